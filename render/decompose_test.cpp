#include "render/decompose.h"

#include <gtest/gtest.h>

#include <set>

namespace brickray {
namespace {

std::vector<uint64_t> uniform(const Vec3i& b, uint64_t w = 10) {
    return std::vector<uint64_t>(size_t(b[0] * b[1] * b[2]), w);
}

/// Every brick lies in exactly one region.
void expectPartition(const KdDecomposition& d, const Vec3i& b) {
    for (int64_t z = 0; z < b[2]; ++z)
        for (int64_t y = 0; y < b[1]; ++y)
            for (int64_t x = 0; x < b[0]; ++x) {
                int owners = 0;
                for (const auto& r : d.regions)
                    if (x >= r.lo[0] && x < r.hi[0] && y >= r.lo[1] && y < r.hi[1] &&
                        z >= r.lo[2] && z < r.hi[2])
                        ++owners;
                EXPECT_EQ(owners, 1) << x << "," << y << "," << z;
            }
}

TEST(Decompose, UniformGridSplitsEvenlyOnCoarseBoundaries) {
    const Vec3i b{8, 8, 8};
    for (int n : {1, 2, 3, 4, 8}) {
        KdDecomposition d = decomposeGrid(b, uniform(b), n, 3);
        ASSERT_EQ(d.regions.size(), size_t(n));
        expectPartition(d, b);
        uint64_t total = 0;
        for (const auto& r : d.regions) total += r.weight;
        EXPECT_EQ(total, 10u * 512u);
        for (const auto& r : d.regions)
            EXPECT_NEAR(double(r.weight), double(total) / n, 0.2 * total / n) << n;
    }
    // Two and four regions of a uniform 8^3 grid split at 4 bricks: on level-2 boundaries.
    EXPECT_EQ(decomposeGrid(b, uniform(b), 2, 3).alignLevel, 2);
    EXPECT_EQ(decomposeGrid(b, uniform(b), 4, 3).alignLevel, 2);
}

TEST(Decompose, BalancesByWeightNotByVolume) {
    // All the weight in the first two x layers: the split goes there.
    const Vec3i b{8, 2, 2};
    std::vector<uint64_t> w(32, 1);
    for (int z = 0; z < 2; ++z)
        for (int y = 0; y < 2; ++y)
            w[size_t((z * 2 + y) * 8 + 0)] = w[size_t((z * 2 + y) * 8 + 1)] = 1000;
    KdDecomposition d = decomposeGrid(b, w, 2, 3);
    expectPartition(d, b);
    EXPECT_EQ(d.nodes[0].axis, 0);
    EXPECT_EQ(d.nodes[0].split, 1);
    EXPECT_EQ(d.alignLevel, 0);
}

TEST(Decompose, OtherVolumesWeighWhereTheyLieInTheWorld) {
    // A second volume at half the resolution (its voxel v is the grid's 2v + 0.5): its brick
    // (2, 0, 0) is centred on grid voxel (79.5, 15.5, 15.5), on the corner of grid bricks 4/5,
    // 0/1, 0/1 (rounded up: (5, 1, 1)); one beyond the grid's -x and +z faces counts in the
    // edge brick (0, 1, 1). With the bytes there the split moves to them.
    const Vec3i b{8, 2, 2};
    std::vector<uint64_t> w(32, 1);
    const Mat4 toGrid = Mat4::translate(0.5, 0.5, 0.5) * Mat4::scale(2, 2, 2);
    addWeights(b, 16, w, toGrid, 16, {{{2, 0, 0}, 5000}, {{-3, 0, 1}, 7}});
    auto at = [&](int x, int y, int z) { return w[size_t((z * 2 + y) * 8 + x)]; };
    EXPECT_EQ(at(5, 1, 1), 5001u);
    EXPECT_EQ(at(0, 1, 1), 8u);
    EXPECT_EQ(at(0, 0, 0), 1u);
    const KdDecomposition d = decomposeGrid(b, w, 2, 3);
    expectPartition(d, b);
    EXPECT_EQ(d.nodes[0].axis, 0);
    EXPECT_GE(d.nodes[0].split, 5);
    EXPECT_LE(d.nodes[0].split, 6);
}

TEST(Decompose, MoreRegionsThanBricksLeavesSomeEmpty) {
    const Vec3i b{1, 1, 2};
    KdDecomposition d = decomposeGrid(b, uniform(b), 4, 1);
    ASSERT_EQ(d.regions.size(), 4u);
    expectPartition(d, b);
    Camera v;
    v.eye = {0, 0, -100};
    v.lookAt = {0, 0, 0};
    std::vector<int> order = d.visibilityOrder(v, Mat4{});
    EXPECT_EQ(std::set<int>(order.begin(), order.end()).size(), 4u);
}

TEST(Decompose, VisibilityOrderIsNearFirst) {
    const Vec3i b{4, 1, 1};
    KdDecomposition d = decomposeGrid(b, uniform(b), 4, 2);
    d.brickEdge = 32;
    d.dims = {128, 32, 32};
    // Regions by x: find each region's x start.
    auto order = [&](const Camera& v) {
        std::vector<int64_t> xs;
        for (int i : d.visibilityOrder(v, Mat4{})) xs.push_back(d.regions[size_t(i)].lo[0]);
        return xs;
    };
    Camera fromLeft;
    fromLeft.eye = {-500, 16, 16};
    fromLeft.lookAt = {64, 16, 16};
    EXPECT_EQ(order(fromLeft), (std::vector<int64_t>{0, 1, 2, 3}));
    Camera fromRight = fromLeft;
    fromRight.eye = {600, 16, 16};
    EXPECT_EQ(order(fromRight), (std::vector<int64_t>{3, 2, 1, 0}));
    // An eye inside: the region holding it first, then outwards on each side in turn.
    Camera inside = fromLeft;
    inside.eye = {70, 16, 16};
    std::vector<int64_t> in = order(inside);
    EXPECT_EQ(in.front(), 2);
    // Orthographic: by the view direction.
    Camera ortho = fromRight;
    ortho.orthoHalfHeight = 50;
    EXPECT_EQ(order(ortho), (std::vector<int64_t>{3, 2, 1, 0}));
    // The regions' boxes for the raycaster: shared faces at brick boundaries, outer faces open.
    RenderRegion r1 = d.renderRegion(1);
    EXPECT_EQ(r1.lo[0], 32.0);
    EXPECT_EQ(r1.hi[0], 64.0);
    EXPECT_LT(d.renderRegion(0).lo[0], 0.0);
    EXPECT_GT(d.renderRegion(3).hi[0], 128.0);
}

}  // namespace
}  // namespace brickray
