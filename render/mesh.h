#pragma once
/// Isosurfaces of a store as triangle meshes (`brickray mesh`): one level's bricks are copied
/// into a sparse OpenVDB grid (absent bricks stay background tiles, so memory follows the
/// stored voxels, not the volume's box) and meshed by OpenVDB's volumeToMesh, whose points are
/// shared by neighbouring polygons (welded across brick faces). Inside is where values lie
/// above the iso value (a density; level sets: below), triangles wind counter-clockwise seen
/// from outside, normals are the normalised negative gradient (world, central differences).
/// A label volume gives one surface per selected id (inside: voxels holding that id).
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "core/math.h"
#include "ingest/store_reader.h"

namespace brickray {

struct Mesh {
    std::vector<std::array<float, 3>> points, normals;
    std::vector<std::array<uint32_t, 3>> triangles;
    std::string name;  ///< the label's name for per-label surfaces, else ""
};

/// The iso surface at `iso` (data units) of level `level`; label: the surface of the voxels
/// holding that id (nearest neighbour ids; iso is then 0.5 of the indicator).
Mesh extractIsosurface(const Store& store, double iso, int level,
                       std::optional<uint32_t> label = std::nullopt);

/// Topology and measures of a mesh: edges used by one triangle (boundary) or more than two
/// (non-manifold), the Euler characteristic V - E + F, area (mm^2) and enclosed volume (mm^3,
/// by the divergence theorem; negative when the triangles wind inward).
struct MeshStats {
    uint64_t vertices = 0, triangles = 0, edges = 0, boundaryEdges = 0, nonManifoldEdges = 0;
    int64_t euler = 0;
    double area = 0, volume = 0;
};
MeshStats meshStats(const Mesh& m);

/// Reads a triangle mesh (OBJ, PLY, STL, OFF, glTF... through Assimp) in the file's units
/// (world mm): polygons triangulated, identical vertices joined, smooth normals where the file
/// has none; every mesh of the file's scene in one. IoError names the file and the problem.
Mesh readMeshFile(const std::string& path);

/// Writes meshes to .obj (one object per mesh, normals) or .ply (binary little-endian, one mesh
/// or all merged) through a temporary name; IoError names the file.
void writeMeshes(const std::string& path, const std::vector<Mesh>& meshes);

}  // namespace brickray
