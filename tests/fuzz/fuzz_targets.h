#pragma once
// Fuzz targets for the readers: each takes arbitrary bytes as a file of one format, opens it
// and reads what it claims to hold. They must never crash, hang or leak: bad input may only
// throw brickray::Error. Built two ways: as libFuzzer binaries (clang, BRICKRAY_BUILD_FUZZERS)
// and as a regression runner over the saved inputs in regressions/ (every build, in ctest).
#include <cstddef>
#include <cstdint>
#include <string>

namespace brickray::fuzz {

enum class Target { Store, Nifti, Nrrd, Raw, Zarray, Brick };
/// Runs one input through a target. Returns normally for accepted or rejected input.
void run(Target t, const uint8_t* data, size_t size);
/// "store", "nifti", "nrrd", "raw", "zarray", "brick" (one stored brick decoded: the store
/// target rarely gets there, since a brick whose checksum fails is not decoded).
Target targetFromName(const std::string& name);

}  // namespace brickray::fuzz
