#include "render/tf_formats.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/error.h"

namespace brickray {

namespace {

constexpr double kPi = 3.14159265358979323846;
/// Pieces per node interval where the colour space or the opacity curve is not linear.
constexpr int kPieces = 16;

using Rgb = std::array<double, 3>;

/// A scalar function of value as nodes (x, y), sorted by x; two nodes at one x make a step.
using Curve = std::vector<std::pair<double, double>>;

double lerp(double a, double b, double f) { return a + (b - a) * f; }

/// The limit from the left (right) at x of the piecewise-linear curve; constant past its ends.
double curveAt(const Curve& c, double x, bool fromRight) {
    if (x < c.front().first) return c.front().second;
    if (x > c.back().first) return c.back().second;
    if (!fromRight) {
        auto it = std::lower_bound(c.begin(), c.end(), x,
                                   [](const auto& p, double v) { return p.first < v; });
        if (it->first == x || it == c.begin()) return it->second;
        auto a = it - 1;
        return lerp(a->second, it->second, (x - a->first) / (it->first - a->first));
    }
    auto it = std::upper_bound(c.begin(), c.end(), x,
                               [](double v, const auto& p) { return v < p.first; });
    auto a = it - 1;  // the last node at or before x
    if (a->first == x || it == c.end()) return a->second;
    return lerp(a->second, it->second, (x - a->first) / (it->first - a->first));
}

/// Our points from colour channels and opacity given on their own nodes: the union of the
/// nodes, with a second point at a value where some channel steps.
std::vector<TfPoint> mergeCurves(const std::array<Curve, 4>& ch) {
    std::vector<double> xs;
    for (const Curve& c : ch)
        for (const auto& p : c) xs.push_back(p.first);
    std::sort(xs.begin(), xs.end());
    xs.erase(std::unique(xs.begin(), xs.end()), xs.end());
    std::vector<TfPoint> out;
    for (double x : xs) {
        double l[4], r[4];
        bool step = false;
        for (int i = 0; i < 4; ++i) {
            l[i] = curveAt(ch[size_t(i)], x, false);
            r[i] = curveAt(ch[size_t(i)], x, true);
            step = step || l[i] != r[i];
        }
        out.push_back({x, l[0], l[1], l[2], l[3]});
        if (step) out.push_back({x, r[0], r[1], r[2], r[3]});
    }
    return out;
}

// ---- Colour spaces (sRGB D65, as VTK's colour transfer function uses them) -----------------

double toLinear(double c) { return c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4); }
double toSrgb(double c) {
    c = c > 0.0031308 ? 1.055 * std::pow(c, 1 / 2.4) - 0.055 : 12.92 * c;
    return std::clamp(c, 0.0, 1.0);
}

constexpr double kWhite[3] = {0.9505, 1.0, 1.089};

Rgb rgbToLab(const Rgb& c) {
    const double r = toLinear(c[0]), g = toLinear(c[1]), b = toLinear(c[2]);
    const double xyz[3] = {0.4124 * r + 0.3576 * g + 0.1805 * b,
                           0.2126 * r + 0.7152 * g + 0.0722 * b,
                           0.0193 * r + 0.1192 * g + 0.9505 * b};
    double f[3];
    for (int i = 0; i < 3; ++i) {
        const double t = xyz[i] / kWhite[i];
        f[i] = t > 0.008856 ? std::cbrt(t) : 7.787 * t + 16.0 / 116.0;
    }
    return {116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])};
}

Rgb labToRgb(const Rgb& lab) {
    const double fy = (lab[0] + 16) / 116, f[3] = {lab[1] / 500 + fy, fy, fy - lab[2] / 200};
    double xyz[3];
    for (int i = 0; i < 3; ++i) {
        const double f3 = f[i] * f[i] * f[i];
        xyz[i] = kWhite[i] * (f3 > 0.008856 ? f3 : (f[i] - 16.0 / 116.0) / 7.787);
    }
    const double r = 3.2406 * xyz[0] - 1.5372 * xyz[1] - 0.4986 * xyz[2];
    const double g = -0.9689 * xyz[0] + 1.8758 * xyz[1] + 0.0415 * xyz[2];
    const double b = 0.0557 * xyz[0] - 0.2040 * xyz[1] + 1.0570 * xyz[2];
    return {toSrgb(r), toSrgb(g), toSrgb(b)};
}

