#include "render/colormaps.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace brickray {

namespace {

using Mat3 = std::array<std::array<double, 3>, 3>;
using Vec3 = std::array<double, 3>;

constexpr double kPi = 3.14159265358979323846;

Vec3 mul(const Mat3& m, const Vec3& v) {
    return {m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2]};
}

Mat3 mul(const Mat3& a, const Mat3& b) {
    Mat3 r{};
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
            for (int k = 0; k < 3; ++k) r[i][j] += a[i][k] * b[k][j];
    return r;
}

Mat3 inverse(const Mat3& m) {
    const double det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) -
                       m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) +
                       m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    Mat3 r;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            // The cofactor of m[j][i], from the cyclic rows and columns.
            const int r0 = (j + 1) % 3, r1 = (j + 2) % 3, c0 = (i + 1) % 3, c1 = (i + 2) % 3;
            r[i][j] = (m[r0][c0] * m[r1][c1] - m[r0][c1] * m[r1][c0]) / det;
        }
    return r;
}

// CIECAM02's chromatic adaptation (CAT02) and Hunt-Pointer-Estevez cone matrices.
const Mat3 kCat02 = {
    {{0.7328, 0.4296, -0.1624}, {-0.7036, 1.6975, 0.0061}, {0.0030, 0.0136, 0.9834}}};
const Mat3 kHpe = {{{0.38971, 0.68898, -0.07868}, {-0.22981, 1.18340, 0.04641}, {0.0, 0.0, 1.0}}};
// XYZ (Y = 1) to linear sRGB, D65 (IEC 61966-2-1).
const Mat3 kXyzToSrgb = {
    {{3.2406, -1.5372, -0.4986}, {-0.9689, 1.8758, 0.0415}, {0.0557, -0.2040, 1.0570}}};

/// The constants of one set of viewing conditions (CIECAM02, average surround).
struct Cam02Constants {
    double c = 0.69, nc = 1.0, fl, n, z, nbb, aw;
    Vec3 dRgb;
};

/// Post-adaptation cone response compression.
double compress(double x, double fl) {
    const double t = std::pow(fl * std::abs(x) / 100.0, 0.42);
    return std::copysign(400.0 * t / (t + 27.13), x) + 0.1;
}

Cam02Constants constants(const Cam02Viewing& v) {
    Cam02Constants k;
    const double la = v.adaptingLuminance, f = 1.0;
    const double d = std::clamp(f * (1.0 - std::exp((-la - 42.0) / 92.0) / 3.6), 0.0, 1.0);
    const double k4 = std::pow(1.0 / (5.0 * la + 1.0), 4);
    k.fl = 0.2 * k4 * (5.0 * la) + 0.1 * (1.0 - k4) * (1.0 - k4) * std::cbrt(5.0 * la);
    k.n = v.backgroundY / v.whiteXyz[1];
    k.z = 1.48 + std::sqrt(k.n);
    k.nbb = 0.725 * std::pow(1.0 / k.n, 0.2);
    const Vec3 rgbW = mul(kCat02, v.whiteXyz);
    for (int i = 0; i < 3; ++i) k.dRgb[i] = d * v.whiteXyz[1] / rgbW[i] + 1.0 - d;
    Vec3 rgbWc;
    for (int i = 0; i < 3; ++i) rgbWc[i] = k.dRgb[i] * rgbW[i];
    const Vec3 rgbPw = mul(mul(kHpe, inverse(kCat02)), rgbWc);
    const Vec3 a = {compress(rgbPw[0], k.fl), compress(rgbPw[1], k.fl), compress(rgbPw[2], k.fl)};
    k.aw = (2.0 * a[0] + a[1] + a[2] / 20.0 - 0.305) * k.nbb;
    return k;
}

double srgbEncode(double linear) {
    return linear <= 0.0031308
               ? 12.92 * linear
               : std::copysign(1.055 * std::pow(std::abs(linear), 1 / 2.4), linear) - 0.055;
}

/// A map's published definition: Bézier control points in (a', b') and the J' range.
struct ColormapDefinition {
    const char* name;
    std::vector<double> ap, bp;
    double jMin, jMax;
};

