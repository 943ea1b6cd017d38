// Settings from the tools users already work in: a ParaView preset and a Slicer .vp render the
// image of the equivalent native TF; `brickray tf` writes presets out and reads them back;
// FreeSurfer and ITK-SNAP label tables colour the image with their own colours and opacities;
// a perceptual preset colours a MIP with its map's colours.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>

#include "render/camera.h"
#include "render/colormaps.h"
#include "render/image_io.h"
#include "tests/cli_support.h"

namespace brickray {
namespace {

void writeText(const std::string& p, const std::string& text) {
    std::ofstream f(p);
    f << text;
}

TEST_F(Cli, ParaViewAndSlicerTransferFunctionsRenderAsTheirNativeEquivalents) {
    const std::string ch2 = ingestCh2();
    ASSERT_FALSE(ch2.empty());
    // Colours and opacity on different nodes; the native TF holds their union.
    writeText(path("pv.json"), R"([{"Name": "two ramps", "ColorSpace": "RGB",
        "RGBPoints": [40, 0.2, 0.1, 0.6,  120, 1, 0.5, 0.2,  200, 1, 1, 0.9],
        "Points": [60, 0, 0.5, 0,  160, 0.5, 0.5, 0,  200, 0.9, 0.5, 0]}])");
    writeText(path("ct.vp"),
              "1\n0\n0.9\n0.1\n0.2\n10\n"
              "6 60 0 160 0.5 200 0.9\n4 0 1 255 1\n"
              "12 40 0.2 0.1 0.6 120 1 0.5 0.2 200 1 1 0.9\n");
    // By hand: colour at 60 is 1/4 of the way from 40 to 120, opacity at 120 is 0.3.
    writeText(path("native.json"), R"({"distance_mm": 1, "points": [
        [40, 0.2, 0.1, 0.6, 0], [60, 0.4, 0.2, 0.5, 0], [120, 1, 0.5, 0.2, 0.3],
        [160, 1, 0.75, 0.55, 0.5], [200, 1, 1, 0.9, 0.9]]})");
    const std::string common = ch2 + " --size 64x64 -q --tf ";
    for (const std::string tf : {"native.json", "pv.json", "ct.vp"}) {
        RunResult r = run("render " + common + path(tf) + " -o " + path(tf + ".png"));
        ASSERT_EQ(r.code, 0) << tf << ": " << r.err;
    }
    for (const std::string tf : {"pv.json", "ct.vp"}) {
        const PngDiff d = comparePngs(path(tf + ".png"), path("native.json.png"));
        ASSERT_EQ(d.w, 64u);
        EXPECT_LE(d.maxAbs, 1.0 / 255) << tf;
        EXPECT_GT(d.lit, 100) << tf;
    }
    // Out as a ParaView preset and back in: the same TF, so the same JSON from `tf`.
    ASSERT_EQ(run("tf " + ch2 + " --tf mri --format paraview -o " + path("mri_pv.json")).code, 0);
    RunResult a = run("tf " + ch2 + " --tf mri");
    RunResult b = run("tf --tf " + path("mri_pv.json"));
    ASSERT_EQ(a.code, 0) << a.err;
    ASSERT_EQ(b.code, 0) << b.err;
    auto ja = nlohmann::json::parse(a.out), jb = nlohmann::json::parse(b.out);
    EXPECT_EQ(ja["points"], jb["points"]);
    EXPECT_EQ(ja["distance_mm"], jb["distance_mm"]);
    // Bad files: one line naming the file and the problem; presets without a store refused.
    writeText(path("bad.vp"), "1\n1\n");
    expectFailure(run("render " + common + path("bad.vp") + " -o " + path("x.png")), 2, "bad.vp",
                  path("x.png"));
    expectFailure(run("tf --tf mri"), 2, "give the store");
    expectFailure(run("tf --tf " + path("pv.json") + "#nosuch"), 2, "two ramps");
}

/// Distance from colour c to the polyline through the map's colours, and where along it (0..1).
std::pair<double, double> distanceToMap(const std::array<double, 3>& c,
                                        const std::vector<std::array<double, 3>>& map) {
    double best = 1e9, at = 0;
    for (size_t i = 0; i + 1 < map.size(); ++i) {
        std::array<double, 3> d{}, w{};
        double dd = 0, dw = 0;
        for (int k = 0; k < 3; ++k) {
            d[k] = map[i + 1][k] - map[i][k];
            w[k] = c[k] - map[i][k];
            dd += d[k] * d[k];
            dw += d[k] * w[k];
        }
        const double f = dd > 0 ? std::clamp(dw / dd, 0.0, 1.0) : 0.0;
        double e = 0;
        for (int k = 0; k < 3; ++k) e += std::pow(w[k] - f * d[k], 2);
        if (std::sqrt(e) < best) best = std::sqrt(e), at = (double(i) + f) / double(map.size() - 1);
    }
    return {best, at};
}

TEST_F(Cli, PerceptualPresetsColourAMipWithTheirMapsColours) {
    const std::string ch2 = ingestCh2();
    ASSERT_FALSE(ch2.empty());
    const auto map = perceptualColormap("viridis", 256);
    // Each lit pixel's colour (unpremultiplied) lies on the map's curve, and the pixels span
    // much of it; the grey preset's pixels do not (the check can tell them apart).
    for (const std::string tf : {"viridis", "grey"}) {
        const std::string out = path("mip-" + tf + ".exr");
        RunResult r =
            run("render " + ch2 + " --mode mip --size 64x64 -q --tf " + tf + " -o " + out);
        ASSERT_EQ(r.code, 0) << r.err;
        uint32_t w = 0, h = 0;
        int channels = 0;
        const std::vector<float> px = readImageChannels(out, w, h, channels);
        ASSERT_GE(channels, 4);
        int lit = 0, off = 0;
        double lo = 1, hi = 0, worst = 0;
        for (size_t i = 0; i < size_t(w) * h; ++i) {
            const float* p = &px[i * size_t(channels)];
            if (p[3] < 0.2f) continue;
            ++lit;
            const auto [d, at] = distanceToMap({p[0] / p[3], p[1] / p[3], p[2] / p[3]}, map);
            worst = std::max(worst, d);
            if (d > 2.0 / 255) ++off;
            lo = std::min(lo, at), hi = std::max(hi, at);
        }
        ASSERT_GT(lit, 500) << tf;
        std::printf("%s: %d lit pixels, %d off the map, farthest %.2f/255, along %.2f..%.2f\n",
                    tf.c_str(), lit, off, worst * 255, lo, hi);
        if (tf == "viridis") {
            EXPECT_EQ(off, 0) << "farthest " << worst * 255 << "/255 from the map";
            EXPECT_GT(hi - lo, 0.3) << "colours from " << lo << " to " << hi << " of the map";
        } else {
            EXPECT_GT(off, lit / 2) << "grey's pixels lie on viridis";
        }
    }
}

