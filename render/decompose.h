#pragma once
/// The split of a volume among the processes of a distributed render: a k-d tree over the
/// level-0 brick grid, balanced by the bricks' stored bytes, its split planes on brick
/// boundaries of as many levels as the balance allows; and the visibility order of its leaves
/// from a camera (the sort-last compositing order).
#include <vector>

#include "core/math.h"
#include "render/camera.h"
#include "render/render_settings.h"

namespace brickray {

class Store;

struct KdDecomposition {
    struct Node {
        int axis = -1;  ///< split axis (0 x, 1 y, 2 z); -1: a leaf
        int64_t split =
            0;  ///< split position in level-0 bricks: left [lo, split), right [split, hi)
        int left = -1, right = -1;  ///< child nodes
        int leaf = -1;              ///< leaves: the region's index
    };
    struct Region {
        Vec3i lo{0, 0, 0}, hi{0, 0, 0};  ///< level-0 brick box [lo, hi) (empty: lo == hi)
        uint64_t weight = 0;             ///< the bricks' stored bytes (+1 per brick)
    };
    std::vector<Node> nodes;  ///< nodes[0] is the root
    std::vector<Region> regions;
    int brickEdge = 32;
    Vec3i dims{0, 0, 0};  ///< level-0 voxels
    /// Every split plane lies on a brick boundary of levels 0 .. alignLevel.
    int alignLevel = 0;

    /// Region i as the box the raycaster takes (level-0 corner coordinates, the last bricks
    /// clipped to the volume).
    RenderRegion renderRegion(int i) const;
    /// The regions front to back along the rays of camera v through a volume with voxel ->
    /// world affine m (a convex partition: one order serves every ray of a view).
    std::vector<int> visibilityOrder(const Camera& v, const Mat4& m) const;
};

/// Splits a level-0 brick grid with the given per-brick weights (x fastest) into n regions.
/// Splits halve the process count and put the plane where the weights divide in that ratio,
/// on the coarsest brick boundary (of levels up to maxLevel) within 5% of the ideal, along the
/// longest axis that can be split; a grid with fewer bricks than n leaves some regions empty.
KdDecomposition decomposeGrid(const Vec3i& bricks, const std::vector<uint64_t>& weights, int n,
                              int maxLevel);
/// The split of a store's level 0 (weights: stored bytes + 1 per brick) into n regions.
KdDecomposition decomposeStore(const Store& store, int n);

/// A fused scene's split: over the first store's level-0 grid, weighted by the stored bytes of
/// every store's level-0 bricks where they lie in the world (a brick counts in the grid brick
/// under its centre, clamped to the grid), so ranks balance the bytes of all the volumes.
/// worldFromVoxel[i]: store i's voxel -> world matrix (its registration times its affine).
KdDecomposition decomposeScene(const std::vector<const Store*>& stores,
                               const std::vector<Mat4>& worldFromVoxel, int n);
/// Adds bricks of another volume to a grid's weights: each brick (level-0 voxel box
/// [lo, lo + edge) of that volume, its stored bytes) counts in the grid brick that holds its
/// centre, mapped by toGrid (that volume's voxels -> the grid's level-0 voxels).
void addWeights(const Vec3i& bricks, int brickEdge, std::vector<uint64_t>& weights,
                const Mat4& toGrid, int otherBrickEdge,
                const std::vector<std::pair<Vec3i, uint64_t>>& otherBricks);

}  // namespace brickray