const std::vector<ColormapDefinition>& definitions() {
    // The parameters the maps were made from (BIDS/colormap's option_a...option_d, CC0):
    // magma = A, inferno = B, plasma = C, viridis = D.
    static const std::vector<ColormapDefinition> kDefs = {
        {"viridis",
         {22.674387857633945, 11.221508276482126, -14.356589454756971, -47.18817758739222,
          -34.59001004812521, -6.0516291196352654},
         {-20.102530541012214, -33.08246073298429, -42.24476439790574, -5.595549738219887,
          42.5065445026178, 40.13395157135497},
         18.8671875,
         92.5},
        {"magma",
         {0.62912107182941668, 5.9459613496072166, 87.724028479236836, -4.6877192059483548},
         {-9.0711805555555429, -75.1519097222222, 44.097222222222229, 18.525752314814838},
         1.1436170212765937,
         98.21808510638297},
        {"inferno",
         {0.62912107182941668, 5.9459613496072166, 109.50795214009284, -21.828857638709152,
          -6.5743399496759416},
         {-9.0711805555555429, -75.1519097222222, 50.040035674319967, 52.94104954493605,
          24.552723501963708},
         1.1436170212765937,
         98.21808510638297},
        {"plasma",
         {-5.4895292543686764, 14.790571669586654, 82.5546687431056, 29.15531114139253,
          -4.1316769886951761, -13.002076438907238},
         {-35.948168839230306, -42.273376159885785, -28.845467523197698, 52.03426124197,
          36.832712600868973, 40.792291220556734},
         16.8314150305,
         95.0},
    };
    return kDefs;
}

/// The Bézier curve of control points (xs, ys) at t in [0, 1] (Bernstein form).
std::array<double, 2> bezier(const std::vector<double>& xs, const std::vector<double>& ys,
                             double t) {
    const int n = int(xs.size()) - 1;
    double x = 0, y = 0, binom = 1;
    for (int i = 0; i <= n; ++i) {
        const double w = binom * std::pow(t, i) * std::pow(1 - t, n - i);
        x += w * xs[size_t(i)];
        y += w * ys[size_t(i)];
        binom = binom * (n - i) / (i + 1);
    }
    return {x, y};
}

}  // namespace

Cam02Viewing colormapDesignViewing() {
    Cam02Viewing v;
    v.adaptingLuminance = 5.0 * 64.0 / kPi;
    return v;
}