TEST_F(Cli, LabelTablesOfFreeSurferAndItkSnapColourTheImage) {
    // A flat label region (id 7) inside an empty box.
    std::vector<uint8_t> v(24 * 24 * 24, 0);
    for (int z = 4; z < 20; ++z)
        for (int y = 4; y < 20; ++y)
            for (int x = 4; x < 20; ++x) v[size_t((z * 24 + y) * 24 + x)] = 7;
    writeNiftiRaw(path("lab.nii"), {24, 24, 24}, DT_UINT8, v.data(), v.size());
    const std::string lab = path("lab.brk");
    ASSERT_EQ(run("ingest " + path("lab.nii") + " -o " + lab + " -q").code, 0);
    writeText(path("fs.txt"),
              "#No. Label Name: R G B A\n0 Unknown 0 0 0 0\n"
              "7 Left-Thing 200 50 25 0\n");
    writeText(path("seen.label"), "    7    30  160  90   1  1  1    \"Thing\"\n");
    writeText(path("hidden.label"), "    7    30  160  90   1  0  1    \"Thing\"\n");
    auto centre = [&](const std::string& table) {
        const std::string png = path(table + ".png");
        RunResult r =
            run("render " + lab + " --labels lab=" + path(table) + " --size 33x33 -q -o " + png);
        EXPECT_EQ(r.code, 0) << r.err;
        uint32_t w = 0, h = 0;
        std::vector<float> rgb = readImageRgb(png, w, h);
        EXPECT_EQ(w, 33u);
        const size_t c = (size_t(16) * w + 16) * 3;
        return std::array<double, 3>{rgb[c] * 255.0, rgb[c + 1] * 255.0, rgb[c + 2] * 255.0};
    };
    const auto fsC = centre("fs.txt");
    const auto seen = centre("seen.label");
    const auto hidden = centre("hidden.label");
    const double fsWant[3] = {200, 50, 25}, snapWant[3] = {30, 160, 90};
    for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(fsC[size_t(c)], fsWant[c], 3.0) << c;
        EXPECT_NEAR(seen[size_t(c)], snapWant[c], 3.0) << c;
        EXPECT_EQ(hidden[size_t(c)], 0.0) << c;  // VIS 0: not drawn
    }
}

TEST_F(Cli, AnnotationsAreDrawnOnlyWhereTheyBelong) {
    const std::string ch2 = ingestCh2();
    ASSERT_FALSE(ch2.empty());
    const std::string common = "render " + ch2 + " --size 160x120 -q --lod-bias 2 ";
    ASSERT_EQ(run(common + "-o " + path("plain.png")).code, 0);
    RunResult r = run(common + "--annotate scale,orientation,colorbar -o " + path("ann.png"));
    ASSERT_EQ(r.code, 0) << r.err;
    uint32_t w = 0, h = 0, w2 = 0, h2 = 0;
    const std::vector<float> a = readImageRgb(path("plain.png"), w, h);
    const std::vector<float> b = readImageRgb(path("ann.png"), w2, h2);
    ASSERT_EQ(w2, w);
    ASSERT_EQ(h2, h);
    // Changes only near the edges (letters, bar, colour bar), none in the image's middle.
    int changedEdge = 0, changedMiddle = 0;
    for (uint32_t y = 0; y < h; ++y)
        for (uint32_t x = 0; x < w; ++x) {
            const size_t i = (size_t(y) * w + x) * 3;
            const bool changed = std::abs(a[i] - b[i]) + std::abs(a[i + 1] - b[i + 1]) +
                                     std::abs(a[i + 2] - b[i + 2]) >
                                 0.02;
            const bool middle = x > w / 4 && x < w * 3 / 4 && y > h / 4 && y < h * 3 / 4;
            (middle ? changedMiddle : changedEdge) += changed;
        }
    EXPECT_GT(changedEdge, 100);
    EXPECT_EQ(changedMiddle, 0);
    // The viewer draws them the same way: its offscreen screenshot is render's image.
    {
        std::ofstream f(path("s.json"));
        f << "{\"steps\": [{\"hold\": 60, \"screenshot\": \"" << path("view.png") << "\"}]}";
    }
    RunResult v = run("view " + ch2 + " --offscreen --script " + path("s.json") +
                      " --size 160x120 --lod-bias 2 --annotate scale,orientation,colorbar -q");
    ASSERT_EQ(v.code, 0) << v.err;
    const PngDiff d = comparePngs(path("view.png"), path("ann.png"));
    ASSERT_EQ(d.w, w);
    EXPECT_LE(d.maxAbs, 2.0 / 255);
    expectFailure(run(common + "--annotate compass -o " + path("x.png")), 2, "--annotate",
                  path("x.png"));
}

/// Writes a NIfTI of nx x ny x nz voxels with nt time points and nu components (uint16).
void writeNifti5(const std::string& p, int nx, int ny, int nz, int nt, int nu,
                 const std::vector<uint16_t>& v) {
    int dims[8] = {nu > 1 ? 5 : nt > 1 ? 4 : 3, nx, ny, nz, nt, nu, 1, 1};
    nifti_image* nim = nifti_make_new_nim(dims, DT_UINT16, 0);
    nim->pixdim[1] = nim->dx = 1.5f;
    nim->data = const_cast<uint16_t*>(v.data());
    nifti_set_filenames(nim, p.c_str(), 0, 1);
    nifti_image_write(nim);
    nim->data = nullptr;
    nifti_image_free(nim);
}

