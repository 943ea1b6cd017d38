// Unit tests of the perceptual colour maps: the CAM02-UCS inverse at white, grey and black, the
// generated maps against entries of the published 256-colour tables and their lightness order
// (the presets built from them: transfer_function_test.cpp).
#include "render/colormaps.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/error.h"

namespace brickray {
namespace {

TEST(Colormaps, Cam02UcsWhiteAndGreysAreSrgbWhiteAndGreysUnderFullAdaptation) {
    // Bright enough to adapt fully (D = 1): the adopted white and its greys are achromatic,
    // so J' = 100 is sRGB white up to the 4-digit sRGB matrix.
    Cam02Viewing bright;
    bright.adaptingLuminance = 1e4;
    const auto white = cam02UcsToSrgb(100, 0, 0, bright);
    for (double c : white) EXPECT_NEAR(c, 1.0, 5e-4);
    const auto grey = cam02UcsToSrgb(50, 0, 0, bright);
    EXPECT_NEAR(grey[0], grey[1], 5e-4);
    EXPECT_NEAR(grey[1], grey[2], 5e-4);
    EXPECT_GT(grey[0], 0.3);
    EXPECT_LT(grey[0], 0.7);
    // Under partial adaptation (the design conditions, D = 0.94) white keeps a tint.
    const auto tinted = cam02UcsToSrgb(100, 0, 0, colormapDesignViewing());
    EXPECT_GT(std::abs(tinted[0] - tinted[2]), 1e-3);
    for (const Cam02Viewing& v : {Cam02Viewing{}, colormapDesignViewing(), bright})
        for (double c : cam02UcsToSrgb(0, 0, 0, v)) EXPECT_EQ(c, 0.0);
}

struct Entry {
    int index;
    double r, g, b;
};

// Entries 0, 51, 102, 153, 204 and 255 of the tables matplotlib ships (the published maps).
const std::vector<std::pair<const char*, std::vector<Entry>>> kPublished = {
    {"viridis",
     {{0, 0.267004, 0.004874, 0.329415},
      {51, 0.253935, 0.265254, 0.529983},
      {102, 0.163625, 0.471133, 0.558148},
      {153, 0.134692, 0.658636, 0.517649},
      {204, 0.477504, 0.821444, 0.318195},
      {255, 0.993248, 0.906157, 0.143936}}},
    {"magma",
     {{0, 0.001462, 0.000466, 0.013866},
      {51, 0.232077, 0.059889, 0.437695},
      {102, 0.550287, 0.161158, 0.505719},
      {153, 0.868793, 0.287728, 0.409303},
      {204, 0.994738, 0.62435, 0.427397},
      {255, 0.987053, 0.991438, 0.749504}}},
    {"inferno",
     {{0, 0.001462, 0.000466, 0.013866},
      {51, 0.258234, 0.038571, 0.406485},
      {102, 0.578304, 0.148039, 0.404411},
      {153, 0.865006, 0.316822, 0.226055},
      {204, 0.987622, 0.64532, 0.039886},
      {255, 0.988362, 0.998364, 0.644924}}},
    {"plasma",
     {{0, 0.050383, 0.029803, 0.527975},
      {51, 0.417642, 0.000564, 0.65839},
      {102, 0.69284, 0.165141, 0.564522},
      {153, 0.881443, 0.392529, 0.383229},
      {204, 0.98826, 0.652325, 0.211364},
      {255, 0.940015, 0.975158, 0.131326}}},
};

TEST(Colormaps, GeneratedMapsMatchThePublishedTablesWithinATenthOfAnLsb) {
    for (const auto& [name, entries] : kPublished) {
        const auto map = perceptualColormap(name, 256);
        ASSERT_EQ(map.size(), 256u);
        for (const Entry& e : entries) {
            SCOPED_TRACE(std::string(name) + " entry " + std::to_string(e.index));
            const auto& c = map[size_t(e.index)];
            EXPECT_NEAR(c[0], e.r, 0.1 / 255);
            EXPECT_NEAR(c[1], e.g, 0.1 / 255);
            EXPECT_NEAR(c[2], e.b, 0.1 / 255);
        }
    }
}

double relativeLuminance(const std::array<double, 3>& srgb) {
    auto lin = [](double c) {
        return c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4);
    };
    return 0.2126 * lin(srgb[0]) + 0.7152 * lin(srgb[1]) + 0.0722 * lin(srgb[2]);
}

TEST(Colormaps, LuminanceRisesStrictlyAlongEveryMap) {
    for (const auto& name : perceptualColormapNames()) {
        SCOPED_TRACE(name);
        const auto map = perceptualColormap(name, 64);
        ASSERT_EQ(map.size(), 64u);
        for (size_t i = 1; i < map.size(); ++i)
            EXPECT_GT(relativeLuminance(map[i]), relativeLuminance(map[i - 1])) << "at " << i;
    }
}

TEST(Colormaps, UnknownNamesAndTooFewColoursAreRefused) {
    EXPECT_FALSE(isPerceptualColormap("jet"));
    EXPECT_THROW(perceptualColormap("jet"), UsageError);
    EXPECT_THROW(perceptualColormap("viridis", 1), UsageError);
    const auto two = perceptualColormap("viridis", 2);
    ASSERT_EQ(two.size(), 2u);
    EXPECT_NEAR(two[0][0], 0.267004, 0.1 / 255);
    EXPECT_NEAR(two[1][2], 0.143936, 0.1 / 255);
}

}  // namespace
}  // namespace brickray
