#pragma once
/// Morton (Z-order) codes of brick coordinates: 21 bits per axis, bit 3n = x, 3n+1 = y,
/// 3n+2 = z. The 8 children (2i+a, 2j+b, 2k+c) of a node are consecutive codes.
#include <cstdint>

#include "core/math.h"

namespace brickray {

constexpr int kMortonBitsPerAxis = 21;
constexpr int64_t kMortonMaxCoord = (int64_t(1) << kMortonBitsPerAxis) - 1;

inline uint64_t mortonSpread(uint64_t v) {
    v &= 0x1fffff;
    v = (v | v << 32) & 0x1f00000000ffffULL;
    v = (v | v << 16) & 0x1f0000ff0000ffULL;
    v = (v | v << 8) & 0x100f00f00f00f00fULL;
    v = (v | v << 4) & 0x10c30c30c30c30c3ULL;
    v = (v | v << 2) & 0x1249249249249249ULL;
    return v;
}
inline uint64_t mortonCompact(uint64_t v) {
    v &= 0x1249249249249249ULL;
    v = (v ^ (v >> 2)) & 0x10c30c30c30c30c3ULL;
    v = (v ^ (v >> 4)) & 0x100f00f00f00f00fULL;
    v = (v ^ (v >> 8)) & 0x1f0000ff0000ffULL;
    v = (v ^ (v >> 16)) & 0x1f00000000ffffULL;
    v = (v ^ (v >> 32)) & 0x1fffffULL;
    return v;
}
/// Morton code of brick coordinate (i, j, k); each must be in [0, 2^21).
inline uint64_t mortonEncode(uint64_t i, uint64_t j, uint64_t k) {
    return mortonSpread(i) | (mortonSpread(j) << 1) | (mortonSpread(k) << 2);
}
inline Vec3i mortonDecode(uint64_t code) {
    return {int64_t(mortonCompact(code)), int64_t(mortonCompact(code >> 1)),
            int64_t(mortonCompact(code >> 2))};
}

}  // namespace brickray
