// Annotations: orientation letters from the camera (RAS+ world), the scale bar's length and
// where it is drawn, the colour bar's colours, and bad --annotate values.
#include "render/annotations.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "render/render_settings.h"

namespace brickray {
namespace {

StoreMeta cube() {
    StoreMeta m;
    m.dims = {100, 100, 100};
    return m;
}

TEST(Annotations, LettersFollowTheCameraInTheRasWorld) {
    EXPECT_EQ(anatomicalLetters({1, 0, 0}), "R");
    EXPECT_EQ(anatomicalLetters({0, -1, 0}), "P");
    EXPECT_EQ(anatomicalLetters({0, 0, -2}), "I");
    EXPECT_EQ(anatomicalLetters({-0.8, 0.6, 0}), "LA");
    EXPECT_EQ(anatomicalLetters({0.9, 0.1, 0.3}), "R");
    // Facing the patient (anterior view): their right on the image's left, head up.
    using L = std::array<std::string, 4>;  // left, right, top, bottom
    EXPECT_EQ(edgeLetters(defaultCamera(cube(), "anterior", 64, 64)), (L{"R", "L", "S", "I"}));
    EXPECT_EQ(edgeLetters(defaultCamera(cube(), "posterior", 64, 64)), (L{"L", "R", "S", "I"}));
    EXPECT_EQ(edgeLetters(defaultCamera(cube(), "left", 64, 64)), (L{"A", "P", "S", "I"}));
    EXPECT_EQ(edgeLetters(defaultCamera(cube(), "superior", 64, 64)), (L{"L", "R", "A", "P"}));
}

TEST(Annotations, ScaleBarLengthAndPixels) {
    Camera c = defaultCamera(cube(), "anterior", 200, 150);
    c.orthoHalfHeight = 75;  // 1 mm per pixel
    EXPECT_NEAR(millimetresPerPixel(c), 1.0, 1e-12);
    Camera p = defaultCamera(cube(), "anterior", 200, 100, 90);
    const double d = std::sqrt(std::pow(p.eye[1] - p.lookAt[1], 2));
    EXPECT_NEAR(millimetresPerPixel(p), 2 * d / 100, 1e-9);
    EXPECT_EQ(scaleBarMillimetres(1.0, 500), 100);
    EXPECT_EQ(scaleBarMillimetres(0.37, 512), 20);
    EXPECT_EQ(scaleBarMillimetres(1.0, 200), 50);

    RenderImage img;
    img.width = 200, img.height = 150;
    img.rgba.assign(size_t(200) * 150 * 4, 0.f);
    img.aux.assign(img.rgba.size(), 0.f);
    TransferFunction tf;
    tf.points = {{0, 1, 0, 0, 1}, {100, 0, 0, 1, 1}};
    Annotations a = parseAnnotations("scale,orientation,colorbar");
    drawAnnotations(img, c, a, tf);
    auto px = [&](int x, int y, int ch) { return img.at(uint32_t(x), uint32_t(y), ch); };
    // The bar: 50 mm = 50 px from x = 15 (margin 5 + text size 10), its bottom row at y = 144.
    for (int x = 16; x < 64; ++x) EXPECT_EQ(px(x, 144, 0), 1.f) << x;
    EXPECT_EQ(px(70, 144, 0), 0.f);
    // Orientation letters: lit pixels near the middle of the left and top edges.
    auto litNear = [&](int cx, int cy, int r) {
        int n = 0;
        for (int y = std::max(0, cy - r); y < std::min(150, cy + r); ++y)
            for (int x = std::max(0, cx - r); x < std::min(200, cx + r); ++x)
                n += px(x, y, 1) > 0.5f;
        return n;
    };
    EXPECT_GT(litNear(9, 75, 8), 5);
    EXPECT_GT(litNear(100, 10, 8), 5);
    EXPECT_EQ(litNear(100, 75, 20), 0);  // the middle stays untouched
    // The colour bar: blue at its top, red at its bottom (x in [179, 185), y in [45, 105)).
    EXPECT_GT(px(182, 46, 2), 0.9f);
    EXPECT_LT(px(182, 46, 0), 0.1f);
    EXPECT_GT(px(182, 104, 0), 0.9f);

    EXPECT_THROW(parseAnnotations("scale,compass"), SettingError);
    EXPECT_FALSE(parseAnnotations("none").any());
    EXPECT_TRUE(parseAnnotations("all").colorBar);
}

}  // namespace
}  // namespace brickray
