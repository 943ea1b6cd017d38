// CLI tests of the defects a new user met (issue 13): each case gave a wrong result with exit 0,
// an error from deep inside, or diagnostics that ignored -q. Each test fails on the code before
// the fix and passes after.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>

#include <gdcmTrace.h>

#include "ingest/dicom_test_support.h"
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
    for (const std::string cmd : {"ingest " + dir + " -f -o " + path("mr.brk"), "info " + dir}) {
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
            gdcmLines += line.find("GDCM Warning: No PhotometricInterpretation") != std::string::npos;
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

}  // namespace
}  // namespace brickray
