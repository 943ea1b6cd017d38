#pragma once
/// The camera, in world millimetres: a look-at pose, a perspective or orthographic projection,
/// the image (or a tile of it), and the two settings that follow the pixel footprint (LOD bias,
/// step). Image row 0 is the top; rays go through pixel centres. The GPU pass, the CPU
/// references and the viewer all derive their rays from here (cameraBasis), and paging gets
/// the rays of a frame from frameRays.
#include <cstdint>

#include "core/math.h"
#include "paging/frame_rays.h"

namespace brickray {

struct Camera {
    Vec3d eye{0, 0, 0}, lookAt{0, 0, 1}, up{0, 1, 0};
    double fovYDeg = 40;         ///< perspective vertical field of view
    double orthoHalfHeight = 0;  ///< > 0: orthographic with this half image height (mm)
    uint32_t width = 128, height = 128;
    /// A tile of a larger image: this view draws pixels [tileX, tileX + width) x [tileY,
    /// tileY + height) of a fullWidth x fullHeight image (0: the view is the whole image).
    uint32_t tileX = 0, tileY = 0, fullWidth = 0, fullHeight = 0;
    uint32_t imageWidth() const { return fullWidth ? fullWidth : width; }
    uint32_t imageHeight() const { return fullHeight ? fullHeight : height; }
    double lodBias = 1.0;     ///< multiplies the footprint (> 1: coarser)
    double stepVoxels = 0.5;  ///< sample spacing in level-0 voxels
    bool operator==(const Camera&) const = default;
};

/// A camera's orthonormal frame and the size of one pixel of the whole image (mm for
/// orthographic cameras, at unit distance for perspective ones).
struct CameraBasis {
    Vec3d forward, right, up;
    double pixelSize = 0;
    bool ortho = false;
};
/// Throws SettingError (field lookAt or up) when eye and look-at coincide or up is parallel to
/// the view direction.
CameraBasis cameraBasis(const Camera& cam);

/// The rays of the camera's dispatch (its tile, if it is one) as paging's traversal takes them.
FrameRays frameRays(const Camera& cam);

/// The ray of pixel (x, y) of the camera's tile: origin and unit direction in world mm (with
/// the camera's basis, when the caller has it for many pixels).
void pixelRay(const Camera& cam, uint32_t x, uint32_t y, Vec3d& origin, Vec3d& dir);
void pixelRay(const Camera& cam, const CameraBasis& basis, uint32_t x, uint32_t y, Vec3d& origin,
              Vec3d& dir);

/// Interactive moves (the viewer): orbit about the look-at point (radians, stopping short of the
/// poles), pan in the image plane (mm), dolly towards the look-at point (factor < 1: closer;
/// orthographic cameras zoom), fly (mm along forward, right, up).
void orbitCamera(Camera& v, double yawRad, double pitchRad);
void panCamera(Camera& v, double dxMm, double dyMm);
void dollyCamera(Camera& v, double factor);
void flyCamera(Camera& v, double forwardMm, double rightMm, double upMm);

}  // namespace brickray
