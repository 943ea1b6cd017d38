#pragma once
/// Exact ray-triangle intersection of a scene's meshes for the CPU references (hybrid
/// rendering): a bounding volume hierarchy over every triangle (median splits, 4 per leaf) and
/// Moller-Trumbore tests in double precision. The GPU draws the same surfaces by depth peeling;
/// a ray's hits here are its layers there: the first n distinct surfaces front to back.
#include <array>
#include <vector>

#include "core/math.h"
#include "render/render_settings.h"

namespace brickray {

struct MeshHit {
    double t = 0;                   ///< world mm along the unit direction
    Vec3d normal{0, 0, 0};          ///< unit, interpolated from the vertices (0: none)
    std::array<double, 4> color{};  ///< the mesh's colour and opacity
};

/// Where a ray with these hits stops taking samples: its first opaque hit, or tf.
double firstOpaqueT(const std::vector<MeshHit>& hits, double tf);

class MeshTracer {
  public:
    explicit MeshTracer(const std::vector<SceneMesh>& meshes);
    bool empty() const { return mTris.empty(); }
    /// The first `maxHits` hits of origin + t dir with t >= 0, nearest first; hits within 1e-9
    /// mm of each other (a ray through a shared edge or vertex) count once.
    std::vector<MeshHit> hits(const Vec3d& origin, const Vec3d& dir, size_t maxHits) const;

  private:
    struct Tri {
        Vec3d p[3], n[3];
        uint32_t mesh;
    };
    struct Node {
        Vec3d lo, hi;
        uint32_t first = 0, count = 0;  ///< leaf: triangles [first, first + count)
        uint32_t left = 0, right = 0;   ///< inner (count 0): children
    };
    uint32_t build(uint32_t first, uint32_t count);
    std::vector<Tri> mTris;
    std::vector<Node> mNodes;
    std::vector<std::array<double, 4>> mColors;
};

}  // namespace brickray
