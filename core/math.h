#pragma once
/// Small double-precision math every layer uses: 3-vectors, half-open integer boxes, row-major
/// 4x4 affines. Which space a value is in (voxel, brick, world) is said by its name.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>

namespace brickray {

using Vec3i = std::array<int64_t, 3>;
using Vec3d = std::array<double, 3>;

inline Vec3d add(const Vec3d& a, const Vec3d& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
inline Vec3d sub(const Vec3d& a, const Vec3d& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
inline Vec3d scale(const Vec3d& a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }
inline double dot(const Vec3d& a, const Vec3d& b) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
inline double norm(const Vec3d& a) { return std::sqrt(dot(a, a)); }
inline Vec3d cross(const Vec3d& a, const Vec3d& b) {
    return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

/// Half-open integer box [lo, hi) in some voxel or brick space.
struct Box3 {
    Vec3i lo{0, 0, 0};
    Vec3i hi{0, 0, 0};

    int64_t extent(int axis) const { return hi[axis] - lo[axis]; }
    bool empty() const { return hi[0] <= lo[0] || hi[1] <= lo[1] || hi[2] <= lo[2]; }
    uint64_t count() const {
        return empty() ? 0 : uint64_t(extent(0)) * uint64_t(extent(1)) * uint64_t(extent(2));
    }
    bool contains(const Box3& o) const {
        for (int a = 0; a < 3; ++a)
            if (o.lo[a] < lo[a] || o.hi[a] > hi[a]) return false;
        return true;
    }
    Box3 intersect(const Box3& o) const {
        Box3 r;
        for (int a = 0; a < 3; ++a) {
            r.lo[a] = std::max(lo[a], o.lo[a]);
            r.hi[a] = std::min(hi[a], o.hi[a]);
        }
        return r;
    }
    bool operator==(const Box3&) const = default;
};

/// Row-major 4x4 matrix; used for voxel(level 0) -> world (mm) affines.
struct Mat4 {
    std::array<double, 16> m{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    double& operator()(int r, int c) { return m[r * 4 + c]; }
    double operator()(int r, int c) const { return m[r * 4 + c]; }
    Mat4 operator*(const Mat4& o) const;
    bool operator==(const Mat4&) const = default;
    Vec3d transformPoint(const Vec3d& p) const;
    static Mat4 scale(double sx, double sy, double sz);
    static Mat4 translate(double tx, double ty, double tz);
    /// Inverse of an affine [A t; 0 1] (= [A^-1, -A^-1 t]); throws Error when A is singular.
    Mat4 inverseAffine() const;
};

}  // namespace brickray
