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

// ---- Building blocks of the references (this one and fusion's) ---------------------------

/// A ray in a volume's corner coordinates (level-0 voxel + 1/2): u(t) = o + d t for world t
/// (mm along the unit dir), and the part of it with t >= 0 inside the box [0, dims]
/// (tf < tn: none).
struct VolumeRay {
    Vec3d o, d;
    double tn = 0, tf = -1;
};
VolumeRay volumeRay(const Mat4& worldToVoxel, const Vec3i& dims, const Vec3d& origin,
                    const Vec3d& dir);
/// Narrows [tn, tf] of the ray origin + t dir to the side each plane keeps; returns the index of
/// the plane that last moved tn (the cut face the ray enters through), or -1.
int clipRay(const std::vector<ClipPlane>& clips, const Vec3d& origin, const Vec3d& dir, double& tn,
            double& tf);
/// World gradient (stored units per mm): central differences of value (at corner coordinates)
/// at +-0.5 voxel, taken to world space by the inverse affine's transpose.
template <typename F>
Vec3d centralGradient(const F& value, const Vec3d& u, const Mat4& worldToVoxel) {
    Vec3d g;
    for (size_t a = 0; a < 3; ++a) {
        Vec3d p = u, q = u;
        p[a] += 0.5;
        q[a] -= 0.5;
        g[a] = value(p) - value(q);
    }
    const Mat4& m = worldToVoxel;
    return {g[0] * m(0, 0) + g[1] * m(1, 0) + g[2] * m(2, 0),
            g[0] * m(0, 1) + g[1] * m(1, 1) + g[2] * m(2, 1),
            g[0] * m(0, 2) + g[1] * m(1, 2) + g[2] * m(2, 2)};
}
/// Opacity of a sample of length ds (mm) for a TF whose alpha refers to refMm:
/// 1 - (1 - a)^(ds / refMm), with a clamped to [0, 1].
double correctOpacity(double a, double ds, double refMm);

/// The shaders' Blinn-Phong headlight (two-sided, L = V = -dir) of colour at a sample with
/// gradient grad, clamped to [0, 1] so premultiplied output keeps colour <= alpha.
Vec3d shadeHeadlight(const RenderSettings& s, const Vec3d& color, const Vec3d& grad,
                     const Vec3d& dir);

}  // namespace brickray