Rgb labToMsh(const Rgb& lab) {
    const double m = std::sqrt(lab[0] * lab[0] + lab[1] * lab[1] + lab[2] * lab[2]);
    const double s = m > 0.001 ? std::acos(std::clamp(lab[0] / m, -1.0, 1.0)) : 0;
    const double h = s > 0.001 ? std::atan2(lab[2], lab[1]) : 0;
    return {m, s, h};
}

Rgb mshToLab(const Rgb& msh) {
    return {msh[0] * std::cos(msh[1]), msh[0] * std::sin(msh[1]) * std::cos(msh[2]),
            msh[0] * std::sin(msh[1]) * std::sin(msh[2])};
}

double angleDiff(double a, double b) {
    double d = std::fabs(a - b);
    while (d > 2 * kPi) d -= 2 * kPi;
    return d > kPi ? 2 * kPi - d : d;
}

/// Moreland's hue spin for the unsaturated end of a diverging segment.
double adjustHue(const Rgb& msh, double unsatM) {
    if (msh[0] >= unsatM - 0.1) return msh[2];
    const double spin =
        msh[1] * std::sqrt(unsatM * unsatM - msh[0] * msh[0]) / (msh[0] * std::sin(msh[1]));
    return msh[2] > -0.3 * kPi ? msh[2] + spin : msh[2] - spin;
}

/// Moreland's diverging interpolation (a white middle between distinct saturated hues).
Rgb diverging(const Rgb& c1, const Rgb& c2, double w) {
    Rgb m1 = labToMsh(rgbToLab(c1)), m2 = labToMsh(rgbToLab(c2));
    if (m1[1] > 0.05 && m2[1] > 0.05 && angleDiff(m1[2], m2[2]) > 0.33 * kPi) {
        const double mid = std::max({m1[0], m2[0], 88.0});
        if (w < 0.5) {
            m2 = {mid, 0, 0};
            w = 2 * w;
        } else {
            m1 = {mid, 0, 0};
            w = 2 * w - 1;
        }
    }
    if (m1[1] < 0.05 && m2[1] > 0.05)
        m1[2] = adjustHue(m2, m1[0]);
    else if (m2[1] < 0.05 && m1[1] > 0.05)
        m2[2] = adjustHue(m1, m2[0]);
    return labToRgb(
        mshToLab({lerp(m1[0], m2[0], w), lerp(m1[1], m2[1], w), lerp(m1[2], m2[2], w)}));
}

Rgb rgbToHsv(const Rgb& c) {
    const double mx = std::max({c[0], c[1], c[2]}), mn = std::min({c[0], c[1], c[2]});
    const double d = mx - mn;
    double h = 0;
    if (d > 0) {
        if (mx == c[0])
            h = (c[1] - c[2]) / d;
        else if (mx == c[1])
            h = 2 + (c[2] - c[0]) / d;
        else
            h = 4 + (c[0] - c[1]) / d;
        h /= 6;
        if (h < 0) h += 1;
    }
    return {h, mx > 0 ? d / mx : 0, mx};
}

/// HSV the short way round the hue circle (VTK's HSVWrap).
Rgb hsvBetween(const Rgb& c1, const Rgb& c2, double w) {
    Rgb a = rgbToHsv(c1), b = rgbToHsv(c2);
    if (b[0] - a[0] > 0.5)
        a[0] += 1;
    else if (a[0] - b[0] > 0.5)
        b[0] += 1;
    return hsvToRgb({lerp(a[0], b[0], w), lerp(a[1], b[1], w), lerp(a[2], b[2], w)});
}

