// Transfer functions from ParaView presets and Slicer .vp files: nodes merged exactly, colour
// spaces and opacity curves as VTK evaluates them, round trips, and bad files named.
#include "render/tf_formats.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"

namespace brickray {
namespace {

void expectSameFunction(const TransferFunction& a, const TransferFunction& b, double lo, double hi,
                        double tol) {
    for (int i = 0; i <= 2000; ++i) {
        const double v = lo + (hi - lo) * i / 2000.0;
        const Rgba x = a.eval(v), y = b.eval(v);
        for (int c = 0; c < 4; ++c) ASSERT_NEAR(x[size_t(c)], y[size_t(c)], tol) << "at " << v;
    }
}

TEST(TfFormats, ParaViewColoursAndOpacityOnTheirOwnNodesMergeExactly) {
    // Colours at 0, 100, 300; opacity at 50, 200 (ParaView keeps them apart).
    const std::string pv = R"([{"Name": "test", "ColorSpace": "RGB",
        "RGBPoints": [0, 0, 0, 1,  100, 1, 0, 0,  300, 1, 1, 1],
        "Points": [50, 0, 0.5, 0,  200, 0.8, 0.5, 0]}])";
    ASSERT_TRUE(isParaViewPreset(pv));
    const TransferFunction tf = parseParaViewPreset(pv, "test.json");
    EXPECT_EQ(tf.name, "test");
    // The same function written by hand on the union of the nodes.
    TransferFunction ref;
    ref.points = {{0, 0, 0, 1, 0},
                  {50, 0.5, 0, 0.5, 0},
                  {100, 1, 0, 0, 0.8 * 50 / 150},
                  {200, 1, 0.5, 0.5, 0.8},
                  {300, 1, 1, 1, 0.8}};
    expectSameFunction(tf, ref, -50, 350, 1e-12);
    EXPECT_EQ(tf.points.size(), 5u);
}

TEST(TfFormats, OursToParaViewAndBackIsLossless) {
    TransferFunction tf;
    tf.name = "mine";
    tf.distanceMm = 0.5;
    tf.points = {{-3.25, 0.1, 0.2, 0.3, 0},
                 {17.125, 0.9, 0.1, 0.05, 0.3},
                 {17.125, 0.2, 0.8, 0.3, 0.75},  // a step
                 {1e4 / 3, 1, 1, 0.95, 1}};
    tf.gradient = {{0, 0}, {12.5, 1}};
    const std::string pv = transferFunctionToParaView(tf);
    ASSERT_TRUE(isParaViewPreset(pv));
    const TransferFunction back = parseParaViewPreset(pv, "back.json");
    EXPECT_EQ(back, tf) << pv;
}

TEST(TfFormats, ColourSpacesAndOpacityCurvesFollowVtk) {
    // Moreland's cool-to-warm map: its middle is a neutral grey of about 221/255.
    const std::string cw = R"({"ColorSpace": "Diverging", "Name": "Cool to Warm",
        "RGBPoints": [0, 0.23137254902, 0.298039215686, 0.752941176471,
                      1, 0.705882352941, 0.0156862745098, 0.149019607843]})";
    const TransferFunction d = parseParaViewPreset(cw, "cw.json");
    const Rgba mid = d.eval(0.5);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(mid[size_t(c)], 0.865, 0.01) << c;
    EXPECT_NEAR(d.eval(0)[0], 0.23137254902, 1e-12);
    EXPECT_NEAR(d.eval(1)[2], 0.149019607843, 1e-12);
    // No "Points": ParaView's default ramp 0..1 over the colour range.
    EXPECT_NEAR(d.eval(0.25)[3], 0.25, 1e-12);
    // HSV goes the short way round: red to magenta passes no green.
    const TransferFunction h = parseParaViewPreset(
        R"({"ColorSpace": "HSV", "RGBPoints": [0, 1, 0, 0, 1, 1, 0, 1]})", "h.json");
    for (double v = 0; v <= 1; v += 0.05) EXPECT_LT(h.eval(v)[1], 1e-9) << v;
    // Midpoint 0.25 (linear): halfway reached a quarter of the way; sharpness 1: a step there.
    const TransferFunction m = parseParaViewPreset(
        R"({"RGBPoints": [0, 1, 1, 1, 1, 1, 1, 1], "Points": [0, 0, 0.25, 0, 1, 1, 0.5, 0]})",
        "m.json");
    EXPECT_NEAR(m.eval(0.25)[3], 0.5, 1e-12);
    EXPECT_NEAR(m.eval(0.625)[3], 0.75, 1e-12);
    const TransferFunction s = parseParaViewPreset(
        R"({"RGBPoints": [0, 1, 1, 1, 1, 1, 1, 1], "Points": [0, 0, 0.5, 1, 1, 1, 0.5, 0]})",
        "s.json");
    EXPECT_EQ(s.eval(0.49)[3], 0);
    EXPECT_EQ(s.eval(0.51)[3], 1);
    // In between, a smooth curve that stays between the ends and passes the midpoint.
    const TransferFunction c = parseParaViewPreset(
        R"({"RGBPoints": [0, 1, 1, 1, 1, 1, 1, 1], "Points": [0, 0, 0.5, 0.5, 1, 1, 0.5, 0]})",
        "c.json");
    EXPECT_NEAR(c.eval(0.5)[3], 0.5, 1e-9);
    EXPECT_LT(c.eval(0.25)[3], 0.25);
    EXPECT_GT(c.eval(0.75)[3], 0.75);
}

