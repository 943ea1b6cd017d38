// brickray movie: a turntable as H.264 (read back by ffprobe) and as PNG frames (frame 0 is
// `render`'s image, frame N/2 of a full turn is the view from the other side), a scripted
// camera path, and bad requests refused without leaving a file.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>

#include "tests/cli_support.h"

namespace brickray {
namespace {

/// ffprobe's "codec,width,height,frames" of the first video stream ("" without ffprobe).
std::string probe(const std::string& video) {
    if (std::system("command -v ffprobe > /dev/null 2>&1") != 0) return "";
    const std::string cmd =
        "ffprobe -v error -count_frames -select_streams v:0 -show_entries "
        "stream=codec_name,width,height,nb_read_frames -of csv=p=0 '" +
        video + "'";
    FILE* p = ::popen(cmd.c_str(), "r");
    std::string out;
    char buf[256];
    while (p && std::fgets(buf, sizeof buf, p)) out += buf;
    if (p) ::pclose(p);
    while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
    return out;
}

TEST_F(Cli, MovieTurntableAsVideoAndAsFrames) {
    const std::string store = ingestCh2();
    ASSERT_FALSE(store.empty());
    if (std::system("command -v ffmpeg > /dev/null 2>&1") != 0)
        GTEST_SKIP() << "no ffmpeg (tools/setup.sh installs it)";
    const std::string mp4 = path("turn.mp4");
    RunResult r = run("movie " + store + " -o " + mp4 + " --frames 12 --size 64x47 -q --stats " +
                      path("movie.json"));
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_EQ(probe(mp4), "h264,64,48,12");  // an odd edge is padded to even
    const auto st = nlohmann::json::parse(std::ifstream(path("movie.json")));
    EXPECT_EQ(st["frames"], 12);
    EXPECT_EQ(st["per_frame"].size(), 12u);
    for (const auto& f : st["per_frame"]) EXPECT_TRUE(f["converged"].get<bool>());

    // Frames: the first is render's view, the middle one of a full turn the opposite side.
    r = run("movie " + store + " -o " + path("f%03d.png") + " --frames 4 --size 80x80 -q");
    ASSERT_EQ(r.code, 0) << r.err;
    for (int i = 0; i < 4; ++i) {
        char name[32];
        std::snprintf(name, sizeof name, "f%03d.png", i);
        EXPECT_TRUE(fs::exists(path(name))) << name;
    }
    EXPECT_FALSE(fs::exists(path("f004.png")));
    ASSERT_EQ(run("render " + store + " -o " + path("front.png") + " --size 80x80 -q").code, 0);
    ASSERT_EQ(
        run("render " + store + " -o " + path("back.png") + " --size 80x80 -q --view posterior")
            .code,
        0);
    EXPECT_EQ(comparePngs(path("f000.png"), path("front.png")).maxAbs, 0);
    const PngDiff back = comparePngs(path("f002.png"), path("back.png"));
    EXPECT_LE(back.maxAbs, 1.5 / 255) << back.psnr;
    EXPECT_GT(comparePngs(path("f001.png"), path("front.png")).maxAbs, 0.1);  // it turned
}

TEST_F(Cli, MovieFollowsAScriptAndRefusesBadRequests) {
    const std::string store = ingestCh2();
    ASSERT_FALSE(store.empty());
    {
        std::ofstream s(path("path.json"));
        s << R"({"steps": [{"view": "left", "frames": 0, "hold": 2}, {"view": "superior",
                 "frames": 3}, {"mode": "mip", "hold": 1}]})";
    }
    RunResult r = run("movie " + store + " -o " + path("p%d.png") + " --script " +
                      path("path.json") + " --size 48x48 -q");
    ASSERT_EQ(r.code, 0) << r.err;
    for (int i = 0; i < 6; ++i)
        EXPECT_TRUE(fs::exists(path("p" + std::to_string(i) + ".png"))) << i;
    EXPECT_FALSE(fs::exists(path("p6.png")));
    // Held frames repeat; the cut to "left" is render's left view.
    EXPECT_EQ(comparePngs(path("p0.png"), path("p1.png")).maxAbs, 0);
    ASSERT_EQ(
        run("render " + store + " -o " + path("left.png") + " --size 48x48 -q --view left").code,
        0);
    EXPECT_EQ(comparePngs(path("p0.png"), path("left.png")).maxAbs, 0);

    const std::string m = "movie " + store + " --size 32x32 ";
    expectFailure(run(m + "-o " + path("x.gif")), 2, "output must be a video", path("x.gif"));
    expectFailure(run(m + "-o " + path("x%d%d.png")), 2, "PNG pattern", "");
    expectFailure(run(m + "-o " + path("x.mp4") + " --script " + path("path.json") + " --frames 3"),
                  2, "--frames does not apply with --script", path("x.mp4"));
    expectFailure(run(m + "-o " + path("x%d.png") + " --fps 30"), 2, "--fps does not apply",
                  path("x0.png"));
    expectFailure(run(m + "-o " + path("x.mp4") + " --frames 0"), 2, "--frames", path("x.mp4"));
    {
        std::ofstream s(path("shot.json"));
        s << R"({"steps": [{"view": "left", "screenshot": "a.png"}]})";
    }
    expectFailure(run(m + "-o " + path("x.mp4") + " --script " + path("shot.json")), 2,
                  "\"screenshot\" is for the viewer", path("x.mp4"));
    if (std::system("command -v ffmpeg > /dev/null 2>&1") == 0) {
        // ffmpeg cannot write there: a runtime error naming the file, and no partial video.
        const std::string bad = path("missing/dir/x.mp4");
        expectFailure(run(m + "-o " + bad + " --frames 2"), 1, "x.mp4", bad);
        EXPECT_FALSE(fs::exists(path("missing/dir/x.partial.mp4")));
    }
}

}  // namespace
}  // namespace brickray
