// Unit tests of transfer functions: evaluation, parsing and its errors, presets, the GPU
// tables and the visible-entry counts the shaders' cell test reads.
#include "render/transfer_function.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "render/colormaps.h"

namespace brickray {
namespace {

const char* kRamp = R"({"distance_mm": 0.5,
  "points": [[10, 0, 0, 0, 0], [20, 1, 0.5, 0, 0.8], [40, 1, 1, 1, 0.2]]})";

StoreMeta byteMeta() {
    StoreMeta m;
    m.dims = {16, 16, 16};
    m.valueMax = 255;
    m.histogram.lo = 0;
    m.histogram.hi = 255;
    m.histogram.counts.assign(kHistogramBins, 100);
    m.histogram.counts[0] = 100000;  // mostly background
    return m;
}

TEST(TransferFunction, EvaluatesPiecewiseLinearlyAndConstantBeyondItsEnds) {
    const TransferFunction tf = parseTransferFunction(kRamp, "ramp");
    EXPECT_EQ(tf.distanceMm, 0.5);
    EXPECT_EQ(tf.lo(), 10);
    EXPECT_EQ(tf.hi(), 40);
    const Rgba mid = tf.eval(15);
    EXPECT_DOUBLE_EQ(mid[0], 0.5);
    EXPECT_DOUBLE_EQ(mid[1], 0.25);
    EXPECT_DOUBLE_EQ(mid[3], 0.4);
    EXPECT_DOUBLE_EQ(tf.eval(30)[3], 0.5);
    EXPECT_EQ(tf.eval(-100)[3], 0);    // below: the first point's
    EXPECT_EQ(tf.eval(1000)[3], 0.2);  // above: the last point's
    // The largest alpha over an interval: at a point inside it, else at an end.
    EXPECT_DOUBLE_EQ(tf.maxAlpha(0, 100), 0.8);
    EXPECT_DOUBLE_EQ(tf.maxAlpha(25, 30), tf.eval(25)[3]);
    EXPECT_DOUBLE_EQ(tf.maxAlpha(0, 10), 0);
    EXPECT_EQ(tf.gradientFactor(123), 1);  // no gradient ramp
}

TEST(TransferFunction, JsonRoundTrips) {
    TransferFunction tf = parseTransferFunction(kRamp, "ramp");
    tf.gradient = {{0, 0}, {50, 1}};
    const TransferFunction back = parseTransferFunction(transferFunctionToJson(tf), "back");
    ASSERT_EQ(back.points.size(), tf.points.size());
    EXPECT_EQ(back.distanceMm, tf.distanceMm);
    for (double v : {5.0, 12.5, 20.0, 33.0, 50.0})
        for (int c = 0; c < 4; ++c) EXPECT_DOUBLE_EQ(back.eval(v)[c], tf.eval(v)[c]) << v;
    EXPECT_DOUBLE_EQ(back.gradientFactor(25), 0.5);
}

TEST(TransferFunction, BadFilesAreRefusedNamingTheSourceAndTheProblem) {
    const std::vector<std::pair<const char*, const char*>> bad = {
        {"not json", "not JSON"},
        {R"({"distance_mm": 1})", "points"},
        {R"({"points": []})", "empty"},
        {R"({"points": [[1, 0, 0, 0]]})", "[value, r, g, b, a]"},
        {R"({"points": [[1, 0, 0, 0, 1.5]]})", "[0, 1]"},
        {R"({"points": [[1, 0, 0, 0, 1]], "distance_mm": 0})", "distance_mm"},
        {R"({"points": [[1, 0, 0, 0, 1]], "gradient": [[-1, 0.5]]})", "gradient"},
    };
    for (const auto& [text, what] : bad) {
        try {
            parseTransferFunction(text, "my-tf.json");
            ADD_FAILURE() << text << ": accepted";
        } catch (const UsageError& e) {
            const std::string msg = e.what();
            EXPECT_NE(msg.find("my-tf.json"), std::string::npos) << msg;
            EXPECT_NE(msg.find(what), std::string::npos) << msg;
        }
    }
}

