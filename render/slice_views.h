#pragma once
/// The viewer's layouts of a 3D view and three orthogonal slice views (axial, coronal,
/// sagittal) linked by one crosshair point: where each view lies in the window, the slice
/// planes through the point, pixel <-> world mapping of a slice view, and what is drawn over
/// the views (the crosshair lines in each slice, the three planes' outlines in the 3D view).
/// The slices themselves are render/slice.h's.
#include <array>
#include <optional>
#include <string>

#include "render/slice.h"

namespace brickray {

enum class ViewerLayout { ThreeD, Slices, Quad };
/// "3d", "slices" or "quad"; SettingError("layout") otherwise.
ViewerLayout parseViewerLayout(const std::string& text);
const char* viewerLayoutName(ViewerLayout l);

/// A view's rectangle in the window (pixels, y down); w == 0: the layout has no such view.
struct ViewRect {
    uint32_t x = 0, y = 0, w = 0, h = 0;
    bool empty() const { return w == 0 || h == 0; }
    bool contains(double px, double py) const {
        return !empty() && px >= x && py >= y && px < double(x) + w && py < double(y) + h;
    }
};

/// The slice views, in this order: axial (seen from below, as --view inferior: the patient's
/// right on the image's left, anterior up), coronal (from the front), sagittal (from the
/// left). Each view's plane is perpendicular to world axis z, y, x.
constexpr int kSliceViews = 3;
const char* sliceViewName(int view);  ///< "axial", "coronal", "sagittal"
int sliceViewAxis(int view);          ///< 2, 1, 0
/// The colour of a view's plane wherever it is drawn (its outline in the 3D view, its line in
/// the other slices): axial red, coronal green, sagittal yellow.
std::array<float, 3> sliceViewColour(int view);

struct ViewLayout {
    ViewRect view3d;
    std::array<ViewRect, kSliceViews> slices;
    /// The view under window pixel (px, py): 0..2 a slice view, 3 the 3D view, -1 none.
    int viewAt(double px, double py) const;
};
/// 3d: the 3D view fills the window. quad: 3D top left, axial top right, coronal bottom left,
/// sagittal bottom right. slices: the three slice views side by side. Views are separated by
/// 2-pixel gaps.
ViewLayout layoutViews(ViewerLayout layout, uint32_t width, uint32_t height);

/// The plane of slice view `view` through `point`, fitted into a w x h view (slicePlane: the
/// visible volumes' box on the plane, centred).
SlicePlane crosshairPlane(const FusionSettings& fs, int view, const Vec3d& point, uint32_t w,
                          uint32_t h);

/// Where a world point falls in a camera's image (continuous pixel coordinates: pixel (x, y)
/// covers [x, x+1) x [y, y+1)); nullopt behind a perspective eye.
std::optional<std::array<double, 2>> projectToImage(const Camera& cam, const Vec3d& world);
/// The world point on a slice's plane under image position (px, py) (continuous, as above).
Vec3d sliceWorldAt(const SlicePlane& sp, double px, double py);

/// Draws the crosshair into the image of slice view `view` (whose plane is sp): the lines where
/// the other two views' planes through `point` cut it, in their colours, with a gap of a few
/// pixels round the point itself.
void drawCrosshair(RenderImage& img, const SlicePlane& sp, int view, const Vec3d& point);
/// Draws the outlines of the three planes through `point` within the world box [lo, hi] into a
/// 3D view's image (cam), each in its view's colour.
void drawPlaneOutlines(RenderImage& img, const Camera& cam, const Vec3d& lo, const Vec3d& hi,
                       const Vec3d& point);
/// Copies src into dst at rect (src is rect.w x rect.h).
void blitImage(RenderImage& dst, const RenderImage& src, const ViewRect& rect);

}  // namespace brickray
