#pragma once
#include <cstdint>

#include "core/math.h"

namespace brickray {

/// The rays of one dispatch, in world millimetres, as the traversal shaders take them (render's
/// camera computes them: render/camera.h). Pixel (x, y) of the width x height dispatch has the
/// offset c = (x + 0.5 - width / 2, y + 0.5 - height / 2) pixels from its centre; its ray starts
/// at origin + c.x * rightPixel - c.y * upPixel along forward (orthographic), or at origin along
/// normalize(forward + c.x * rightPixel - c.y * upPixel) (perspective).
struct FrameRays {
    Vec3d origin{0, 0, 0}, forward{0, 0, 1};
    Vec3d rightPixel{1, 0, 0}, upPixel{0, 1, 0};  ///< one pixel (at unit distance if perspective)
    double pixelSize = 1;  ///< their length: the pixel footprint the LOD rule scales
    bool perspective = false;
    uint32_t width = 0, height = 0;
    double lodBias = 1.0;     ///< multiplies the footprint (> 1: coarser)
    double stepVoxels = 0.5;  ///< sample spacing in level-0 voxels
    Vec3d eye{0, 0, 0};       ///< the viewer's position: loads nearest to it go first
};

}  // namespace brickray
