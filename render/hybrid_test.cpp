// Hybrid rendering (--mesh): meshes rasterised into depth-peeled layers and composited with the
// raycaster's samples, against the CPU reference that intersects the same triangles exactly.
// The scene says what is right: opaque spheres in front of, inside and behind a dense block,
// a semi-transparent sphere through it (two layers per ray), an iso surface, and a sphere in
// the block's shadow.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "ingest/test_support.h"
#include "render/fusion.h"
#include "render/fusion_reference.h"
#include "render/mesh.h"
#include "render/mesh_trace.h"
#include "render/raycaster.h"
#include "render/reference.h"

namespace brickray {
namespace {

using testing_support::buildTestStore;
using testing_support::FunctionSource;

constexpr int kN = 64;  // voxels per axis, 1 mm, world = voxel index

// A dense block x in [4, 36], y in [4, 60], z in [28, 36] (value 1, soft by one voxel).
double block(int64_t x, int64_t y, int64_t z) {
    const double d = std::max({4.0 - x, x - 36.0, 4.0 - y, y - 60.0, 28.0 - z, z - 36.0});
    return std::clamp(0.5 - d, 0.0, 1.0);
}

TransferFunction blockTf() {
    TransferFunction tf;
    tf.points = {{0.0, 0, 0, 0, 0}, {0.3, 0.2, 0.9, 0.3, 0}, {1.0, 0.2, 0.9, 0.3, 0.5}};
    tf.distanceMm = 1;
    return tf;
}

// A UV sphere (counter-clockwise seen from outside, unit normals).
std::shared_ptr<const Mesh> sphereMesh(Vec3d c, double r, int nu = 48, int nv = 24) {
    auto m = std::make_shared<Mesh>();
    auto vertex = [&](double th, double ph) {
        const Vec3d n{std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th)};
        m->points.push_back(
            {float(c[0] + r * n[0]), float(c[1] + r * n[1]), float(c[2] + r * n[2])});
        m->normals.push_back({float(n[0]), float(n[1]), float(n[2])});
    };
    vertex(0, 0);
    for (int j = 1; j < nv; ++j)
        for (int i = 0; i < nu; ++i) vertex(M_PI * j / nv, 2 * M_PI * i / nu);
    vertex(M_PI, 0);
    auto at = [&](int j, int i) { return uint32_t(1 + (j - 1) * nu + (i % nu)); };
    const uint32_t last = uint32_t(m->points.size() - 1);
    for (int i = 0; i < nu; ++i) m->triangles.push_back({0, at(1, i), at(1, i + 1)});
    for (int j = 1; j < nv - 1; ++j)
        for (int i = 0; i < nu; ++i) {
            m->triangles.push_back({at(j, i), at(j + 1, i), at(j + 1, i + 1)});
            m->triangles.push_back({at(j, i), at(j + 1, i + 1), at(j, i + 1)});
        }
    for (int i = 0; i < nu; ++i) m->triangles.push_back({last, at(nv - 1, i + 1), at(nv - 1, i)});
    return m;
}

// Looking down -z at the whole volume, one pixel per mm: pixel (i, j)'s ray is at world
// (i, 63 - j).
RenderSettings topView() {
    RenderSettings s;
    s.camera.eye = {31.5, 31.5, 100};
    s.camera.lookAt = {31.5, 31.5, 0};
    s.camera.up = {0, 1, 0};
    s.camera.orthoHalfHeight = 32;
    s.camera.width = s.camera.height = kN;
    s.camera.lodBias = 0;
    s.camera.stepVoxels = 0.5;
    s.tf = blockTf();
    s.window = std::array<double, 2>{0, 1};
    return s;
}

struct Px {
    double r, g, b;
};
Px pixelAt(const RenderImage& im, double wx, double wy) {
    const uint32_t x = uint32_t(std::lround(wx)), y = uint32_t(std::lround(63 - wy));
    return {im.at(x, y, 0), im.at(x, y, 1), im.at(x, y, 2)};
}

// Mean |rgb - ref|, and the fraction of pixels off by more than 0.05 (silhouette pixels, where a
// pixel centre on a triangle edge may fall to either side).
struct ImageDiff {
    double mean = 0, max = 0, offFraction = 0;
};
ImageDiff diff(const RenderImage& a, const RenderImage& b) {
    ImageDiff d;
    const size_t n = size_t(a.width) * a.height;
    size_t off = 0;
    for (size_t p = 0; p < n; ++p) {
        double worst = 0;
        for (int c = 0; c < 3; ++c) {
            const double e = std::abs(double(a.rgba[p * 4 + c]) - double(b.rgba[p * 4 + c]));
            d.mean += e / 3;
            worst = std::max(worst, e);
        }
        d.max = std::max(d.max, worst);
        off += worst > 0.05;
    }
    d.mean /= double(n);
    d.offFraction = double(off) / double(n);
    return d;
}

class Hybrid : public testing::Test {
  protected:
    static void SetUpTestSuite() {
        std::string why;
        if (!vk::Context::available(&why)) return;
        sCtx = new vk::Context();
        FunctionSource src({kN, kN, kN}, DType::Float32, block);
        sStore = Store::open(buildTestStore(src, "hybrid_block.brk", 16)).release();
        sVol = new DenseVolume(DenseVolume::load(*sStore));
        sRc = new Raycaster(*sCtx, *sStore, PagerOptions{});
    }
    static void TearDownTestSuite() {
        delete sRc;
        delete sVol;
        delete sStore;
        delete sCtx;
    }
    void SetUp() override {
        if (!sCtx) GTEST_SKIP() << "no Vulkan device";
    }
    static void compare(const RenderSettings& s, const char* what, double meanBound,
                        double offBound) {
        RenderStats st;
        const RenderImage gpu = sRc->render(s, 50, &st);
        ASSERT_TRUE(st.converged) << what;
        const RenderImage ref = renderReference(*sStore, *sVol, s);
        const ImageDiff d = diff(gpu, ref);
        std::printf("%s (%s): mean |rgb - ref| %.4f, max %.3f, %.2f%% of pixels off by > 0.05\n",
                    what, st.variant.c_str(), d.mean, d.max, 100 * d.offFraction);
        EXPECT_LT(d.mean, meanBound) << what;
        EXPECT_LT(d.offFraction, offBound) << what;
    }
    static inline vk::Context* sCtx = nullptr;
    static inline Store* sStore = nullptr;
    static inline DenseVolume* sVol = nullptr;
    static inline Raycaster* sRc = nullptr;
};

TEST_F(Hybrid, MeshesInFrontOfInsideAndBehindTheBlockComeOutInDepthOrder) {
    RenderSettings s = topView();
    const RenderImage plain = sRc->render(s, 50);
    // Red in front of the block (z 41 ... 51), blue inside it 1 mm under its top (z 26 ... 35),
    // red behind it (z 11 ... 21); all opaque.
    s.meshes = {{sphereMesh({16, 32, 46}, 5), {1, 0.1, 0.1, 1}},
                {sphereMesh({26, 32, 31}, 4), {0.1, 0.2, 1, 1}},
                {sphereMesh({24, 16, 16}, 5), {1, 0.1, 0.1, 1}}};
    const RenderImage gpu = sRc->render(s, 50);
    const RenderImage ref = renderReference(*sStore, *sVol, s);
    for (const RenderImage* im : {&gpu, &ref}) {
        const char* who = im == &gpu ? "gpu" : "reference";
        const Px front = pixelAt(*im, 16, 32), inside = pixelAt(*im, 26, 32),
                 behind = pixelAt(*im, 24, 16), bare = pixelAt(plain, 24, 16);
        std::printf("%s: front %.3f %.3f %.3f, inside %.3f %.3f %.3f, behind %.3f %.3f %.3f\n", who,
                    front.r, front.g, front.b, inside.r, inside.g, inside.b, behind.r, behind.g,
                    behind.b);
        // In front: the mesh's red (with the headlight's white highlight), none of the
        // block's green.
        EXPECT_GT(front.r, front.g + 0.4) << who;
        EXPECT_NEAR(front.g, front.b, 0.02) << who;
        // Inside: the blue mesh through 1 mm of the block (opacity 0.5 per mm).
        EXPECT_GT(inside.b, 0.2) << who;
        EXPECT_GT(inside.g, 0.2) << who;
        // Behind 8 mm of it: the block as without the mesh.
        EXPECT_NEAR(behind.r, bare.r, 0.01) << who;
        EXPECT_NEAR(behind.g, bare.g, 0.01) << who;
    }
    compare(s, "opaque spheres, orthographic", 0.004, 0.02);
}

TEST_F(Hybrid, ASemiTransparentSphereIsCompositedFrontAndBackAroundTheBlock) {
    RenderSettings s = topView();
    s.shade = true;
    // Perspective, from above and aside; the sphere (opacity 0.4) encloses part of the block,
    // so rays pass its front, the block, and its back.
    s.camera.orthoHalfHeight = 0;
    s.camera.eye = {90, -40, 110};
    s.camera.lookAt = {31.5, 31.5, 31.5};
    s.camera.up = {0, 0, 1};
    s.camera.fovYDeg = 40;
    s.meshes = {{sphereMesh({40, 32, 30}, 18), {0.9, 0.6, 0.2, 0.4}}};
    compare(s, "semi-transparent sphere, perspective", 0.004, 0.03);
    const RenderImage two = sRc->render(s, 50);
    // One layer: only the front surface.
    s.meshLayers = 1;
    compare(s, "one layer", 0.004, 0.03);
    const RenderImage one = sRc->render(s, 50);
    s.meshes.clear();
    const RenderImage none = sRc->render(s, 50);
    // Each layer shows: the back of the sphere changes the image, and so does its front.
    EXPECT_GT(diff(two, one).mean, 0.01);
    EXPECT_GT(diff(one, none).mean, 0.02);
}

TEST_F(Hybrid, AMeshAndTheIsoSurfaceHideEachOther) {
    RenderSettings s = topView();
    s.mode = Mode::Iso;
    s.iso = 0.5;
    // Its cap out of the block's top (z 36, where the value is 0.5): the cap shows within
    // 5.2 mm of its axis, the iso surface beyond (the rim: 5.39 mm off the axis).
    s.meshes = {{sphereMesh({20, 32, 33}, 6), {0.2, 0.4, 1, 1}}};
    const RenderImage gpu = sRc->render(s, 50);
    const Px cap = pixelAt(gpu, 20, 32), rim = pixelAt(gpu, 25, 34);
    std::printf("cap %.3f %.3f %.3f, rim %.3f %.3f %.3f\n", cap.r, cap.g, cap.b, rim.r, rim.g,
                rim.b);
    EXPECT_GT(cap.b, cap.r + 0.3);
    EXPECT_GT(rim.r, 0.8) << "the iso surface's colour where the sphere is under it";
    EXPECT_GE(rim.r, rim.b);
    compare(s, "iso surface", 0.004, 0.03);
}

TEST_F(Hybrid, AMeshInTheBlocksShadowIsDarkened) {
    RenderSettings s = topView();
    // Beside the block and below it; the light from (-2, 0, 1) crosses the block first.
    s.meshes = {{sphereMesh({50, 32, 14}, 5), {0.9, 0.9, 0.9, 1}}};
    const RenderImage unlit = sRc->render(s, 50);
    s.shadows = true;
    s.light = Vec3d{-2, 0, 1};
    const RenderImage lit = sRc->render(s, 50);
    const Px a = pixelAt(unlit, 50, 32), b = pixelAt(lit, 50, 32);
    std::printf("sphere top: unlit %.3f, in shadow %.3f\n", a.r, b.r);
    EXPECT_LT(b.r, 0.6 * a.r);
    compare(s, "shadowed mesh", 0.006, 0.03);
}

// A second volume: a soft ball at (48, 40, 24), radius 10, fused with the block.
double ball(int64_t x, int64_t y, int64_t z) {
    const double r =
        std::sqrt((x - 48.0) * (x - 48.0) + (y - 40.0) * (y - 40.0) + (z - 24.0) * (z - 24.0));
    return std::clamp(0.5 - (r - 10), 0.0, 1.0);
}

TEST_F(Hybrid, FusedVolumesTakeMeshesToo) {
    FunctionSource src({kN, kN, kN}, DType::Float32, ball);
    std::unique_ptr<Store> second = Store::open(buildTestStore(src, "hybrid_ball.brk", 16));
    const DenseVolume secondVol = DenseVolume::load(*second);
    FusionSettings fs;
    fs.base = topView();
    fs.base.tf.reset();
    fs.base.shade = true;
    FusionLayer a, b;
    a.store = sStore;
    a.name = "block";
    a.tf = blockTf();
    b.store = second.get();
    b.name = "ball";
    b.tf = blockTf();
    b.tf->points = {{0.0, 0, 0, 0, 0}, {0.3, 0.9, 0.3, 0.2, 0}, {1.0, 0.9, 0.3, 0.2, 0.3}};
    fs.layers = {a, b};
    // An opaque sphere in the ball, a semi-transparent one over the block.
    fs.base.meshes = {{sphereMesh({48, 40, 24}, 6), {0.2, 0.4, 1, 1}},
                      {sphereMesh({20, 20, 40}, 8), {1, 1, 0.2, 0.5}}};
    FusionRenderer fr(*sCtx, fs.layers, PagerOptions{});
    FusionStats st;
    const RenderImage gpu = fr.render(fs, 50, &st);
    ASSERT_TRUE(st.converged);
    const RenderImage ref = renderFusionReference(fs, {sVol, &secondVol});
    const ImageDiff d = diff(gpu, ref);
    std::printf("fused (%s): mean |rgb - ref| %.4f, max %.3f, %.2f%% of pixels off by > 0.05\n",
                st.variant.c_str(), d.mean, d.max, 100 * d.offFraction);
    EXPECT_NE(st.variant.find("/mesh"), std::string::npos);
    EXPECT_LT(d.mean, 0.004);
    EXPECT_LT(d.offFraction, 0.03);
    // The opaque sphere inside the ball (4 mm under its top): blue under the ball's red.
    const Px in = pixelAt(gpu, 48, 40);
    std::printf("in the ball: %.3f %.3f %.3f\n", in.r, in.g, in.b);
    EXPECT_GT(in.b, 0.05);
    EXPECT_GT(in.r, in.b);
    fs.base.meshes.clear();
    EXPECT_GT(diff(gpu, fr.render(fs, 50)).mean, 0.01);
}

TEST(MeshTracer, FindsBothSidesOfASphereInOrderAndSharedEdgesOnce) {
    const MeshTracer tr({{sphereMesh({0, 0, 0}, 10), {1, 1, 1, 0.5}}});
    // Through the centre along x (a vertex ring's edges lie on this plane).
    const std::vector<MeshHit> h = tr.hits({-50, 0, 0}, {1, 0, 0}, 8);
    ASSERT_EQ(h.size(), 2u);
    EXPECT_NEAR(h[0].t, 40, 0.2);
    EXPECT_NEAR(h[1].t, 60, 0.2);
    EXPECT_NEAR(h[0].normal[0], -1, 1e-3);
    EXPECT_EQ(tr.hits({-50, 0, 0}, {1, 0, 0}, 1).size(), 1u);
    EXPECT_TRUE(tr.hits({-50, 20, 0}, {1, 0, 0}, 8).empty());
    // From inside: only the far side.
    EXPECT_EQ(tr.hits({0, 0, 0}, {0, 0, 1}, 8).size(), 1u);
}

}  // namespace
}  // namespace brickray