TEST_F(Cli, ChannelsAndTimePointsIngestAsSeparateStoresAndChannelsGetTheirColours) {
    const int nx = 40, ny = 24, nz = 20, nt = 3, nu = 2;
    const size_t n3 = size_t(nx) * ny * nz;
    // Component c is bright in its own half in x (left: 0, right: 1); time shifts the values.
    auto value = [&](int x, int y, int z, int t, int c) {
        const bool mine = c == 0 ? x < nx / 2 : x >= nx / 2;
        return uint16_t((mine ? 3000 : 100) + 40 * t + (x * 7 + y * 3 + z) % 50);
    };
    std::vector<uint16_t> all(n3 * nt * nu);
    std::vector<std::vector<uint16_t>> single(size_t(nt * nu), std::vector<uint16_t>(n3));
    for (int c = 0; c < nu; ++c)
        for (int t = 0; t < nt; ++t)
            for (int z = 0; z < nz; ++z)
                for (int y = 0; y < ny; ++y)
                    for (int x = 0; x < nx; ++x) {
                        const size_t i = (size_t(z) * ny + y) * nx + x;
                        all[(size_t(c) * nt + t) * n3 + i] = value(x, y, z, t, c);
                        single[size_t(c * nt + t)][i] = value(x, y, z, t, c);
                    }
    writeNifti5(path("cells.nii.gz"), nx, ny, nz, nt, nu, all);
    RunResult r = run("ingest " + path("cells.nii.gz") + " -o " + path("cells.brk") +
                      " --channel all --time all --json -q");
    ASSERT_EQ(r.code, 0) << r.err;
    auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["channels"], nu);
    EXPECT_EQ(j["time_points"], nt);
    ASSERT_EQ(j["stores"].size(), size_t(nt * nu));
    // Each store equals a separate ingest of its volume, level by level.
    for (int c = 0; c < nu; ++c)
        for (int t = 0; t < nt; ++t) {
            const std::string one = path(fmt::format("one_c{}_t{}.nii", c, t));
            writeNifti5(one, nx, ny, nz, 1, 1, single[size_t(c * nt + t)]);
            ASSERT_EQ(run("ingest " + one + " -o " + one + ".brk -q").code, 0);
            const std::string series = path(fmt::format("cells_c{}_t{}.brk", c, t));
            for (int level : {0, 1}) {
                ASSERT_EQ(
                    run(fmt::format("extract {} --level {} -o {}.raw -q", series, level, series))
                        .code,
                    0);
                ASSERT_EQ(
                    run(fmt::format("extract {}.brk --level {} -o {}.raw -q", one, level, one))
                        .code,
                    0);
                std::ifstream a(series + ".raw", std::ios::binary),
                    b(one + ".raw", std::ios::binary);
                std::stringstream sa, sb;
                sa << a.rdbuf();
                sb << b.rdbuf();
                EXPECT_EQ(sa.str(), sb.str())
                    << "channel " << c << " time " << t << " level " << level;
            }
            RunResult info = run("info " + series);
            EXPECT_NE(info.out.find(fmt::format("channel    {} of {}", c, nu)), std::string::npos);
            EXPECT_NE(info.out.find(fmt::format("time       {} of {}", t, nt)), std::string::npos);
        }
    // One time point of one channel; a missing one is refused by its flag.
    ASSERT_EQ(run("ingest " + path("cells.nii.gz") + " -o " + path("t2.brk") + " --time 2 -q").code,
              0);
    expectFailure(run("ingest " + path("cells.nii.gz") + " -o " + path("t9.brk") + " --time 9"), 2,
                  "--time 9", path("t9.brk"));
    // The two channels fused: green on the left (channel 0), magenta on the right (channel 1).
    RunResult img = run("render " + path("cells_c0_t0.brk") + " " + path("cells_c1_t0.brk") +
                        " --size 64x48 --mode mip -q -o " + path("ch.png"));
    ASSERT_EQ(img.code, 0) << img.err;
    uint32_t w = 0, h = 0;
    std::vector<float> rgb = readImageRgb(path("ch.png"), w, h);
    auto at = [&](uint32_t x, uint32_t y, int ch) {
        return rgb[(size_t(y) * w + x) * 3 + size_t(ch)];
    };
    // The anterior view puts the volume's +x (channel 1) on the image's left.
    const uint32_t left = w / 2 - 8, right = w / 2 + 8, mid = h / 2;
    EXPECT_GT(at(right, mid, 1), at(right, mid, 0) + 0.2f);  // channel 0: green
    EXPECT_GT(at(left, mid, 0), at(left, mid, 1) + 0.2f);    // channel 1: magenta
    EXPECT_NEAR(at(left, mid, 0), at(left, mid, 2), 0.05f);
}

