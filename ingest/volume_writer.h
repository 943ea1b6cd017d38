#pragma once
/// Writers for extracted voxels: raw (little-endian, x fastest), NIfTI-1 (.nii, .nii.gz) and
/// OME-Zarr v0.4 (.zarr folder, zstd chunks of 64^3), streamed slab by slab.
#include <functional>
#include <string>

#include "types.h"

namespace brickray {

/// Writes a volume of dims/dtype to path (.raw, .nii, .nii.gz or .zarr by name), pulling z-slabs
/// from readSlab(z0, nz, dst). Written crash-safe (temporary name, then rename). Throws IoError;
/// UsageError for a name of any other format (checked before anything is written).
void writeVolume(const std::string& path, const Vec3i& dims, DType dtype, const Mat4& affine,
                 double valueScale, double valueOffset,
                 const std::function<void(int64_t z0, int64_t nz, void* dst)>& readSlab,
                 uint64_t slabBudgetBytes = 64 << 20);

}  // namespace brickray
