// Shadows and ambient occlusion (--shadows, --ao): the raycaster's light grid against the CPU
// reference's exact rays from every sample, on scenes whose answer can be seen: an opaque
// sphere over a slab (the shadow's position and penumbra) and a slab with a trench (the
// trench's floor occluded, the open top not).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "ingest/test_support.h"
#include "render/raycaster.h"
#include "render/reference.h"

namespace brickray {
namespace {

using testing_support::buildTestStore;
using testing_support::FunctionSource;

// A value that ramps from 1 inside to 0 outside over one voxel at signed distance 0.
double inside(double signedDistance) { return std::clamp(0.5 - signedDistance, 0.0, 1.0); }

class Lighting : public testing::Test {
  protected:
    static void SetUpTestSuite() {
        std::string why;
        if (!vk::Context::available(&why)) return;
        sCtx = new vk::Context();
    }
    static void TearDownTestSuite() { delete sCtx; }
    void SetUp() override {
        if (!sCtx) GTEST_SKIP() << "no Vulkan device";
    }
    static inline vk::Context* sCtx = nullptr;
};

// 96 x 64 x 48 voxels of 1 mm: a slab z in [4, 12] (value 0.5) and a sphere of radius 8 at
// (30, 32, 32) (value 1). The light comes from (-1, 0, 1): the sphere's shadow falls on the
// slab's top around x = 50.
constexpr int kW = 96, kH = 64, kD = 48;
double sphereOverSlab(int64_t x, int64_t y, int64_t z) {
    const double r =
        std::sqrt((x - 30.0) * (x - 30.0) + (y - 32.0) * (y - 32.0) + (z - 32.0) * (z - 32.0));
    const double slab = inside(std::max(4.0 - double(z), double(z) - 12.0));
    return std::max(inside(r - 8), 0.5 * slab);
}

TransferFunction sceneTf() {
    TransferFunction tf;
    tf.points = {{0.0, 0, 0, 0, 0},
                 {0.3, 0.9, 0.9, 0.9, 0},
                 {0.5, 0.9, 0.9, 0.9, 0.6},
                 {0.7, 1.0, 0.55, 0.3, 0.6},
                 {1.0, 1.0, 0.55, 0.3, 0.95}};
    tf.distanceMm = 1;
    return tf;
}

// Looking straight down at the scene, one pixel per mm, every sample at level 0.
RenderSettings topView() {
    RenderSettings s;
    s.camera.eye = {47.5, 31.5, 100};
    s.camera.lookAt = {47.5, 31.5, 0};
    s.camera.up = {0, 1, 0};
    s.camera.orthoHalfHeight = 32;
    s.camera.width = kW;
    s.camera.height = kH;
    s.camera.lodBias = 0;
    s.camera.stepVoxels = 0.5;
    s.tf = sceneTf();
    s.window = std::array<double, 2>{0, 1};
    return s;
}

double luma(const RenderImage& im, uint32_t x, uint32_t y) {
    return 0.299 * im.at(x, y, 0) + 0.587 * im.at(x, y, 1) + 0.114 * im.at(x, y, 2);
}

struct ImageDiff {
    double mean = 0, max = 0;
};
ImageDiff diff(const RenderImage& a, const RenderImage& b) {
    ImageDiff d;
    size_t n = 0;
    for (size_t i = 0; i < a.rgba.size(); ++i) {
        if (i % 4 == 3) continue;
        const double e = std::abs(double(a.rgba[i]) - double(b.rgba[i]));
        d.mean += e;
        d.max = std::max(d.max, e);
        ++n;
    }
    d.mean /= double(n);
    return d;
}

// Along image row y, the slab's shadow on the lit side of the sphere (x from 40 on): where the
// brightness first falls below, and last rises above, the middle of lit and shadowed, with
// sub-pixel interpolation; and the penumbra (10 % to 90 % of the step) at its far edge.
struct ShadowProfile {
    double enter = -1, leave = -1, penumbra = -1, lit = 0, dark = 0;
};
ShadowProfile shadowProfile(const RenderImage& im, uint32_t y) {
    ShadowProfile p;
    p.lit = luma(im, kW - 4, 4);  // the slab far from the sphere and its shadow
    p.dark = 1e9;
    for (uint32_t x = 40; x < kW - 4; ++x) p.dark = std::min(p.dark, luma(im, x, y));
    auto crossing = [&](double level, bool falling, uint32_t from, uint32_t to) {
        for (uint32_t x = from; x + 1 < to; ++x) {
            const double a = luma(im, x, y), b = luma(im, x + 1, y);
            if (falling ? (a >= level && b < level) : (a < level && b >= level))
                return x + (level - a) / (b - a);
        }
        return -1.0;
    };
    const double mid = 0.5 * (p.lit + p.dark);
    p.enter = crossing(mid, true, 38, kW - 4);
    p.leave = crossing(mid, false, uint32_t(std::max(p.enter, 38.0)), kW - 4);
    const double lo = p.dark + 0.1 * (p.lit - p.dark), hi = p.dark + 0.9 * (p.lit - p.dark);
    const double a = crossing(lo, false, uint32_t(std::max(p.enter, 38.0)), kW - 4);
    const double b = crossing(hi, false, uint32_t(std::max(a, 38.0)), kW - 4);
    if (a >= 0 && b >= 0) p.penumbra = b - a;
    return p;
}

// A scene's store, its level 0 for the reference, and a raycaster over it.
struct Scene {
    std::unique_ptr<Store> store;
    DenseVolume vol;
    std::unique_ptr<Raycaster> rc;
};
Scene makeScene(vk::Context& ctx, double (*field)(int64_t, int64_t, int64_t), const char* name,
                int brick = 16) {
    FunctionSource src({kW, kH, kD}, DType::Float32, field);
    Scene sc;
    sc.store = Store::open(buildTestStore(src, name, brick));
    sc.vol = DenseVolume::load(*sc.store);
    sc.rc = std::make_unique<Raycaster>(ctx, *sc.store, PagerOptions{});
    return sc;
}

TEST_F(Lighting, TheSphereCastsItsShadowWhereTheExactRaysPutIt) {
    Scene sc = makeScene(*sCtx, sphereOverSlab, "shadow_scene.brk", 16);
    const DenseVolume& vol = sc.vol;
    Raycaster& rc = *sc.rc;
    RenderSettings s = topView();
    s.shade = true;
    const RenderImage plain = rc.render(s, 50);
    s.shadows = true;
    s.light = Vec3d{-1, 0, 1};
    const RenderImage ref = renderReference(*sc.store, vol, s);
    const uint32_t row = 32;  // through the sphere's centre
    const ShadowProfile pr = shadowProfile(ref, row), pp = shadowProfile(plain, row);
    std::printf("reference: lit %.3f, shadow %.3f, edges %.2f .. %.2f, penumbra %.2f px\n", pr.lit,
                pr.dark, pr.enter, pr.leave, pr.penumbra);
    // The scene is what the test says: a dark shadow with the predicted edges (the sphere's
    // tangent rays from (-1, 0, 1) meet the slab's top, z = 12, at x = 50 -+ 8 sqrt 2 around
    // the sphere's footprint), which the unlit image does not have.
    ASSERT_LT(pr.dark, 0.7 * pr.lit);
    EXPECT_NEAR(pr.leave, 50 + 8 * std::sqrt(2.0), 2.0);
    EXPECT_GT(pp.dark, 0.8 * pp.lit) << "without --shadows the slab is evenly lit";

    for (uint32_t res : {96u, 48u, 24u}) {
        s.lightResolution = res;  // grid levels 0, 1, 2
        RenderStats st;
        const RenderImage gpu = rc.render(s, 50, &st);
        ASSERT_TRUE(st.converged);
        const ImageDiff d = diff(gpu, ref);
        const ShadowProfile pg = shadowProfile(gpu, row);
        std::printf(
            "light grid %u: mean |rgb - ref| %.4f, max %.3f; edges %.2f .. %.2f (ref %.2f .. "
            "%.2f), penumbra %.2f (ref %.2f), shadow %.3f (ref %.3f), lit %.3f\n",
            res, d.mean, d.max, pg.enter, pg.leave, pr.enter, pr.leave, pg.penumbra, pr.penumbra,
            pg.dark, pr.dark, pg.lit);
        const double cell = 96.0 / res;  // grid cell, voxels
        EXPECT_NEAR(pg.leave, pr.leave, 0.5 + 0.5 * cell) << res;
        // (The near edge touches the sphere's image: a coarse grid's penumbra can hide it.)
        if (res >= 48) {
            EXPECT_NEAR(pg.enter, pr.enter, 1.0 + 1.0 * cell) << res;
        }
        EXPECT_NEAR(pg.dark, pr.dark, 0.03 + 0.02 * cell) << res;
        // The penumbra is the grid's: about a cell of it more than the exact rays'.
        EXPECT_LT(pg.penumbra, pr.penumbra + 1.5 * cell + 1) << res;
        // The slab's semi-transparent top shadows itself within a cell: marched at the
        // sample's level, not interpolated from the grid (which alone made the lit slab 0.48 /
        // 0.56 / 0.61 at grids 96 / 48 / 24 against the exact 0.47, mean errors up to 0.13).
        EXPECT_NEAR(pg.lit, pr.lit, 0.015) << res;
        EXPECT_LT(d.mean, 0.01) << res;
        EXPECT_LT(d.max, 0.2) << res;
    }
}

// 96 x 64 x 48: a slab z in [4, 24] with a trench 6 mm wide and 14 mm deep along y at x = 48.
double trenchSlab(int64_t x, int64_t y, int64_t z) {
    const double slab = std::max(4.0 - double(z), double(z) - 24.0);
    const double trench = std::min(3.0 - std::abs(double(x) - 47.5), double(z) - 10.0);
    return 0.5 * inside(std::max(slab, trench));
}

// Nearly opaque: the surface's first samples give the colour.
TransferFunction opaqueTf() {
    TransferFunction tf;
    tf.points = {{0.0, 0, 0, 0, 0}, {0.2, 0.9, 0.9, 0.9, 0}, {0.5, 0.9, 0.9, 0.9, 0.98}};
    tf.distanceMm = 1;
    return tf;
}

TEST_F(Lighting, AmbientOcclusionDarkensTheTrenchAsTheExactRaysDo) {
    Scene sc = makeScene(*sCtx, trenchSlab, "ao_scene.brk", 16);
    const DenseVolume& vol = sc.vol;
    Raycaster& rc = *sc.rc;
    RenderSettings s = topView();
    s.tf = opaqueTf();
    s.ao = true;
    s.aoRadiusMm = 6;
    s.ambient = 0.6;
    s.diffuse = 0.4;
    for (uint32_t dirs : {6u, 14u, 26u}) {
        s.aoDirections = dirs;
        const RenderImage ref = renderReference(*sc.store, vol, s);
        const double top = luma(ref, 20, 32), floor = luma(ref, 47, 32);
        const RenderStats st{};
        const RenderImage gpu = rc.render(s, 50);
        const ImageDiff d = diff(gpu, ref);
        const double gTop = luma(gpu, 20, 32), gFloor = luma(gpu, 47, 32);
        std::printf(
            "ao %u directions: top %.3f floor %.3f (reference %.3f %.3f); mean |rgb - ref| "
            "%.4f, max %.3f\n",
            dirs, gTop, gFloor, top, floor, d.mean, d.max);
        // Six axis directions see the trench's floor and the open top alike (their sideways
        // rays run inside the surface's own layer in both); the diagonals tell them apart.
        if (dirs > 6) {
            ASSERT_LT(floor, 0.9 * top) << "the trench's floor is occluded";
            EXPECT_LT(gFloor, 0.9 * gTop) << "the trench's floor is occluded";
        }
        EXPECT_NEAR(gTop, top, 0.07);
        EXPECT_NEAR(gFloor, floor, 0.07);
        EXPECT_LT(d.mean, 0.07);
        EXPECT_LT(d.max, 0.25);
        // Without AO the floor is as bright as the top (the opacity behind both saturates).
        RenderSettings u = s;
        u.ao = false;
        const RenderImage flat = rc.render(u, 50);
        EXPECT_NEAR(luma(flat, 47, 32), luma(flat, 20, 32), 0.02);
        (void)st;
    }
}

TEST_F(Lighting, AFrameDrawnBeforeTheLightGridsBricksArriveIsDrawnAgain) {
    // A store larger than one frame's first loads: the first frame's grid samples coarse
    // ancestors; the converged render must equal a render on a warm cache.
    FunctionSource src({kW, kH, kD}, DType::Float32, sphereOverSlab);
    auto store = Store::open(buildTestStore(src, "shadow_scene_cold.brk", 8));
    RenderSettings s = topView();
    s.shade = true;
    s.shadows = true;
    s.light = Vec3d{-1, 0.3, 1};
    s.lightResolution = 48;
    Raycaster cold(*sCtx, *store, PagerOptions{});
    RenderStats st;
    const RenderImage first = cold.render(s, 50, &st);
    ASSERT_TRUE(st.converged);
    const uint64_t passes = cold.lightGridPasses();
    const RenderImage again = cold.render(s, 50);
    EXPECT_EQ(cold.lightGridPasses(), passes) << "the complete grid is kept";
    EXPECT_GE(passes, 2u) << "the first grid met missing bricks and was drawn again";
    const ImageDiff d = diff(first, again);
    std::printf("cold render: %d frames; against a warm render max %.2e\n", st.frames, d.max);
    EXPECT_EQ(d.max, 0.0);
    // Another light: a new grid.
    s.light = Vec3d{1, 0.3, 1};
    const RenderImage other = cold.render(s, 50);
    EXPECT_GT(cold.lightGridPasses(), passes);
    EXPECT_GT(diff(other, again).max, 0.1);
}

// Iso surfaces: exact rays from the hit (no grid), hard shadows and hemisphere occlusion.
TEST_F(Lighting, IsoSurfacesCastHardShadowsAndTakeOcclusionLikeTheReference) {
    Scene sc = makeScene(*sCtx, sphereOverSlab, "iso_shadow_scene.brk", 16);
    const DenseVolume& vol = sc.vol;
    Raycaster& rc = *sc.rc;
    RenderSettings s = topView();
    s.tf.reset();
    s.mode = Mode::Iso;
    s.iso = 0.25;  // the slab's and the sphere's surfaces
    s.shadows = true;
    s.light = Vec3d{-1, 0, 1};
    const RenderImage ref = renderReference(*sc.store, vol, s);
    const RenderImage gpu = rc.render(s, 50);
    const ShadowProfile pr = shadowProfile(ref, 32), pg = shadowProfile(gpu, 32);
    size_t off = 0;
    for (size_t i = 0; i < gpu.rgba.size(); i += 4)
        off += std::abs(gpu.rgba[i] - ref.rgba[i]) > 0.05;
    std::printf(
        "iso shadows: edge %.2f (ref %.2f), shadow %.3f lit %.3f (ref %.3f %.3f); %zu of %u "
        "pixels differ > 0.05\n",
        pg.leave, pr.leave, pg.dark, pg.lit, pr.dark, pr.lit, off, kW * kH);
    ASSERT_LT(pr.dark, 0.6 * pr.lit);
    EXPECT_NEAR(pr.leave, 50 + 8 * std::sqrt(2.0), 2.0);
    EXPECT_NEAR(pg.leave, pr.leave, 1.0);
    EXPECT_NEAR(pg.dark, pr.dark, 0.01);
    EXPECT_NEAR(pg.lit, pr.lit, 0.01);
    EXPECT_LT(double(off), 0.03 * kW * kH) << "only the hard shadow's edge pixels differ";

    Scene tsc = makeScene(*sCtx, trenchSlab, "iso_ao_scene.brk", 16);
    const DenseVolume& tvol = tsc.vol;
    Raycaster& trc = *tsc.rc;
    RenderSettings a = topView();
    a.tf.reset();
    a.mode = Mode::Iso;
    a.iso = 0.25;
    a.ao = true;
    a.aoRadiusMm = 6;
    a.aoDirections = 26;
    a.ambient = 0.6;  // (no specular: the top stays below 1)
    a.diffuse = 0.2;
    a.specular = 0;
    const RenderImage aref = renderReference(*tsc.store, tvol, a);
    const RenderImage agpu = trc.render(a, 50);
    const ImageDiff d = diff(agpu, aref);
    const double top = luma(aref, 20, 32), floor = luma(aref, 47, 32);
    std::printf("iso ao: top %.3f floor %.3f (reference %.3f %.3f); mean %.4f max %.3f\n",
                luma(agpu, 20, 32), luma(agpu, 47, 32), top, floor, d.mean, d.max);
    ASSERT_LT(floor, 0.85 * top) << "the trench's floor is occluded";
    EXPECT_NEAR(luma(agpu, 20, 32), top, 0.01);
    EXPECT_NEAR(luma(agpu, 47, 32), floor, 0.03);
    EXPECT_LT(d.mean, 0.01);
}

TEST(LightingSettings, DirectionsAndDefaults) {
    const auto& dirs = aoDirectionTable();
    for (size_t i = 0; i < 26; ++i) {
        EXPECT_NEAR(norm(dirs[i]), 1.0, 1e-12);
        int nonZero = 0;
        for (double c : dirs[i]) nonZero += std::abs(c) > 1e-9;
        EXPECT_EQ(nonZero, i < 6 ? 1 : i < 14 ? 3 : 2) << i;  // axes, corners, edges
    }
    StoreMeta m;
    m.dims = {301, 370, 316};
    for (int l = 0; l < 5; ++l) m.levels.push_back(LevelMeta{levelDims(m.dims, l)});
    EXPECT_EQ(lightGridLevel(m, 96), 2);   // 93 voxels on the longest axis
    EXPECT_EQ(lightGridLevel(m, 256), 1);  // 185
    EXPECT_EQ(lightGridLevel(m, 8), 4);    // the coarsest, 24
    RenderSettings s;
    s.camera.eye = {0, -100, 0};
    s.camera.lookAt = {0, 0, 0};
    s.camera.up = {0, 0, 1};
    s.shadows = true;
    m.affine = Mat4();
    m.histogram.lo = 0;
    m.histogram.hi = 1;
    m.histogram.counts.assign(kHistogramBins, 1);
    m.valueScale = 1;
    ResolvedSettings r = resolveSettings(s, m);
    // Above (+z) and behind (-y, towards the eye).
    EXPECT_NEAR(r.lightDir[0], 0, 1e-12);
    EXPECT_NEAR(r.lightDir[1], -std::sqrt(0.5), 1e-12);
    EXPECT_NEAR(r.lightDir[2], std::sqrt(0.5), 1e-12);
    EXPECT_NEAR(r.aoRadiusMm, 3 * 4, 1e-12);  // 3 cells of level 2 (1 mm voxels)
    s.mode = Mode::Mip;
    EXPECT_FALSE(resolveSettings(s, m).lit()) << "MIP has no lit samples";
    s.mode = Mode::Iso;
    EXPECT_TRUE(resolveSettings(s, m).lit());
    s.mode = Mode::Dvr;
    s.light = Vec3d{0, 0, 0};
    EXPECT_THROW(resolveSettings(s, m), SettingError);
    s.light.reset();
    s.aoDirections = 7;
    EXPECT_THROW(resolveSettings(s, m), SettingError);
    s.aoDirections = 14;
    s.aoStrength = 1.5;
    EXPECT_THROW(resolveSettings(s, m), SettingError);
}

}  // namespace
}  // namespace brickray