TEST_F(Cli, TheViewerStepsThroughATimeSeries) {
    // Three time points: a bright block that moves along x, over a faint ramp.
    const int nx = 40, ny = 24, nz = 20, nt = 3;
    const size_t n3 = size_t(nx) * ny * nz;
    std::vector<uint16_t> all(n3 * nt);
    for (int t = 0; t < nt; ++t)
        for (int z = 0; z < nz; ++z)
            for (int y = 0; y < ny; ++y)
                for (int x = 0; x < nx; ++x) {
                    const bool block = x >= 4 + 12 * t && x < 12 + 12 * t && y > 6 && y < 18;
                    all[size_t(t) * n3 + (size_t(z) * ny + y) * nx + x] =
                        uint16_t(block ? 3000 : 100 + x);
                }
    writeNifti5(path("beat.nii.gz"), nx, ny, nz, nt, 1, all);
    ASSERT_EQ(run("ingest " + path("beat.nii.gz") + " -o " + path("beat.brk") +
                  " --time all --brick 8 -q")
                  .code,
              0);
    std::string stores;
    for (int t = 0; t < nt; ++t) stores += " " + path(fmt::format("beat_t{}.brk", t));
    const std::string flags = " --size 80x48 --mode mip --window 0,3000 -q";
    for (int t = 0; t < nt; ++t)
        ASSERT_EQ(run("render " + path(fmt::format("beat_t{}.brk", t)) + flags + " -o " +
                      path(fmt::format("r{}.png", t)))
                      .code,
                  0);
    {
        std::ofstream f(path("s.json"));
        f << "{\"steps\": [";
        for (int t : {0, 2, 1})
            f << (t == 0 ? "" : ",") << "{\"time\": " << t << ", \"hold\": 40, \"screenshot\": \""
              << path(fmt::format("v{}.png", t)) << "\"}";
        f << "]}";
    }
    RunResult v = run("view" + stores + " --series --offscreen --script " + path("s.json") + flags +
                      " --frame-stats " + path("fs.json"));
    ASSERT_EQ(v.code, 0) << v.err;
    // Each step kept the bricks the two time points share (those the block is in neither) and
    // dropped the others; the images are still each time point's own.
    std::ifstream fsj(path("fs.json"));
    const nlohmann::json steps = nlohmann::json::parse(fsj)["time_steps"];
    ASSERT_EQ(steps.size(), 2u);  // 0 -> 2 and 2 -> 1 (the first step shows 0 already)
    for (const auto& s : steps) {
        EXPECT_TRUE(s["shared"].get<bool>()) << s.dump();
        EXPECT_GT(s["kept_gpu_bricks"].get<int>(), 0) << s.dump();
        EXPECT_GT(s["dropped_gpu_bricks"].get<int>(), 0) << s.dump();
    }
    for (int t = 0; t < nt; ++t) {
        const PngDiff d =
            comparePngs(path(fmt::format("v{}.png", t)), path(fmt::format("r{}.png", t)));
        EXPECT_LE(d.maxAbs, 2.0 / 255) << "time point " << t;
    }
    EXPECT_GT(comparePngs(path("v0.png"), path("v2.png")).maxAbs, 0.5);  // the block moved
    // A time point outside the series, and a store that is not of it.
    {
        std::ofstream f(path("bad.json"));
        f << "{\"steps\": [{\"time\": 3, \"hold\": 1}]}";
    }
    RunResult bad =
        run("view" + stores + " --series --offscreen --script " + path("bad.json") + flags);
    EXPECT_EQ(bad.code, 2);
    EXPECT_NE(bad.err.find("3 time points"), std::string::npos) << bad.err;
    std::vector<uint16_t> other(size_t(nx) * ny * 7, 5);
    writeNifti5(path("other.nii"), nx, ny, 7, 1, 1, other);
    ASSERT_EQ(run("ingest " + path("other.nii") + " -o " + path("other.brk") + " -q").code, 0);
    RunResult mixed = run("view " + path("beat_t0.brk") + " " + path("other.brk") +
                          " --series --offscreen --script " + path("s.json") + flags);
    EXPECT_EQ(mixed.code, 2);
    EXPECT_NE(mixed.err.find("other.brk"), std::string::npos) << mixed.err;
}

TEST_F(Cli, TheViewerNudgesAndRegistersTheMovingVolume) {
    // Colin27 over itself moved 6 mm along x: a nudge of -6 mm puts it back exactly, and a
    // registration from a pose 5 mm and 5 degrees off finds the alignment again.
    const std::string ch2 = ingestCh2();
    ASSERT_FALSE(ch2.empty());
    {
        std::ofstream(path("t6.txt")) << "1 0 0 6\n0 1 0 0\n0 0 1 0\n0 0 0 1\n";
        std::ofstream f(path("s.json"));
        f << R"({"steps": [{"view": "left", "hold": 40, "screenshot": ")" << path("before.png")
          << R"("}, {"nudge": [-6, 0, 0, 0, 0, 0], "hold": 40, "screenshot": ")"
          << path("nudged.png")
          << R"("}, {"nudge": [3, -4, 2, 5, 0, -3], "register": true, "hold": 40, "screenshot": ")"
          << path("registered.png")
          << R"("}, {"nudge": [-3, 2, 0, 0, 3, 0], "register": "background", "hold": 400,)"
          << R"( "screenshot": ")" << path("background.png") << R"("}]})";
    }
    const std::string scene =
        ch2 + " " + ch2 + " --tf 1=grey --tf 2=hot --weight 2=0.5" + " --size 120x120 -q";
    RunResult v =
        run("view " + scene + " --transform 2=" + path("t6.txt") + " --offscreen --script " +
            path("s.json") + " --frame-stats " + path("fs.json"));
    ASSERT_EQ(v.code, 0) << v.err;
    ASSERT_EQ(run("render " + scene + " --view left -o " + path("aligned.png")).code, 0);
    EXPECT_GT(comparePngs(path("before.png"), path("aligned.png")).maxAbs, 0.1);
    EXPECT_LE(comparePngs(path("nudged.png"), path("aligned.png")).maxAbs, 2.0 / 255);
    const PngDiff reg = comparePngs(path("registered.png"), path("aligned.png"));
    EXPECT_GE(reg.psnr, 40) << "max " << reg.maxAbs;
    std::ifstream f(path("fs.json"));
    const nlohmann::json stats = nlohmann::json::parse(f);
    ASSERT_EQ(stats["registrations"].size(), 2u);
    for (const nlohmann::json& r : stats["registrations"]) {
        EXPECT_EQ(r["metric_name"], "mi");
        EXPECT_GT(r["metric"].get<double>(), 0.5);
        for (int i : {3, 7, 11}) EXPECT_LT(std::abs(r["matrix"][size_t(i)].get<double>()), 0.5);
    }
    // In the background (the G key's way) frames go on while it runs, each far shorter than
    // the registration, and the pose it finds is shown after.
    size_t during = 0;
    double longest = 0;
    for (const auto& fr : stats["frames"])
        if (fr.value("registering", false)) {
            ++during;
            longest = std::max(longest, fr["frame_ms"].get<double>());
        }
    const double seconds = stats["registrations"][1]["seconds"].get<double>();
    EXPECT_GE(during, 2u);
    EXPECT_LT(longest, 1000 * seconds);
    EXPECT_GE(comparePngs(path("background.png"), path("aligned.png")).psnr, 40);
    // One volume has nothing to move onto.
    RunResult one = run("view " + ch2 + " --size 64x64 -q --offscreen --script " + path("s.json"));
    EXPECT_EQ(one.code, 2);
    EXPECT_NE(one.err.find("second intensity volume"), std::string::npos) << one.err;
}