TEST(TransferFunction, EveryPresetLoadsWithSortedPointsInRange) {
    const StoreMeta m = byteMeta();
    ASSERT_FALSE(transferFunctionPresets().empty());
    for (const std::string& name : transferFunctionPresets()) {
        const TransferFunction tf = loadTransferFunction(name, m);
        ASSERT_FALSE(tf.points.empty()) << name;
        for (size_t i = 0; i < tf.points.size(); ++i) {
            const TfPoint& p = tf.points[i];
            if (i > 0) EXPECT_LE(tf.points[i - 1].value, p.value) << name;
            for (double c : {p.r, p.g, p.b, p.a}) EXPECT_TRUE(c >= 0 && c <= 1) << name;
        }
        EXPECT_GT(tf.maxAlpha(tf.lo(), tf.hi()), 0) << name << " shows nothing";
    }
    EXPECT_THROW(loadTransferFunction("no-such-preset-or-file", m), Error);
}

TEST(TransferFunction, PerceptualPresetsCarryTheMapsColoursWithGreysOpacityRamp) {
    const StoreMeta m = byteMeta();
    const TransferFunction grey = loadTransferFunction("grey", m);
    for (const auto& name : perceptualColormapNames()) {
        SCOPED_TRACE(name);
        const TransferFunction tf = loadTransferFunction(name, m);
        const auto map = perceptualColormap(name, 256);
        ASSERT_EQ(tf.points.size(), 256u);
        EXPECT_DOUBLE_EQ(tf.lo(), grey.lo());
        EXPECT_DOUBLE_EQ(tf.hi(), grey.hi());
        for (size_t i = 0; i < 256; i += 51) {
            EXPECT_DOUBLE_EQ(tf.points[i].r, map[i][0]);
            EXPECT_DOUBLE_EQ(tf.points[i].g, map[i][1]);
            EXPECT_DOUBLE_EQ(tf.points[i].b, map[i][2]);
            // Grey's alpha is linear from 0 to 1 over the same range.
            EXPECT_NEAR(tf.points[i].a, grey.eval(tf.points[i].value)[3], 1e-12);
        }
    }
    const auto presets = transferFunctionPresets();
    for (const char* n : {"viridis", "magma", "inferno", "plasma"})
        EXPECT_NE(std::find(presets.begin(), presets.end(), n), presets.end()) << n;
}

TEST(TransferFunction, TablesSampleTheFunctionInStoredUnits) {
    StoreMeta m = byteMeta();
    m.valueScale = 2;  // data = 2 * stored + 5
    m.valueOffset = 5;
    const TransferFunction tf = parseTransferFunction(kRamp, "ramp");
    const TfTables t = buildTfTables(tf, m, false, false, 101);
    ASSERT_EQ(t.entries, 101u);
    ASSERT_EQ(t.data.size(), 101u);
    EXPECT_DOUBLE_EQ(t.storedLo, (10 - 5) / 2.0);  // the TF's end points, exactly
    EXPECT_DOUBLE_EQ(t.storedHi, (40 - 5) / 2.0);
    for (uint32_t i = 0; i < t.entries; ++i) {
        const double stored = t.storedLo + (t.storedHi - t.storedLo) * i / (t.entries - 1);
        const Rgba k = tf.eval(stored * 2 + 5);
        for (int c = 0; c < 4; ++c) EXPECT_NEAR(t.data[i][size_t(c)], k[size_t(c)], 1e-6) << i;
    }
}

