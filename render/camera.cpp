#include "render/camera.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace brickray {

CameraBasis cameraBasis(const Camera& cam) {
    CameraBasis b;
    Vec3d fwd = sub(cam.lookAt, cam.eye);
    const double fl = norm(fwd);
    if (!(fl > 0)) throw SettingError("lookAt", " and the eye coincide (no view direction)");
    b.forward = scale(fwd, 1 / fl);
    Vec3d right = cross(b.forward, cam.up);
    const double rl = norm(right);
    if (!(rl > 0)) throw SettingError("up", " is parallel to the view direction");
    b.right = scale(right, 1 / rl);
    b.up = cross(b.right, b.forward);
    b.ortho = cam.orthoHalfHeight > 0;
    b.pixelSize = b.ortho ? 2 * cam.orthoHalfHeight / cam.imageHeight()
                          : 2 * std::tan(cam.fovYDeg * M_PI / 360) / cam.imageHeight();
    return b;
}

FrameRays frameRays(const Camera& cam) {
    const CameraBasis b = cameraBasis(cam);
    // A tile: the shader's pixel offsets from the tile's centre, moved to the image's centre
    // (the eye moves for orthographic views, the central ray turns for perspective ones).
    const double offX = cam.tileX + 0.5 * cam.width - 0.5 * cam.imageWidth();
    const double offY = cam.tileY + 0.5 * cam.height - 0.5 * cam.imageHeight();
    const Vec3d shift = sub(scale(b.right, offX * b.pixelSize), scale(b.up, offY * b.pixelSize));
    FrameRays r;
    r.origin = b.ortho ? add(cam.eye, shift) : cam.eye;
    r.forward = b.ortho ? b.forward : add(b.forward, shift);
    r.rightPixel = scale(b.right, b.pixelSize);
    r.upPixel = scale(b.up, b.pixelSize);
    r.pixelSize = b.pixelSize;
    r.perspective = !b.ortho;
    r.width = cam.width;
    r.height = cam.height;
    r.lodBias = cam.lodBias;
    r.stepVoxels = cam.stepVoxels;
    r.eye = cam.eye;
    return r;
}

void pixelRay(const Camera& cam, uint32_t x, uint32_t y, Vec3d& origin, Vec3d& dir) {
    pixelRay(cam, cameraBasis(cam), x, y, origin, dir);
}

void pixelRay(const Camera& cam, const CameraBasis& b, uint32_t x, uint32_t y, Vec3d& origin,
              Vec3d& dir) {
    const double cxp = cam.tileX + x + 0.5 - 0.5 * cam.imageWidth();
    const double cyp = cam.tileY + y + 0.5 - 0.5 * cam.imageHeight();
    const Vec3d off = sub(scale(b.right, cxp * b.pixelSize), scale(b.up, cyp * b.pixelSize));
    if (b.ortho) {
        origin = add(cam.eye, off);
        dir = b.forward;
    } else {
        origin = cam.eye;
        dir = add(b.forward, off);
        dir = scale(dir, 1 / norm(dir));
    }
}

namespace {

Vec3d forwardOf(const Camera& v) {
    Vec3d f = sub(v.lookAt, v.eye);
    return scale(f, 1 / std::max(norm(f), 1e-12));
}

Vec3d rightOf(const Camera& v) {
    Vec3d r = cross(forwardOf(v), v.up);
    return scale(r, 1 / std::max(norm(r), 1e-12));
}

}  // namespace

void orbitCamera(Camera& v, double yaw, double pitch) {
    const Vec3d up = scale(v.up, 1 / std::max(norm(v.up), 1e-12));
    Vec3d off = sub(v.eye, v.lookAt);
    auto rotate = [](const Vec3d& p, const Vec3d& axis, double a) {  // Rodrigues
        const double c = std::cos(a), s = std::sin(a);
        const Vec3d k = scale(axis, 1 / std::max(norm(axis), 1e-12));
        return add(add(scale(p, c), scale(cross(k, p), s)), scale(k, dot(k, p) * (1 - c)));
    };
    off = rotate(off, up, yaw);
    const Vec3d right = cross(scale(off, -1), up);
    const Vec3d next = rotate(off, right, pitch);
    // Stop short of the poles (the up vector would become the view direction).
    if (std::abs(dot(scale(next, 1 / norm(next)), up)) < 0.995) off = next;
    v.eye = add(v.lookAt, off);
}

void panCamera(Camera& v, double dx, double dy) {
    const Vec3d r = rightOf(v);
    const Vec3d u = cross(r, forwardOf(v));
    const Vec3d d = add(scale(r, dx), scale(u, dy));
    v.eye = add(v.eye, d);
    v.lookAt = add(v.lookAt, d);
}

void dollyCamera(Camera& v, double factor) {
    const Vec3d off = sub(v.eye, v.lookAt);
    const double l = norm(off);
    v.eye = add(v.lookAt, scale(off, std::max(factor * l, 1e-3) / std::max(l, 1e-12)));
    if (v.orthoHalfHeight > 0) v.orthoHalfHeight *= factor;
}

void flyCamera(Camera& v, double fwd, double right, double up) {
    const Vec3d f = forwardOf(v), r = rightOf(v);
    const Vec3d u = cross(r, f);
    const Vec3d d = add(add(scale(f, fwd), scale(r, right)), scale(u, up));
    v.eye = add(v.eye, d);
    v.lookAt = add(v.lookAt, d);
}

}  // namespace brickray
