// Viewer scripts: every key read into its step, and every malformed script refused with a
// message naming the file, the step and the key.
#include "render/viewer_script.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace brickray {
namespace {

TEST(ViewerScript, ReadsEveryKey) {
    const ViewerScript s = parseViewerScript(R"({"steps": [
        {"eye": [1, 2, 3], "look_at": [4, 5, 6], "up": [0, 0, 1], "frames": 12, "hold": 3,
         "screenshot": "a.png", "screenshot_ui": true, "mode": "mip", "tf": "hot",
         "lod_bias": 2, "step": 0.25, "shade": false, "shadows": true, "ao": false, "hide": ["aal"], "show": ["ch2", "pet"],
         "time": 2, "nudge": [1, 2, 3, 4, 5, 6], "register": true},
        {"view": "left"}]})",
                                             "s.json");
    ASSERT_EQ(s.steps.size(), 2u);
    const ViewerStep& a = s.steps[0];
    EXPECT_EQ(*a.eye, (Vec3d{1, 2, 3}));
    EXPECT_EQ(*a.lookAt, (Vec3d{4, 5, 6}));
    EXPECT_EQ(*a.up, (Vec3d{0, 0, 1}));
    EXPECT_EQ(a.frames, 12);
    EXPECT_EQ(a.hold, 3);
    EXPECT_EQ(a.screenshot, "a.png");
    EXPECT_TRUE(a.screenshotUi);
    EXPECT_EQ(*a.mode, Mode::Mip);
    EXPECT_EQ(a.tf, "hot");
    EXPECT_EQ(*a.lodBias, 2);
    EXPECT_EQ(*a.step, 0.25);
    EXPECT_EQ(*a.shade, false);
    EXPECT_EQ(*a.shadows, true);
    EXPECT_EQ(*a.ao, false);
    EXPECT_EQ(a.hide, std::vector<std::string>{"aal"});
    EXPECT_EQ(a.show, (std::vector<std::string>{"ch2", "pet"}));
    EXPECT_EQ(*a.time, 2);
    EXPECT_EQ(*a.nudge, (std::array<double, 6>{1, 2, 3, 4, 5, 6}));
    EXPECT_TRUE(a.registerMoving);
    const ViewerStep& b = s.steps[1];
    EXPECT_EQ(b.view, "left");
    EXPECT_FALSE(b.eye || b.mode || b.lodBias || b.step || b.shade || b.time || b.nudge ||
                 b.registerMoving);
    EXPECT_EQ(b.frames, 0);
}

TEST(ViewerScript, MalformedScriptsNameTheFileStepAndKey) {
    struct Case {
        const char* json;
        const char* says;
    };
    const Case cases[] = {
        {"not json", "not JSON"},
        {"[1, 2]", "expected {\"steps\""},
        {R"({"steps": []})", "no steps"},
        {R"({"steps": [3]})", "step 1: not an object"},
        {R"({"steps": [{"frames": 2}, {"eye": [1, 2]}]})", "step 2: \"eye\" must be [x, y, z]"},
        {R"({"steps": [{"frames": "ten"}]})", "\"frames\" must be a number"},
        {R"({"steps": [{"frames": -1}]})", "frames and hold must be >= 0"},
        {R"({"steps": [{"step": 0}]})", "step must be positive"},
        {R"({"steps": [{"lod_bias": -2}]})", "lod_bias must be >= 0"},
        {R"({"steps": [{"view": 3}]})", "\"view\" must be a string"},
        {R"({"steps": [{"shade": "yes"}]})", "\"shade\" must be true or false"},
        {R"({"steps": [{"shadows": 1}]})", "\"shadows\" must be true or false"},
        {R"({"steps": [{"mode": "xyz"}]})", "step 1: \"mode\": unknown mode 'xyz'"},
        {R"({"steps": [{"hide": "aal"}]})", "\"hide\" must be a list"},
        {R"({"steps": [{"show": [1]}]})", "\"show\" must be a list of volume names"},
        {R"({"steps": [{"zoom": 2}]})", "unknown key \"zoom\""},
        {R"({"steps": [{"time": 1.5}]})", "\"time\" must be a time point index >= 0"},
        {R"({"steps": [{"time": -1}]})", "\"time\" must be a time point index >= 0"},
        {R"({"steps": [{"nudge": [1, 2]}]})", "\"nudge\" must be [tx, ty, tz, rx, ry, rz]"},
        {R"({"steps": [{"register": 1}]})", "\"register\" must be true, false or \"background\""},
        {R"({"steps": [{"layout": "four-up"}]})", "\"layout\" 'four-up': 3d, slices or quad"},
        {R"({"steps": [{"click": [3]}]})", "\"click\" must be [x, y] (window pixels)"},
        {R"({"steps": [{"scroll": [1, 2]}]})", "\"scroll\" must be [x, y, notches]"},
        {R"({"steps": [{"window": [5, 2]}]})", "\"window\" must be [lo, hi] with hi > lo"},
        {R"({"steps": [{"crosshair": [1, 2]}]})", "\"crosshair\" must be [x, y, z]"},
        {R"({"steps": [{"planes": 1}]})", "\"planes\" must be true or false"},
    };
    for (const Case& c : cases) {
        try {
            (void)parseViewerScript(c.json, "orbit.json");
            ADD_FAILURE() << "accepted: " << c.json;
        } catch (const UsageError& e) {
            const std::string what = e.what();
            EXPECT_NE(what.find("'orbit.json'"), std::string::npos) << what;
            EXPECT_NE(what.find(c.says), std::string::npos) << what << "\n  for " << c.json;
        }
    }
}

}  // namespace
}  // namespace brickray