TEST_F(Cli, TheViewerLinksThreeSliceViewsThroughOneCrosshair) {
    // Colin27 with the AAL atlas in the quad layout, offscreen: every slice view equals
    // `brickray slice` of its plane through the crosshair (but for the crosshair's lines); a
    // click in the axial view moves the point there, the wheel in the sagittal view pages x.
    const std::string ch2 = ingestCh2(), aal = path("aal.brk");
    ASSERT_FALSE(ch2.empty());
    ASSERT_EQ(run("ingest " BRICKRAY_TEMPLATES "/aal.nii.gz -o " + aal + " -q").code, 0);
    const std::string scene = ch2 + " " + aal + " --labels aal -q";
    // Window pixels of the 320x240 quad layout: axial top right, sagittal bottom right.
    const double clickX = 161 + 50.25, clickY = 30.5, scrollX = 161 + 60, scrollY = 121 + 60;
    writeText(path("s.json"), fmt::format(R"({{"steps": [
        {{"layout": "quad", "crosshair": [10, -20, 15], "view": "left", "hold": 3,
          "screenshot": "{}"}},
        {{"click": [{}, {}], "hold": 1, "screenshot": "{}"}},
        {{"scroll": [{}, {}, -4], "window": [30, 110], "hold": 1, "screenshot": "{}"}}]}})",
                                          path("q0.png"), clickX, clickY, path("q1.png"), scrollX,
                                          scrollY, path("q2.png")));
    RunResult v = run("view " + scene + " --size 320x240 --offscreen --script " + path("s.json") +
                      " --frame-stats " + path("fs.json"));
    ASSERT_EQ(v.code, 0) << v.err;
    std::ifstream f(path("fs.json"));
    const nlohmann::json stats = nlohmann::json::parse(f);
    auto lastOfStep = [&](int step) {
        nlohmann::json last;
        for (const auto& fr : stats["frames"])
            if (fr["step"] == step) last = fr;
        return last;
    };
    std::vector<std::array<double, 3>> points;
    for (int step = 0; step < 3; ++step) {
        SCOPED_TRACE("step " + std::to_string(step));
        const nlohmann::json fr = lastOfStep(step);
        ASSERT_TRUE(fr.contains("crosshair")) << fr.dump();
        points.push_back(fr["crosshair"].get<std::array<double, 3>>());
        uint32_t W, H;
        const std::vector<float> shot =
            readImageRgb(path("q" + std::to_string(step) + ".png"), W, H);
        ASSERT_EQ(W, 320u);
        ASSERT_EQ(H, 240u);
        ASSERT_EQ(fr["slices"].size(), 3u);
        for (const auto& s : fr["slices"]) {
            const std::string plane = s["plane"];
            const auto rect = s["rect"].get<std::array<uint32_t, 4>>();
            const auto px = s["crosshair_px"].get<std::array<double, 2>>();
            const std::string ref = path(fmt::format("{}-{}.png", plane, step));
            RunResult r =
                run(fmt::format("slice {} --plane {} --at {} --size {}x{} --annotate "
                                "orientation{} -o {}",
                                scene, plane, s["at"].get<double>(), rect[2], rect[3],
                                step == 2 ? " --window 30,110" : "", ref));
            ASSERT_EQ(r.code, 0) << r.err;
            uint32_t w, h;
            const std::vector<float> want = readImageRgb(ref, w, h);
            ASSERT_EQ(w, rect[2]);
            ASSERT_EQ(h, rect[3]);
            // Every pixel off the crosshair's row and column is the slice's.
            const int cx = int(std::floor(px[0])), cy = int(std::floor(px[1]));
            double worst = 0;
            size_t lit = 0, compared = 0;
            for (uint32_t y = 0; y < h; ++y)
                for (uint32_t x = 0; x < w; ++x) {
                    if (int(x) == cx || int(y) == cy) continue;
                    ++compared;
                    for (int c = 0; c < 3; ++c) {
                        const float a = shot[(size_t(rect[1] + y) * W + rect[0] + x) * 3 + c];
                        const float b = want[(size_t(y) * w + x) * 3 + c];
                        worst = std::max(worst, double(std::abs(a - b)));
                        lit += c == 0 && b > 0.1f;
                    }
                }
            EXPECT_LE(worst, 1.0 / 255) << plane;
            EXPECT_GT(lit, compared / 4) << plane << ": the slice is nearly empty";
            // The crosshair's row is drawn (the other planes' lines), not the slice.
            size_t drawn = 0;
            for (uint32_t x = 0; x < w; ++x)
                drawn += std::abs(shot[(size_t(rect[1] + cy) * W + rect[0] + x) * 3] -
                                  want[(size_t(cy) * w + x) * 3]) > 0.05f;
            EXPECT_GT(drawn, w / 2) << plane;
        }
    }
    // The click put the crosshair under the clicked pixel of the axial view; z stayed.
    EXPECT_EQ(points[0], (std::array<double, 3>{10, -20, 15}));
    const nlohmann::json axial = lastOfStep(1)["slices"][0];
    EXPECT_EQ(axial["plane"], "axial");
    EXPECT_NEAR(axial["crosshair_px"][0].get<double>(), clickX - 161, 1e-6);
    EXPECT_NEAR(axial["crosshair_px"][1].get<double>(), clickY, 1e-6);
    EXPECT_DOUBLE_EQ(points[1][2], 15);
    EXPECT_GT(std::abs(points[1][0] - 10) + std::abs(points[1][1] + 20), 5);
    // Four notches down in the sagittal view: x moved by four 1 mm voxels.
    EXPECT_NEAR(points[2][0], points[1][0] - 4, 1e-9);
    EXPECT_DOUBLE_EQ(points[2][1], points[1][1]);
    // Clicks outside every view and unknown layouts are refused.
    writeText(path("bad.json"), R"({"steps": [{"layout": "quad", "click": [160, 10]}]})");
    RunResult bad =
        run("view " + scene + " --size 320x240 --offscreen --script " + path("bad.json"));
    EXPECT_EQ(bad.code, 2);
    EXPECT_NE(bad.err.find("in no view"), std::string::npos) << bad.err;
    RunResult layout =
        run("view " + scene + " --layout four-up --offscreen --script " + path("bad.json"));
    EXPECT_EQ(layout.code, 2);
    EXPECT_NE(layout.err.find("3d, slices or quad"), std::string::npos) << layout.err;
}

