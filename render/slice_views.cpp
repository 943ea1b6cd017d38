#include "render/slice_views.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace brickray {

ViewerLayout parseViewerLayout(const std::string& text) {
    if (text == "3d") return ViewerLayout::ThreeD;
    if (text == "slices") return ViewerLayout::Slices;
    if (text == "quad") return ViewerLayout::Quad;
    throw SettingError("layout", fmt::format(" '{}': 3d, slices or quad", text));
}

const char* viewerLayoutName(ViewerLayout l) {
    switch (l) {
        case ViewerLayout::ThreeD:
            return "3d";
        case ViewerLayout::Slices:
            return "slices";
        case ViewerLayout::Quad:
            return "quad";
    }
    return "?";
}

const char* sliceViewName(int view) {
    static const char* names[kSliceViews] = {"axial", "coronal", "sagittal"};
    return names[std::clamp(view, 0, kSliceViews - 1)];
}

int sliceViewAxis(int view) { return 2 - std::clamp(view, 0, kSliceViews - 1); }

std::array<float, 3> sliceViewColour(int view) {
    switch (view) {
        case 0:
            return {0.95f, 0.25f, 0.2f};
        case 1:
            return {0.3f, 0.85f, 0.3f};
        default:
            return {0.95f, 0.85f, 0.2f};
    }
}

int ViewLayout::viewAt(double px, double py) const {
    for (int v = 0; v < kSliceViews; ++v)
        if (slices[size_t(v)].contains(px, py)) return v;
    return view3d.contains(px, py) ? 3 : -1;
}

ViewLayout layoutViews(ViewerLayout layout, uint32_t width, uint32_t height) {
    constexpr uint32_t gap = 2;
    ViewLayout v;
    switch (layout) {
        case ViewerLayout::ThreeD:
            v.view3d = {0, 0, width, height};
            break;
        case ViewerLayout::Quad: {
            const uint32_t w0 = width > gap ? (width - gap) / 2 : 0;
            const uint32_t h0 = height > gap ? (height - gap) / 2 : 0;
            const uint32_t x1 = w0 + gap, y1 = h0 + gap;
            const uint32_t w1 = width > x1 ? width - x1 : 0, h1 = height > y1 ? height - y1 : 0;
            v.view3d = {0, 0, w0, h0};
            v.slices[0] = {x1, 0, w1, h0};
            v.slices[1] = {0, y1, w0, h1};
            v.slices[2] = {x1, y1, w1, h1};
            break;
        }
        case ViewerLayout::Slices: {
            const uint32_t w = width > 2 * gap ? (width - 2 * gap) / 3 : 0;
            for (uint32_t i = 0; i < 3; ++i) {
                const uint32_t x = i * (w + gap);
                v.slices[i] = {x, 0, i == 2 && width > x ? width - x : w, height};
            }
            break;
        }
    }
    return v;
}

SlicePlane crosshairPlane(const FusionSettings& fs, int view, const Vec3d& point, uint32_t w,
                          uint32_t h) {
    return slicePlane(fs, sliceViewName(view), point[size_t(sliceViewAxis(view))], w, h);
}

std::optional<std::array<double, 2>> projectToImage(const Camera& cam, const Vec3d& world) {
    const CameraBasis b = cameraBasis(cam);
    const Vec3d d = sub(world, cam.eye);
    double x = dot(d, b.right), y = dot(d, b.up);
    if (!b.ortho) {
        const double z = dot(d, b.forward);
        if (!(z > 1e-9)) return std::nullopt;
        x /= z, y /= z;
    }
    return std::array<double, 2>{0.5 * cam.imageWidth() + x / b.pixelSize - cam.tileX,
                                 0.5 * cam.imageHeight() - y / b.pixelSize - cam.tileY};
}

Vec3d sliceWorldAt(const SlicePlane& sp, double px, double py) {
    const Camera& cam = sp.camera;
    const CameraBasis b = cameraBasis(cam);
    const double x = px - 0.5 * cam.imageWidth(), y = py - 0.5 * cam.imageHeight();
    const Vec3d onImage =
        add(cam.eye, sub(scale(b.right, x * b.pixelSize), scale(b.up, y * b.pixelSize)));
    // Along the view direction onto the plane through the look-at point.
    return add(onImage, scale(b.forward, dot(sub(cam.lookAt, onImage), b.forward)));
}

