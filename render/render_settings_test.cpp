// Unit tests of render settings: name parsing, defaults resolved against a store's metadata,
// and invalid values reported by the setting they belong to (no front end's flag names).
#include "render/render_settings.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "core/error.h"
#include "render/raycaster.h"

namespace brickray {
namespace {

// A 64^3 uint8 volume of 1 mm voxels at the origin, values spread evenly over 0..255.
StoreMeta cubeMeta() {
    StoreMeta m;
    m.dims = {64, 64, 64};
    m.valueMin = 0;
    m.valueMax = 255;
    m.histogram.lo = 0;
    m.histogram.hi = 255;
    m.histogram.counts.assign(kHistogramBins, 1000);
    m.levels.resize(3);
    for (int l = 0; l < 3; ++l) m.levels[l].dims = {64 >> l, 64 >> l, 64 >> l};
    return m;
}

RenderSettings cubeSettings(const StoreMeta& m) {
    RenderSettings s;
    s.camera = defaultCamera(m, "anterior", 32, 32);
    return s;
}

TEST(RenderSettings, ModeAndClassifyNamesRoundTrip) {
    for (Mode m : {Mode::Dvr, Mode::Mip, Mode::MinIp, Mode::Average, Mode::Drr, Mode::Iso,
                   Mode::Cvp, Mode::Mida, Mode::MipDvr, Mode::Depth})
        EXPECT_EQ(parseMode(modeName(m)), m) << modeName(m);
    EXPECT_EQ(parseMode("xray"), Mode::Average);
    for (Classify c :
         {Classify::None, Classify::Post, Classify::PreIntegrated, Classify::TwoD, Classify::Pre})
        EXPECT_EQ(parseClassify(classifyName(c)), c) << classifyName(c);
}

TEST(RenderSettings, DefaultsResolveAgainstTheStore) {
    const StoreMeta m = cubeMeta();
    RenderSettings s = cubeSettings(m);
    ResolvedSettings r = resolveSettings(s, m);
    EXPECT_EQ(r.classify, Classify::Post);      // DVR: through the TF
    EXPECT_EQ(r.windowLo, 0);                   // the data's low end ...
    EXPECT_NEAR(r.windowHi, 255 * 0.999, 0.6);  // ... to its 99.9th percentile
    EXPECT_DOUBLE_EQ(r.iso, (r.windowLo + r.windowHi) / 2);
    EXPECT_NEAR(r.drrScale, 4 / (64 * std::sqrt(3.0)), 1e-12);  // 4 / the box's diagonal
    s.mode = Mode::Mip;
    EXPECT_EQ(resolveSettings(s, m).classify, Classify::None);  // raw values, grey window
    s.tf = loadTransferFunction("mri", m);
    EXPECT_EQ(resolveSettings(s, m).classify, Classify::Post);  // MIP through a given TF
    s.mode = Mode::Iso;
    EXPECT_EQ(resolveSettings(s, m).classify, Classify::None);
    s.window = std::array<double, 2>{10, 30};
    s.iso.reset();
    EXPECT_DOUBLE_EQ(resolveSettings(s, m).iso, 20);
}

TEST(RenderSettings, SlabPlanesKeepTheSlab) {
    const auto planes = slabPlanes({0, 0, 2}, 10, 4);  // |z - 10| <= 2, normal normalised
    ASSERT_EQ(planes.size(), 2u);
    auto inside = [&](double z) {
        for (const ClipPlane& p : planes)
            if (p.normal[2] * z + p.offset < 0) return false;
        return true;
    };
    EXPECT_TRUE(inside(8.01));
    EXPECT_TRUE(inside(11.99));
    EXPECT_FALSE(inside(7.99));
    EXPECT_FALSE(inside(12.01));
}

// Each invalid value throws a SettingError that names the library's setting, and the message
// names no command-line flag (the CLI maps settings to its flags).
TEST(RenderSettings, InvalidValuesNameTheirSetting) {
    const StoreMeta m = cubeMeta();
    struct Case {
        const char* field;
        std::function<void()> call;
    };
    auto resolveWith = [&](std::function<void(RenderSettings&)> change) {
        return [&m, change] {
            RenderSettings s = cubeSettings(m);
            change(s);
            resolveSettings(s, m);
        };
    };
    const std::vector<Case> cases = {
        {"mode", [] { parseMode("volumetric"); }},
        {"classify", [] { parseClassify("late"); }},
        {"view", [&] { defaultCamera(m, "north", 8, 8); }},
        {"slab",
         [] {
             slabPlanes({0, 0, 0}, 0, 1);
         }},
        {"slab",
         [] {
             slabPlanes({0, 0, 1}, 0, 0);
         }},
        {"lodBias", resolveWith([](RenderSettings& s) { s.camera.lodBias = -1; })},
        {"stepVoxels", resolveWith([](RenderSettings& s) { s.camera.stepVoxels = 0; })},
        {"stepVoxels", resolveWith([](RenderSettings& s) { s.camera.stepVoxels = 1e-9; })},
        {"window", resolveWith([](RenderSettings& s) {
             s.window = std::array<double, 2>{5, 5};
         })},
        {"midaGamma", resolveWith([](RenderSettings& s) { s.midaGamma = 2; })},
        {"mipWeight", resolveWith([](RenderSettings& s) { s.mipWeight = -0.5; })},
        {"depthCue", resolveWith([](RenderSettings& s) { s.depthCue = -1; })},
        {"drrScale", resolveWith([](RenderSettings& s) { s.drrScale = -1; })},
        {"depthOpacity", resolveWith([](RenderSettings& s) { s.depthOpacity = 0; })},
        {"background", resolveWith([](RenderSettings& s) {
             s.background = {0, 2, 0};
         })},
        {"isoColor", resolveWith([](RenderSettings& s) {
             s.isoColor = {-1, 0, 0};
         })},
        {"classify", resolveWith([](RenderSettings& s) { s.classify = Classify::None; })},
        {"classify", resolveWith([](RenderSettings& s) {
             s.mode = Mode::Mip;
             s.classify = Classify::PreIntegrated;
         })},
    };
    for (const Case& c : cases) {
        try {
            c.call();
            ADD_FAILURE() << c.field << ": no error";
        } catch (const SettingError& e) {
            EXPECT_EQ(e.field(), c.field) << e.what();
            EXPECT_EQ(std::string(e.what()), e.field() + e.detail());
            EXPECT_EQ(std::string(e.what()).find("--"), std::string::npos) << e.what();
        }
    }
}

}  // namespace
}  // namespace brickray

