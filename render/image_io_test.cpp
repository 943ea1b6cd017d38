// Image helpers without a device: resampling for the viewer's reduced-resolution frames.
#include "render/image_io.h"

#include <gtest/gtest.h>

namespace brickray {
namespace {

RenderImage twoByTwo() {
    RenderImage img;
    img.width = img.height = 2;
    // Red 0, 1 along x; green 0, 1 along y; blue constant; alpha 1. aux.x: the pixel index.
    for (uint32_t y = 0; y < 2; ++y)
        for (uint32_t x = 0; x < 2; ++x) {
            img.rgba.insert(img.rgba.end(), {float(x), float(y), 0.5f, 1.f});
            img.aux.insert(img.aux.end(), {float(y * 2 + x), 0, 0, 0});
        }
    return img;
}

TEST(ResizeImage, SameSizeIsACopy) {
    const RenderImage a = twoByTwo();
    const RenderImage b = resizeImage(a, 2, 2);
    EXPECT_EQ(a.rgba, b.rgba);
    EXPECT_EQ(a.aux, b.aux);
}

TEST(ResizeImage, UpscalingInterpolatesBetweenPixelCentresAndClampsAtEdges) {
    const RenderImage b = resizeImage(twoByTwo(), 4, 4);
    ASSERT_EQ(b.width, 4u);
    ASSERT_EQ(b.rgba.size(), 64u);
    // Output centres x + 0.5 map to input x' = (x + 0.5) / 2 - 0.5: -0.25 (clamped to 0),
    // 0.25, 0.75, 1.25 (clamped to 1).
    const float expected[4] = {0, 0.25f, 0.75f, 1};
    for (uint32_t y = 0; y < 4; ++y)
        for (uint32_t x = 0; x < 4; ++x) {
            EXPECT_FLOAT_EQ(b.at(x, y, 0), expected[x]) << x << "," << y;
            EXPECT_FLOAT_EQ(b.at(x, y, 1), expected[y]) << x << "," << y;
            EXPECT_FLOAT_EQ(b.at(x, y, 2), 0.5f);
            EXPECT_FLOAT_EQ(b.auxAt(x, y, 0), float((y / 2) * 2 + x / 2)) << "nearest aux";
        }
}

TEST(ResizeImage, OddSizesKeepTheImageInsideItsRange) {
    const RenderImage b = resizeImage(twoByTwo(), 5, 3);
    for (float v : b.rgba) {
        EXPECT_GE(v, 0.f);
        EXPECT_LE(v, 1.f);
    }
    EXPECT_FLOAT_EQ(b.at(2, 1, 0), 0.5f);  // the centre column lies midway
    EXPECT_FLOAT_EQ(b.at(2, 1, 1), 0.5f);
}

}  // namespace
}  // namespace brickray
