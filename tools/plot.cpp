#include "tools/plot.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <map>

#include "fmt/format.h"
#include "render/image_io.h"

namespace brickray::cli {

namespace {

// 3x5 glyphs, rows top to bottom, 3 bits each (bit 2 = left column).
const std::map<char, std::array<int, 5>>& font() {
    static const std::map<char, std::array<int, 5>> f = {
        {'0', {7, 5, 5, 5, 7}}, {'1', {2, 6, 2, 2, 7}}, {'2', {7, 1, 7, 4, 7}},
        {'3', {7, 1, 7, 1, 7}}, {'4', {5, 5, 7, 1, 1}}, {'5', {7, 4, 7, 1, 7}},
        {'6', {7, 4, 7, 5, 7}}, {'7', {7, 1, 1, 1, 1}}, {'8', {7, 5, 7, 5, 7}},
        {'9', {7, 5, 7, 1, 7}}, {'A', {2, 5, 7, 5, 5}}, {'B', {6, 5, 6, 5, 6}},
        {'C', {3, 4, 4, 4, 3}}, {'D', {6, 5, 5, 5, 6}}, {'E', {7, 4, 6, 4, 7}},
        {'F', {7, 4, 6, 4, 4}}, {'G', {3, 4, 5, 5, 3}}, {'H', {5, 5, 7, 5, 5}},
        {'I', {7, 2, 2, 2, 7}}, {'J', {1, 1, 1, 5, 2}}, {'K', {5, 5, 6, 5, 5}},
        {'L', {4, 4, 4, 4, 7}}, {'M', {5, 7, 7, 5, 5}}, {'N', {6, 5, 5, 5, 5}},
        {'O', {2, 5, 5, 5, 2}}, {'P', {6, 5, 6, 4, 4}}, {'Q', {2, 5, 5, 6, 3}},
        {'R', {6, 5, 6, 5, 5}}, {'S', {3, 4, 2, 1, 6}}, {'T', {7, 2, 2, 2, 2}},
        {'U', {5, 5, 5, 5, 7}}, {'V', {5, 5, 5, 5, 2}}, {'W', {5, 5, 7, 7, 5}},
        {'X', {5, 5, 2, 5, 5}}, {'Y', {5, 5, 2, 2, 2}}, {'Z', {7, 1, 2, 4, 7}},
        {'.', {0, 0, 0, 0, 2}}, {'-', {0, 0, 7, 0, 0}}, {'/', {1, 1, 2, 4, 4}},
        {'(', {1, 2, 2, 2, 1}}, {')', {4, 2, 2, 2, 4}}, {':', {0, 2, 0, 2, 0}},
        {'=', {0, 7, 0, 7, 0}}, {'+', {0, 2, 7, 2, 0}}, {'%', {5, 1, 2, 4, 5}},
        {' ', {0, 0, 0, 0, 0}}};
    return f;
}

struct Canvas {
    RenderImage img;
    Canvas(int w, int h) {
        img.width = uint32_t(w);
        img.height = uint32_t(h);
        img.rgba.assign(size_t(w) * h * 4, 1.f);
        img.aux.assign(size_t(w) * h * 4, 0.f);
    }
    void put(int x, int y, const std::array<float, 3>& c) {
        if (x < 0 || y < 0 || x >= int(img.width) || y >= int(img.height)) return;
        float* p = &img.rgba[(size_t(y) * img.width + x) * 4];
        p[0] = c[0], p[1] = c[1], p[2] = c[2], p[3] = 1;
    }
    void line(int x0, int y0, int x1, int y1, const std::array<float, 3>& c) {
        const int n = std::max(std::abs(x1 - x0), std::abs(y1 - y0)) + 1;
        for (int i = 0; i <= n; ++i) put(x0 + (x1 - x0) * i / n, y0 + (y1 - y0) * i / n, c);
    }
    void text(int x, int y, const std::string& s, const std::array<float, 3>& c, int scale = 2) {
        for (char ch : s) {
            auto it = font().find(char(std::toupper(static_cast<unsigned char>(ch))));
            if (it != font().end())
                for (int r = 0; r < 5; ++r)
                    for (int b = 0; b < 3; ++b)
                        if (it->second[size_t(r)] & (4 >> b))
                            for (int dy = 0; dy < scale; ++dy)
                                for (int dx = 0; dx < scale; ++dx)
                                    put(x + b * scale + dx, y + r * scale + dy, c);
            x += 4 * scale;
        }
    }
    void marker(int x, int y, const std::array<float, 3>& c, bool ring) {
        for (int dy = -4; dy <= 4; ++dy)
            for (int dx = -4; dx <= 4; ++dx) {
                const int d2 = dx * dx + dy * dy;
                if (d2 <= 9) put(x + dx, y + dy, c);
                if (ring && d2 >= 14 && d2 <= 22) put(x + dx, y + dy, {0, 0, 0});
            }
    }
};

std::string tick(double v) {
    if (std::abs(v) >= 100) return fmt::format("{:.0f}", v);
    if (std::abs(v) >= 10) return fmt::format("{:.0f}", v);
    return fmt::format("{:.2g}", v);
}

}  // namespace

void writeScatterPlot(const std::string& path, const std::vector<PlotPoint>& points,
                      const std::vector<std::string>& groups, const std::string& title,
                      const std::string& xLabel, const std::string& yLabel, bool logX, int width,
                      int height) {
    static const std::array<float, 3> palette[] = {
        {0.12f, 0.47f, 0.71f}, {1.0f, 0.50f, 0.05f},  {0.17f, 0.63f, 0.17f}, {0.84f, 0.15f, 0.16f},
        {0.58f, 0.40f, 0.74f}, {0.55f, 0.34f, 0.29f}, {0.89f, 0.47f, 0.76f}, {0.50f, 0.50f, 0.50f}};
    Canvas cv(width, height);
    const int left = 80, right = width - 190, top = 40, bottom = height - 60;
    auto fx = [&](double x) { return logX ? std::log10(std::max(x, 1e-9)) : x; };
    double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
    for (const auto& p : points) {
        if (!std::isfinite(p.y)) continue;
        x0 = std::min(x0, fx(p.x)), x1 = std::max(x1, fx(p.x));
        y0 = std::min(y0, p.y), y1 = std::max(y1, p.y);
    }
    if (!(x1 > x0)) x0 -= 0.5, x1 += 0.5;
    if (!(y1 > y0)) y0 -= 1, y1 += 1;
    const double padX = (x1 - x0) * 0.06, padY = (y1 - y0) * 0.08;
    x0 -= padX, x1 += padX, y0 -= padY, y1 += padY;
    auto px = [&](double x) { return int(left + (fx(x) - x0) / (x1 - x0) * (right - left)); };
    auto py = [&](double y) { return int(bottom - (y - y0) / (y1 - y0) * (bottom - top)); };
    const std::array<float, 3> black{0, 0, 0}, grey{0.85f, 0.85f, 0.85f};
    // Grid and ticks.
    for (int i = 0; i <= 5; ++i) {
        const double yv = y0 + (y1 - y0) * i / 5;
        const int y = py(yv);
        cv.line(left, y, right, y, grey);
        cv.text(left - 8 - 8 * int(tick(yv).size()), y - 5, tick(yv), black);
        const double xl = x0 + (x1 - x0) * i / 5;
        const int x = int(left + (xl - x0) / (x1 - x0) * (right - left));
        cv.line(x, top, x, bottom, grey);
        const std::string t = tick(logX ? std::pow(10, xl) : xl);
        cv.text(x - 4 * int(t.size()), bottom + 8, t, black);
    }
    cv.line(left, top, left, bottom, black);
    cv.line(left, bottom, right, bottom, black);
    cv.text(left, 12, title, black);
    cv.text((left + right) / 2 - 4 * int(xLabel.size()), bottom + 30, xLabel, black);
    cv.text(8, top - 18, yLabel, black);
    // Pareto front, then the points.
    std::vector<PlotPoint> front;
    for (const auto& p : points)
        if (p.front && std::isfinite(p.y)) front.push_back(p);
    std::sort(front.begin(), front.end(),
              [](const PlotPoint& a, const PlotPoint& b) { return a.x < b.x; });
    for (size_t i = 1; i < front.size(); ++i)
        cv.line(px(front[i - 1].x), py(front[i - 1].y), px(front[i].x), py(front[i].y), black);
    for (const auto& p : points)
        if (std::isfinite(p.y)) cv.marker(px(p.x), py(p.y), palette[size_t(p.group) % 8], p.front);
    // Legend.
    for (size_t g = 0; g < groups.size(); ++g) {
        const int y = top + 10 + int(g) * 22;
        cv.marker(right + 20, y + 4, palette[g % 8], false);
        cv.text(right + 32, y, groups[g], black);
    }
    cv.marker(right + 20, top + 14 + int(groups.size()) * 22, {1, 1, 1}, true);
    cv.text(right + 32, top + 10 + int(groups.size()) * 22, "PARETO FRONT", black);
    writeImage(path, cv.img, 8);
}

}  // namespace brickray::cli
