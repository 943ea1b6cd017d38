#include "types.h"

#include <algorithm>
#include <cstring>
#include <limits>

namespace brickray {

size_t dtypeBytes(DType t) {
    switch (t) {
        case DType::UInt8:
            return 1;
        case DType::UInt16:
            return 2;
        case DType::Int16:
            return 2;
        case DType::Float32:
            return 4;
    }
    return 0;
}

const char* dtypeName(DType t) {
    switch (t) {
        case DType::UInt8:
            return "uint8";
        case DType::UInt16:
            return "uint16";
        case DType::Int16:
            return "int16";
        case DType::Float32:
            return "float32";
    }
    return "?";
}

DType parseDType(const std::string& name) {
    if (name == "uint8" || name == "u8") return DType::UInt8;
    if (name == "uint16" || name == "u16") return DType::UInt16;
    if (name == "int16" || name == "i16") return DType::Int16;
    if (name == "float32" || name == "float" || name == "f32") return DType::Float32;
    throw UsageError(
        fmt::format("unknown data type '{}' (expected uint8, uint16, int16, float32)", name));
}

double castToDType(DType t, double v) {
    return dispatchDType(t, [&](auto tag) -> double {
        using T = decltype(tag);
        if constexpr (std::is_floating_point_v<T>) {
            return double(T(v));
        } else {
            double r = std::round(v);
            r = std::clamp(r, double(std::numeric_limits<T>::lowest()),
                           double(std::numeric_limits<T>::max()));
            return r;
        }
    });
}

int levelCount(const Vec3i& dims0, int64_t brickEdge) {
    int l = 0;
    while (true) {
        Vec3i d = levelDims(dims0, l);
        if (d[0] <= brickEdge && d[1] <= brickEdge && d[2] <= brickEdge) return l + 1;
        ++l;
    }
}

Mat4 levelAffine(const Mat4& affine0, int level) {
    double s = double(int64_t(1) << level);
    double t = (s - 1.0) / 2.0;
    return affine0 * Mat4::translate(t, t, t) * Mat4::scale(s, s, s);
}

}  // namespace brickray
