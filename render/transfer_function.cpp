#include "render/transfer_function.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>

#include "core/error.h"
#include "render/colormaps.h"
#include "render/tf_formats.h"

namespace brickray {

namespace {

double lerp(double a, double b, double f) { return a + (b - a) * f; }

double clamp01(double x) { return std::min(1.0, std::max(0.0, x)); }

/// The single-colour presets (channels of fluorescence microscopy and the like).
std::optional<std::array<double, 3>> channelColour(const std::string& name) {
    static const std::map<std::string, std::array<double, 3>> kColours = {
        {"green", {0, 1, 0}},  {"magenta", {1, 0, 1}}, {"cyan", {0, 1, 1}},
        {"yellow", {1, 1, 0}}, {"red", {1, 0, 0}},     {"blue", {0.2, 0.4, 1}}};
    auto it = kColours.find(name);
    if (it == kColours.end()) return std::nullopt;
    return it->second;
}

}  // namespace

std::string channelPreset(int64_t channel, const std::string& name) {
    if (name == "red" || name == "green" || name == "blue") return name;
    if (name == "alpha") return "grey";
    static const char* kOrder[] = {"green", "magenta", "cyan", "yellow", "red", "blue"};
    return kOrder[size_t(channel % 6)];
}

Rgba TransferFunction::eval(double v) const {
    const TfPoint& f = points.front();
    const TfPoint& l = points.back();
    if (v <= f.value) return {f.r, f.g, f.b, f.a};
    if (v >= l.value) return {l.r, l.g, l.b, l.a};
    auto it = std::upper_bound(points.begin(), points.end(), v,
                               [](double x, const TfPoint& p) { return x < p.value; });
    const TfPoint& b = *it;
    const TfPoint& a = *(it - 1);
    double t = b.value > a.value ? (v - a.value) / (b.value - a.value) : 1.0;
    return {lerp(a.r, b.r, t), lerp(a.g, b.g, t), lerp(a.b, b.b, t), lerp(a.a, b.a, t)};
}

double TransferFunction::gradientFactor(double m) const {
    if (gradient.empty()) return 1;
    if (m <= gradient.front()[0]) return gradient.front()[1];
    if (m >= gradient.back()[0]) return gradient.back()[1];
    for (size_t i = 1; i < gradient.size(); ++i)
        if (m < gradient[i][0]) {
            const auto& a = gradient[i - 1];
            const auto& b = gradient[i];
            return lerp(a[1], b[1], (m - a[0]) / (b[0] - a[0]));
        }
    return gradient.back()[1];
}

double TransferFunction::maxAlpha(double lo, double hi) const {
    // Piecewise linear: the maximum is at an end of the interval or at a control point in it.
    double m = std::max(eval(lo)[3], eval(hi)[3]);
    for (const TfPoint& p : points)
        if (p.value > lo && p.value < hi) m = std::max(m, p.a);
    return m;
}

TransferFunction parseTransferFunction(const std::string& text, const std::string& source) {
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(text);
    } catch (const std::exception& e) {
        throw UsageError(fmt::format("transfer function '{}': not JSON: {}", source, e.what()));
    }
    auto bad = [&](const std::string& what) {
        return UsageError(fmt::format("transfer function '{}': {}", source, what));
    };
    if (!j.is_object() || !j.contains("points") || !j["points"].is_array())
        throw bad("expected an object with a \"points\" array of [value, r, g, b, a]");
    TransferFunction tf;
    tf.name = source;
    if (j.contains("distance_mm")) {
        if (!j["distance_mm"].is_number() || !(j["distance_mm"].get<double>() > 0))
            throw bad("\"distance_mm\" must be a positive number");
        tf.distanceMm = j["distance_mm"].get<double>();
    }
    for (const auto& p : j["points"]) {
        if (!p.is_array() || p.size() != 5) throw bad("each point must be [value, r, g, b, a]");
        for (const auto& x : p)
            if (!x.is_number()) throw bad("point entries must be numbers");
        TfPoint q{p[0].get<double>(), p[1].get<double>(), p[2].get<double>(), p[3].get<double>(),
                  p[4].get<double>()};
        if (!std::isfinite(q.value)) throw bad("point values must be finite");
        for (double c : {q.r, q.g, q.b, q.a})
            if (!(c >= 0 && c <= 1)) throw bad("colours and alpha must lie in [0, 1]");
        tf.points.push_back(q);
    }
    if (tf.points.empty()) throw bad("\"points\" is empty");
    std::stable_sort(tf.points.begin(), tf.points.end(),
                     [](const TfPoint& a, const TfPoint& b) { return a.value < b.value; });
    if (j.contains("gradient")) {
        if (!j["gradient"].is_array()) throw bad("\"gradient\" must be [[magnitude, factor], ...]");
        for (const auto& g : j["gradient"]) {
            if (!g.is_array() || g.size() != 2 || !g[0].is_number() || !g[1].is_number())
                throw bad("each gradient entry must be [magnitude, factor]");
            double m = g[0].get<double>(), f = g[1].get<double>();
            if (!(m >= 0) || !(f >= 0 && f <= 1))
                throw bad("gradient magnitudes must be >= 0 and factors in [0, 1]");
            tf.gradient.push_back({m, f});
        }
        std::sort(tf.gradient.begin(), tf.gradient.end());
    }
    return tf;
}

