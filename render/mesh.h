#pragma once
/// Isosurfaces of a store as triangle meshes (`brickray mesh`): the bricks the surface passes
/// through are copied into sparse OpenVDB grids, a brick layer at a time (memory follows the
/// surface, not the volume), and meshed by OpenVDB's volumeToMesh, whose points are shared by
/// neighbouring polygons (welded across brick faces and slabs). Inside is where values lie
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

/// How extractIsosurface works through the level, and what it reports.
struct MeshStatsOut {
    uint64_t peakSlabVoxels = 0;  ///< voxels held for the largest slab
};
struct MeshOptions {
    /// One brick layer at a time (memory follows the surface's bricks in one layer, not the
    /// volume's); false: the whole level in one grid (the comparison the tests make).
    bool slabs = true;
    /// > 0: a slab needing more bytes of voxels is refused (UsageError naming the budget).
    uint64_t memoryBudgetBytes = 0;
    MeshStatsOut* stats = nullptr;
};

/// The iso surface at `iso` (data units) of level `level`; label: the surface of the voxels
/// holding that id (nearest neighbour ids; iso is then 0.5 of the indicator). Only the bricks
/// whose values (apron included) reach both sides of the surface are read into the grid, a
/// brick layer at a time with two voxels of its neighbours; the other stored bricks become
/// constant tiles of their side. Each slab keeps the polygons whose points lie in its cells
/// and welds the points it shares with the last slab (the same cells, the same values: the
/// same points), so the surface is the whole level's, welded across every brick face.
Mesh extractIsosurface(const Store& store, double iso, int level,
                       std::optional<uint32_t> label = std::nullopt, const MeshOptions& opts = {});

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
