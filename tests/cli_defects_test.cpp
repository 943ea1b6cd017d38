// CLI tests of the defects a new user met (issue 13): each case gave a wrong result with exit 0,
// an error from deep inside, or diagnostics that ignored -q. Each test fails on the code before
// the fix and passes after.
#include <gdcmTrace.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <set>

#include "core/bytes.h"
#include "ingest/dicom_test_support.h"
#include "ingest/file_io.h"
#include "tests/cli_support.h"

namespace brickray {

void writeLevelSetSphere(const std::string& path, float radiusMm, float voxelMm);

namespace {

/// Mean of the RGB channels of a PNG.
double meanRgb(const std::string& png) {
    uint32_t w = 0, h = 0;
    std::vector<float> px = readImageRgb(png, w, h);
    double s = 0;
    for (float v : px) s += v;
    return px.empty() ? 0 : s / double(px.size());
}

TEST_F(Cli, OneInfiniteVoxelLeavesTheDefaultRendersAndHistogramUseful) {
    // A smooth float ball, values 0..100, with one +Inf voxel in a corner.
    const Vec3i d{40, 40, 40};
    std::vector<float> v(size_t(d[0] * d[1] * d[2]));
    for (int64_t z = 0; z < d[2]; ++z)
        for (int64_t y = 0; y < d[1]; ++y)
            for (int64_t x = 0; x < d[0]; ++x) {
                const double r = std::hypot(x - 19.5, y - 19.5, z - 19.5);
                v[size_t((z * d[1] + y) * d[0] + x)] = float(std::max(0.0, 100 - 6 * r));
            }
    const float finiteMax = *std::max_element(v.begin(), v.end());
    v[size_t(3 * d[0] * d[1] + 2 * d[0] + 1)] = INFINITY;
    writeNiftiRaw(path("inf.nii"), d, DT_FLOAT32, v.data(), v.size() * 4);
    const std::string store = path("inf.brk");
    ASSERT_EQ(run("ingest " + path("inf.nii") + " -o " + store + " -q").code, 0);
    auto j = nlohmann::json::parse(run("info --json " + store).out);
    EXPECT_EQ(j["inf_count"], 1);
    // The histogram spans the finite values and spreads them over many bins.
    EXPECT_DOUBLE_EQ(j["histogram"]["hi"].get<double>(), finiteMax);
    int used = 0;
    for (const auto& c : j["histogram"]["counts"]) used += c.get<uint64_t>() > 0;
    EXPECT_GT(used, 100);
    const std::string info = run("info " + store).out;
    EXPECT_NE(info.find(fmt::format("over [0, {:g}]", finiteMax)), std::string::npos) << info;
    // The default DVR and MIP show the ball.
    for (const char* mode : {"dvr", "mip"}) {
        const std::string png = path(std::string(mode) + ".png");
        RunResult r = run("render " + store + " --mode " + mode + " --size 64x64 -o " + png);
        ASSERT_EQ(r.code, 0) << r.err;
        EXPECT_GT(meanRgb(png), 0.03) << mode;
    }
}

TEST_F(Cli, GdcmDiagnosticsGoThroughOurLoggingOncePerSeriesAndQuietSilencesThem) {
    // An MR series with a rescale (GDCM comments on every slice of such a series).
    dicom_test::SeriesSpec mr;
    mr.uid = "1.2.826.0.1.3680043.2.1125.7";
    mr.mr = true;
    mr.slices = 40;
    mr.slope = 1.5;
    mr.intercept = -10;
    mr.noPhotometric = true;
    const std::string dir = path("mr");
    gdcm::Trace::WarningOff();  // the writer here comments too
    dicom_test::writeSeries(dir, mr);
    for (const std::string& cmd : {"ingest " + dir + " -f -o " + path("mr.brk"), "info " + dir}) {
        RunResult quiet = run(cmd + " -q");
        ASSERT_EQ(quiet.code, 0) << quiet.err;
        EXPECT_EQ(quiet.err, "") << cmd;
        RunResult loud = run(cmd);
        ASSERT_EQ(loud.code, 0) << loud.err;
        // Every line is ours, and none repeats (no per-slice chatter).
        std::istringstream lines(loud.err);
        std::set<std::string> seen;
        int gdcmLines = 0;
        for (std::string line; std::getline(lines, line);) {
            EXPECT_TRUE(line.rfind("ingest", 0) == 0 || line.rfind(dir, 0) == 0 ||
                        line.rfind("'" + dir, 0) == 0 || line.rfind("warning: ", 0) == 0)
                << "not our logging: " << line;
            EXPECT_TRUE(seen.insert(line).second) << "repeated: " << line;
            gdcmLines +=
                line.find("GDCM Warning: No PhotometricInterpretation") != std::string::npos;
        }
        // Once per series, with its count (ingest decodes every slice; info reads headers).
        EXPECT_EQ(gdcmLines, cmd.rfind("ingest", 0) == 0 ? 1 : 0) << loud.err;
    }
    // The MR rescale is applied (GDCM alone ignores it for MR Image Storage): 1.5 * raw - 10.
    auto j = nlohmann::json::parse(run("info --json " + path("mr.brk")).out);
    EXPECT_EQ(j["dtype"], "float32");
    EXPECT_DOUBLE_EQ(j["value_range"][0].get<double>(), 1.5 * 0 - 10);
}

TEST_F(Cli, ALevelSetRendersAsItsZeroSurfaceByDefault) {
    // An OpenVDB level-set sphere of radius 10 mm (0.5 mm voxels): outside, the signed distance
    // is above 0, so a first-hit-above iso drew the whole box face.
    writeLevelSetSphere(path("ls.vdb"), 10.f, 0.5f);
    const std::string store = path("ls.brk");
    ASSERT_EQ(run("ingest " + path("ls.vdb") + " -o " + store + " -q").code, 0);
    auto j = nlohmann::json::parse(run("info --json " + store).out);
    EXPECT_EQ(j["grid_class"], "level_set");
    // Orthographic, 12 mm half height: the disc of radius 10 covers pi 100 / 576 of the image.
    const std::string cam = " --size 48x48 --view anterior --ortho 12 -q";
    RunResult g = run("render " + store + " -o " + path("gpu.png") + cam + " --stats -");
    ASSERT_EQ(g.code, 0) << g.err;
    EXPECT_EQ(nlohmann::json::parse(g.out)["variant"].get<std::string>().rfind("iso/", 0), 0u);
    ASSERT_EQ(run("render " + store + " -o " + path("ref.png") + cam + " --reference").code, 0);
    const PngDiff d = comparePngs(path("gpu.png"), path("ref.png"));
    uint32_t w, h;
    std::vector<float> px = readImageRgb(path("gpu.png"), w, h);
    double lit = 0;
    for (size_t i = 0; i < px.size(); i += 3) lit += px[i] > 0.02f;
    const double expected = M_PI * 100 / 576 * w * h;
    EXPECT_NEAR(lit, expected, 0.08 * expected);
    EXPECT_GT(d.psnr, 30) << "GPU against the CPU reference";
    // The same surface from inside: the eye at the centre sees the sphere all round.
    RunResult in = run("render " + store + " -o " + path("in.png") +
                       " --size 16x16 --eye 0,0,0 --look-at 0,1,0 --up 0,0,1 --fov 60 -q");
    ASSERT_EQ(in.code, 0) << in.err;
    EXPECT_GT(meanRgb(path("in.png")), 0.1);
}

TEST_F(Cli, BudgetsTooSmallAreRefusedAndAFullHostCacheIsNotAReadError) {
    const std::string store = ingestCh2();
    ASSERT_FALSE(store.empty());
    const std::string out = path("x.png");
    expectFailure(run("render " + store + " -o " + out + " --host-budget 0"), 2, "--host-budget",
                  out);
    // A host budget that holds only a few bricks at a time: the render converges to the same
    // image, with no brick reported unreadable and no read error.
    const std::string cam = " --size 48x48 --mode mip -q --stats - -o ";
    RunResult small = run("render " + store + cam + path("small.png") + " --host-budget 300K");
    ASSERT_EQ(small.code, 0) << small.err;
    EXPECT_EQ(small.err.find("unreadable"), std::string::npos) << small.err;
    auto st = nlohmann::json::parse(small.out);
    EXPECT_TRUE(st["converged"].get<bool>());
    EXPECT_EQ(st["paging"]["read_errors"], 0);
    EXPECT_EQ(st["paging"]["unreadable_bricks"], 0);
    EXPECT_GT(st["paging"]["loads_over_host_budget"].get<int>(), 0);
    ASSERT_EQ(run("render " + store + cam + path("big.png")).code, 0);
    // The same image; bricks land in other atlas slots (load order), which moves texture
    // coordinates by float roundings that 8-bit sub-texel filtering can turn into one level.
    EXPECT_LE(comparePngs(path("small.png"), path("big.png")).maxAbs, 1.5 / 255);
}

TEST_F(Cli, LibrarySettingErrorsNameTheFlagTheUserTyped) {
    // The libraries name their settings (lodBias, gpuBudgetBytes, brickEdge...); the CLI
    // reports them by its flags.
    const std::string store = ingestCh2();
    ASSERT_FALSE(store.empty());
    const std::string out = path("x.png");
    const std::string r = "render " + store + " -o " + out + " --size 16x16 ";
    expectFailure(run(r + "--gpu-budget 64K"), 2, "--gpu-budget 64.0 KiB is too small", out);
    expectFailure(run(r + "--lod-bias -1"), 2, "--lod-bias must be >= 0", out);
    expectFailure(run(r + "--mode mida --gamma 3"), 2, "--gamma must be in [-1, 1]", out);
    expectFailure(run(r + "--mode mip-dvr --blend 2"), 2, "--blend must be in [0, 1]", out);
    expectFailure(run(r + "--view north"), 2, "--view: unknown side 'north'", out);
    expectFailure(run(r + "--mode mip --window 5,5"), 2, "--window: high must be greater than low",
                  out);
    expectFailure(run(r + "--eye 1,2,3 --look-at 1,2,3 --up 0,0,1"), 2,
                  "--look-at and the eye coincide", out);
    expectFailure(run(r + "--eye 0,0,300 --look-at 0,0,0 --up 0,0,-2"), 2,
                  "--up is parallel to the view direction", out);
    const std::string brk = path("b4.brk");
    {
        std::ofstream raw(path("v.raw"));
        raw << "0123";
    }
    expectFailure(run("ingest " + path("v.raw") + " -o " + brk), 2,
                  "raw input needs its dimensions and data type (--dims and --dtype give them)",
                  brk);
    expectFailure(run("ingest " + kCh2 + " -o " + brk + " --brick 4"), 2,
                  "--brick 4 is out of range", brk);
}

TEST_F(Cli, TheSameRenderTwiceGivesTheSamePixels) {
    // Loads finish in any order; bricks must still land in the same atlas slots, since slot
    // positions enter texture coordinates whose roundings 8-bit filter weights can turn into a
    // grey level (before: 4-6 of 256^2 pixels of this fused perspective MIP differed between
    // runs).
    const std::string ch2 = ingestCh2(), pet = path("pet.brk");
    ASSERT_FALSE(ch2.empty());
    ASSERT_EQ(run("ingest 'synthetic:pet?dims=91x109x91&spacing=2x2x2&origin=-87,-126,-70"
                  "&dtype=uint16' -o " +
                  pet + " -q")
                  .code,
              0);
    const std::string r = "render " + ch2 + " " + pet + " --mode mip --size 256x256 -q -o ";
    ASSERT_EQ(run(r + path("a.png")).code, 0);
    for (const char* again : {"b.png", "c.png"}) {
        ASSERT_EQ(run(r + path(again)).code, 0);
        const PngDiff d = comparePngs(path(again), path("a.png"));
        EXPECT_EQ(d.maxAbs, 0) << again;
    }
}

TEST_F(Cli, ImagesLargerThanATileAreDrawnInTilesAndHugeOnesRefusedAtTheDoor) {
    const std::string store = ingestCh2();
    ASSERT_FALSE(store.empty());
    // 1100 x 40 is two tiles (at most 1024 a side): perspective and orthographic, both seamless
    // against the CPU reference of the whole image.
    for (const std::string cam : {" --view left", " --view superior --ortho 90"}) {
        const std::string common = " --size 1100x40 --mode mip --lod-bias 0 -q" + cam;
        RunResult g = run("render " + store + " -o " + path("g.png") + common + " --stats -");
        ASSERT_EQ(g.code, 0) << g.err;
        ASSERT_EQ(run("render " + store + " -o " + path("r.png") + common + " --reference").code,
                  0);
        const PngDiff d = comparePngs(path("g.png"), path("r.png"));
        EXPECT_EQ(d.w, 1100u);
        EXPECT_GT(d.lit, 1000) << cam;
        EXPECT_GT(d.psnr, 40) << cam;
    }
    // Larger than half this machine's memory: one line at the door, no file.
    const double hugeBytes = 16384.0 * 16384.0 * 52;
    if (double(physicalMemoryBytes()) / 2 < hugeBytes)
        expectFailure(run("render " + store + " -o " + path("h.png") + " --size 16384x16384"), 2,
                      "--size 16384x16384", path("h.png"));
}

TEST_F(Cli, WritersRefuseExtensionsTheyDoNotWrite) {
    expectFailure(run("generate 'synthetic:sphere?dims=8x8x8' -o " + path("x.png")), 2, "x.png",
                  path("x.png"));
    const std::string store = path("s.brk");
    ASSERT_EQ(run("ingest 'synthetic:sphere?dims=16x16x16' -o " + store + " -q").code, 0);
    expectFailure(run("extract " + store + " --level 0 -o " + path("l0.png")), 2, "l0.png",
                  path("l0.png"));
    EXPECT_EQ(run("extract " + store + " --level 0 -o " + path("l0.raw")).code, 0);
}

TEST_F(Cli, ShadedExrKeepsPremultipliedColourAtMostAlpha) {
    const std::string store = ingestCh2();
    ASSERT_FALSE(store.empty());
    for (const std::string extra : {"", " --reference"}) {
        const std::string exr = path("s.exr");
        ASSERT_EQ(run("render " + store + " --shade --size 48x48 -q -o " + exr + extra).code, 0);
        uint32_t w, h;
        int n;
        const std::vector<float> px = readImageChannels(exr, w, h, n);
        ASSERT_GE(n, 4);
        double worst = -1, lit = 0;
        for (size_t i = 0; i < px.size(); i += size_t(n)) {
            for (int c = 0; c < 3; ++c) worst = std::max(worst, double(px[i + c] - px[i + 3]));
            lit += px[i + 3] > 0.5f;
        }
        EXPECT_LE(worst, 1e-6) << "colour above alpha" << extra;
        EXPECT_GT(lit, 100);
    }
}

TEST_F(Cli, OptionsThatChangeNothingAreRefused) {
    const std::string ch2 = path("ch2.brk"), aal = path("aal.brk"), out = path("x.png");
    ASSERT_EQ(run("ingest " + kCh2 + " -o " + ch2 + " -q").code, 0);
    ASSERT_EQ(run("ingest " BRICKRAY_TEMPLATES "/aal.nii.gz -o " + aal + " -q").code, 0);
    const std::string r = "render " + ch2 + " -o " + out + " --size 16x16 ";
    expectFailure(run("render " + ch2 + " " + aal + " --labels aal --select aal=999 -o " + out), 2,
                  "999", out);
    expectFailure(run(r + "--iso 90"), 2, "--iso", out);
    expectFailure(run(r + "--mode mip --threshold 3"), 2, "--threshold", out);
    expectFailure(run(r + "--mode mip --shade"), 2, "--shade", out);
    expectFailure(run(r + "--mode iso --tf mri"), 2, "--tf", out);
    expectFailure(run(r + "--ortho 50 --fov 20"), 2, "--fov", out);
    expectFailure(run(r + "--classify preint --no-skip-cells"), 2, "--no-skip-cells", out);
    // Fused: only unshaded, unmasked DVR skips cells.
    expectFailure(
        run("render " + ch2 + " " + aal + " --labels aal --shade --no-skip-cells -o " + out), 2,
        "--no-skip-cells", out);
    expectFailure(
        run("render " + ch2 + " " + aal + " --labels aal --mode mip --no-skip-cells -o " + out), 2,
        "--no-skip-cells", out);
    expectFailure(run(r + "--mode average --no-skip-cells"), 2, "--no-skip-cells", out);
    expectFailure(run(r + "--mode mip --no-skip-cells"), 2, "--no-skip-cells", out);
    expectFailure(run(r + "--mode minip --no-skip-cells"), 2, "--no-skip-cells", out);
    expectFailure(run(r + "--mode iso --interp nearest --no-skip-cells"), 2, "--no-skip-cells",
                  out);
    expectFailure(run("render " + ch2 + " -o " + path("x.exr") + " --bits 16"), 2, "--bits",
                  path("x.exr"));
    expectFailure(run("render " + ch2 + " " + aal + " --outline ch2 -o " + out), 2, "--outline",
                  out);
    expectFailure(run("ingest " + kCh2 + " -o " + path("v.brk") + " --vdb-grid density"), 2,
                  "--vdb-grid", path("v.brk"));
    expectFailure(run("ingest " + kCh2 + " -o " + path("v.brk") + " --spacing 1,1,1"), 2,
                  "--spacing", path("v.brk"));
    // What applies stays accepted: the iso value in iso mode, a label by its id.
    EXPECT_EQ(run(r + "--mode iso --iso 90 -q").code, 0);
    EXPECT_EQ(run(r + "--shade --depth-cue 0.01 --no-skip-cells -q").code, 0);
    EXPECT_EQ(run(r + "--mode drr --no-skip-cells -q").code, 0);
    EXPECT_EQ(run(r + "--mode iso --iso 90 --no-skip-cells -q").code, 0);
    EXPECT_EQ(
        run("render " + ch2 + " " + aal + " --labels aal --no-skip-cells --size 16x16 -q -o " + out)
            .code,
        0);
    EXPECT_EQ(
        run("render " + ch2 + " " + aal + " --labels aal --select aal=37 --size 16x16 -q -o " + out)
            .code,
        0);
}

TEST_F(Cli, TheBackgroundIsChosenFromTheDataSoAirBricksAreEmpty) {
    // A CT-like volume: air -1024 everywhere but a ball of 400.
    const Vec3i d{96, 96, 96};
    std::vector<int16_t> v(size_t(d[0] * d[1] * d[2]), -1024);
    for (int64_t z = 0; z < d[2]; ++z)
        for (int64_t y = 0; y < d[1]; ++y)
            for (int64_t x = 0; x < d[0]; ++x)
                if (std::hypot(x - 48, y - 48, z - 48) < 20)
                    v[size_t((z * d[1] + y) * d[0] + x)] = 400;
    std::ofstream(path("ct.raw"), std::ios::binary)
        .write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * 2));
    const std::string raw = "ingest " + path("ct.raw") + " --dims 96,96,96 --dtype int16 -q -o ";
    ASSERT_EQ(run(raw + path("ct.brk")).code, 0);
    auto j = nlohmann::json::parse(run("info --json " + path("ct.brk")).out);
    EXPECT_EQ(j["background"], -1024);
    // 27 level-0 bricks, of which the ball touches 7 (3x3x3 grid of 32^3): the rest are empty.
    EXPECT_EQ(j["levels"][0]["record_count"], 7);
    EXPECT_EQ(j["levels"][0]["constant_bricks"], 0);
    // The flag overrides: with background 0 every air brick is stored as a constant brick.
    ASSERT_EQ(run(raw + path("ct0.brk") + " --background-value 0").code, 0);
    auto j0 = nlohmann::json::parse(run("info --json " + path("ct0.brk")).out);
    EXPECT_EQ(j0["background"], 0);
    EXPECT_EQ(j0["levels"][0]["record_count"], 27);
    expectFailure(run(raw + path("bad.brk") + " --background-value 40000"), 2, "--background-value",
                  path("bad.brk"));
}