namespace {

void plot(RenderImage& img, int x, int y, const std::array<float, 3>& c) {
    if (x < 0 || y < 0 || x >= int(img.width) || y >= int(img.height)) return;
    float* p = &img.rgba[(size_t(y) * img.width + size_t(x)) * 4];
    p[0] = c[0], p[1] = c[1], p[2] = c[2], p[3] = 1;
}

/// A 1-pixel line between continuous image positions, skipping the pixels within `gap` of
/// (gx, gy).
void drawLine(RenderImage& img, double x0, double y0, double x1, double y1,
              const std::array<float, 3>& c, double gx = 0, double gy = 0, double gap = -1) {
    const double len = std::max(std::fabs(x1 - x0), std::fabs(y1 - y0));
    const int n = int(std::ceil(std::min(len, 1e5)));
    for (int i = 0; i <= n; ++i) {
        const double t = n ? double(i) / n : 0;
        const double x = x0 + (x1 - x0) * t, y = y0 + (y1 - y0) * t;
        if (gap >= 0 && std::fabs(x - gx) <= gap && std::fabs(y - gy) <= gap) continue;
        plot(img, int(std::floor(x)), int(std::floor(y)), c);
    }
}

}  // namespace

void drawCrosshair(RenderImage& img, const SlicePlane& sp, int view, const Vec3d& point) {
    const auto at = projectToImage(sp.camera, point);
    if (!at) return;
    const CameraBasis b = cameraBasis(sp.camera);
    const double far = double(img.width) + img.height;
    for (int other = 0; other < kSliceViews; ++other) {
        if (other == view) continue;
        // The other plane's normal is a world axis; its trace here runs along this plane's
        // normal crossed with it.
        Vec3d n{0, 0, 0};
        n[size_t(sliceViewAxis(other))] = 1;
        const Vec3d dir = cross(b.forward, n);
        const double dx = dot(dir, b.right), dy = -dot(dir, b.up);
        const double l = std::hypot(dx, dy);
        if (!(l > 1e-9)) continue;  // the planes are parallel
        const double ux = dx / l * far, uy = dy / l * far;
        drawLine(img, (*at)[0] - ux, (*at)[1] - uy, (*at)[0] + ux, (*at)[1] + uy,
                 sliceViewColour(other), (*at)[0], (*at)[1], 4);
    }
}

void drawPlaneOutlines(RenderImage& img, const Camera& cam, const Vec3d& lo, const Vec3d& hi,
                       const Vec3d& point) {
    const CameraBasis b = cameraBasis(cam);
    const double nearZ = 1e-3;
    for (int view = 0; view < kSliceViews; ++view) {
        const int a = sliceViewAxis(view), u = (a + 1) % 3, v = (a + 2) % 3;
        if (point[size_t(a)] < lo[size_t(a)] || point[size_t(a)] > hi[size_t(a)]) continue;
        std::array<Vec3d, 4> corner;
        for (int k = 0; k < 4; ++k) {
            Vec3d p = point;
            p[size_t(u)] = (k == 1 || k == 2) ? hi[size_t(u)] : lo[size_t(u)];
            p[size_t(v)] = k >= 2 ? hi[size_t(v)] : lo[size_t(v)];
            corner[size_t(k)] = p;
        }
        for (int k = 0; k < 4; ++k) {
            Vec3d p = corner[size_t(k)], q = corner[size_t((k + 1) % 4)];
            if (!b.ortho) {  // clip the edge to the near side of the eye
                const double zp = dot(sub(p, cam.eye), b.forward);
                const double zq = dot(sub(q, cam.eye), b.forward);
                if (zp < nearZ && zq < nearZ) continue;
                if (zp < nearZ) p = add(p, scale(sub(q, p), (nearZ - zp) / (zq - zp)));
                if (zq < nearZ) q = add(q, scale(sub(p, q), (nearZ - zq) / (zp - zq)));
            }
            const auto s = projectToImage(cam, p), e = projectToImage(cam, q);
            if (s && e) drawLine(img, (*s)[0], (*s)[1], (*e)[0], (*e)[1], sliceViewColour(view));
        }
    }
}

void blitImage(RenderImage& dst, const RenderImage& src, const ViewRect& r) {
    if (src.width != r.w || src.height != r.h)
        throw Error(fmt::format("blitImage: a {}x{} image into a {}x{} view", src.width, src.height,
                                r.w, r.h));
    for (uint32_t y = 0; y < r.h && r.y + y < dst.height; ++y) {
        const uint32_t n = std::min(r.w, dst.width > r.x ? dst.width - r.x : 0);
        std::copy_n(&src.rgba[size_t(y) * src.width * 4], size_t(n) * 4,
                    &dst.rgba[(size_t(r.y + y) * dst.width + r.x) * 4]);
    }
}

}  // namespace brickray
