// Numerical stability on stiff and extreme cases, each against the CPU double-precision
// reference (or a closed form) with a stated bound: stiff transfer functions, nearly
// transparent media over 10^4 steps, step sizes 0.01..4 voxels, opacity correction at
// alpha -> 1 and step -> 0, the pre-integration table's sf = sb diagonal, extreme floats
// (+-1e30, denormals, NaN, Inf), uint16 full range, an 8192^3 grid at 0.1 mm 1000 mm from the
// origin, cameras inside / parallel to a face / on a brick boundary, and 0.1 x 0.1 x 5 mm
// voxels.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "ingest/synthetic_source.h"
#include "ingest/test_support.h"
#include "render/fusion.h"
#include "render/raycaster.h"
#include "render/reference.h"

namespace brickray {
namespace {

using testing_support::buildTestStore;
using testing_support::FunctionSource;

class Stability : public testing::Test {
  protected:
    static void SetUpTestSuite() {
        if (vk::Context::available()) sCtx = new vk::Context();
    }
    static void TearDownTestSuite() {
        delete sCtx;
        sCtx = nullptr;
    }
    void SetUp() override {
        if (!sCtx) GTEST_SKIP() << "no Vulkan device";
    }
    static std::unique_ptr<Store> build(VolumeSource& src, const std::string& name, int B = 16) {
        return Store::open(buildTestStore(src, name, B));
    }
    /// GPU (converged, level 0) against the reference; prints and returns the error.
    static ImageError compare(const Store& store, RenderSettings s, const char* what,
                              RenderImage* gpuOut = nullptr, RenderImage* refOut = nullptr) {
        s.camera.lodBias = 0;
        Raycaster rc(*sCtx, store, PagerOptions{});
        RenderStats st;
        RenderImage gpu = rc.render(s, 200, &st);
        DenseVolume vol = DenseVolume::load(store);
        RenderImage ref = renderReference(store, vol, s);
        for (float v : gpu.rgba) EXPECT_TRUE(std::isfinite(v)) << what << ": non-finite pixel";
        const ImageError e = imageError(gpu, ref);
        int lit = 0;
        for (size_t i = 3; i < ref.rgba.size(); i += 4) lit += ref.rgba[i] > 0.02f;
        std::printf("[ stability ] %-44s %-18s max %.5f PSNR %6.1f dB (%d lit)\n", what,
                    st.variant.c_str(), e.maxAbs, e.psnr, lit);
        EXPECT_TRUE(st.converged) << what;
        if (gpuOut) *gpuOut = std::move(gpu);
        if (refOut) *refOut = std::move(ref);
        return e;
    }
    static RenderSettings settingsFor(const Store& store, const char* side = "anterior",
                                      uint32_t size = 48) {
        RenderSettings s;
        s.camera = defaultCamera(store.meta(), side, size, size, 30);
        return s;
    }
    static vk::Context* sCtx;
};
vk::Context* Stability::sCtx = nullptr;

double ball(int64_t x, int64_t y, int64_t z, double c, double full) {
    const double r = std::sqrt((x - c) * (x - c) + (y - c) * (y - c) + (z - c) * (z - c));
    return std::clamp(full * (1 - r / (1.2 * c)), 0.0, full);
}

/// Pixels whose RGB differs by more than `tol` anywhere.
double fractionDiffering(const RenderImage& a, const RenderImage& b, double tol) {
    size_t n = 0;
    for (size_t i = 0; i < a.rgba.size(); i += 4)
        for (int c = 0; c < 3; ++c)
            if (std::abs(a.rgba[i + c] - b.rgba[i + c]) > tol) {
                ++n;
                break;
            }
    return double(n) / double(a.rgba.size() / 4);
}

/// A uniform slab seen orthographically along -z from above its centre (cx, cy).
Camera slabCamera(double cx, double cy, double eyeZ, double halfHeight, uint32_t size) {
    Camera v;
    v.eye = {cx, cy, eyeZ};
    v.lookAt = {cx, cy, 0};
    v.up = {0, 1, 0};
    v.orthoHalfHeight = halfHeight;
    v.width = v.height = size;
    v.lodBias = 0;
    return v;
}

/// The closed form of a uniform medium along pixel (x, y): the reference lattice takes n
/// samples of ds mm, so A = 1 - (1 - alpha)^(n ds / d0). Returns A and n.
std::pair<double, double> slabOpacity(const Store& store, const RenderSettings& s, uint32_t x,
                                      uint32_t y, double alpha, double d0) {
    const RayLattice lat = referenceRayLattice(store.meta(), s, x, y);
    const double n = std::ceil((lat.tf - lat.tn) / lat.ds - 0.5);
    return {1 - std::pow(1 - alpha, n * lat.ds / d0), n};
}

TEST_F(Stability, StiffTransferFunctions) {
    FunctionSource src(
        {40, 40, 40}, DType::UInt8,
        [](int64_t x, int64_t y, int64_t z) { return ball(x, y, z, 19.5, 250); }, "ball");
    auto store = build(src, "stiff.brk");
    RenderSettings s = settingsFor(*store);
    s.camera.stepVoxels = 0.25;
    // A thin, fully opaque shell: alpha 0 -> 1 -> 0 within 2 data units around 150 (a quarter
    // of the value change between neighbouring voxels). Point-sampled (post-classified) it is
    // aliased: a sample lands in the band or not, so a sub-texel difference in where it lands
    // flips a pixel, and a few pixels do differ. Pre-integration integrates the band between
    // samples and is stable: GPU and reference then agree.
    TransferFunction shell;
    shell.points =
        std::vector<TfPoint>{{149, 1, 0.8, 0.5, 0}, {150, 1, 0.8, 0.5, 1}, {151, 1, 0.8, 0.5, 0}};
    s.tf = shell;
    RenderImage gpu, ref;
    compare(*store, s, "thin opaque shell, post-classified", &gpu, &ref);
    const double flipped = fractionDiffering(gpu, ref, 8.0 / 255);
    std::printf("[ stability ] thin shell, post: %.1f%% of pixels flipped by aliasing\n",
                100 * flipped);
    EXPECT_LT(flipped, 0.15);
    s.classify = Classify::PreIntegrated;
    ImageError e = compare(*store, s, "thin opaque shell, pre-integrated");
    EXPECT_GT(e.psnr, 35);
    // Extinction so high that alpha is ~1 per step: alpha 0.999 per micrometre.
    TransferFunction wall;
    wall.distanceMm = 0.001;
    wall.points = std::vector<TfPoint>{{0, 0, 0, 0, 0},
                                       {99, 0, 0, 0, 0},
                                       {100, 0.2, 0.9, 0.4, 0.999},
                                       {255, 0.2, 0.9, 0.4, 0.999}};
    s.tf = wall;
    s.classify = Classify::Post;
    s.camera.stepVoxels = 0.5;
    compare(*store, s, "alpha ~ 1 per step, post-classified", &gpu, &ref);
    const double wallFlipped = fractionDiffering(gpu, ref, 8.0 / 255);
    std::printf("[ stability ] alpha ~ 1 per step: %.1f%% of pixels differ by > 8/255\n",
                100 * wallFlipped);
    EXPECT_LT(wallFlipped, 0.15);
    for (float v : gpu.rgba) ASSERT_TRUE(std::isfinite(v));
    s.classify = Classify::PreIntegrated;
    e = compare(*store, s, "alpha ~ 1 per step, pre-integrated");
    EXPECT_GT(e.psnr, 35);
}

TEST_F(Stability, NearlyTransparentOverTenThousandSteps) {
    // A uniform slab 128 voxels deep, alpha 1e-4 per mm, step 0.01 voxel: 12800 samples. The
    // accumulated opacity has the closed form 1 - (1 - a)^(n ds / d0).
    FunctionSource src(
        {24, 24, 128}, DType::UInt8, [](int64_t, int64_t, int64_t) { return 200; }, "slab");
    auto store = build(src, "transparent.brk");
    RenderSettings s;
    s.camera = slabCamera(12, 12, 400, 8, 16);
    s.camera.stepVoxels = 0.01;
    TransferFunction tf;
    const double a = 1e-4;
    tf.points = std::vector<TfPoint>{{0, 1, 1, 1, a}, {255, 1, 1, 1, a}};
    s.tf = tf;
    s.terminateOpacity = 1;
    Raycaster rc(*sCtx, *store, PagerOptions{});
    RenderImage gpu = rc.render(s, 50);
    double worst = 0;
    for (uint32_t y = 0; y < 16; ++y)
        for (uint32_t x = 0; x < 16; ++x) {
            const double exact = slabOpacity(*store, s, x, y, a, tf.distanceMm).first;
            worst = std::max(worst, std::abs(gpu.at(x, y, 3) - exact) / exact);
            EXPECT_GT(gpu.auxAt(x, y, 3), 12000) << "samples";
        }
    std::printf("[ stability ] 12800 steps of alpha 1e-6: worst relative opacity error %.2e\n",
                worst);
    EXPECT_LT(worst, 2e-3);
}

TEST_F(Stability, StepSizesFromOneHundredthToFourVoxels) {
    FunctionSource src(
        {32, 32, 32}, DType::UInt16,
        [](int64_t x, int64_t y, int64_t z) { return ball(x, y, z, 15.5, 4000); }, "ball16");
    auto store = build(src, "steps.brk");
    RenderSettings s = settingsFor(*store, "anterior", 32);
    TransferFunction tf;
    tf.points = std::vector<TfPoint>{
        {500, 0.3, 0.5, 1, 0}, {2000, 1, 0.6, 0.3, 0.2}, {4000, 1, 1, 0.9, 0.6}};
    s.tf = tf;
    for (double step : {0.01, 0.1, 0.5, 1.0, 2.0, 4.0}) {
        s.camera.stepVoxels = step;
        const std::string what = fmt::format("step {} voxels", step);
        ImageError e = compare(*store, s, what.c_str());
        EXPECT_TRUE(e.maxAbs <= 2.0 / 255 || e.psnr >= 45) << what << " " << e.psnr;
    }
}

TEST_F(Stability, OpacityCorrectionAtTheLimits) {
    // A uniform slab crossed orthographically: A = 1 - (1 - alpha)^(n ds / d0) exactly.
    FunctionSource src(
        {16, 16, 64}, DType::UInt8, [](int64_t, int64_t, int64_t) { return 100; }, "slab");
    auto store = build(src, "limits.brk");
    RenderSettings s;
    s.camera = slabCamera(8, 8, 300, 4, 8);
    s.terminateOpacity = 1;
    for (double alpha : {0.5, 0.99, 1 - 1e-6}) {
        // 0.0025 voxels: 25600 samples per ray. (lavapipe ends a shader's loops after 65535
        // iterations in all, about 32k samples per ray; a GPU has no such limit.)
        for (double step : {0.0025, 0.01, 1.0, 4.0}) {
            TransferFunction tf;
            tf.distanceMm = 20;  // per 20 mm: over the 64 mm slab the result stays below 1
            tf.points = std::vector<TfPoint>{{0, 1, 1, 1, alpha}, {255, 1, 1, 1, alpha}};
            s.tf = tf;
            s.camera.stepVoxels = step;
            Raycaster rc(*sCtx, *store, PagerOptions{});
            RenderImage gpu = rc.render(s, 50);
            const auto [exact, n] = slabOpacity(*store, s, 4, 4, alpha, tf.distanceMm);
            const double got = gpu.at(4, 4, 3);
            std::printf(
                "[ stability ] alpha %.6f step %5.3f: A %.7f exact %.7f (%.0f of %.0f "
                "samples)\n",
                alpha, step, got, exact, gpu.auxAt(4, 4, 3), n);
            EXPECT_NEAR(got, exact, std::max(2e-4, 2e-3 * (1 - exact)))
                << "alpha " << alpha << " step " << step;
        }
    }
}

TEST_F(Stability, PreIntegrationOfEqualFrontAndBack) {
    // Constant media: every segment has sf == sb, the table's diagonal (the 0/0 case of the
    // analytic formula); it must equal post-classification of that value.
    FunctionSource src(
        {24, 24, 24}, DType::UInt8, [](int64_t, int64_t, int64_t) { return 120; }, "const");
    auto store = build(src, "preint.brk");
    RenderSettings s = settingsFor(*store, "anterior", 24);
    TransferFunction tf;
    tf.points = std::vector<TfPoint>{
        {0, 0, 0, 0, 0}, {100, 0.9, 0.3, 0.2, 0.05}, {140, 0.2, 0.9, 0.3, 0.3}, {255, 1, 1, 1, 1}};
    s.tf = tf;
    s.classify = Classify::PreIntegrated;
    RenderImage pre;
    ImageError e = compare(*store, s, "pre-integrated, sf = sb", &pre);
    EXPECT_TRUE(e.maxAbs <= 2.0 / 255 || e.psnr >= 45) << e.psnr;
    s.classify = Classify::Post;
    RenderImage post;
    compare(*store, s, "post-classified, same scene", &post);
    const ImageError d = imageError(pre, post);
    std::printf("[ stability ] pre-integrated vs post on constant media: max %.5f\n", d.maxAbs);
    EXPECT_LT(d.maxAbs, 3.0 / 255);
}

TEST_F(Stability, ExtremeFloatsFollowThePolicyEndToEnd) {
    // +-1e30, denormals, NaN and +-Inf among ordinary values. Policy (FORMAT.md section 5):
    // NaN -> background, +-Inf -> +-FLT_MAX at ingest; the renderer clamps to the TF's ends.
    const float denorm = std::numeric_limits<float>::denorm_min() * 7;
    FunctionSource src(
        {24, 24, 24}, DType::Float32,
        [&](int64_t x, int64_t y, int64_t z) -> double {
            const int k = int((x * 7 + y * 13 + z * 31) % 23);
            if (k == 0) return std::numeric_limits<double>::quiet_NaN();
            if (k == 1) return std::numeric_limits<double>::infinity();
            if (k == 2) return -std::numeric_limits<double>::infinity();
            if (k == 3) return 1e30;
            if (k == 4) return -1e30;
            if (k == 5) return denorm;
            return ball(x, y, z, 11.5, 1.0);
        },
        "extreme");
    auto store = build(src, "extreme.brk");
    EXPECT_GT(store->meta().nanCount, 0u);
    EXPECT_GT(store->meta().infCount, 0u);
    RenderSettings s = settingsFor(*store, "anterior", 32);
    TransferFunction tf;
    tf.points =
        std::vector<TfPoint>{{0.0, 0, 0, 0, 0}, {0.5, 1, 0.5, 0.2, 0.1}, {1.0, 1, 1, 1, 0.4}};
    s.tf = tf;
    ImageError e = compare(*store, s, "floats +-1e30, denormals, NaN, Inf (dvr)");
    EXPECT_TRUE(e.maxAbs <= 2.0 / 255 || e.psnr >= 45) << e.psnr;
    s.mode = Mode::Mip;
    s.window = std::array<double, 2>{0.0, 1.0};
    e = compare(*store, s, "floats +-1e30, denormals, NaN, Inf (mip)");
    EXPECT_TRUE(e.maxAbs <= 2.0 / 255 || e.psnr >= 45) << e.psnr;
}

TEST_F(Stability, Uint16FullRange) {
    FunctionSource src(
        {32, 32, 32}, DType::UInt16,
        [](int64_t x, int64_t y, int64_t z) {
            return std::round((x + 32 * (y + 32 * z)) * 65535.0 / 32767.0);
        },
        "ramp16");
    auto store = build(src, "u16.brk");
    EXPECT_EQ(store->meta().valueMax, 65535);
    RenderSettings s = settingsFor(*store, "superior", 32);
    s.mode = Mode::Mip;
    s.window = std::array<double, 2>{0.0, 65535.0};
    RenderImage gpu, ref;
    ImageError e = compare(*store, s, "uint16 ramp 0..65535 (mip)", &gpu, &ref);
    EXPECT_TRUE(e.maxAbs <= 2.0 / 255 || e.psnr >= 45) << e.psnr;
    float top = 0, refTop = 0;
    for (size_t i = 0; i < gpu.aux.size(); i += 4) top = std::max(top, gpu.aux[i + 2]);
    for (size_t i = 0; i < ref.aux.size(); i += 4) refTop = std::max(refTop, ref.aux[i + 2]);
    EXPECT_GT(top, 65000) << "the top of the range survives";
    EXPECT_NEAR(top, refTop, 2.0) << "MIP maximum (stored units) against the reference";
    s.mode = Mode::Dvr;
    TransferFunction tf;
    tf.points =
        std::vector<TfPoint>{{0, 0, 0, 1, 0}, {32768, 0, 1, 0, 0.05}, {65535, 1, 0, 0, 0.3}};
    s.tf = tf;
    e = compare(*store, s, "uint16 ramp 0..65535 (dvr)");
    EXPECT_TRUE(e.maxAbs <= 2.0 / 255 || e.psnr >= 45) << e.psnr;
}

TEST_F(Stability, An8192CubedGridAtATenthOfAMillimetreFarFromTheOrigin) {
    // A sphere of radius 40 voxels (4 mm) in an 8192^3 grid of 0.1 mm voxels whose origin is
    // 1000 mm away: ray positions carry world offsets of ~1400 mm. The iso surface's distance
    // must match the analytic sphere to a small fraction of a voxel everywhere (banding would
    // show as errors of whole voxels).
    auto src = makeSynthetic(
        "synthetic:sphere?dims=8192x8192x8192&radius=40&spacing=0.1x0.1x0.1&origin=1000,1000,"
        "1000");
    auto store = build(*src, "huge.brk", 32);
    const Vec3d centre{1000 + 0.1 * 4095.5, 1000 + 0.1 * 4095.5, 1000 + 0.1 * 4095.5};
    RenderSettings s;
    s.mode = Mode::Iso;
    s.iso = 127.5;
    s.camera.eye = {centre[0] + 3, centre[1] - 30, centre[2] + 2};
    s.camera.lookAt = centre;
    s.camera.up = {0, 0, 1};
    s.camera.fovYDeg = 12;
    s.camera.width = s.camera.height = 48;
    s.camera.lodBias = 0;
    s.camera.stepVoxels = 0.5;
    Raycaster rc(*sCtx, *store, PagerOptions{});
    RenderStats st;
    RenderImage img = rc.render(s, 100, &st);
    EXPECT_TRUE(st.converged);
    // The voxelised sphere: values 255 inside radius 40 voxels about voxel 4095.5; trilinear
    // iso 127.5 sits on the voxel-centre boundary, within half a voxel of r = 40 voxels.
    double worst = 0;
    int hits = 0;
    for (uint32_t y = 0; y < 48; ++y)
        for (uint32_t x = 0; x < 48; ++x) {
            const float t = img.auxAt(x, y, 0);
            if (t < 0) continue;
            ++hits;
            Vec3d o, d;
            pixelRay(s.camera, x, y, o, d);
            const Vec3d p = add(o, scale(d, t));
            const double r = norm(sub(p, centre)) / 0.1;  // voxels
            worst = std::max(worst, std::abs(r - 40));
        }
    std::printf(
        "[ stability ] 8192^3 at 0.1 mm, 1000 mm off: %d hits, worst radius error %.3f "
        "voxels\n",
        hits, worst);
    EXPECT_GT(hits, 300);
    EXPECT_LT(worst, 0.75) << "banding: ray positions lose precision far from the origin";
}

TEST_F(Stability, AwkwardCameras) {
    FunctionSource src(
        {32, 32, 32}, DType::UInt8,
        [](int64_t x, int64_t y, int64_t z) { return ball(x, y, z, 15.5, 240); }, "ball");
    auto store = build(src, "cams.brk");
    TransferFunction tf;
    tf.points =
        std::vector<TfPoint>{{30, 0.3, 0.5, 1, 0}, {120, 1, 0.6, 0.3, 0.1}, {240, 1, 1, 0.9, 0.5}};
    RenderSettings s;
    s.tf = tf;
    s.camera.width = s.camera.height = 40;
    struct Cam {
        const char* what;
        Vec3d eye, look;
        double ortho;
    };
    const Cam cams[] = {
        {"eye inside the volume", {16, 10, 17}, {16, 40, 17}, 0},
        {"orthographic, parallel to the x faces", {0, -100, 16}, {0, 0, 16}, 20},
        {"rays exactly on a brick boundary plane", {16, -80, 16}, {16, 0, 16}, 12},
        {"eye on a brick corner", {16, 16, 16}, {40, 30, 25}, 0},
        {"axis-aligned perspective", {16, 16, -60}, {16, 16, 0}, 0},
    };
    for (const Cam& c : cams) {
        s.camera.eye = c.eye;
        s.camera.lookAt = c.look;
        s.camera.up = {0, 0, 1};
        if (c.eye[0] == c.look[0] && c.eye[1] == c.look[1]) s.camera.up = {0, 1, 0};
        s.camera.orthoHalfHeight = c.ortho;
        s.camera.fovYDeg = 60;
        ImageError e = compare(*store, s, c.what);
        EXPECT_TRUE(e.maxAbs <= 2.0 / 255 || e.psnr >= 45) << c.what << " " << e.psnr;
    }
}

TEST_F(Stability, VeryAnisotropicVoxels) {
    // 0.1 x 0.1 x 5 mm: 50:1. Steps follow the finest axis; the LOD rule and gradients must
    // stay correct along the coarse one.
    FunctionSource src(
        {64, 64, 12}, DType::UInt8,
        [](int64_t x, int64_t y, int64_t z) {
            const double dx = (x - 31.5) * 0.1, dy = (y - 31.5) * 0.1, dz = (z - 5.5) * 5;
            const double r = std::sqrt(dx * dx + dy * dy + dz * dz);
            return std::clamp(250 * (1 - r / 30), 0.0, 250.0);
        },
        "aniso", Mat4::scale(0.1, 0.1, 5));
    auto store = build(src, "aniso.brk");
    RenderSettings s = settingsFor(*store, "anterior", 40);
    s.camera.eye = {s.camera.eye[0] + 20, s.camera.eye[1], s.camera.eye[2] + 40};
    TransferFunction tf;
    tf.points =
        std::vector<TfPoint>{{30, 0.3, 0.5, 1, 0}, {150, 1, 0.6, 0.3, 0.1}, {250, 1, 1, 0.9, 0.5}};
    s.tf = tf;
    ImageError e = compare(*store, s, "0.1 x 0.1 x 5 mm voxels (dvr)");
    EXPECT_TRUE(e.maxAbs <= 2.0 / 255 || e.psnr >= 45) << e.psnr;
    // Shading differentiates along the 5 mm axis, where the hardware filter's 8-bit sub-texel
    // weights (1/256 of 5 mm) show in the normals: a looser bound.
    s.shade = true;
    e = compare(*store, s, "0.1 x 0.1 x 5 mm voxels (dvr, shaded)");
    EXPECT_GT(e.psnr, 40);
    s.mode = Mode::Mip;
    s.shade = false;
    e = compare(*store, s, "0.1 x 0.1 x 5 mm voxels (mip)");
    EXPECT_TRUE(e.maxAbs <= 2.0 / 255 || e.psnr >= 45) << e.psnr;
}

// The cell-skipping cases: a ball of 250 in 0 (a 64^3 uint8 volume), and thin bright tubes one
// voxel across (3000) in dim deterministic noise (0..60, uint16); a TF that shows only a
// 2-unit band (the ball's surface as a thin opaque shell) and one that shows only the tubes.
FunctionSource ballSource() {
    return FunctionSource(
        {64, 64, 64}, DType::UInt8,
        [](int64_t x, int64_t y, int64_t z) { return ball(x, y, z, 31.5, 250); }, "ball");
}

FunctionSource tubesSource() {
    return FunctionSource(
        {64, 64, 64}, DType::UInt16,
        [](int64_t x, int64_t y, int64_t z) {
            // A tube along x at (y, z) = (21, 40), one along the diagonal of y and z.
            if ((y == 21 && z == 40) || (y == z && x == 44)) return 3000.0;
            return double((x * 7919 + y * 104729 + z * 1299709) % 61);
        },
        "tubes");
}

TransferFunction bandTf() {
    TransferFunction t;
    t.points =
        std::vector<TfPoint>{{149, 1, 0.8, 0.5, 0}, {150, 1, 0.8, 0.5, 1}, {151, 1, 0.8, 0.5, 0}};
    return t;
}

TransferFunction brightTf() {
    TransferFunction t;
    t.points = std::vector<TfPoint>{{0, 1, 1, 1, 0}, {100, 1, 1, 1, 0}, {3000, 1, 0.9, 0.6, 0.9}};
    return t;
}

TEST_F(Stability, InBrickCellSkippingNeverRemovesAVisibleSample) {
    // Skipping min/max cells inside bricks must change no pixel and must take fewer samples
    // where it applies: the thin opaque shell (a 2-unit-wide TF band), thin bright tubes one
    // voxel across in a dim, noisy volume (DVR, shaded or not, DRR and iso; MIP and MinIP test
    // no cells). The samples it keeps are taken at the very positions they have without
    // skipping, so the images agree to float rounding (a position moved by a skip, even by
    // 1e-4 texel, moves a steep edge's value by a grey level: lavapipe's filter weights have
    // 8 bits).
    FunctionSource shellSrc = ballSource();
    FunctionSource tubes = tubesSource();
    auto shell = build(shellSrc, "cells-shell.brk", 32);
    auto thin = build(tubes, "cells-tubes.brk", 32);
    struct Case {
        const Store* store;
        const char* what;
        Mode mode;
        std::optional<TransferFunction> tf;
        bool mustSkip;
        bool shade = false;  // and depth-cued
        std::optional<double> iso = std::nullopt;
    };
    const TransferFunction band = bandTf(), bright = brightTf();
    const std::vector<Case> cases = {
        {shell.get(), "thin shell, dvr", Mode::Dvr, band, false},
        {thin.get(), "one-voxel tubes, dvr", Mode::Dvr, bright, true},
        {shell.get(), "thin shell, dvr shaded", Mode::Dvr, band, false, true},
        {thin.get(), "one-voxel tubes, dvr shaded", Mode::Dvr, bright, true, true},
        {thin.get(), "one-voxel tubes, drr", Mode::Drr, std::nullopt, true},
        // Iso: a cell wholly on the side the ray is on cannot hold a crossing.
        {shell.get(), "ball surface, iso", Mode::Iso, std::nullopt, true, false, 125.0},
        {thin.get(), "one-voxel tubes, iso", Mode::Iso, std::nullopt, true, false, 1500.0},
        // Inside the noise every cell straddles the value: nothing to skip, same crossings.
        {thin.get(), "noise, iso 30", Mode::Iso, std::nullopt, false, false, 30.0},
    };
    for (const Case& c : cases)
        for (const char* side : {"anterior", "left", "superior"}) {
            RenderSettings s = settingsFor(*c.store, side, 64);
            s.mode = c.mode;
            s.tf = c.tf;
            s.shade = c.shade;
            s.iso = c.iso;
            if (c.shade) s.depthCue = 0.01;
            if (c.mode == Mode::Drr) s.window = std::array<double, 2>{100, 3000};  // noise: air
            s.camera.lodBias = 0;
            s.camera.stepVoxels = 0.5;
            Raycaster rc(*sCtx, *c.store, PagerOptions{});
            RenderStats on, off;
            RenderImage a = rc.render(s, 50, &on);
            s.skipCells = false;
            RenderImage b = rc.render(s, 50, &off);
            const ImageError e = imageError(a, b);
            std::printf("[ stability ] cells %-24s %-9s max %.5f, samples %llu vs %llu\n", c.what,
                        side, e.maxAbs, (unsigned long long)a.samples(),
                        (unsigned long long)b.samples());
            EXPECT_TRUE(on.converged && off.converged) << c.what;
            EXPECT_LE(e.maxAbs, 1e-5) << c.what << " " << side;
            for (size_t i = 0; i < a.aux.size(); i += 4) {
                if (a.aux[i] >= 0 || b.aux[i] >= 0) {  // where the first hit is the same
                    ASSERT_NEAR(a.aux[i], b.aux[i], 1e-3 + 1e-4 * std::abs(b.aux[i]))
                        << c.what << " " << side << " pixel " << i / 4;
                }
            }
            if (c.mustSkip) {
                EXPECT_LT(a.samples(), b.samples() * 0.8) << c.what << " " << side;
            }
            EXPECT_LE(a.samples(), b.samples()) << c.what << " " << side;
        }
}

TEST_F(Stability, FusedCellSkippingNeverRemovesAVisibleSample) {
    // The fused pass tests each sampled volume's cells: where none can change the image the
    // ray steps on, and an idle volume's fetch is left out (DVR; fused MIP tests no cells).
    // Skipping on vs off, three views: the thin shell with the one-voxel tubes, and each with
    // a label volume that is mostly background (id 0) with a small cube and a one-voxel line
    // of ids.
    FunctionSource shellSrc = ballSource();
    FunctionSource tubes = tubesSource();
    FunctionSource labelSrc(
        {64, 64, 64}, DType::UInt8,
        [](int64_t x, int64_t y, int64_t z) {
            if (x >= 40 && x < 46 && y >= 10 && y < 16 && z >= 30 && z < 36) return 5.0;
            if (y == 50 && z == 12) return 9.0;
            return 0.0;
        },
        "labels");
    auto shell = build(shellSrc, "fcells-shell.brk", 32);
    auto thin = build(tubes, "fcells-tubes.brk", 32);
    auto labels = build(labelSrc, "fcells-labels.brk", 32);
    const TransferFunction band = bandTf(), bright = brightTf();
    auto layer = [](const Store* s, const char* name, std::optional<TransferFunction> tf) {
        FusionLayer l;
        l.store = s;
        l.name = name;
        l.tf = std::move(tf);
        return l;
    };
    struct Case {
        const char* what;
        Mode mode;
        std::vector<FusionLayer> layers;
    };
    FusionLayer lab = layer(labels.get(), "labels", std::nullopt);
    lab.role = LayerRole::Label;
    lab.labels = LabelTable::generated(9);
    lab.select = {"5", "9"};  // ids 1-4 and 6-8 hidden: only cells holding 5 or 9 are sampled
    const std::vector<Case> cases = {
        {"shell + tubes, dvr",
         Mode::Dvr,
         {layer(shell.get(), "shell", band), layer(thin.get(), "tubes", bright)}},
        {"shell + labels, dvr", Mode::Dvr, {layer(shell.get(), "shell", band), lab}},
        {"tubes + labels, dvr", Mode::Dvr, {layer(thin.get(), "tubes", bright), lab}},
    };
    for (const Case& c : cases)
        for (const char* side : {"anterior", "left", "superior"}) {
            FusionSettings fs;
            fs.base = settingsFor(*shell, side, 64);
            fs.base.mode = c.mode;
            fs.base.camera.lodBias = 0;
            fs.base.camera.stepVoxels = 0.5;
            fs.layers = c.layers;
            FusionRenderer fr(*sCtx, fs.layers, PagerOptions{});
            FusionStats on, off;
            RenderImage a = fr.render(fs, 50, &on);
            fs.base.skipCells = false;
            RenderImage b = fr.render(fs, 50, &off);
            const ImageError e = imageError(a, b);
            std::printf("[ stability ] fused cells %-20s %-9s %s max %.5f, samples %llu vs %llu\n",
                        c.what, side, on.variant.c_str(), e.maxAbs, (unsigned long long)a.samples(),
                        (unsigned long long)b.samples());
            EXPECT_EQ(on.variant.rfind("fuse2/", 0), 0u) << on.variant;
            EXPECT_TRUE(on.converged && off.converged) << c.what;
            EXPECT_LE(e.maxAbs, 1.0 / 255) << c.what << " " << side;
            EXPECT_LT(a.samples(), b.samples() * 0.8) << c.what << " " << side;
        }
}

}  // namespace
}  // namespace brickray
