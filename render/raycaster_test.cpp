// The GPU raycaster against the CPU double-precision reference (same equations, level 0,
// no paging) and against closed forms on analytic volumes. Runs on whatever Vulkan device
// exists (lavapipe in CI); skips only when there is none.
#include "render/raycaster.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <functional>

#include "ingest/morton.h"
#include "ingest/pyramid_builder.h"
#include "ingest/synthetic_source.h"
#include "render/reference.h"

namespace brickray {
namespace {

std::string tempPath(const std::string& name) {
    return testing::TempDir() + "/" + std::to_string(::getpid()) + "-" + name;
}

/// A volume given by a function of the level-0 voxel index.
class FunctionSource : public VolumeSource {
  public:
    FunctionSource(Vec3i dims, DType t, std::function<double(double, double, double)> f,
                   Mat4 affine = Mat4())
        : mF(std::move(f)) {
        mInfo.dims = dims;
        mInfo.dtype = t;
        mInfo.affine = affine;
        mInfo.sourcePath = mInfo.sourceFormat = "function";
    }
    const VolumeInfo& info() const override { return mInfo; }
    void read(const Box3& box, void* dst) override {
        dispatchDType(mInfo.dtype, [&](auto tag) {
            using T = decltype(tag);
            T* o = static_cast<T*>(dst);
            for (int64_t z = box.lo[2]; z < box.hi[2]; ++z)
                for (int64_t y = box.lo[1]; y < box.hi[1]; ++y)
                    for (int64_t x = box.lo[0]; x < box.hi[0]; ++x)
                        *o++ = T(mF(double(x), double(y), double(z)));
        });
    }

  private:
    VolumeInfo mInfo;
    std::function<double(double, double, double)> mF;
};

std::unique_ptr<Store> build(VolumeSource& src, const std::string& name, int B) {
    const std::string path = tempPath(name);
    BuildOptions o;
    o.brickEdge = B;
    o.progress = false;
    buildStore(src, path, o);
    return Store::open(path);
}

struct Diff {
    double maxAbs = 0, psnr = 0;
};

Diff compare(const RenderImage& a, const RenderImage& b) {
    Diff d;
    double se = 0;
    size_t n = 0;
    for (size_t i = 0; i < a.rgba.size(); ++i) {
        if (i % 4 == 3) continue;
        const double e = std::abs(double(a.rgba[i]) - double(b.rgba[i]));
        d.maxAbs = std::max(d.maxAbs, e);
        se += e * e;
        ++n;
    }
    const double mse = se / std::max<size_t>(n, 1);
    d.psnr = mse > 0 ? 10 * std::log10(1 / mse) : 200;
    return d;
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
    };
    Raycaster rc(*sCtx, *sMl, PagerOptions{});
    for (const Case& c : cases) {
        RenderSettings s = mlSettings();
        c.set(s);
        RenderStats st;
        RenderImage gpu = rc.render(s, 50, &st);
        RenderImage ref = renderReference(*sMl, *sMlVol, s);
        Diff d = compare(gpu, ref);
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
                       [&](double x, double y, double z) { return ball(x, y, z, c, R); });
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
    auto chord = [&](double b) { return b < R ? 2 * std::sqrt(R * R - b * b) : 0.0; };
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
    s.mode = Mode::Average;
    RenderImage avg = rc.render(s, 50);
    s.mode = Mode::Drr;
    s.drrScale = 0.02;
    RenderImage drr = rc.render(s, 50);
    s.mode = Mode::Iso;
    s.iso = 0.5;
    s.camera.stepVoxels = 0.5;
    RenderImage iso = rc.render(s, 50);

    double worstOpacity = 0, worstAvg = 0, worstDrr = 0, worstIso = 0;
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
            const double L = chord(b);  // the sharp chord, for the report
            (void)L;
            worstOpacity =
                std::max(worstOpacity, std::abs(dvr.auxAt(x, y, 2) - (1 - std::exp(-tau))));
            EXPECT_EQ(mip.auxAt(x, y, 2), 1.0f) << "MIP inside the ball is its plateau";
            worstAvg = std::max(worstAvg, std::abs(avg.auxAt(x, y, 2) - mass / N));
            if (getenv("BALL_DEBUG") && (x == 24 || y == 24))
                std::printf("b %.2f mass %.5f gpu %.5f avg %.6f vs %.6f samples %.0f\n", b, mass,
                            drr.auxAt(x, y, 2) / 0.02, avg.auxAt(x, y, 2), mass / N,
                            avg.auxAt(x, y, 3));
            worstDrr = std::max(worstDrr, std::abs(drr.auxAt(x, y, 2) / (0.02 * mass) - 1));
            // The iso surface v = 0.5 is the sphere r = R: hit at z = c - sqrt(R^2 - b^2).
            const double tHit = 50 + c - std::sqrt(R * R - b * b);
            worstIso = std::max(worstIso, std::abs(iso.auxAt(x, y, 0) - tHit));
        }
    std::printf(
        "ball: %d rays; |opacity - (1 - exp(-tau))| %.2e, |mean - L/N| %.2e, "
        "DRR relative %.2e, iso hit %.4f voxel\n",
        inside, worstOpacity, worstAvg, worstDrr, worstIso);
    EXPECT_GT(inside, 500);
    EXPECT_LT(worstOpacity, 1e-3);
    EXPECT_LT(worstAvg, 1e-3);
    EXPECT_LT(worstDrr, 2e-3);  // relative; the voxelised shell accounts for ~1.6e-3
    EXPECT_LT(worstIso, 0.05);
}

}  // namespace
}  // namespace brickray
