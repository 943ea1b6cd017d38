// The GPU raycaster against the CPU double-precision reference (same equations, level 0,
// no paging) and against closed forms on analytic volumes. Runs on whatever Vulkan device
// exists (lavapipe in CI); skips only when there is none.
#include "render/raycaster.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <functional>

#include "core/morton.h"
#include "ingest/pyramid_builder.h"
#include "ingest/synthetic_source.h"
#include "ingest/test_support.h"
#include "render/decompose.h"
#include "render/reference.h"

namespace brickray {
namespace {

using testing_support::buildTestStore;
using testing_support::FunctionSource;

std::unique_ptr<Store> build(VolumeSource& src, const std::string& name, int B) {
    return Store::open(buildTestStore(src, name, B));
}

class Render : public testing::Test {
  protected:
    static void SetUpTestSuite() {
        std::string why;
        if (!vk::Context::available(&why)) return;
        sCtx = new vk::Context();
        // Smooth, dense, odd-sized, anisotropic and rotated: rays cross many brick faces of
        // B = 16 at oblique angles.
        auto ml = makeSynthetic("synthetic:marschner-lobb?dims=41x37x45&dtype=uint16");
        sMl = build(*ml, "ml.brk", 16).release();
        sMlVol = new DenseVolume(DenseVolume::load(*sMl));
    }
    static void TearDownTestSuite() {
        delete sMlVol;
        delete sMl;
        delete sCtx;
    }
    void SetUp() override {
        if (!sCtx) GTEST_SKIP() << "no Vulkan device";
    }
    static RenderSettings mlSettings() {
        RenderSettings s;
        s.camera = defaultCamera(sMl->meta(), "anterior", 64, 64, 30);
        s.camera.eye = {s.camera.eye[0] + 35, s.camera.eye[1] - 10, s.camera.eye[2] + 25};
        s.camera.lodBias = 0;  // level 0 everywhere: the reference's resolution
        s.camera.stepVoxels = 0.5;
        TransferFunction tf;
        const double hi = sMl->meta().valueMax;
        tf.points = {{0.25 * hi, 0.2, 0.4, 1.0, 0},
                     {0.5 * hi, 1.0, 0.6, 0.2, 0.15},
                     {0.9 * hi, 1.0, 1.0, 0.9, 0.6}};
        tf.gradient = {{0, 0.2}, {0.05 * hi, 1.0}};
        s.tf = tf;
        return s;
    }
    static inline vk::Context* sCtx = nullptr;
    static inline Store* sMl = nullptr;
    static inline DenseVolume* sMlVol = nullptr;
};

struct Case {
    const char* name;
    std::function<void(RenderSettings&)> set;
};

TEST_F(Render, EveryModeMatchesTheReference) {
    const double hi = sMl->meta().valueMax;
    const std::vector<Case> cases = {
        {"dvr", [](RenderSettings&) {}},
        {"dvr-shaded", [](RenderSettings& s) { s.shade = true; }},
        {"dvr-preint", [](RenderSettings& s) { s.classify = Classify::PreIntegrated; }},
        {"dvr-2d", [](RenderSettings& s) { s.classify = Classify::TwoD; }},
        {"dvr-pre", [](RenderSettings& s) { s.classify = Classify::Pre; }},
        {"dvr-cue", [](RenderSettings& s) { s.depthCue = 0.02; }},
        {"dvr-ortho",
         [](RenderSettings& s) {
             s.camera.orthoHalfHeight = 40;
             s.background = {0.2, 0.3, 0.4};
         }},
        {"dvr-clip-cut",
         [](RenderSettings& s) {
             s.clips = {{{1, 0, 0}, -20}, {{0, -1, 1}, 5}};
             s.capPlane = 0;
         }},
        {"mip",
         [](RenderSettings& s) {
             s.mode = Mode::Mip;
             s.tf.reset();
         }},
        {"mip-tf", [](RenderSettings& s) { s.mode = Mode::Mip; }},
        {"minip",
         [](RenderSettings& s) {
             s.mode = Mode::MinIp;
             s.tf.reset();
         }},
        {"average",
         [](RenderSettings& s) {
             s.mode = Mode::Average;
             s.tf.reset();
         }},
        {"drr", [](RenderSettings& s) { s.mode = Mode::Drr; }},
        {"iso",
         [hi](RenderSettings& s) {
             s.mode = Mode::Iso;
             s.iso = 0.55 * hi;
         }},
        {"iso-cue",
         [hi](RenderSettings& s) {
             s.mode = Mode::Iso;
             s.iso = 0.4 * hi;
             s.depthCue = 0.01;
         }},
        {"cvp",
         [hi](RenderSettings& s) {
             s.mode = Mode::Cvp;
             s.threshold = 0.6 * hi;
         }},
        {"mida", [](RenderSettings& s) { s.mode = Mode::Mida; }},
        {"mida-dvr-side",
         [](RenderSettings& s) {
             s.mode = Mode::Mida;
             s.midaGamma = -0.5;
         }},
        {"mida-mip-side",
         [](RenderSettings& s) {
             s.mode = Mode::Mida;
             s.midaGamma = 0.6;
         }},
        {"mip-dvr",
         [](RenderSettings& s) {
             s.mode = Mode::MipDvr;
             s.mipWeight = 0.3;
         }},
        {"depth", [](RenderSettings& s) { s.mode = Mode::Depth; }},
        {"depth-shade",  // --shade has no meaning in depth mode, for the reference too
         [](RenderSettings& s) {
             s.mode = Mode::Depth;
             s.shade = true;
         }},
    };
    Raycaster rc(*sCtx, *sMl, PagerOptions{});
    for (const Case& c : cases) {
        RenderSettings s = mlSettings();
        c.set(s);
        RenderStats st;
        RenderImage gpu = rc.render(s, 50, &st);
        RenderImage ref = renderReference(*sMl, *sMlVol, s);
        ImageError d = imageError(gpu, ref);
        double covered = 0;
        for (size_t i = 3; i < ref.rgba.size(); i += 4) covered += ref.rgba[i] > 0.01;
        std::printf("%-14s %-22s max %.4f (%.2f/255)  PSNR %.1f dB  covered %.0f px\n", c.name,
                    st.variant.c_str(), d.maxAbs, d.maxAbs * 255, d.psnr, covered);
        EXPECT_TRUE(st.converged) << c.name;
        EXPECT_GT(covered, 200) << c.name << ": the scene must show something";
        EXPECT_TRUE(d.maxAbs <= 2.0 / 255 || d.psnr >= 45) << c.name;
        if (s.mode == Mode::Depth) {
            // Depth: the distances themselves, within a step.
            double worst = 0;
            for (size_t i = 0; i < gpu.aux.size(); i += 4)
                if (ref.aux[i] >= 0)
                    worst = std::max(worst, double(std::abs(gpu.aux[i] - ref.aux[i])));
            EXPECT_LT(worst, 0.75) << "depth (mm)";
        }
    }
}

/// A ball of radius R (voxels) around (c, c, c): density 1 inside, 0 outside, with a smooth
/// shell: a linear ramp of width W across r = R, wide enough that trilinear interpolation of
/// the voxels reproduces the continuous field (up to its curvature, ~1e-3).
constexpr double kShell = 6;
double ball(double x, double y, double z, double c, double R) {
    const double r = std::sqrt((x - c) * (x - c) + (y - c) * (y - c) + (z - c) * (z - c));
    return std::clamp(0.5 + (R - r) / kShell, 0.0, 1.0);
}

TEST_F(Render, AnalyticBall) {
    const int N = 72;
    const double c = (N - 1) / 2.0, R = 30;
    FunctionSource src({N, N, N}, DType::Float32,
                       [&](int64_t x, int64_t y, int64_t z) { return ball(x, y, z, c, R); });
    auto store = build(src, "ball.brk", 16);
    Raycaster rc(*sCtx, *store, PagerOptions{});
    RenderSettings s;
    // Orthographic along +z through the centre: pixel (x, y) has impact parameter b.
    s.camera.orthoHalfHeight = 36;
    s.camera.width = s.camera.height = 48;
    s.camera.eye = {c, c, -50};
    s.camera.lookAt = {c, c, c};
    s.camera.up = {0, 1, 0};
    s.camera.lodBias = 0;
    s.camera.stepVoxels = 0.1;
    const double pixel = 2 * 36.0 / 48;
    auto impact = [&](uint32_t x, uint32_t y) {
        const double px = (x + 0.5 - 24) * pixel, py = (y + 0.5 - 24) * pixel;
        return std::hypot(px, py);
    };
    // Alpha linear in density: extinction sigma = -ln(1 - 0.01) per mm inside.
    TransferFunction tf;
    tf.points = {{0, 1, 1, 1, 0}, {1, 1, 1, 1, 0.01}};
    s.tf = tf;
    s.window = std::array<double, 2>{0, 1};

    s.mode = Mode::Dvr;
    s.terminateOpacity = 1;
    RenderImage dvr = rc.render(s, 50);
    s.mode = Mode::Mip;
    s.tf.reset();
    RenderImage mip = rc.render(s, 50);
    s.mode = Mode::MinIp;
    RenderImage minip = rc.render(s, 50);
    s.mode = Mode::Average;
    RenderImage avg = rc.render(s, 50);
    s.mode = Mode::Drr;
    s.drrScale = 0.02;
    RenderImage drr = rc.render(s, 50);
    s.mode = Mode::Iso;
    s.iso = 0.5;
    s.camera.stepVoxels = 0.5;
    RenderImage iso = rc.render(s, 50);

    double worstOpacity = 0, worstAvg = 0, worstDrr = 0, worstIso = 0, worstMipT = 0;
    double worstMinT = 0;
    int inside = 0;
    for (uint32_t y = 0; y < 48; ++y)
        for (uint32_t x = 0; x < 48; ++x) {
            const double b = impact(x, y);
            if (b > R - kShell) continue;  // rays that graze the shell
            ++inside;
            // The continuous model along the ray (z through the volume box [-0.5, N - 0.5]):
            // optical depth and density integral by fine quadrature of the analytic field.
            double tau = 0, mass = 0;
            const int q = 20000;
            const double h = double(N) / q;
            for (int i = 0; i < q; ++i) {
                const double zz = -0.5 + (i + 0.5) * h;
                const double v = ball(c + std::sqrt(b * b / 2), c + std::sqrt(b * b / 2), zz, c, R);
                tau += -std::log(1 - 0.01 * v) * h;
                mass += v * h;
            }
            worstOpacity =
                std::max(worstOpacity, std::abs(dvr.auxAt(x, y, 2) - (1 - std::exp(-tau))));
            EXPECT_EQ(mip.auxAt(x, y, 2), 1.0f) << "MIP inside the ball is its plateau";
            // Its depth is the first sample on the plateau, where all 8 voxels around the
            // sample are 1 (voxels at r <= R - W/2): between the sphere r = R - W/2 and the one
            // sqrt(3) voxels inside it (the last sample on the plateau lies ~2 sqrt(R^2 - b^2)
            // further).
            const double Rp = R - kShell / 2, Ri = Rp - std::sqrt(3.0);
            if (b < Ri - 1) {
                const double t0 = 50 + c - std::sqrt(Rp * Rp - b * b) - 0.1,
                             t1 = 50 + c - std::sqrt(Ri * Ri - b * b) + 0.1;
                const double tm = mip.auxAt(x, y, 0);
                worstMipT = std::max(worstMipT, std::max(t0 - tm, tm - t1));
            }
            // MinIP: 0, first met at the ray's first sample (air before the ball).
            EXPECT_EQ(minip.auxAt(x, y, 2), 0.0f);
            worstMinT = std::max(worstMinT, std::abs(minip.auxAt(x, y, 0) - (50 - 0.5 + 0.05)));
            worstAvg = std::max(worstAvg, std::abs(avg.auxAt(x, y, 2) - mass / N));
            worstDrr = std::max(worstDrr, std::abs(drr.auxAt(x, y, 2) / (0.02 * mass) - 1));
            // The iso surface v = 0.5 is the sphere r = R: hit at z = c - sqrt(R^2 - b^2).
            const double tHit = 50 + c - std::sqrt(R * R - b * b);
            worstIso = std::max(worstIso, std::abs(iso.auxAt(x, y, 0) - tHit));
        }
    std::printf(
        "ball: %d rays; |opacity - (1 - exp(-tau))| %.2e, |mean - mass/N| %.2e, "
        "DRR relative %.2e, iso hit %.4f voxel, MIP depth beyond its bounds %.3f, MinIP depth "
        "%.3f voxel\n",
        inside, worstOpacity, worstAvg, worstDrr, worstIso, worstMipT, worstMinT);
    EXPECT_GT(inside, 500);
    EXPECT_LT(worstOpacity, 1e-3);
    EXPECT_LT(worstAvg, 1e-3);
    EXPECT_LT(worstDrr, 2e-3);  // relative; the voxelised shell accounts for ~1.6e-3
    EXPECT_LT(worstIso, 0.05);
    EXPECT_LE(worstMipT, 0.0);
    EXPECT_LT(worstMinT, 0.06);
}

TEST_F(Render, NoSeamsAcrossBrickFaces) {
    // Small bricks (B = 8): every ray crosses dozens of faces. At level 0 the bricked render
    // equals the reference within one 8-bit step.
    auto ml = makeSynthetic("synthetic:marschner-lobb?dims=41x37x45&dtype=uint16");
    auto store = build(*ml, "ml8.brk", 8);
    DenseVolume vol = DenseVolume::load(*store);
    Raycaster rc(*sCtx, *store, PagerOptions{});
    for (Mode m : {Mode::Dvr, Mode::Mip, Mode::Average}) {
        RenderSettings s = mlSettings();
        s.terminateOpacity = 1;  // termination at 0.99 may fall one sample apart
        s.mode = m;
        if (m != Mode::Dvr) s.tf.reset();
        RenderImage gpu = rc.render(s, 50);
        RenderImage ref = renderReference(*store, vol, s);
        // Rays whose last sample sits on the box face to float precision may take one sample
        // more or less than the double reference: not a seam; counted, and must be rare.
        int boundary = 0;
        for (uint32_t y = 0; y < gpu.height; ++y)
            for (uint32_t x = 0; x < gpu.width; ++x) {
                RayLattice r = referenceRayLattice(store->meta(), s, x, y);
                const double q = (r.tf - r.tn) / r.ds - 0.5;
                if (!(r.tf > r.tn) || std::abs(q - std::round(q)) > 1e-3) continue;
                ++boundary;
                const size_t i = (size_t(y) * gpu.width + x) * 4;
                for (int c = 0; c < 4; ++c) gpu.rgba[i + c] = ref.rgba[i + c];
            }
        EXPECT_LT(boundary, int(gpu.width * gpu.height / 50));
        ImageError d = imageError(gpu, ref);
        std::printf("B=8 %-8s max %.2f/255 (%d rays with a boundary sample apart)\n", modeName(m),
                    d.maxAbs * 255, boundary);
        EXPECT_LE(d.maxAbs, 1.0 / 255) << modeName(m);
    }
}

TEST_F(Render, RegionRendersComposeToTheWholeImage) {
    // The volume split as a distributed render splits it (2 and 3 regions of B = 8 bricks),
    // each region drawn on its own; composited in visibility order (DVR: each region's rays
    // starting at the opacity in front, so early termination stops where the whole ray does;
    // MIP: the maximum) they give the whole render: the same samples, on the same lattice,
    // through level changes along the ray (LOD bias 3) and at level 0. (Under MPI, the
    // ranks' first pass runs in parallel from no front; tests/check_mpi.py covers that.)
    auto ml = makeSynthetic("synthetic:marschner-lobb?dims=41x37x45&dtype=uint16");
    auto store = build(*ml, "ml8r.brk", 8);
    Raycaster rc(*sCtx, *store, PagerOptions{});
    for (int n : {2, 3})
        for (double bias : {0.0, 3.0})
            for (Mode m : {Mode::Dvr, Mode::Mip}) {
                RenderSettings s = mlSettings();
                s.camera.lodBias = bias;
                s.mode = m;
                if (m != Mode::Dvr) s.tf.reset();
                const RenderImage whole = rc.render(s, 50);
                const KdDecomposition kd = decomposeStore(*store, n);
                const size_t pixels = size_t(whole.width) * whole.height;
                std::vector<float> C(pixels * 3, 0.f), A(pixels, 0.f), best(pixels, -1e30f);
                for (int r : kd.visibilityOrder(s.camera, store->meta().affine)) {
                    RenderSettings rs = s;
                    rs.region = kd.renderRegion(r);
                    if (m == Mode::Dvr) rc.setFrontOpacity(A);
                    const RenderImage part = rc.render(rs, 50);
                    rc.setFrontOpacity({});
                    for (size_t i = 0; i < pixels; ++i) {
                        if (m == Mode::Mip) {
                            if (part.aux[i * 4 + 3] > 0)
                                best[i] = std::max(best[i], part.aux[i * 4 + 2]);
                            continue;
                        }
                        const float t = 1.f - A[i];
                        for (int c = 0; c < 3; ++c) C[i * 3 + c] += t * part.rgba[i * 4 + c];
                        A[i] += t * part.rgba[i * 4 + 3];
                    }
                }
                double maxDiff = 0;
                for (size_t i = 0; i < pixels; ++i) {
                    if (m == Mode::Mip) {
                        if (whole.aux[i * 4 + 3] > 0) {
                            const double dd = std::abs(best[i] - whole.aux[i * 4 + 2]);
                            maxDiff = std::max(maxDiff, dd);
                        }
                        continue;
                    }
                    for (int c = 0; c < 3; ++c)
                        maxDiff = std::max(maxDiff,
                                           double(std::abs(C[i * 3 + c] - whole.rgba[i * 4 + c])));
                    maxDiff = std::max(maxDiff, double(std::abs(A[i] - whole.rgba[i * 4 + 3])));
                }
                std::printf("%d regions, bias %.0f, %s: max difference %.2e\n", n, bias,
                            modeName(m), maxDiff);
                // The samples are the same; their values are not bit for bit where a region
                // render holds a brick in another atlas slot (lavapipe's 8-bit filter weights
                // round the shifted texture coordinate differently): measured at most 1.5/255
                // (DVR) and 6e-5 of the value (MIP, at coarse levels).
                const double tol = m == Mode::Mip ? 1e-4 * store->meta().valueMax : 2.0 / 255;
                EXPECT_LE(maxDiff, tol) << n << " " << bias << " " << modeName(m);
            }
}

int footprintLevel(double t, const Camera& v, const StoreMeta& m) {
    const double pixel = 2 * std::tan(v.fovYDeg * M_PI / 360) / v.height;
    const double fp = t * pixel * v.lodBias;
    return std::clamp(int(std::floor(std::log2(std::max(fp / 1.0, 1e-30)))), 0, m.levelCount() - 1);
}

TEST_F(Render, LevelOfDetailFollowsTheFootprint) {
    auto ml = makeSynthetic("synthetic:marschner-lobb?dims=96x96x96&dtype=uint8");
    auto store = build(*ml, "ml96.brk", 8);
    DenseVolume vol = DenseVolume::load(*store);
    const StoreMeta& m = store->meta();
    Raycaster rc(*sCtx, *store, PagerOptions{});
    const double radius = std::sqrt(3.0) * 48;
    double lastMeanLevel = -1;
    for (double dist : {150.0, 600.0}) {
        RenderSettings s;
        s.mode = Mode::Mip;
        s.camera.width = s.camera.height = 64;
        s.camera.fovYDeg = 40;
        s.camera.lookAt = {47.5, 47.5, 47.5};
        s.camera.eye = {47.5, 47.5 - dist, 47.5};
        s.camera.up = {0, 0, 1};
        s.camera.lodBias = 4;
        RenderStats st;
        RenderImage img = rc.render(s, 100, &st);
        const int nearLevel = footprintLevel(dist - radius, s.camera, m);
        const int farLevel = footprintLevel(dist + radius, s.camera, m);
        double sum = 0, n = 0;
        int finestSeen = 99;
        for (size_t i = 0; i < img.aux.size(); i += 4) {
            const float f = img.aux[i + 1];
            if (f < 0) continue;
            EXPECT_GE(int(f), nearLevel);
            EXPECT_LE(int(f), farLevel);
            finestSeen = std::min(finestSeen, int(f));
            sum += f, ++n;
        }
        // The eye-nearest face of the box is at dist - 48 on the axis.
        const int faceLevel = footprintLevel(dist - 48, s.camera, m);
        std::printf(
            "distance %.0f: finest level per pixel mean %.2f, min %d (rule at the near "
            "face: %d), bricks used per level:",
            dist, sum / n, finestSeen, faceLevel);
        for (auto b : st.bricksUsed) std::printf(" %llu", (unsigned long long)b);
        std::printf("\n");
        EXPECT_NEAR(finestSeen, faceLevel, 1);
        EXPECT_GT(sum / n, lastMeanLevel);
        lastMeanLevel = sum / n;
    }
    // Error against the level-0 reference grows smoothly with the bias.
    RenderSettings s;
    s.camera = defaultCamera(m, "anterior", 64, 64, 30);
    TransferFunction tf;
    tf.points = {{60, 0.2, 0.4, 1.0, 0}, {128, 1.0, 0.6, 0.2, 0.2}, {230, 1, 1, 0.9, 0.7}};
    s.tf = tf;
    s.camera.lodBias = 0;
    RenderImage ref = renderReference(*store, vol, s);
    double prev = 0;
    for (double bias : {0.0, 1.0, 2.0, 4.0, 8.0, 16.0}) {
        s.camera.lodBias = bias;
        const double e = imageError(rc.render(s, 100), ref).rmse;
        std::printf("lod bias %5.1f: RMSE %.5f against level 0\n", bias, e);
        EXPECT_GE(e, prev * 0.9 - 1e-4) << "bias " << bias;
        if (prev > 1e-3) {
            EXPECT_LT(e, prev * 6) << "a jump, not a smooth growth, at " << bias;
        }
        prev = e;
    }
    EXPECT_GT(prev, 0.005) << "the coarsest bias must differ from level 0";
}

// `render`'s discovery frame asks for the bricks at the levels the full frame wants, so the
// full frame that follows finds them resident: one discovery and one full frame, also in
// perspective, where the levels change along each ray. (Its field of view was once doubled,
// which asked for a coarser level everywhere and cost a round of loads and a frame.)
TEST_F(Render, DiscoveryAsksForTheLevelsTheFrameWants) {
    auto ml = makeSynthetic("synthetic:marschner-lobb?dims=128x128x128&dtype=uint8");
    auto store = build(*ml, "ml128.brk", 16);
    TransferFunction tf;
    tf.points = {{0, 1, 1, 1, 0.002}, {255, 1, 0.8, 0.6, 0.01}};  // faint: rays cross it all
    for (bool ortho : {false, true}) {
        Raycaster rc(*sCtx, *store, PagerOptions{});
        RenderSettings s;
        s.camera = defaultCamera(store->meta(), "anterior", 128, 128, 30);
        if (ortho) s.camera.orthoHalfHeight = 100;
        s.tf = tf;
        s.terminateOpacity = 1;
        RenderStats st;
        rc.render(s, 20, &st);
        int levels = 0;
        for (uint64_t n : st.bricksRequested) levels += n > 0;
        std::printf("%s: %d frames, bricks requested per level:", ortho ? "ortho" : "persp",
                    st.frames);
        for (uint64_t n : st.bricksRequested) std::printf(" %llu", (unsigned long long)n);
        std::printf("\n");
        EXPECT_TRUE(st.converged);
        EXPECT_EQ(st.frames, 2) << (ortho ? "ortho" : "perspective");
        if (!ortho) EXPECT_GE(levels, 2) << "the view should span levels";
    }
}

TEST_F(Render, OpacityCorrectionMakesTheStepIrrelevant) {
    // A band-limited scene (the smooth-shelled ball, a soft TF) sampled at 0.25 and at 1 voxel:
    // with alpha corrected to the step the images agree; summing uncorrected alphas would make
    // the fine step four times as opaque.
    const int N = 48;
    const double c = (N - 1) / 2.0;
    FunctionSource src({N, N, N}, DType::Float32,
                       [&](int64_t x, int64_t y, int64_t z) { return ball(x, y, z, c, 18); });
    auto store = build(src, "ball-step.brk", 16);
    Raycaster rc(*sCtx, *store, PagerOptions{});
    RenderSettings s;
    s.camera = defaultCamera(store->meta(), "anterior", 64, 64, 30);
    s.camera.eye = {s.camera.eye[0] + 20, s.camera.eye[1], s.camera.eye[2] + 15};
    s.camera.lodBias = 0;
    // Unshaded: a specular highlight is its own sampling problem, not the opacity's.
    TransferFunction tf;
    tf.points = {{0, 1, 0.5, 0.2, 0}, {1, 1, 0.9, 0.7, 0.08}};
    s.tf = tf;
    s.terminateOpacity = 1;
    s.camera.stepVoxels = 0.25;
    RenderImage fine = rc.render(s, 50);
    s.camera.stepVoxels = 1.0;
    RenderImage coarse = rc.render(s, 50);
    ImageError d = imageError(fine, coarse);
    double maxAlpha = 0;
    for (size_t i = 3; i < fine.rgba.size(); i += 4)
        maxAlpha = std::max<double>(maxAlpha, fine.rgba[i]);
    std::printf("DVR step 0.25 vs 1.0 voxel: max %.2f/255, PSNR %.1f dB (peak opacity %.2f)\n",
                d.maxAbs * 255, d.psnr, maxAlpha);
    double alphaDiff = 0;
    for (size_t i = 3; i < fine.rgba.size(); i += 4)
        alphaDiff = std::max<double>(alphaDiff, std::abs(fine.rgba[i] - coarse.rgba[i]));
    std::printf("  opacity max difference %.5f\n", alphaDiff);
    EXPECT_LE(alphaDiff, 1.0 / 255);
    EXPECT_GT(maxAlpha, 0.5);
    EXPECT_LE(d.maxAbs, 2.0 / 255);
}

TEST_F(Render, TransparentBricksAreNeverRequested) {
    const double hi = sMl->meta().valueMax;
    RenderSettings s = mlSettings();
    TransferFunction tf;
    tf.points = {{0.7 * hi, 1, 1, 1, 0}, {hi, 1, 1, 1, 0.5}};
    s.tf = tf;
    Raycaster rc(*sCtx, *sMl, PagerOptions{});
    rc.render(s, 50);
    size_t requested = 0;
    for (const BrickKey& k : rc.pager().everRequested()) {
        const BrickRecord* r = sMl->find(int(k.level), mortonDecode(k.morton));
        ASSERT_NE(r, nullptr);
        EXPECT_GT(r->subtreeMax, 0.69 * hi) << "a brick transparent under the TF was requested";
        ++requested;
    }
    // A TF that shows everything needs more bricks.
    Raycaster all(*sCtx, *sMl, PagerOptions{});
    tf.points = {{0, 1, 1, 1, 0.01}, {hi, 1, 1, 1, 0.5}};
    s.tf = tf;
    all.render(s, 50);
    std::printf("bricks requested: %zu with a TF transparent below 70%%, %zu with all visible\n",
                requested, all.pager().everRequested().size());
    EXPECT_LT(requested, all.pager().everRequested().size());
}

// MIP and MinIP classify only the extremum: a ray stops once it reaches the value past which
// the TF (grey window) clamps, and subtrees wholly where the colour is transparent are never
// requested. Neither may change a pixel; `exactExtremum` marches every ray to its end.
TEST_F(Render, ExtremaStopWhereTheColourCannotChange) {
    // A bright ball (up to 250) in faint noise (5..15); `dark` flips it for MinIP.
    auto volume = [](bool dark) {
        return [dark](int64_t x, int64_t y, int64_t z) {
            const double r =
                std::sqrt(double((x - 30) * (x - 30) + (y - 34) * (y - 34) + (z - 31) * (z - 31)));
            const double noise = double((x * 7 + y * 13 + z * 29) % 11);
            const double v = r < 20 ? std::min(250.0, 20 + 30 * (20 - r)) : 5 + noise;
            return dark ? 255 - v : v;
        };
    };
    for (const bool dark : {false, true}) {
        FunctionSource src({64, 64, 64}, DType::UInt8, volume(dark), dark ? "dark" : "bright");
        auto store = build(src, dark ? "extrema-dark.brk" : "extrema-bright.brk", 8);
        const DenseVolume vol = DenseVolume::load(*store);
        for (const bool grey : {true, false}) {
            RenderSettings s;
            s.camera = defaultCamera(store->meta(), "left", 64, 64, 30);
            s.camera.lodBias = 0;
            s.camera.stepVoxels = 0.5;
            s.mode = dark ? Mode::MinIp : Mode::Mip;
            // MIP: clear below 30, flat from 200; MinIP: flat below 55, clear from 225 (with
            // the TF; the grey window's top is white, which MinIP cannot skip).
            const double clearEnd = dark ? 225 : 30, flatEnd = dark ? 55 : 200;
            const bool clears = !(dark && grey);
            if (grey) {
                s.window =
                    std::array<double, 2>{std::min(clearEnd, flatEnd), std::max(clearEnd, flatEnd)};
            } else {
                TransferFunction tf;
                tf.points = {{std::min(clearEnd, flatEnd), 1, 0.5, 0.2, dark ? 1.0 : 0.0},
                             {std::max(clearEnd, flatEnd), 0.2, 0.6, 1, dark ? 0.0 : 1.0}};
                s.tf = tf;
            }
            RenderSettings exact = s;
            exact.exactExtremum = true;
            Raycaster fast(*sCtx, *store, PagerOptions{}), full(*sCtx, *store, PagerOptions{});
            RenderImage a = fast.render(s, 50), b = full.render(exact, 50);
            RenderImage ref = renderReference(*store, vol, s);
            double rgba = 0, samplesA = 0, samplesB = 0;
            int stopped = 0, reached = 0;
            for (size_t i = 0; i < a.rgba.size(); i += 4) {
                for (int c = 0; c < 4; ++c)
                    rgba = std::max(rgba, double(std::abs(a.rgba[i + c] - b.rgba[i + c])));
                samplesA += a.aux[i + 3], samplesB += b.aux[i + 3];
                const float va = a.aux[i + 2], vb = b.aux[i + 2];
                if (a.aux[i + 3] == 0) continue;  // it met only transparent bricks
                const bool past = dark ? va <= flatEnd : va >= flatEnd;
                if (!past) {
                    // A ray that never got there took the same samples, or skipped only
                    // transparent ones and ended transparent too.
                    const bool clear = clears && (dark ? va >= clearEnd && vb >= clearEnd
                                                       : va <= clearEnd && vb <= clearEnd);
                    if (!clear) EXPECT_EQ(va, vb) << "pixel " << i / 4;
                } else {
                    ++reached;
                    stopped += a.aux[i + 3] < b.aux[i + 3];  // it stopped there
                    EXPECT_TRUE(dark ? vb <= va : vb >= va) << "pixel " << i / 4;
                }
            }
            const ImageError d = imageError(a, ref);
            std::printf(
                "%s %s: stopped rays %d of %d reaching the clamp, samples %.0f of %.0f, max |rgba| "
                "vs exact %.2g, vs reference %.2f/255\n",
                dark ? "minip" : "mip", grey ? "grey" : "tf", stopped, reached, samplesA, samplesB,
                rgba, d.maxAbs * 255);
            EXPECT_LE(rgba, 1e-6) << "the colour past the clamp is the clamp's";
            // A ray stops at the end of the segment where it reaches the clamp: it saves
            // samples where a later segment would have been sampled (not where every brick
            // after it is skipped anyway).
            EXPECT_GT(reached, 100);
            EXPECT_GT(stopped, reached / 4);
            EXPECT_LT(samplesA, clears ? 0.8 * samplesB : samplesB);
            EXPECT_TRUE(d.maxAbs <= 2.0 / 255 || d.psnr >= 45);
            // No brick wholly where the colour is transparent was requested (the noise's).
            if (!clears) continue;
            size_t requested = 0;
            for (const BrickKey& k : fast.pager().everRequested()) {
                const BrickRecord* r = store->find(int(k.level), mortonDecode(k.morton));
                ASSERT_NE(r, nullptr);
                if (dark)
                    EXPECT_LE(r->subtreeMin, clearEnd) << "a brick all transparent was requested";
                else
                    EXPECT_GE(r->subtreeMax, clearEnd) << "a brick all transparent was requested";
                ++requested;
            }
            EXPECT_LT(requested, full.pager().everRequested().size());
        }
    }
}

TEST(RenderVariants, LeaveOutWhatTheSceneDoesNotNeed) {
    auto src = makeSynthetic("synthetic:sphere?dims=16x16x16");
    auto store = build(*src, "variants.brk", 8);
    RenderSettings s;
    s.mode = Mode::Mip;
    EXPECT_EQ(Raycaster::variantName(resolveSettings(s, store->meta())), "mip/none");
    s.mode = Mode::Dvr;
    EXPECT_EQ(Raycaster::variantName(resolveSettings(s, store->meta())), "dvr/post");
    s.shade = true;
    s.clips = boxPlanes({0, 0, 0}, {8, 8, 8});
    EXPECT_EQ(Raycaster::variantName(resolveSettings(s, store->meta())), "dvr/post/shade/clip6");
    s.mode = Mode::Mip;  // shading has no meaning for MIP: not compiled in
    EXPECT_EQ(Raycaster::variantName(resolveSettings(s, store->meta())), "mip/none/clip6");
    s.clips.push_back({{1, 0, 0}, 0});
    EXPECT_THROW(resolveSettings(s, store->meta()), UsageError);
}

}  // namespace
}  // namespace brickray