TEST_F(Cli, ANiftiWithAWrongMagicIsRefused) {
    std::vector<uint8_t> v(8 * 8 * 8, 7);
    writeNiftiRaw(path("ok.nii"), {8, 8, 8}, DT_UINT8, v.data(), v.size());
    ASSERT_EQ(run("ingest " + path("ok.nii") + " -q -o " + path("ok.brk")).code, 0);
    {
        std::fstream f(path("ok.nii"), std::ios::in | std::ios::out | std::ios::binary);
        f.seekp(344);
        f.write("XY1\0", 4);
    }
    expectFailure(run("ingest " + path("ok.nii") + " -o " + path("bad.brk")), 1, "magic",
                  path("bad.brk"));
}

TEST_F(Cli, AnEmptyImageGetsAWarningThatSaysWhy) {
    const std::string store = ingestCh2();
    ASSERT_FALSE(store.empty());
    {
        std::ofstream f(path("high.json"));
        f << "{\"points\": [[300, 1, 1, 1, 0], [400, 1, 1, 1, 1]]}";
    }
    const std::string r = "render " + store + " --size 24x24 -o " + path("e.png") + " ";
    RunResult tf = run(r + "--tf " + path("high.json"));
    EXPECT_EQ(tf.code, 0);
    EXPECT_NE(tf.err.find("transparent over the data's values [0, 254]"), std::string::npos)
        << tf.err;
    RunResult iso = run(r + "--mode iso --iso 500");
    EXPECT_NE(iso.err.find("iso value 500 lies outside"), std::string::npos) << iso.err;
    RunResult away = run(r + "--eye 0,0,1000 --look-at 0,1,2000");
    EXPECT_NE(away.err.find("no ray meets the volume"), std::string::npos) << away.err;
    RunResult fine = run(r);
    EXPECT_EQ(fine.err.find("shows nothing"), std::string::npos) << fine.err;
}

