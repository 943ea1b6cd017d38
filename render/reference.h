#pragma once
/// The CPU reference renderer: double precision, the raycaster's equations on the full-
/// resolution (level 0) data, with no level of detail, no paging and no skipping. Tests and the
/// error-vs-time benchmark compare the GPU renderer against it. It holds level 0 in memory.
#include <functional>

#include "ingest/store_reader.h"
#include "render/raycaster.h"
#include "render/render_settings.h"

namespace brickray {

/// Level 0 of a store as floats (stored units; exact for every supported dtype).
struct DenseVolume {
    Vec3i dims{0, 0, 0};
    std::vector<float> data;
    static DenseVolume load(const Store& store, uint64_t maxBytes = uint64_t(8) << 30);
    double at(int64_t x, int64_t y, int64_t z) const {
        return data[size_t((z * dims[1] + y) * dims[0] + x)];
    }
    /// Trilinear at level-0 voxel coordinates, indices clamped to the volume (the edge voxel
    /// repeats, as in the bricks' apron).
    double sample(double x, double y, double z) const;
};

/// The reference's ray of pixel (x, y): parametric range [tn, tf] (world mm; tf < tn: no
/// hit) and its step ds; samples sit at tn + (k + 1/2) ds < tf.
struct RayLattice {
    double tn, tf, ds;
};
RayLattice referenceRayLattice(const StoreMeta& meta, const RenderSettings& s, uint32_t x,
                               uint32_t y);

/// Renders settings over the volume (threads: 0 = all cores).
/// registration: world -> world applied after the store's affine (fusion's --transform).
RenderImage renderReference(const Store& store, const DenseVolume& volume,
                            const RenderSettings& settings, int threads = 0,
                            const Mat4& registration = Mat4());

/// Calls pixel(x, y, origin, dir) for every pixel of the camera from `threads` threads
/// (0 = all cores), rows handed out in turn.
void forEachPixel(const Camera& cam, int threads,
                  const std::function<void(uint32_t, uint32_t, const Vec3d&, const Vec3d&)>& pixel);

/// The shaders' Blinn-Phong headlight (two-sided, L = V = -dir) of colour at a sample with
/// gradient grad, clamped to [0, 1] so premultiplied output keeps colour <= alpha.
Vec3d shadeHeadlight(const RenderSettings& s, const Vec3d& color, const Vec3d& grad,
                     const Vec3d& dir);

}  // namespace brickray