std::array<double, 3> cam02UcsToSrgb(double jPrime, double aPrime, double bPrime,
                                     const Cam02Viewing& viewing) {
    const Cam02Constants k = constants(viewing);
    // CAM02-UCS (c1 = 0.007, c2 = 0.0228) back to lightness J, colourfulness M and hue h.
    const double c1 = 0.007, c2 = 0.0228;
    const double j = jPrime / (1.0 + 100.0 * c1 - c1 * jPrime);
    if (!(j > 0)) return {0, 0, 0};
    const double m = (std::exp(c2 * std::hypot(aPrime, bPrime)) - 1.0) / c2;
    const double h = std::atan2(bPrime, aPrime);
    // CIECAM02's inverse model: chroma, the achromatic response and the opponent dimensions.
    const double chroma = m / std::pow(k.fl, 0.25);
    const double t = std::pow(
        chroma / (std::sqrt(j / 100.0) * std::pow(1.64 - std::pow(0.29, k.n), 0.73)), 1 / 0.9);
    const double et = 0.25 * (std::cos(h + 2.0) + 3.8);
    const double achromatic = k.aw * std::pow(j / 100.0, 1.0 / (k.c * k.z));
    const double p2 = achromatic / k.nbb + 0.305, p3 = 21.0 / 20.0;
    double a = 0, b = 0;
    if (t > 0) {
        const double p1 = (50000.0 / 13.0) * k.nc * k.nbb * et / t;
        const double s = std::sin(h), c = std::cos(h);
        if (std::abs(s) >= std::abs(c)) {
            b = p2 * (2 + p3) * (460.0 / 1403) /
                (p1 / s + (2 + p3) * (220.0 / 1403) * (c / s) - 27.0 / 1403 + p3 * (6300.0 / 1403));
            a = b * c / s;
        } else {
            a = p2 * (2 + p3) * (460.0 / 1403) /
                (p1 / c + (2 + p3) * (220.0 / 1403) -
                 (27.0 / 1403 - p3 * (6300.0 / 1403)) * (s / c));
            b = a * s / c;
        }
    }
    const Vec3 rgbA = {(460 * p2 + 451 * a + 288 * b) / 1403, (460 * p2 - 891 * a - 261 * b) / 1403,
                       (460 * p2 - 220 * a - 6300 * b) / 1403};
    // Undo the compression, the HPE space and the chromatic adaptation.
    Vec3 rgbP;
    for (int i = 0; i < 3; ++i) {
        const double x = rgbA[i] - 0.1;
        rgbP[i] = std::copysign(
            100.0 / k.fl * std::pow(27.13 * std::abs(x) / (400.0 - std::abs(x)), 1 / 0.42), x);
    }
    static const Mat3 kCat02FromHpe = mul(kCat02, inverse(kHpe));
    static const Mat3 kXyzFromCat02 = inverse(kCat02);
    Vec3 rgbC = mul(kCat02FromHpe, rgbP);
    for (int i = 0; i < 3; ++i) rgbC[i] /= k.dRgb[i];
    Vec3 xyz = mul(kXyzFromCat02, rgbC);
    for (double& x : xyz) x /= 100.0;
    const Vec3 lin = mul(kXyzToSrgb, xyz);
    return {srgbEncode(lin[0]), srgbEncode(lin[1]), srgbEncode(lin[2])};
}

std::vector<std::string> perceptualColormapNames() {
    std::vector<std::string> names;
    for (const auto& d : definitions()) names.push_back(d.name);
    return names;
}

bool isPerceptualColormap(const std::string& name) {
    for (const auto& d : definitions())
        if (name == d.name) return true;
    return false;
}

std::vector<std::array<double, 3>> perceptualColormap(const std::string& name, int count) {
    const ColormapDefinition* def = nullptr;
    for (const auto& d : definitions())
        if (name == d.name) def = &d;
    if (!def) throw UsageError(fmt::format("colour map '{}': not a perceptual colour map", name));
    if (count < 2)
        throw UsageError(fmt::format("colour map '{}': {} colours (need >= 2)", name, count));
    // The curve's arc length over a fine grid of t, to place the colours evenly along it.
    constexpr int kGrid = 1000;
    std::vector<double> arc(kGrid, 0.0);
    auto prev = bezier(def->ap, def->bp, 0.0);
    for (int i = 1; i < kGrid; ++i) {
        const auto p = bezier(def->ap, def->bp, double(i) / (kGrid - 1));
        arc[size_t(i)] = arc[size_t(i - 1)] + std::hypot(p[0] - prev[0], p[1] - prev[1]);
        prev = p;
    }
    const Cam02Viewing viewing = colormapDesignViewing();
    std::vector<std::array<double, 3>> colours;
    for (int i = 0; i < count; ++i) {
        const double s = double(i) / (count - 1);
        // The t at normalised arc length s (linear between grid points).
        const double target = s * arc.back();
        const auto it = std::lower_bound(arc.begin(), arc.end(), target);
        double t = 1.0;
        if (it == arc.begin()) {
            t = 0.0;
        } else if (it != arc.end()) {
            const size_t hi = size_t(it - arc.begin());
            const double f = (target - arc[hi - 1]) / (arc[hi] - arc[hi - 1]);
            t = (double(hi - 1) + f) / (kGrid - 1);
        }
        const auto ab = bezier(def->ap, def->bp, t);
        const double jp = def->jMin + (def->jMax - def->jMin) * s;
        auto rgb = cam02UcsToSrgb(jp, ab[0], ab[1], viewing);
        for (double& c : rgb) c = std::clamp(c, 0.0, 1.0);
        colours.push_back(rgb);
    }
    return colours;
}

}  // namespace brickray