TEST_F(Cli, RgbVoxelsIngestAsThreeChannelsThatRenderInTheirOwnColours) {
    // NIfTI RGB24: the left third of x is red, the middle green, the right blue.
    const int nx = 48, ny = 20, nz = 16;
    std::vector<uint8_t> rgb(size_t(nx) * ny * nz * 3, 10);
    for (int z = 0; z < nz; ++z)
        for (int y = 0; y < ny; ++y)
            for (int x = 0; x < nx; ++x)
                rgb[((size_t(z) * ny + y) * nx + x) * 3 + size_t(3 * x / nx)] = 250;
    {
        int dims[8] = {3, nx, ny, nz, 1, 1, 1, 1};
        nifti_image* nim = nifti_make_new_nim(dims, DT_RGB24, 0);
        nim->data = rgb.data();
        nifti_set_filenames(nim, path("rgb.nii").c_str(), 0, 1);
        nifti_image_write(nim);
        nim->data = nullptr;
        nifti_image_free(nim);
    }
    RunResult r =
        run("ingest " + path("rgb.nii") + " -o " + path("rgb.brk") + " --channel all --json -q");
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_EQ(nlohmann::json::parse(r.out)["channels"], 3);
    const char* names[] = {"red", "green", "blue"};
    for (int c = 0; c < 3; ++c) {
        RunResult info = run("info " + path(fmt::format("rgb_c{}.brk", c)) + " --json");
        ASSERT_EQ(info.code, 0) << info.err;
        EXPECT_EQ(nlohmann::json::parse(info.out)["channel"]["name"], names[c]);
    }
    RunResult img = run("render " + path("rgb_c0.brk") + " " + path("rgb_c1.brk") + " " +
                        path("rgb_c2.brk") + " --size 96x40 --mode mip -q -o " + path("rgb.png"));
    ASSERT_EQ(img.code, 0) << img.err;
    uint32_t w = 0, h = 0;
    std::vector<float> px = readImageRgb(path("rgb.png"), w, h);
    // The anterior view puts +x on the image's left: blue, green, red from left to right, over
    // the columns the volume covers on the middle row.
    const uint32_t y = h / 2;
    uint32_t x0 = w, x1 = 0;
    for (uint32_t x = 0; x < w; ++x) {
        const float* p = &px[(size_t(y) * w + x) * 3];
        if (std::max({p[0], p[1], p[2]}) > 0.5f) x0 = std::min(x0, x), x1 = std::max(x1, x);
    }
    ASSERT_LT(x0 + 6, x1);
    for (int third = 0; third < 3; ++third) {
        const uint32_t x = x0 + uint32_t((x1 - x0) * (2 * third + 1) / 6);
        const int c = 2 - third;  // the channel drawn there
        const float* p = &px[(size_t(y) * w + x) * 3];
        SCOPED_TRACE(fmt::format("x {}: {} {} {}", x, p[0], p[1], p[2]));
        for (int o = 0; o < 3; ++o)
            if (o != c) {
                EXPECT_GT(p[c], p[o] + 0.3f);
            }
    }
}

TEST_F(Cli, SlicesShowTheVoxelsOfThePlaneAtTheLevelTheirPixelsNeed) {
    // v(x, y, z) = 4x + 2y + z: linear, so every level and every trilinear sample is exact.
    const int nx = 40, ny = 24, nz = 16;
    std::vector<uint8_t> v(size_t(nx) * ny * nz), comb(v.size());
    for (int z = 0; z < nz; ++z)
        for (int y = 0; y < ny; ++y)
            for (int x = 0; x < nx; ++x) {
                v[size_t((z * ny + y) * nx + x)] = uint8_t(4 * x + 2 * y + z);
                comb[size_t((z * ny + y) * nx + x)] = x % 4 == 0 ? 200 : 0;
            }
    writeNiftiRaw(path("ramp.nii"), {nx, ny, nz}, DT_UINT8, v.data(), v.size());
    writeNiftiRaw(path("comb.nii"), {nx, ny, nz}, DT_UINT8, comb.data(), comb.size());
    ASSERT_EQ(run("ingest " + path("ramp.nii") + " -o " + path("ramp.brk") + " --brick 8 -q").code,
              0);
    ASSERT_EQ(run("ingest " + path("comb.nii") + " -o " + path("comb.brk") + " --brick 8 -q").code,
              0);
    // Axial at z = 5: seen from below, the patient's right (+x) on the left, anterior (+y) up.
    RunResult r = run("slice " + path("ramp.brk") + " --plane axial --at 5 --window 0,255 -q -o " +
                      path("ax.png"));
    ASSERT_EQ(r.code, 0) << r.err;
    uint32_t w = 0, h = 0;
    std::vector<float> img = readImageRgb(path("ax.png"), w, h);
    ASSERT_EQ(w, uint32_t(nx));
    ASSERT_EQ(h, uint32_t(ny));
    double worst = 0;
    for (uint32_t j = 0; j < h; ++j)
        for (uint32_t i = 0; i < w; ++i) {
            const int x = nx - 1 - int(i), y = ny - 1 - int(j);
            worst = std::max(worst,
                             std::abs(img[(size_t(j) * w + i) * 3] * 255.0 - (4 * x + 2 * y + 5)));
        }
    EXPECT_LE(worst, 1.0);
    // Coronal and sagittal frame their planes (x by z, y by z).
    ASSERT_EQ(run("slice " + path("ramp.brk") + " --plane coronal -q -o " + path("co.png")).code,
              0);
    readImageRgb(path("co.png"), w, h);
    EXPECT_EQ(w, uint32_t(nx));
    EXPECT_EQ(h, uint32_t(nz));
    ASSERT_EQ(run("slice " + path("ramp.brk") + " --plane sagittal -q -o " + path("sa.png")).code,
              0);
    readImageRgb(path("sa.png"), w, h);
    EXPECT_EQ(w, uint32_t(ny));
    EXPECT_EQ(h, uint32_t(nz));
    // 4 mm pixels read level 2 (means of 4^3 voxels: 50 everywhere on the comb), where level 0
    // between the teeth would give 0.
    ASSERT_EQ(run("slice " + path("comb.brk") +
                  " --plane axial --at 7.5 --pixel 4 --window 0,255 -q -o " + path("c4.png"))
                  .code,
              0);
    img = readImageRgb(path("c4.png"), w, h);
    ASSERT_EQ(w, uint32_t(nx / 4));
    for (uint32_t i = 0; i < w * h; ++i) EXPECT_NEAR(img[i * 3] * 255, 50, 1.0) << i;
    // Bad requests: one line naming the flag, no file.
    const std::string base = "slice " + path("ramp.brk") + " -o " + path("x.png") + " ";
    expectFailure(run(base + "--plane diagonal"), 2, "--plane", path("x.png"));
    expectFailure(run(base + "--plane 0,0,1,3 --at 2"), 2, "--at", path("x.png"));
    expectFailure(run(base + "--eye 1,2,3"), 2, "--eye", path("x.png"));
    expectFailure(run(base + "--pixel -1"), 2, "--pixel", path("x.png"));
}