/// vtkPiecewiseFunction between two nodes: the midpoint moves where the curve is halfway, the
/// sharpness goes from linear (0) through a Hermite curve to a step (1).
double piecewiseBetween(double v1, double v2, double x, double midpoint, double sharpness) {
    x = x < midpoint ? 0.5 * x / midpoint : 0.5 + 0.5 * (x - midpoint) / (1 - midpoint);
    if (sharpness > 0.99) return x < 0.5 ? v1 : v2;
    if (sharpness < 0.01) return lerp(v1, v2, x);
    if (x < 0.5)
        x = 0.5 * std::pow(x * 2, 1 + 10 * sharpness);
    else if (x > 0.5)
        x = 1 - 0.5 * std::pow((1 - x) * 2, 1 + 10 * sharpness);
    const double xx = x * x, xxx = xx * x;
    const double h1 = 2 * xxx - 3 * xx + 1, h2 = -2 * xxx + 3 * xx, h3 = xxx - 2 * xx + x,
                 h4 = xxx - xx;
    const double t = (1 - sharpness) * (v2 - v1);
    const double v = h1 * v1 + h2 * v2 + h3 * t + h4 * t;
    return std::clamp(v, std::min(v1, v2), std::max(v1, v2));
}

}  // namespace

std::array<double, 3> hsvToRgb(const std::array<double, 3>& hsv) {
    const double h = std::fmod(hsv[0] + 1, 1.0) * 6, s = hsv[1], v = hsv[2];
    const int i = int(h) % 6;
    const double f = h - std::floor(h);
    const double p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
    switch (i) {
        case 0:
            return {v, t, p};
        case 1:
            return {q, v, p};
        case 2:
            return {p, v, t};
        case 3:
            return {p, q, v};
        case 4:
            return {t, p, v};
        default:
            return {v, p, q};
    }
}

bool isParaViewPreset(const std::string& text) {
    nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
    if (j.is_discarded()) return false;
    return j.is_array() || (j.is_object() && j.contains("RGBPoints"));
}

