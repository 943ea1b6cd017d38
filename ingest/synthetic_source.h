#pragma once
/// Procedural volumes for tests and benchmarks, evaluated box by box (nothing is ever held
/// whole, so 1024^3 or 4096^3 volumes ingest without a file that size).
///
/// Spec: "synthetic:NAME[?key=value&key=value...]"; keys common to all:
///   dims=XxYxZ (default 256x256x256), dtype=uint8|uint16|int16|float32 (default uint8),
///   spacing=SXxSYxSZ in mm (default 1x1x1), origin=X,Y,Z world mm of voxel 0 (default 0),
///   seed=N (default 1).
/// Names and their own keys:
///   sphere         constant density `value` (default: dtype's "full" value, 1.0 for float)
///                  inside radius `radius` voxels (default 0.4 * min dim) about the centre.
///   marschner-lobb the Marschner-Lobb test signal (fM=6, alpha=0.25) over [-1,1]^3, scaled
///                  to the dtype's full value.
///   noise          fractal value noise, `octaves` (5), `period` voxels (64), in [0, full].
///   blobs          `count` compactly supported bumps (default one per 128^3 voxels) of radius
///                  3..`radius` (12) voxels; exactly 0 elsewhere, so the volume is sparse.
///   pet            a PET-like uptake map: a low smooth uptake inside the central ellipsoid
///                  (semi-axes 0.42 dims, exactly 0 outside) with `count` (6) Gaussian hot
///                  spots of sigma 3..8 mm; e.g. "synthetic:pet?dims=91x109x91&spacing=2x2x2&
///                  origin=-88,-124,-70&dtype=uint16".
/// "Full value": 255 (uint8), 4095 (uint16, int16: 12-bit CT-like range), 1.0 (float32).
#include <memory>
#include <string>

#include "volume_source.h"

namespace brickray {

std::unique_ptr<VolumeSource> makeSynthetic(const std::string& spec);

/// Marschner-Lobb signal at p in [-1,1]^3, in [0, 1].
double marschnerLobb(double x, double y, double z);

}  // namespace brickray