namespace brickray {
namespace {

// The discovery frame's view (one ray per k x k pixels) spans the same frustum and gives each
// ray the footprint, so the levels, that the full view's rays have there.
TEST(ProbeView, SameFrustumAndFootprintAtOneRayPerKPixels) {
    for (bool ortho : {false, true})
        for (uint32_t k : {1u, 2u, 8u})
            for (auto [w, h] : {std::pair{512u, 512u}, std::pair{96u, 64u}, std::pair{0u, 0u}}) {
                Camera v;
                const bool tile = w == 0;  // a 256^2 tile at (512, 256) of a 1024x768 image
                if (tile) {
                    w = h = 256;
                    v.fullWidth = 1024;
                    v.fullHeight = 768;
                    v.tileX = 512;
                    v.tileY = 256;
                }
                v.eye = {10, -400, 30};
                v.lookAt = {0, 0, 0};
                v.up = {0, 0, 1};
                v.width = w;
                v.height = h;
                v.fovYDeg = 30;
                v.orthoHalfHeight = ortho ? 120 : 0;
                v.lodBias = 1.5;
                const Camera p = probeView(v, k);
                EXPECT_EQ(p.width, w / k);
                EXPECT_EQ(p.height, h / k);
                const CameraBasis bv = cameraBasis(v), bp = cameraBasis(p);
                const std::string what = fmt::format("{} k={} {}x{}{}", ortho ? "ortho" : "persp",
                                                     k, w, h, tile ? " tile" : "");
                EXPECT_NEAR(bp.pixelSize, k * bv.pixelSize, 1e-9 * bv.pixelSize) << what;
                EXPECT_NEAR(bp.pixelSize * p.lodBias, bv.pixelSize * v.lodBias, 1e-9 * bv.pixelSize)
                    << what;
                // Probe pixel (i, j) is the centre of v's pixels k i .. k i + k - 1: between
                // v's pixels k i + k/2 - 1 and k i + k/2 (for k = 1, pixel i itself).
                for (auto [i, j] : {std::pair{0u, 0u}, std::pair{w / k - 1, h / k - 1}}) {
                    Vec3d po, pd, ao, ad, bo, bd;
                    pixelRay(p, i, j, po, pd);
                    const uint32_t a = k == 1 ? 0 : k / 2 - 1, b = k == 1 ? 0 : k / 2;
                    pixelRay(v, k * i + a, k * j + a, ao, ad);
                    pixelRay(v, k * i + b, k * j + b, bo, bd);
                    const Vec3d mo = scale(add(ao, bo), 0.5), md = scale(add(ad, bd), 0.5);
                    const Vec3d un = scale(md, 1 / norm(md));
                    const double angle = norm(sub(scale(pd, 1 / norm(pd)), un));
                    if (ortho)
                        EXPECT_LT(norm(sub(po, mo)), 1e-3 * bv.pixelSize) << what;
                    else
                        EXPECT_LT(angle, 1e-2 * bv.pixelSize) << what << " pixel " << i;
                }
            }
}

}  // namespace
}  // namespace brickray