TransferFunction parseParaViewPreset(const std::string& text, const std::string& source,
                                     const std::string& name) {
    auto bad = [&](const std::string& what) {
        return UsageError(fmt::format("ParaView preset '{}': {}", source, what));
    };
    nlohmann::json all = nlohmann::json::parse(text, nullptr, false);
    if (all.is_discarded()) throw bad("not JSON");
    if (all.is_object()) all = nlohmann::json::array({all});
    if (!all.is_array() || all.empty()) throw bad("expected an array of presets");
    const nlohmann::json* pick = nullptr;
    for (const auto& p : all)
        if (p.is_object() && (name.empty() || p.value("Name", "") == name)) {
            pick = &p;
            break;
        }
    if (!pick) {
        std::string names;
        for (const auto& p : all)
            if (p.is_object() && p.contains("Name"))
                names += (names.empty() ? "" : ", ") + p.value("Name", "");
        throw bad(name.empty() ? "no preset object in the array"
                               : fmt::format("no preset named '{}' (presets: {})", name, names));
    }
    const nlohmann::json& p = *pick;
    if (!p.contains("RGBPoints")) {
        if (p.contains("IndexedColors"))
            throw bad(
                "an indexed (categorical) colour map is a label table, not a transfer "
                "function; give the label volume a label list");
        throw bad("no \"RGBPoints\" [x, r, g, b, ...]");
    }
    auto numbers = [&](const char* key, size_t group) {
        const nlohmann::json& a = p[key];
        if (!a.is_array() || a.empty() || a.size() % group != 0)
            throw bad(fmt::format("\"{}\" must be a non-empty array of groups of {} numbers", key,
                                  group));
        std::vector<double> v;
        for (const auto& x : a) {
            if (!x.is_number() || !std::isfinite(x.get<double>()))
                throw bad(fmt::format("\"{}\" holds a value that is not a finite number", key));
            v.push_back(x.get<double>());
        }
        for (size_t i = group; i < v.size(); i += group)
            if (v[i] < v[i - group])
                throw bad(fmt::format("\"{}\": the values must not decrease", key));
        return v;
    };
    const std::vector<double> rgb = numbers("RGBPoints", 4);
    for (size_t i = 0; i < rgb.size(); i += 4)
        for (size_t c = 1; c < 4; ++c)
            if (!(rgb[i + c] >= 0 && rgb[i + c] <= 1)) throw bad("colours must lie in [0, 1]");
    const std::string space = p.value("ColorSpace", "RGB");
    static const std::vector<std::string> kSpaces = {"RGB",       "HSV",  "Lab",
                                                     "Diverging", "Step", "Lab/CIEDE2000"};
    if (std::find(kSpaces.begin(), kSpaces.end(), space) == kSpaces.end())
        throw bad(fmt::format(
            "colour space '{}' is not one of RGB, HSV, Lab, Lab/CIEDE2000, Diverging, Step",
            space));

    std::array<Curve, 4> ch;
    const size_t nc = rgb.size() / 4;
    for (size_t i = 0; i < nc; ++i) {
        const double x = rgb[4 * i];
        const Rgb c = {rgb[4 * i + 1], rgb[4 * i + 2], rgb[4 * i + 3]};
        if (i > 0 && space != "RGB") {
            const double x0 = rgb[4 * (i - 1)];
            const Rgb c0 = {rgb[4 * (i - 1) + 1], rgb[4 * (i - 1) + 2], rgb[4 * (i - 1) + 3]};
            if (space == "Step") {
                for (int k = 0; k < 3; ++k) ch[size_t(k)].push_back({x, c0[size_t(k)]});
            } else if (x > x0) {
                for (int s = 1; s < kPieces; ++s) {
                    const double w = double(s) / kPieces;
                    const Rgb m =
                        space == "HSV" ? hsvBetween(c0, c, w)
                        : space == "Diverging"
                            ? diverging(c0, c, w)
                            : [&] {
                                  const Rgb a = rgbToLab(c0), b = rgbToLab(c);
                                  return labToRgb({lerp(a[0], b[0], w), lerp(a[1], b[1], w),
                                                   lerp(a[2], b[2], w)});
                              }();
                    for (int k = 0; k < 3; ++k)
                        ch[size_t(k)].push_back({lerp(x0, x, w), m[size_t(k)]});
                }
            }
        }
        for (int k = 0; k < 3; ++k) ch[size_t(k)].push_back({x, c[size_t(k)]});
    }
    if (p.contains("Points")) {
        const std::vector<double> o = numbers("Points", 4);
        const size_t no = o.size() / 4;
        for (size_t i = 0; i < no; ++i) {
            const double x = o[4 * i], a = o[4 * i + 1];
            if (!(a >= 0 && a <= 1)) throw bad("opacities must lie in [0, 1]");
            const double mid = o[4 * i + 2], sharp = o[4 * i + 3];
            if (!(mid > 0 && mid < 1) || !(sharp >= 0 && sharp <= 1))
                throw bad("opacity midpoints must lie in (0, 1) and sharpness in [0, 1]");
            if (i > 0) {
                const double x0 = o[4 * (i - 1)], a0 = o[4 * (i - 1) + 1];
                const double m0 = o[4 * (i - 1) + 2], s0 = o[4 * (i - 1) + 3];
                const bool linear = std::fabs(m0 - 0.5) < 1e-9 && s0 < 0.01;
                if (!linear && x > x0) {
                    if (s0 > 0.99) {
                        // A step at the midpoint.
                        const double xm = lerp(x0, x, m0);
                        ch[3].push_back({xm, a0});
                        ch[3].push_back({xm, a});
                    } else {
                        for (int s = 1; s < kPieces; ++s) {
                            const double w = double(s) / kPieces;
                            ch[3].push_back({lerp(x0, x, w), piecewiseBetween(a0, a, w, m0, s0)});
                        }
                    }
                }
            }
            ch[3].push_back({x, a});
        }
    } else {
        ch[3] = {{rgb.front(), 0.0}, {rgb[4 * (nc - 1)], 1.0}};  // ParaView's default ramp
    }

    TransferFunction tf;
    tf.name = p.value("Name", source);
    tf.points = mergeCurves(ch);
    if (p.contains("brickray")) {
        // Our own export: the distance the opacities are for, and the gradient ramp.
        const nlohmann::json& b = p["brickray"];
        nlohmann::json native = {{"points", nlohmann::json::array({{0, 0, 0, 0, 0}})}};
        if (b.contains("distance_mm")) native["distance_mm"] = b["distance_mm"];
        if (b.contains("gradient")) native["gradient"] = b["gradient"];
        const TransferFunction extra = parseTransferFunction(native.dump(), source);
        tf.distanceMm = extra.distanceMm;
        tf.gradient = extra.gradient;
        if (b.contains("name") && b["name"].is_string()) tf.name = b["name"].get<std::string>();
    }
    return tf;
}