TEST(TfFormats, SlicerVolumePropertyMergesItsFunctions) {
    // Slicer's CT-AAA-like layout: opacity and colour on different nodes; gradient all 1.
    const std::string vp =
        "1\n1\n0.9\n0.1\n0.2\n10\n"
        "8 -3024 0 100 0 200 0.5 3071 0.6\n"
        "4 0 1 255 1\n"
        "12 -3024 0 0 0 150 1 0 0 3071 1 1 1\n";
    const TransferFunction tf = parseSlicerVolumeProperty(vp, "ct.vp");
    EXPECT_TRUE(tf.gradient.empty());
    EXPECT_NEAR(tf.eval(150)[3], 0.25, 1e-12);
    EXPECT_NEAR(tf.eval(100)[0], (100.0 + 3024) / 3174, 1e-12);
    EXPECT_NEAR(tf.eval(150)[0], 1, 1e-12);
    EXPECT_NEAR(tf.eval(200)[0], 1, 1e-12);
    EXPECT_NEAR(tf.eval(200)[1], 50.0 / 2921, 1e-12);
    // A gradient ramp that is not constant is kept.
    const TransferFunction g = parseSlicerVolumeProperty(
        "0\n0\n1\n0\n0\n1\n4 0 0 10 1\n4 0 0 100 1\n8 0 1 1 1 10 1 1 1\n", "g.vp");
    ASSERT_EQ(g.gradient.size(), 2u);
    EXPECT_EQ(g.gradient[1][0], 100);
}

TEST(TfFormats, BadFilesAreNamedWithTheProblem) {
    auto fails = [](auto f, const std::string& part) {
        try {
            f();
            ADD_FAILURE() << "no error; expected one naming " << part;
        } catch (const UsageError& e) {
            EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
        }
    };
    fails([] { parseParaViewPreset(R"([{"IndexedColors": [1, 0, 0]}])", "cat.json"); },
          "label table");
    fails([] { parseParaViewPreset(R"({"RGBPoints": [0, 1, 1]})", "short.json"); }, "groups of 4");
    fails([] { parseParaViewPreset(R"({"ColorSpace": "CMYK", "RGBPoints": [0, 1, 1, 1]})", "x"); },
          "CMYK");
    fails([] { parseParaViewPreset(R"({"RGBPoints": [1, 1, 1, 1, 0, 0, 0, 0]})", "x"); },
          "decrease");
    fails([] { parseParaViewPreset(R"([{"Name": "a", "RGBPoints": [0, 1, 1, 1]}])", "x", "b"); },
          "presets: a");
    fails([] { parseSlicerVolumeProperty("1\n1\n0.9\n0.1\n0.2\n10\n", "few.vp"); },
          "expected 9 lines");
    fails(
        [] { parseSlicerVolumeProperty("1\n1\n1\n0\n0\n1\n3 0 0 1\n2 0 1\n4 0 1 1 1\n", "n.vp"); },
        "line 7");
    fails(
        [] { parseSlicerVolumeProperty("1\n1\n1\n0\nabc\n1\n2 0 0\n2 0 1\n4 0 1 1 1\n", "t.vp"); },
        "'abc'");
}

}  // namespace
}  // namespace brickray