TEST_F(Cli, RegisterRefusesBadRequestsNamingTheFlag) {
    const std::string ch2 = ingestCh2();
    ASSERT_FALSE(ch2.empty());
    const std::string base = "register " + ch2 + " " + ch2 + " -o " + path("reg.txt") + " ";
    expectFailure(run(base + "--metric cosine"), 2, "--metric", path("reg.txt"));
    expectFailure(run(base + "--dof 7"), 2, "--dof", path("reg.txt"));
    expectFailure(run(base + "--init " + path("nosuch.txt")), 2, "nosuch.txt", path("reg.txt"));
    {
        std::ofstream f(path("far.txt"));
        f << "1 0 0 5000\n0 1 0 0\n0 0 1 0\n0 0 0 1\n";
    }
    expectFailure(run(base + "--init " + path("far.txt")), 1, "do not overlap", path("reg.txt"));
    // A store onto itself from the identity stays there.
    RunResult r = run(base + "--init identity --levels 2 -q");
    ASSERT_EQ(r.code, 0) << r.err;
    std::ifstream in(path("reg.txt"));
    std::string header;
    std::getline(in, header);
    EXPECT_EQ(header.rfind("# brickray register", 0), 0u);
    double m[16];
    for (double& x : m) in >> x;
    for (int i = 0; i < 16; ++i) EXPECT_NEAR(m[i], (i % 5 == 0) ? 1.0 : 0.0, 1e-9) << i;
}

/// An OBJ's vertices and triangles (1-based "f a//a b//b c//c"), per object.
struct ObjMesh {
    std::vector<std::array<double, 3>> v;
    std::vector<std::array<size_t, 3>> f;
    int objects = 0;
};
ObjMesh readObj(const std::string& path) {
    ObjMesh m;
    std::ifstream in(path);
    for (std::string line; std::getline(in, line);) {
        std::istringstream ls(line);
        std::string tag;
        ls >> tag;
        if (tag == "v") {
            std::array<double, 3> p;
            ls >> p[0] >> p[1] >> p[2];
            m.v.push_back(p);
        } else if (tag == "f") {
            std::array<size_t, 3> t;
            for (size_t& i : t) {
                std::string tok;
                ls >> tok;
                i = std::stoul(tok.substr(0, tok.find('/'))) - 1;
            }
            m.f.push_back(t);
        } else if (tag == "o") {
            ++m.objects;
        }
    }
    return m;
}

