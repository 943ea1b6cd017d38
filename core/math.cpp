#include "core/math.h"

#include "core/error.h"

namespace brickray {

Mat4 Mat4::operator*(const Mat4& o) const {
    Mat4 r;
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) {
            double s = 0;
            for (int k = 0; k < 4; ++k) s += (*this)(i, k) * o(k, j);
            r(i, j) = s;
        }
    return r;
}

Vec3d Mat4::transformPoint(const Vec3d& p) const {
    Vec3d r;
    for (int i = 0; i < 3; ++i)
        r[i] = (*this)(i, 0) * p[0] + (*this)(i, 1) * p[1] + (*this)(i, 2) * p[2] + (*this)(i, 3);
    return r;
}

Mat4 Mat4::scale(double sx, double sy, double sz) {
    Mat4 r;
    r(0, 0) = sx;
    r(1, 1) = sy;
    r(2, 2) = sz;
    return r;
}

Mat4 Mat4::translate(double tx, double ty, double tz) {
    Mat4 r;
    r(0, 3) = tx;
    r(1, 3) = ty;
    r(2, 3) = tz;
    return r;
}

Mat4 Mat4::inverseAffine() const {
    const Mat4& m = *this;
    const double a = m(0, 0), b = m(0, 1), c = m(0, 2), d = m(1, 0), e = m(1, 1), f = m(1, 2),
                 g = m(2, 0), h = m(2, 1), i = m(2, 2);
    const double det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g);
    if (std::abs(det) < 1e-300) throw Error("volume affine is singular");
    Mat4 r;
    r(0, 0) = (e * i - f * h) / det;
    r(0, 1) = (c * h - b * i) / det;
    r(0, 2) = (b * f - c * e) / det;
    r(1, 0) = (f * g - d * i) / det;
    r(1, 1) = (a * i - c * g) / det;
    r(1, 2) = (c * d - a * f) / det;
    r(2, 0) = (d * h - e * g) / det;
    r(2, 1) = (b * g - a * h) / det;
    r(2, 2) = (a * e - b * d) / det;
    for (int row = 0; row < 3; ++row)
        r(row, 3) = -(r(row, 0) * m(0, 3) + r(row, 1) * m(1, 3) + r(row, 2) * m(2, 3));
    return r;
}

}  // namespace brickray
