#pragma once
/// A sparse OpenVDB level set for tests and benchmarks (`brickray generate … -o X.vdb`).
#include <string>

namespace brickray {

/// Writes `synthetic:spheres?dims=XxYxZ&count=N&radius=R&seed=S` as an OpenVDB FloatGrid of
/// class level set (1 mm voxels, a narrow band of 3 voxels each side): the union of `count`
/// spheres (default 16) of radius R/4..R voxels (default 48) at random centres, two of them in
/// opposite corners so that the active box spans about the dims. Written under a temporary
/// name, then renamed. Throws UsageError for another spec, IoError when the file cannot be
/// written.
void writeLevelSetSpheres(const std::string& spec, const std::string& path);

}  // namespace brickray