TEST_F(Cli, MeshOfASphereIsWatertightWithItsAnalyticAreaAndVolume) {
    // f = R - r (R = 40 voxels of 0.8 mm): the surface f = 0 is a sphere of 32 mm.
    const int n = 100;
    std::vector<float> f(size_t(n) * n * n);
    const double c = (n - 1) / 2.0;
    for (int z = 0; z < n; ++z)
        for (int y = 0; y < n; ++y)
            for (int x = 0; x < n; ++x)
                f[size_t((z * n + y) * n + x)] = float(
                    40 - std::sqrt((x - c) * (x - c) + (y - c) * (y - c) + (z - c) * (z - c)));
    writeNiftiRaw(path("ball.nii"), {n, n, n}, DT_FLOAT32, f.data(), f.size() * 4);
    {
        // 0.8 mm voxels.
        nifti_image* nim = nifti_image_read(path("ball.nii").c_str(), 1);
        ASSERT_TRUE(nim);
        nim->dx = nim->dy = nim->dz = 0.8f;
        nim->pixdim[1] = nim->pixdim[2] = nim->pixdim[3] = 0.8f;
        nifti_image_write(nim);
        nifti_image_free(nim);
    }
    ASSERT_EQ(run("ingest " + path("ball.nii") + " -o " + path("ball.brk") + " -q").code, 0);
    RunResult r = run("mesh " + path("ball.brk") + " --iso 0 -o " + path("ball.obj") + " -q");
    ASSERT_EQ(r.code, 0) << r.err;
    // Measured here from the file, independently of the tool's own report.
    const ObjMesh m = readObj(path("ball.obj"));
    ASSERT_GT(m.f.size(), 1000u);
    std::map<std::pair<size_t, size_t>, int> edges;
    double area = 0, volume = 0;
    for (const auto& t : m.f) {
        for (int e = 0; e < 3; ++e) {
            size_t a = t[size_t(e)], b = t[size_t((e + 1) % 3)];
            ++edges[{std::min(a, b), std::max(a, b)}];
        }
        const auto &p = m.v[t[0]], &q = m.v[t[1]], &w = m.v[t[2]];
        const double u[3] = {q[0] - p[0], q[1] - p[1], q[2] - p[2]};
        const double v[3] = {w[0] - p[0], w[1] - p[1], w[2] - p[2]};
        const double cr[3] = {u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2],
                              u[0] * v[1] - u[1] * v[0]};
        area += 0.5 * std::sqrt(cr[0] * cr[0] + cr[1] * cr[1] + cr[2] * cr[2]);
        volume += (p[0] * (q[1] * w[2] - q[2] * w[1]) - p[1] * (q[0] * w[2] - q[2] * w[0]) +
                   p[2] * (q[0] * w[1] - q[1] * w[0])) /
                  6;
    }
    int boundary = 0, nonManifold = 0;
    for (const auto& [e, k] : edges) boundary += k == 1, nonManifold += k > 2;
    EXPECT_EQ(boundary, 0);
    EXPECT_EQ(nonManifold, 0);
    EXPECT_EQ(int64_t(m.v.size()) - int64_t(edges.size()) + int64_t(m.f.size()), 2);
    const double R = 32;
    EXPECT_NEAR(area, 4 * M_PI * R * R, 0.01 * 4 * M_PI * R * R);
    EXPECT_NEAR(volume, 4.0 / 3 * M_PI * R * R * R, 0.01 * 4.0 / 3 * M_PI * R * R * R);
    // The mesh and the raycaster's iso mode put the surface in the same place: first hits of
    // an orthographic iso render (EXR Z, mm along the ray) against the rays' hits on the mesh.
    const std::string cam = "--eye 39.6,250,39.6 --look-at 39.6,39.6,39.6 --up 0,0,1 --ortho 45";
    ASSERT_EQ(run("render " + path("ball.brk") + " --mode iso --iso 0 --size 64x64 --lod-bias 0 " +
                  cam + " -q -o " + path("iso.exr"))
                  .code,
              0);
    uint32_t iw = 0, ih = 0;
    int ch = 0;
    const std::vector<float> iso = readImageChannels(path("iso.exr"), iw, ih, ch);
    ASSERT_EQ(ch, 5);
    Camera c3;
    c3.eye = {39.6, 250, 39.6}, c3.lookAt = {39.6, 39.6, 39.6}, c3.up = {0, 0, 1};
    c3.width = c3.height = 64, c3.orthoHalfHeight = 45;
    double worstHit = 0;
    int compared = 0;
    for (uint32_t py = 2; py < 64; py += 5)
        for (uint32_t px = 2; px < 64; px += 5) {
            const float z = iso[(size_t(py) * iw + px) * 5 + 4];
            Vec3d o, d;
            pixelRay(c3, px, py, o, d);
            double best = 1e300;
            for (const auto& t : m.f) {  // Moller-Trumbore
                const auto &a = m.v[t[0]], &b = m.v[t[1]], &cc = m.v[t[2]];
                const Vec3d e1{b[0] - a[0], b[1] - a[1], b[2] - a[2]};
                const Vec3d e2{cc[0] - a[0], cc[1] - a[1], cc[2] - a[2]};
                const Vec3d pv = cross(d, e2);
                const double det = dot(e1, pv);
                if (std::fabs(det) < 1e-12) continue;
                const Vec3d tv{o[0] - a[0], o[1] - a[1], o[2] - a[2]};
                const double u = dot(tv, pv) / det;
                if (u < 0 || u > 1) continue;
                const Vec3d qv = cross(tv, e1);
                const double v = dot(d, qv) / det;
                if (v < 0 || u + v > 1) continue;
                const double tt = dot(e2, qv) / det;
                if (tt > 0) best = std::min(best, tt);
            }
            const bool meshHit = best < 1e299, isoHit = z >= 0;
            if (meshHit != isoHit) {
                // Only at the silhouette may one of them graze past the other.
                const double r = std::hypot(o[0] - 39.6, o[2] - 39.6);
                EXPECT_NEAR(r, R, 0.8) << "pixel " << px << "," << py;
                continue;
            }
            if (!meshHit) continue;
            worstHit = std::max(worstHit, std::fabs(best - z));
            ++compared;
        }
    EXPECT_GT(compared, 50);
    std::printf("iso render vs mesh: %d rays, largest first-hit difference %.3f mm\n", compared,
                worstHit);
    EXPECT_LE(worstHit, 0.5 * 0.8);  // half a voxel
    // PLY too; label surfaces one object each; bad requests named.
    ASSERT_EQ(run("mesh " + path("ball.brk") + " --iso 10 -o " + path("ball.ply") + " -q").code, 0);
    std::ifstream ply(path("ball.ply"));
    std::string magic;
    std::getline(ply, magic);
    EXPECT_EQ(magic, "ply");
    std::vector<uint8_t> lab(size_t(32) * 32 * 32, 0);
    for (int z = 4; z < 28; ++z)
        for (int y = 4; y < 28; ++y)
            for (int x = 4; x < 28; ++x) lab[size_t((z * 32 + y) * 32 + x)] = x < 16 ? 3 : 5;
    writeNiftiRaw(path("lab.nii"), {32, 32, 32}, DT_UINT8, lab.data(), lab.size());
    ASSERT_EQ(run("ingest " + path("lab.nii") + " -o " + path("lab.brk") + " -q").code, 0);
    RunResult l = run("mesh " + path("lab.brk") + " --labels 3,5 -o " + path("lab.obj") + " -q");
    ASSERT_EQ(l.code, 0) << l.err;
    EXPECT_EQ(readObj(path("lab.obj")).objects, 2);
    expectFailure(run("mesh " + path("ball.brk") + " -o " + path("x.obj")), 2, "--iso",
                  path("x.obj"));
    expectFailure(run("mesh " + path("ball.brk") + " --iso 0 --level 9 -o " + path("x.obj")), 2,
                  "--level", path("x.obj"));
    expectFailure(run("mesh " + path("ball.brk") + " --iso 0 -o " + path("x.stl")), 2, "x.stl",
                  path("x.stl"));
}

}  // namespace
}  // namespace brickray
