#include "brick_layout.h"

#include <algorithm>
#include <cstring>

namespace brickray {

Box3 brickInteriorBox(const Vec3i& b, int B, const Vec3i& dims) {
    Box3 r;
    for (int a = 0; a < 3; ++a) {
        r.lo[a] = std::min<int64_t>(b[a] * B, dims[a]);
        r.hi[a] = std::min<int64_t>((b[a] + 1) * B, dims[a]);
    }
    return r;
}

Box3 brickApronBox(const Vec3i& b, int B, const Vec3i& dims) {
    Box3 r;
    for (int a = 0; a < 3; ++a) {
        r.lo[a] = std::clamp<int64_t>(b[a] * B - 1, 0, dims[a] - 1);
        r.hi[a] = std::clamp<int64_t>((b[a] + 1) * B + 1, 1, dims[a]);
    }
    return r;
}

void extractBrick(const void* region, const Box3& rb, size_t eb, const Vec3i& b, int B,
                  const Vec3i& dims, void* dst) {
    const int E = B + 2;
    const auto* src = static_cast<const char*>(region);
    auto* out = static_cast<char*>(dst);
    const int64_t rx = rb.extent(0), ry = rb.extent(1);
    // Per-axis source index (region-local) of each brick sample, with clamping.
    int64_t idx[3][1024];
    for (int a = 0; a < 3; ++a)
        for (int s = 0; s < E; ++s) {
            int64_t v = std::clamp<int64_t>(b[a] * B - 1 + s, 0, dims[a] - 1);
            BRICKRAY_CHECK(v >= rb.lo[a] && v < rb.hi[a]);
            idx[a][s] = v - rb.lo[a];
        }
    // Rows whose clamped x indices are consecutive (all but bricks at the x faces) are one
    // memcpy; the others gather element by element.
    const bool contiguous = idx[0][E - 1] - idx[0][0] == E - 1;
    for (int z = 0; z < E; ++z)
        for (int y = 0; y < E; ++y) {
            const char* row = src + (size_t(idx[2][z]) * ry + size_t(idx[1][y])) * rx * eb;
            char* o = out + (size_t(z) * E + y) * E * eb;
            if (contiguous) {
                std::memcpy(o, row + size_t(idx[0][0]) * eb, size_t(E) * eb);
            } else if (eb == 1) {
                for (int x = 0; x < E; ++x) o[x] = row[idx[0][x]];
            } else if (eb == 2) {
                for (int x = 0; x < E; ++x) std::memcpy(o + 2 * x, row + 2 * idx[0][x], 2);
            } else {
                for (int x = 0; x < E; ++x) std::memcpy(o + 4 * x, row + 4 * idx[0][x], 4);
            }
        }
}

void copyBrickToRegion(const void* brickData, const Vec3i& b, int B, size_t eb, const Box3& box,
                       void* region) {
    const int E = B + 2;
    Box3 in;
    for (int a = 0; a < 3; ++a) {
        in.lo[a] = b[a] * B;
        in.hi[a] = (b[a] + 1) * B;
    }
    Box3 r = in.intersect(box);
    if (r.empty()) return;
    const auto* src = static_cast<const char*>(brickData);
    auto* dst = static_cast<char*>(region);
    const size_t run = size_t(r.extent(0)) * eb;
    for (int64_t z = r.lo[2]; z < r.hi[2]; ++z)
        for (int64_t y = r.lo[1]; y < r.hi[1]; ++y) {
            size_t s = ((size_t(z - in.lo[2] + 1) * E + size_t(y - in.lo[1] + 1)) * E +
                        size_t(r.lo[0] - in.lo[0] + 1)) *
                       eb;
            size_t d =
                ((size_t(z - box.lo[2]) * box.extent(1) + size_t(y - box.lo[1])) * box.extent(0) +
                 size_t(r.lo[0] - box.lo[0])) *
                eb;
            std::memcpy(dst + d, src + s, run);
        }
}

void fillBrickInRegion(double value, DType dtype, const Vec3i& b, int B, const Box3& box,
                       void* region) {
    Box3 in;
    for (int a = 0; a < 3; ++a) {
        in.lo[a] = b[a] * B;
        in.hi[a] = (b[a] + 1) * B;
    }
    Box3 r = in.intersect(box);
    if (r.empty()) return;
    dispatchDType(dtype, [&](auto tag) {
        using T = decltype(tag);
        T v = T(value);
        T* dst = static_cast<T*>(region);
        for (int64_t z = r.lo[2]; z < r.hi[2]; ++z)
            for (int64_t y = r.lo[1]; y < r.hi[1]; ++y) {
                T* row = dst + (size_t(z - box.lo[2]) * box.extent(1) + size_t(y - box.lo[1])) *
                                   box.extent(0);
                std::fill(row + (r.lo[0] - box.lo[0]), row + (r.hi[0] - box.lo[0]), v);
            }
    });
}

void brickMinMax(DType t, const void* data, size_t n, double& minValue, double& maxValue) {
    dispatchDType(t, [&](auto tag) {
        using T = decltype(tag);
        const T* p = static_cast<const T*>(data);
        T a = p[0], b = p[0];
        for (size_t v = 1; v < n; ++v) {
            a = p[v] < a ? p[v] : a;
            b = p[v] > b ? p[v] : b;
        }
        minValue = double(a);
        maxValue = double(b);
    });
}

Box3 bricksOverlapping(const Box3& v, int B) {
    Box3 r;
    for (int a = 0; a < 3; ++a) {
        r.lo[a] = v.lo[a] / B;
        r.hi[a] = (v.hi[a] + B - 1) / B;
    }
    return r;
}

}  // namespace brickray