std::string transferFunctionToParaView(const TransferFunction& tf) {
    nlohmann::json p;
    p["Name"] = tf.name.empty() ? "brickray" : tf.name;
    p["Creator"] = "brickray";
    p["ColorSpace"] = "RGB";
    p["RGBPoints"] = nlohmann::json::array();
    p["Points"] = nlohmann::json::array();
    for (const TfPoint& q : tf.points) {
        for (double v : {q.value, q.r, q.g, q.b}) p["RGBPoints"].push_back(v);
        for (double v : {q.value, q.a, 0.5, 0.0}) p["Points"].push_back(v);
    }
    p["brickray"] = {{"distance_mm", tf.distanceMm}, {"name", tf.name}};
    if (!tf.gradient.empty()) p["brickray"]["gradient"] = tf.gradient;
    return nlohmann::json::array({p}).dump(1);
}

TransferFunction parseSlicerVolumeProperty(const std::string& text, const std::string& source) {
    std::vector<std::vector<double>> lines;
    std::vector<int> lineNos;
    std::istringstream in(text);
    std::string line;
    int lineNo = 0;
    while (std::getline(in, line)) {
        ++lineNo;
        std::istringstream ls(line);
        std::vector<double> v;
        std::string tok;
        while (ls >> tok) {
            char* end = nullptr;
            const double x = std::strtod(tok.c_str(), &end);
            if (*end != 0 || !std::isfinite(x))
                throw UsageError(
                    fmt::format("Slicer volume property '{}' line {}: '{}' is not a "
                                "number",
                                source, lineNo, tok));
            v.push_back(x);
        }
        if (v.empty()) continue;
        lines.push_back(std::move(v));
        lineNos.push_back(lineNo);
    }
    if (lines.size() != 9)
        throw UsageError(fmt::format(
            "Slicer volume property '{}': expected 9 lines (interpolation, shading, diffuse, "
            "ambient, specular, power, scalar opacity, gradient opacity, colour), found {}",
            source, lines.size()));
    auto function = [&](size_t i, size_t group, const char* what) {
        const std::vector<double>& v = lines[i];
        const size_t n = v.empty() ? 0 : size_t(std::max(0.0, v[0]));
        if (v[0] != double(n) || n != v.size() - 1 || n == 0 || n % group != 0)
            throw UsageError(fmt::format(
                "Slicer volume property '{}' line {}: the {} function must be a count followed "
                "by that many numbers, in groups of {}",
                source, lineNos[i], what, group));
        std::vector<double> out(v.begin() + 1, v.end());
        for (size_t k = group; k < out.size(); k += group)
            if (out[k] < out[k - group])
                throw UsageError(fmt::format(
                    "Slicer volume property '{}' line {}: the {} function's values decrease",
                    source, lineNos[i], what));
        for (size_t k = 0; k < out.size(); k += group)
            for (size_t c = 1; c < group; ++c)
                if (!(out[k + c] >= 0 && out[k + c] <= 1))
                    throw UsageError(fmt::format(
                        "Slicer volume property '{}' line {}: {} entries must lie in [0, 1]",
                        source, lineNos[i], what));
        return out;
    };
    const std::vector<double> op = function(6, 2, "scalar opacity");
    const std::vector<double> grad = function(7, 2, "gradient opacity");
    const std::vector<double> col = function(8, 4, "colour");
    std::array<Curve, 4> ch;
    for (size_t k = 0; k < col.size(); k += 4)
        for (size_t c = 0; c < 3; ++c) ch[c].push_back({col[k], col[k + 1 + c]});
    for (size_t k = 0; k < op.size(); k += 2) ch[3].push_back({op[k], op[k + 1]});
    TransferFunction tf;
    tf.name = source;
    tf.points = mergeCurves(ch);
    bool allOne = true;
    for (size_t k = 0; k < grad.size(); k += 2) allOne = allOne && grad[k + 1] == 1;
    if (!allOne)
        for (size_t k = 0; k < grad.size(); k += 2)
            tf.gradient.push_back({std::max(0.0, grad[k]), grad[k + 1]});
    return tf;
}

}  // namespace brickray