TEST_F(Cli, TheSweepsFindingsAreRefusedAtTheDoor) {
    // Found by the sweep over every render option: values that gave a wrong or empty picture
    // with exit 0.
    const std::string store = ingestCh2();
    ASSERT_FALSE(store.empty());
    const std::string out = path("x.png");
    const std::string r = "render " + store + " -o " + out + " --size 16x16 ";
    expectFailure(run(r + "--background 2,2,2"), 2, "--background", out);
    expectFailure(run(r + "--mode iso --iso-color 5,0,0"), 2, "--iso-color", out);
    expectFailure(run(r + "--mode depth --depth-opacity 3"), 2, "--depth-opacity", out);
    expectFailure(run(r + "--step 1e-9"), 2, "--step", out);
    expectFailure(run(r + "--max-frames 0"), 2, "--max-frames", out);
}

}  // namespace
}  // namespace brickray

namespace brickray {
namespace {

TEST_F(Cli, ShadowsAndOcclusionDarkenTheRenderAndTheirFlagsAreCheckedAtTheDoor) {
    const std::string store = ingestCh2();
    ASSERT_FALSE(store.empty());
    const std::string r = "render " + store + " --size 96x96 --view anterior -q --shade -o ";
    const std::string plain = path("plain.png"), lit = path("lit.png"), ao = path("ao.png");
    ASSERT_EQ(run(r + plain).code, 0);
    const std::string stats = path("lit.json");
    ASSERT_EQ(run(r + lit + " --shadows --light 1,0.6,0.5 --stats " + stats).code, 0);
    ASSERT_EQ(run(r + ao + " --ao --ao-radius 4 --ao-directions 26 --ao-strength 1").code, 0);
    const double p = meanRgb(plain), l = meanRgb(lit), a = meanRgb(ao);
    std::printf("mean rgb: plain %.4f, shadows %.4f, ao %.4f\n", p, l, a);
    EXPECT_LT(l, 0.9 * p) << "shadows darken the head";
    EXPECT_LT(a, p) << "occlusion darkens the ambient term";
    EXPECT_GT(a, 0.5 * p);
    std::ifstream in(stats);
    const std::string js((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_NE(js.find("dvr/post/shade/shadows"), std::string::npos);

    const std::string out = path("x.png");
    const std::string q = "render " + store + " --size 16x16 -o " + out + " ";
    expectFailure(run(q + "--mode mip --shadows"), 2, "--shadows does not apply to --mode mip",
                  out);
    expectFailure(run(q + "--light 0,0,1"), 2, "--light does not apply without --shadows", out);
    expectFailure(run(q + "--ao-radius 3"), 2, "--ao-radius does not apply without --ao", out);
    expectFailure(run(q + "--shadows --light 0,0,0"), 2, "--light: the direction is zero", out);
    expectFailure(run(q + "--ao --ao-directions 7"), 2, "--ao-directions 7: 6, 14 or 26", out);
    expectFailure(run(q + "--ao --ao-radius 1"), 2, "--ao-radius 1: more than 1.5 voxels", out);
    expectFailure(run(q + "--mode iso --shadows --light-resolution 32"), 2,
                  "--light-resolution does not apply", out);
    expectFailure(run("render " + store + " " + store + " --size 16x16 -o " + out + " --shadows"),
                  2, "--shadows does not apply to a fused scene", out);
}

TEST_F(Cli, TheViewerTurnsShadowsOnFromItsScriptAsTheRenderDrawsThem) {
    const std::string store = ingestCh2();
    ASSERT_FALSE(store.empty());
    {
        std::ofstream f(path("lit.json"));
        f << "{\"steps\": [{\"view\": \"anterior\", \"hold\": 50, \"screenshot\": \""
          << path("v0.png") << "\"}, {\"shadows\": true, \"hold\": 50, \"screenshot\": \""
          << path("v1.png") << "\"}]}";
    }
    const std::string flags = " --size 64x64 --shade -q";
    RunResult r = run("view " + store + " --offscreen --script " + path("lit.json") + flags);
    ASSERT_EQ(r.code, 0) << r.err;
    ASSERT_EQ(
        run("render " + store + " --view anterior --shadows -o " + path("r1.png") + flags).code, 0);
    const PngDiff d = comparePngs(path("v1.png"), path("r1.png"));
    EXPECT_LE(d.maxAbs, 2.0 / 255) << "the lit screenshot is the lit render";
    EXPECT_LT(meanRgb(path("v1.png")), 0.9 * meanRgb(path("v0.png")));
    // A fused scene is not lit: the script step is refused.
    expectFailure(
        run("view " + store + " " + store + " --offscreen --script " + path("lit.json") + flags), 2,
        "light single-volume scenes only", "");
}

}  // namespace
}  // namespace brickray
