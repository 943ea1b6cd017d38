// The viewer's layouts and slice-view geometry: views tile the window without overlap, pixel
// <-> world mapping of a slice view round-trips, the crosshair lines pass through the point's
// pixel in the other views' colours, the 3D view's plane outlines land where the planes
// project, and bad layout names are refused.
#include "render/slice_views.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "render/annotations.h"

namespace brickray {
namespace {

/// An axial slice plane as slicePlane makes it (seen from below: +x to the left, +y up).
SlicePlane axialPlane(uint32_t w, uint32_t h, double pixel) {
    SlicePlane sp;
    sp.pixelMm = pixel;
    sp.camera.lookAt = {10, 20, 30};
    sp.camera.eye = {10, 20, -70};
    sp.camera.up = {0, 1, 0};
    sp.camera.width = w, sp.camera.height = h;
    sp.camera.orthoHalfHeight = pixel * h / 2;
    return sp;
}

RenderImage blank(uint32_t w, uint32_t h) {
    RenderImage img;
    img.width = w, img.height = h;
    img.rgba.assign(size_t(w) * h * 4, 0.f);
    return img;
}

bool isColour(const RenderImage& img, int x, int y, const std::array<float, 3>& c) {
    return img.at(uint32_t(x), uint32_t(y), 0) == c[0] &&
           img.at(uint32_t(x), uint32_t(y), 1) == c[1] &&
           img.at(uint32_t(x), uint32_t(y), 2) == c[2];
}

TEST(SliceViews, LayoutsTileTheWindowWithoutOverlap) {
    for (ViewerLayout l : {ViewerLayout::ThreeD, ViewerLayout::Quad, ViewerLayout::Slices})
        for (auto [w, h] : {std::pair{640u, 480u}, {301u, 199u}, {7u, 5u}}) {
            const ViewLayout v = layoutViews(l, w, h);
            std::vector<int> owner(size_t(w) * h, 0);
            auto mark = [&](const ViewRect& r) {
                EXPECT_LE(r.x + r.w, w);
                EXPECT_LE(r.y + r.h, h);
                for (uint32_t y = r.y; y < r.y + r.h; ++y)
                    for (uint32_t x = r.x; x < r.x + r.w; ++x) ++owner[size_t(y) * w + x];
            };
            mark(v.view3d);
            for (const ViewRect& r : v.slices) mark(r);
            size_t covered = 0;
            for (int o : owner) {
                EXPECT_LE(o, 1);
                covered += size_t(o);
            }
            // Only the 2-pixel gaps are left out (all of a tiny window but them).
            if (w >= 100) EXPECT_GT(covered, size_t(w) * h * 95 / 100) << viewerLayoutName(l);
            EXPECT_GT(covered, 0u);
            EXPECT_EQ(v.view3d.empty(), l == ViewerLayout::Slices);
            for (const ViewRect& r : v.slices) EXPECT_EQ(r.empty(), l == ViewerLayout::ThreeD);
        }
    const ViewLayout q = layoutViews(ViewerLayout::Quad, 400, 300);
    EXPECT_EQ(q.viewAt(10, 10), 3);      // 3D top left
    EXPECT_EQ(q.viewAt(390, 10), 0);     // axial top right
    EXPECT_EQ(q.viewAt(10, 290), 1);     // coronal bottom left
    EXPECT_EQ(q.viewAt(390, 290), 2);    // sagittal bottom right
    EXPECT_EQ(q.viewAt(199.5, 10), -1);  // the gap
    EXPECT_EQ(parseViewerLayout("quad"), ViewerLayout::Quad);
    EXPECT_THROW(parseViewerLayout("four-up"), SettingError);
}

TEST(SliceViews, SlicePixelsAndWorldPointsRoundTrip) {
    const SlicePlane sp = axialPlane(120, 80, 0.5);
    // The image centre is the look-at point; one pixel is 0.5 mm; +x world is image left.
    const Vec3d c = sliceWorldAt(sp, 60, 40);
    EXPECT_NEAR(c[0], 10, 1e-9);
    EXPECT_NEAR(c[1], 20, 1e-9);
    EXPECT_NEAR(c[2], 30, 1e-9);
    const Vec3d p = sliceWorldAt(sp, 50, 30);
    EXPECT_NEAR(p[0], 15, 1e-9);                                // 10 pixels left: +5 mm in x
    EXPECT_NEAR(p[1], 25, 1e-9);                                // 10 pixels up: +5 mm in y
    EXPECT_NEAR(p[2], 30, 1e-9);                                // on the plane
    const auto back = projectToImage(sp.camera, {15, 25, 99});  // any depth: orthographic
    ASSERT_TRUE(back);
    EXPECT_NEAR((*back)[0], 50, 1e-9);
    EXPECT_NEAR((*back)[1], 30, 1e-9);
    EXPECT_EQ(edgeLetters(sp.camera), (std::array<std::string, 4>{"R", "L", "A", "P"}));
    // Perspective: behind the eye has no pixel; the look-at point is the image centre.
    Camera persp;
    persp.eye = {0, -100, 0}, persp.lookAt = {0, 0, 0}, persp.up = {0, 0, 1};
    persp.width = 64, persp.height = 48;
    const auto mid = projectToImage(persp, {0, 0, 0});
    ASSERT_TRUE(mid);
    EXPECT_NEAR((*mid)[0], 32, 1e-9);
    EXPECT_NEAR((*mid)[1], 24, 1e-9);
    EXPECT_FALSE(projectToImage(persp, {0, -200, 0}));
}

TEST(SliceViews, TheCrosshairCrossesAtThePointInTheOtherViewsColours) {
    const SlicePlane sp = axialPlane(100, 90, 1);
    const Vec3d point = {0, 40, 30};  // 10 mm to the image's right, 20 mm up of the centre
    RenderImage img = blank(100, 90);
    drawCrosshair(img, sp, 0, point);
    const int px = 60, py = 25;  // the point's pixel
    const auto coronal = sliceViewColour(1), sagittal = sliceViewColour(2);
    // The sagittal plane x = 0 is the vertical line, the coronal plane y = 40 the horizontal.
    for (int y : {0, 10, 80, 89}) EXPECT_TRUE(isColour(img, px, y, sagittal)) << y;
    for (int x : {0, 30, 90, 99}) EXPECT_TRUE(isColour(img, x, py, coronal)) << x;
    EXPECT_FALSE(isColour(img, px, py, sagittal));  // the gap round the point
    EXPECT_FALSE(isColour(img, px - 1, py + 20, sagittal));
    EXPECT_FALSE(isColour(img, px + 20, py - 1, coronal));
    size_t lit = 0;
    for (size_t i = 3; i < img.rgba.size(); i += 4) lit += img.rgba[i] > 0;
    EXPECT_LE(lit, size_t(100 + 90));
}

TEST(SliceViews, PlaneOutlinesLandWhereThePlanesProject) {
    // Looking down -z at the box [-50, 50]^3 orthographically (1 mm pixels): the axial plane's
    // outline is the box's square, the others are lines through the point.
    Camera cam;
    cam.eye = {0, 0, 200}, cam.lookAt = {0, 0, 0}, cam.up = {0, 1, 0};
    cam.width = cam.height = 128;
    cam.orthoHalfHeight = 64;
    RenderImage img = blank(128, 128);
    drawPlaneOutlines(img, cam, {-50, -50, -50}, {50, 50, 50}, {10, -20, 0});
    const auto axial = sliceViewColour(0);
    // Seen from +z with y up, +x is to the image's right: x = -50 is column 14.
    EXPECT_TRUE(isColour(img, 14, 64, axial) || isColour(img, 13, 64, axial));
    EXPECT_TRUE(isColour(img, 64, 14, axial) || isColour(img, 64, 13, axial));
    // The sagittal plane x = 10 is seen edge-on: column 74.
    EXPECT_TRUE(isColour(img, 74, 40, sliceViewColour(2)));
    // The coronal plane y = -20: row 84.
    EXPECT_TRUE(isColour(img, 40, 84, sliceViewColour(1)));
    // A point outside the box along z: no axial outline.
    RenderImage none = blank(128, 128);
    drawPlaneOutlines(none, cam, {-50, -50, -50}, {50, 50, 50}, {0, 0, 60});
    EXPECT_FALSE(isColour(none, 14, 64, axial));
}

}  // namespace
}  // namespace brickray