std::vector<std::string> transferFunctionPresets() {
    std::vector<std::string> names = {"ct-bone",   "ct-soft", "ct-vessels", "mri",
                                      "mri-brain", "grey",    "hot",        "cool-warm"};
    for (const auto& n : perceptualColormapNames()) names.push_back(n);
    for (const char* n : {"green", "magenta", "cyan", "yellow", "red", "blue"}) names.push_back(n);
    return names;
}

double histogramPercentile(const StoreMeta& m, double fraction, bool excludeBackground) {
    const Histogram& h = m.histogram;
    auto toData = [&](double s) { return s * m.valueScale + m.valueOffset; };
    if (h.counts.empty() || !(h.hi > h.lo)) return toData(m.valueMax);
    const int n = int(h.counts.size());
    const double width = (h.hi - h.lo) / n;
    int bgBin = -1;
    if (excludeBackground && m.background >= h.lo && m.background <= h.hi)
        bgBin = std::min(n - 1, int((m.background - h.lo) / width));
    uint64_t total = 0;
    for (int i = 0; i < n; ++i)
        if (i != bgBin) total += h.counts[size_t(i)];
    if (total == 0) return toData(h.hi);
    const double target = fraction * double(total);
    double acc = 0;
    for (int i = 0; i < n; ++i) {
        if (i == bgBin) continue;
        double c = double(h.counts[size_t(i)]);
        if (acc + c >= target && c > 0)
            return toData(h.lo + width * (i + clamp01((target - acc) / c)));
        acc += c;
    }
    return toData(h.hi);
}

