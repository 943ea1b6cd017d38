#pragma once
/// Basic value types shared by every layer: voxel data types, integer boxes, affine matrices.
///
/// Spaces (DESIGN.md): *voxel space* of level l has voxel centres at integer coordinates;
/// level 0 is finest and level l has dims ceil(dims0 / 2^l). *Brick space*: brick (l, i, j, k)
/// covers voxels [B*i, B*(i+1)) per axis of level l. *World space* is millimetres:
/// world = M * (voxel_index_level0, 1) with M the volume's 4x4 affine.
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>
#include <type_traits>

#include "core/error.h"
#include "core/math.h"

namespace brickray {

/// Voxel data type as stored (the source's type is kept; no silent quantisation).
enum class DType : uint8_t { UInt8 = 1, UInt16 = 2, Int16 = 3, Float32 = 4 };

size_t dtypeBytes(DType t);
const char* dtypeName(DType t);
/// Parses "uint8", "uint16", "int16", "float32" (also "float"); throws UsageError otherwise.
DType parseDType(const std::string& name);

/// Calls f with a value of the C++ type matching t (uint8_t, uint16_t, int16_t, float).
template <typename F>
decltype(auto) dispatchDType(DType t, F&& f) {
    switch (t) {
        case DType::UInt8:
            return f(uint8_t{});
        case DType::UInt16:
            return f(uint16_t{});
        case DType::Int16:
            return f(int16_t{});
        case DType::Float32:
            return f(float{});
    }
    throw std::logic_error("bad dtype");
}

/// The value v as it is stored in dtype t (rounded and clamped for integer types).
double castToDType(DType t, double v);

/// Level l dims: ceil(dims0 / 2^l) per axis.
/// Voxel i of a buffer of voxels of type t, as a double (stored units).
inline double voxelAt(DType t, const void* data, size_t i) {
    switch (t) {
        case DType::UInt8:
            return static_cast<const uint8_t*>(data)[i];
        case DType::UInt16:
            return static_cast<const uint16_t*>(data)[i];
        case DType::Int16:
            return static_cast<const int16_t*>(data)[i];
        default:
            return static_cast<const float*>(data)[i];
    }
}

inline Vec3i levelDims(const Vec3i& dims0, int level) {
    Vec3i d;
    for (int a = 0; a < 3; ++a) d[a] = (dims0[a] + (int64_t(1) << level) - 1) >> level;
    return d;
}
/// Number of bricks per axis of a level with the given dims: ceil(dims / B).
inline Vec3i brickGridDims(const Vec3i& dims, int64_t brickEdge) {
    return {(dims[0] + brickEdge - 1) / brickEdge, (dims[1] + brickEdge - 1) / brickEdge,
            (dims[2] + brickEdge - 1) / brickEdge};
}
/// Level count: levels 0..L-1 where level L-1 is the first whose dims fit in one brick.
int levelCount(const Vec3i& dims0, int64_t brickEdge);

/// Voxel -> world affine of level l, given level 0's: a level-l voxel v is centred at level-0
/// voxel coordinate 2^l * v + (2^l - 1) / 2.
Mat4 levelAffine(const Mat4& affine0, int level);

}  // namespace brickray