TEST(TransferFunction, ExtremaClampWhereEveryLookupGivesTheEndEntry) {
    StoreMeta m = byteMeta();
    m.valueScale = 2;  // data = 2 * stored + 5: the ramp's points at stored 2.5, 7.5, 17.5
    m.valueOffset = 5;
    const TransferFunction tf = parseTransferFunction(kRamp, "ramp");
    // Pre-integrated tables span the data range [0, 255], so both ends have flat runs.
    const TfTables t = buildTfTables(tf, m, true, false, 256, 2);
    const double entry = (t.storedHi - t.storedLo) / (t.entries - 1);
    const ExtremumClamp c = extremumClamp(t, false, 0, 1);
    EXPECT_GE(c.flatAbove, 17.5);
    EXPECT_LE(c.flatAbove, 17.5 + 1.5 * entry);
    EXPECT_LE(c.flatBelow, 2.5);
    EXPECT_GE(c.flatBelow, 2.5 - 1.5 * entry);
    EXPECT_EQ(c.clearBelow, c.flatBelow);  // the first point has alpha 0, the last 0.2
    EXPECT_EQ(c.clearAbove, std::numeric_limits<double>::infinity());
    // The shaders' lookup (tfLookup): linear between entries, clamped.
    auto lookup = [&](double v) {
        const double x = std::clamp((v - t.storedLo) / entry, 0.0, double(t.entries - 1));
        const size_t i = std::min(size_t(x), size_t(t.entries - 2));
        std::array<float, 4> k;
        for (int q = 0; q < 4; ++q)
            k[q] = float(t.data[i][q] + (t.data[i + 1][q] - t.data[i][q]) * (x - double(i)));
        return k;
    };
    const auto first = t.data.front(), last = t.data[t.entries - 1];  // (pre-integrated after)
    for (double v = c.flatAbove; v < 300; v += 0.37) EXPECT_EQ(lookup(v), last) << v;
    for (double v = c.flatBelow; v > -50; v -= 0.37) EXPECT_EQ(lookup(v), first) << v;
    EXPECT_NE(lookup(c.flatAbove - 2 * entry), last);
    EXPECT_NE(lookup(c.flatBelow + 2 * entry), first);
    // The grey window: transparent on its low side, whichever way round it lies in storage.
    const ExtremumClamp g = extremumClamp(t, true, 30, 60);
    EXPECT_NEAR(g.flatBelow, 30, 1e-3);
    EXPECT_GT(g.flatAbove, 60);
    EXPECT_NEAR(g.flatAbove, 60, 1e-3);
    EXPECT_EQ(g.clearBelow, g.flatBelow);
    EXPECT_EQ(g.clearAbove, std::numeric_limits<double>::infinity());
    const ExtremumClamp r = extremumClamp(t, true, 60, 30);  // a negative value scale
    EXPECT_EQ(r.clearAbove, r.flatAbove);
    EXPECT_EQ(r.clearBelow, -std::numeric_limits<double>::infinity());
}

TEST(TransferFunction, VisibleCountsCountTheEntriesWithAlphaBefore) {
    std::vector<std::array<float, 4>> tables = {{9, 9, 9, 9},  // another table before
                                                {0, 0, 0, 0}, {1, 0, 0, 0.5f}, {0, 0, 0, 0},
                                                {0, 0, 0, 0}, {1, 1, 1, 1}};
    const uint32_t at = appendVisibleCounts(tables, 1, 5);
    EXPECT_EQ(at, 6u);
    ASSERT_EQ(tables.size(), 6u + 6u);
    const float expected[] = {0, 0, 1, 1, 1, 2};
    for (int i = 0; i < 6; ++i) EXPECT_EQ(tables[at + size_t(i)][0], expected[i]) << i;
    EXPECT_THROW(appendVisibleCounts(tables, 10, 5), Error);
}

TEST(TransferFunction, PreintegrationOfAConstantSegmentIsTheCorrectedSample) {
    const TransferFunction tf = parseTransferFunction(kRamp, "ramp");
    const double a = tf.eval(20)[3];  // 0.8 per 0.5 mm
    const Rgba k = preintegrate(tf, 20, 20, 1.25, 64);
    const double corrected = 1 - std::pow(1 - a, 1.25 / 0.5);
    EXPECT_NEAR(k[3], corrected, 1e-9);
    EXPECT_NEAR(k[0], 1 * corrected, 1e-9);  // premultiplied
    EXPECT_NEAR(k[1], 0.5 * corrected, 1e-9);
    // A segment through a transparent range adds nothing.
    EXPECT_NEAR(preintegrate(tf, 0, 10, 3, 64)[3], 0, 1e-12);
}

TEST(TransferFunction, HistogramPercentilesLeaveTheBackgroundOut) {
    const StoreMeta m = byteMeta();
    // Without the background bin the other 255 bins are even: the median is mid-range.
    EXPECT_NEAR(histogramPercentile(m, 0.5, true), 128, 2);
    // With it, most voxels are background: the median is at the bottom.
    EXPECT_LT(histogramPercentile(m, 0.5, false), 2);
}

}  // namespace
}  // namespace brickray