TransferFunction loadTransferFunction(const std::string& name, const StoreMeta& meta) {
    TransferFunction tf;
    tf.name = name;
    auto pct = [&](double f) { return histogramPercentile(meta, f, true); };
    if (name == "ct-bone") {
        tf.points = {{150, 0.9, 0.7, 0.5, 0},
                     {300, 0.95, 0.85, 0.7, 0.3},
                     {700, 1, 0.97, 0.9, 0.9},
                     {3000, 1, 1, 1, 1}};
    } else if (name == "ct-soft") {
        tf.points = {{-300, 0.8, 0.4, 0.3, 0},
                     {-50, 0.85, 0.55, 0.45, 0.05},
                     {80, 0.9, 0.6, 0.5, 0.15},
                     {300, 0.95, 0.9, 0.8, 0.6},
                     {1200, 1, 1, 1, 0.95}};
    } else if (name == "ct-vessels") {
        tf.points = {{120, 0.8, 0.1, 0.1, 0}, {250, 0.9, 0.2, 0.15, 0.5}, {500, 1, 0.9, 0.8, 0.9}};
    } else if (name == "mri" || name == "mri-brain") {
        // Ramps placed by the intensity distribution of the non-background voxels.
        const double a = pct(name == "mri" ? 0.35 : 0.55), b = pct(0.9), c = pct(0.995);
        const double lo = std::min(a, b - 1e-6), hi = std::max(c, b + 1e-6);
        tf.points = {{lo, 0.75, 0.45, 0.35, 0},
                     {b, 0.95, 0.8, 0.7, name == "mri" ? 0.08 : 0.15},
                     {hi, 1, 1, 0.95, 0.6}};
    } else if (name == "grey" || name == "hot") {
        const double lo = histogramPercentile(meta, 0.0, true), hi = pct(0.995);
        const double h2 = std::max(hi, lo + 1e-6);
        if (name == "grey")
            tf.points = {{lo, 0, 0, 0, 0}, {h2, 1, 1, 1, 1}};
        else
            tf.points = {{lo, 0, 0, 0, 0},
                         {lo + (h2 - lo) / 3, 0.9, 0.1, 0, 0.33},
                         {lo + 2 * (h2 - lo) / 3, 1, 0.8, 0, 0.66},
                         {h2, 1, 1, 1, 1}};
    } else if (name == "cool-warm") {
        // Moreland's diverging map (2009): its two end colours, interpolated in Msh.
        const double lo = histogramPercentile(meta, 0.0, true), hi = pct(0.995);
        const double h2 = std::max(hi, lo + 1e-6);
        const std::string pv = fmt::format(
            R"({{"ColorSpace": "Diverging", "RGBPoints": [{}, 0.230, 0.299, 0.754, {}, 0.706,
            0.016, 0.150], "Points": [{}, 0, 0.5, 0, {}, 1, 0.5, 0]}})",
            lo, h2, lo, h2);
        tf = parseParaViewPreset(pv, name);
        tf.name = name;
    } else if (isPerceptualColormap(name)) {
        // The map's 256 colours over the range grey spans, with grey's opacity ramp.
        const double lo = histogramPercentile(meta, 0.0, true);
        const double hi = std::max(pct(0.995), lo + 1e-6);
        const auto colours = perceptualColormap(name, 256);
        for (size_t i = 0; i < colours.size(); ++i) {
            const double f = double(i) / double(colours.size() - 1);
            tf.points.push_back({lerp(lo, hi, f), colours[i][0], colours[i][1], colours[i][2], f});
        }
    } else if (const auto c = channelColour(name)) {
        // One colour, its opacity rising from 0 to 1 over the upper three quarters of the
        // foreground (like grey: MIP shows the channel at full brightness).
        const double lo = pct(0.25), hi = std::max(pct(0.995), lo + 1e-6);
        tf.points = {{lo, (*c)[0], (*c)[1], (*c)[2], 0}, {hi, (*c)[0], (*c)[1], (*c)[2], 1}};
    } else {
        // A file: ours, a ParaView preset (FILE#NAME picks one of several) or a Slicer .vp.
        std::string path = name, preset;
        std::ifstream in(path);
        if (!in && name.find('#') != std::string::npos) {
            path = name.substr(0, name.rfind('#'));
            preset = name.substr(name.rfind('#') + 1);
            in.open(path);
        }
        if (!in) {
            std::string list;
            for (const auto& p : transferFunctionPresets()) list += (list.empty() ? "" : ", ") + p;
            throw UsageError(fmt::format(
                "transfer function '{}': no such file and not a preset ({})", name, list));
        }
        std::stringstream ss;
        ss << in.rdbuf();
        const std::string text = ss.str();
        if (path.size() > 3 && path.compare(path.size() - 3, 3, ".vp") == 0)
            return parseSlicerVolumeProperty(text, path);
        if (!preset.empty() || isParaViewPreset(text))
            return parseParaViewPreset(text, path, preset);
        return parseTransferFunction(text, name);
    }
    return tf;
}

std::string transferFunctionToJson(const TransferFunction& tf) {
    nlohmann::json j;
    j["distance_mm"] = tf.distanceMm;
    j["points"] = nlohmann::json::array();
    for (const auto& p : tf.points) j["points"].push_back({p.value, p.r, p.g, p.b, p.a});
    if (!tf.gradient.empty()) j["gradient"] = tf.gradient;
    return j.dump(1);
}

Rgba preintegrate(const TransferFunction& tf, double sf, double sb, double lengthMm, int steps) {
    // Front-to-back over `steps` sub-slabs of the linear value ramp (midpoint values), each
    // with its alpha corrected to the sub-slab length: converges to the segment integral.
    double C[3] = {0, 0, 0}, A = 0;
    const double ratio = lengthMm / steps / tf.distanceMm;
    for (int i = 0; i < steps; ++i) {
        const double v = sf + (sb - sf) * (i + 0.5) / steps;
        const Rgba k = tf.eval(v);
        const double a = k[3] >= 1 ? 1 : 1 - std::pow(1 - k[3], ratio);
        for (int c = 0; c < 3; ++c) C[c] += (1 - A) * k[size_t(c)] * a;
        A += (1 - A) * a;
    }
    return {C[0], C[1], C[2], A};
}

