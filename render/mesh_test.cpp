// The slab mesher (extractIsosurface a brick layer at a time) against the whole level meshed in
// one grid: the same triangles, point for point, welded into a watertight surface, for integer
// data with voxels exactly at the iso value, floats, labels, odd dimensions and several brick
// sizes; and the slab holds fewer voxels than the level.
#include "render/mesh.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>

#include "ingest/test_support.h"

namespace brickray {
namespace {

using testing_support::buildTestStore;
using testing_support::FunctionSource;

// The triangles as sets of their corners' positions (order-free), and the points' count.
std::multiset<std::array<float, 9>> triangleSet(const Mesh& m) {
    std::multiset<std::array<float, 9>> out;
    for (const auto& t : m.triangles) {
        std::array<std::array<float, 3>, 3> c = {m.points[t[0]], m.points[t[1]], m.points[t[2]]};
        std::sort(c.begin(), c.end());
        out.insert(
            {c[0][0], c[0][1], c[0][2], c[1][0], c[1][1], c[1][2], c[2][0], c[2][1], c[2][2]});
    }
    return out;
}

void expectSameSurface(const Store& store, double iso, std::optional<uint32_t> label,
                       const char* what) {
    MeshStatsOut slabStats, wholeStats;
    MeshOptions slabs, whole;
    slabs.stats = &slabStats;
    whole.slabs = false;
    whole.stats = &wholeStats;
    const Mesh a = extractIsosurface(store, iso, 0, label, slabs);
    const Mesh b = extractIsosurface(store, iso, 0, label, whole);
    ASSERT_GT(b.triangles.size(), 100u) << what;
    EXPECT_EQ(a.points.size(), b.points.size()) << what;
    EXPECT_EQ(a.triangles.size(), b.triangles.size()) << what;
    EXPECT_TRUE(triangleSet(a) == triangleSet(b)) << what << ": the slabs' triangles differ";
    const MeshStats sa = meshStats(a), sb = meshStats(b);
    EXPECT_EQ(sa.boundaryEdges, sb.boundaryEdges) << what;
    EXPECT_EQ(sa.nonManifoldEdges, 0u) << what;
    EXPECT_EQ(sa.euler, sb.euler) << what;
    EXPECT_NEAR(sa.area, sb.area, 1e-6 * sb.area) << what;
    EXPECT_LT(slabStats.peakSlabVoxels, wholeStats.peakSlabVoxels) << what;
    std::printf(
        "%s: %zu triangles, Euler %lld, %llu boundary edges; slab %llu voxels, level %llu\n", what,
        a.triangles.size(), (long long)sa.euler, (unsigned long long)sa.boundaryEdges,
        (unsigned long long)slabStats.peakSlabVoxels,
        (unsigned long long)wholeStats.peakSlabVoxels);
}

TEST(SlabMesher, GivesTheWholeLevelsSurfaceForEveryKindOfVolume) {
    // uint8 rings of integer values: many voxels sit exactly at the iso value 100.
    auto rings = [](int64_t x, int64_t y, int64_t z) {
        const double r =
            std::sqrt((x - 30.3) * (x - 30.3) + (y - 27.9) * (y - 27.9) + (z - 33.1) * (z - 33.1));
        return std::round(std::clamp(200 - 6 * r + 40 * std::sin(0.4 * x), 0.0, 255.0));
    };
    for (int brick : {8, 16}) {
        FunctionSource src({61, 57, 67}, DType::UInt8, rings);
        auto store = Store::open(buildTestStore(src, "slab_rings.brk", brick));
        expectSameSurface(*store, 100, std::nullopt,
                          brick == 8 ? "uint8 rings, bricks 8" : "uint8 rings, bricks 16");
    }
    // Float blobs touching the volume's faces (open there: the surface closes on the background).
    FunctionSource blobs({48, 40, 52}, DType::Float32, [](int64_t x, int64_t y, int64_t z) {
        return std::sin(0.31 * x) * std::cos(0.27 * y) + std::sin(0.23 * z + 0.5 * x);
    });
    auto fb = Store::open(buildTestStore(blobs, "slab_blobs.brk", 16));
    expectSameSurface(*fb, 0.3, std::nullopt, "float blobs");
    // Labels: two ids in boxes that cross brick layers.
    FunctionSource labels({40, 40, 50}, DType::UInt8, [](int64_t x, int64_t y, int64_t z) {
        if (x > 5 && x < 30 && y > 8 && y < 33 && z > 3 && z < 45)
            return (x + z) % 17 < 9 ? 3.0 : 7.0;
        return 0.0;
    });
    auto lb = Store::open(buildTestStore(labels, "slab_labels.brk", 8));
    expectSameSurface(*lb, 0.5, 3u, "label 3");
}

TEST(SlabMesher, RefusesASlabAboveTheBudgetNamingIt) {
    FunctionSource src({40, 40, 40}, DType::Float32,
                       [](int64_t x, int64_t, int64_t) { return std::sin(0.5 * x); });
    auto store = Store::open(buildTestStore(src, "slab_budget.brk", 16));
    MeshOptions o;
    o.memoryBudgetBytes = 1000;
    try {
        extractIsosurface(*store, 0, 0, std::nullopt, o);
        FAIL() << "no error";
    } catch (const UsageError& e) {
        EXPECT_NE(std::string(e.what()).find("--memory-budget"), std::string::npos) << e.what();
    }
}

}  // namespace
}  // namespace brickray