ExtremumClamp extremumClamp(const TfTables& t, bool grey, double wlo, double whi) {
    const double inf = std::numeric_limits<double>::infinity();
    if (!grey)
        return {t.flatBelow, t.flatAbove, t.clearBelow ? t.flatBelow : -inf,
                t.clearAbove ? t.flatAbove : inf};
    // Grey = clamp((v - wlo) / (whi - wlo), 0, 1): 0 (transparent) on wlo's side.
    const double hair = 1e-6 * std::abs(whi - wlo);
    const double lo = std::min(wlo, whi) - hair, hi = std::max(wlo, whi) + hair;
    return {lo, hi, whi > wlo ? lo : -inf, whi > wlo ? inf : hi};
}

uint32_t appendVisibleCounts(std::vector<std::array<float, 4>>& tables, size_t first,
                             uint32_t entries) {
    if (first + entries > tables.size())
        throw Error("appendVisibleCounts: the entries lie past the tables' end");
    const uint32_t at = uint32_t(tables.size());
    float count = 0;
    for (uint32_t i = 0; i <= entries; ++i) {
        tables.push_back({count, 0, 0, 0});
        if (i < entries && tables[first + i][3] > 0) ++count;
    }
    return at;
}

TfTables buildTfTables(const TransferFunction& tf, const StoreMeta& meta, bool preintegrated,
                       bool twoD, uint32_t entries, uint32_t preintEntries, uint32_t gradEntries,
                       double preintLengthMm) {
    TfTables t;
    if (!(meta.valueScale != 0)) throw Error("store value scale is zero");
    auto toStored = [&](double v) { return (v - meta.valueOffset) / meta.valueScale; };
    auto toData = [&](double s) { return s * meta.valueScale + meta.valueOffset; };
    double a = toStored(tf.lo()), b = toStored(tf.hi());
    if (a > b) std::swap(a, b);
    if (preintegrated) {
        double lo = meta.histogram.lo, hi = meta.histogram.hi;  // stored units, finite data
        if (lo > hi) std::swap(lo, hi);
        if (std::isfinite(lo) && std::isfinite(hi)) a = std::min(a, lo), b = std::max(b, hi);
    }
    if (!(b > a)) {
        a -= 0.5;
        b += 0.5;
    }
    t.storedLo = a;
    t.storedHi = b;
    t.entries = std::max<uint32_t>(entries, 2);
    auto valueAt = [&](uint32_t i, uint32_t n) { return toData(a + (b - a) * i / (n - 1)); };
    t.data.reserve(t.entries);
    for (uint32_t i = 0; i < t.entries; ++i) {
        Rgba k = tf.eval(valueAt(i, t.entries));
        t.data.push_back({float(k[0]), float(k[1]), float(k[2]), float(k[3])});
    }
    {
        // Past entry j (before entry i) every lookup mixes equal entries: the first index of
        // the flat tail and the last of the flat head, half an entry inside.
        const uint32_t n = t.entries;
        uint32_t j = n - 1, i = 0;
        while (j > 0 && t.data[j - 1] == t.data[n - 1]) --j;
        while (i + 1 < n && t.data[i + 1] == t.data[0]) ++i;
        t.flatAbove = a + (b - a) * (double(j) + 0.5) / (n - 1);
        t.flatBelow = a + (b - a) * (double(i) - 0.5) / (n - 1);
        t.clearBelow = t.data[0][3] <= 0;
        t.clearAbove = t.data[n - 1][3] <= 0;
    }
    if (preintegrated) {
        t.preintEntries = std::max<uint32_t>(preintEntries, 2);
        t.preintLengthMm = preintLengthMm > 0 ? preintLengthMm : tf.distanceMm;
        for (uint32_t j = 0; j < t.preintEntries; ++j)        // back value
            for (uint32_t i = 0; i < t.preintEntries; ++i) {  // front value
                Rgba k = preintegrate(tf, valueAt(i, t.preintEntries), valueAt(j, t.preintEntries),
                                      t.preintLengthMm, 64);
                t.data.push_back({float(k[0]), float(k[1]), float(k[2]), float(k[3])});
            }
    }
    if (twoD) {
        t.gradEntries = std::max<uint32_t>(gradEntries, 2);
        double gmax = tf.gradient.empty() ? 1.0 : tf.gradient.back()[0];
        if (!(gmax > 0)) gmax = 1;
        t.gradHi = gmax / std::abs(meta.valueScale);  // stored units per mm
        for (uint32_t j = 0; j < t.gradEntries; ++j) {
            double f = tf.gradientFactor(gmax * j / (t.gradEntries - 1));
            for (uint32_t i = 0; i < t.entries; ++i) {
                auto k = t.data[i];
                t.data.push_back({k[0], k[1], k[2], float(k[3] * f)});
            }
        }
    }
    return t;
}

}  // namespace brickray
