#include "render/annotations.h"

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imagebufalgo.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>

#include "core/error.h"

namespace brickray {

namespace {

constexpr const char* kFont = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// A filled rectangle [x0, x1) x [y0, y1) of one colour (clipped to the image), alpha 1.
void fillRect(RenderImage& img, int x0, int y0, int x1, int y1, const std::array<float, 3>& c) {
    x0 = std::max(0, x0), y0 = std::max(0, y0);
    x1 = std::min(int(img.width), x1), y1 = std::min(int(img.height), y1);
    for (int y = y0; y < y1; ++y)
        for (int x = x0; x < x1; ++x) {
            float* p = &img.rgba[(size_t(y) * img.width + size_t(x)) * 4];
            p[0] = c[0], p[1] = c[1], p[2] = c[2], p[3] = 1;
        }
}

std::string numberText(double v) {
    std::ostringstream s;
    s.precision(std::fabs(v) >= 1000 || v == std::round(v) ? 6 : 3);
    s << v;
    return s.str();
}

}  // namespace

Annotations parseAnnotations(const std::string& text) {
    Annotations a;
    std::string item;
    std::istringstream in(text);
    while (std::getline(in, item, ',')) {
        if (item == "scale")
            a.scaleBar = true;
        else if (item == "orientation")
            a.orientation = true;
        else if (item == "colorbar")
            a.colorBar = true;
        else if (item == "all")
            a.scaleBar = a.orientation = a.colorBar = true;
        else if (item != "none" && !item.empty())
            throw SettingError("annotate",
                               fmt::format(" '{}': expected scale, orientation, colorbar, all "
                                           "or none (comma-separated)",
                                           item));
    }
    return a;
}

std::string anatomicalLetters(const Vec3d& d) {
    static const char kPos[3] = {'R', 'A', 'S'}, kNeg[3] = {'L', 'P', 'I'};
    std::array<int, 3> order = {0, 1, 2};
    std::sort(order.begin(), order.end(),
              [&](int a, int b) { return std::fabs(d[size_t(a)]) > std::fabs(d[size_t(b)]); });
    const double first = std::fabs(d[size_t(order[0])]);
    if (!(first > 0)) return "";
    std::string s(1, d[size_t(order[0])] > 0 ? kPos[order[0]] : kNeg[order[0]]);
    const double second = std::fabs(d[size_t(order[1])]);
    if (second > 0.5 * first) s += d[size_t(order[1])] > 0 ? kPos[order[1]] : kNeg[order[1]];
    return s;
}

std::array<std::string, 4> edgeLetters(const Camera& cam) {
    const CameraBasis b = cameraBasis(cam);
    auto neg = [](const Vec3d& v) { return Vec3d{-v[0], -v[1], -v[2]}; };
    return {anatomicalLetters(neg(b.right)), anatomicalLetters(b.right), anatomicalLetters(b.up),
            anatomicalLetters(neg(b.up))};
}

double millimetresPerPixel(const Camera& cam) {
    const CameraBasis b = cameraBasis(cam);
    if (b.ortho) return b.pixelSize;
    const Vec3d d = sub(cam.lookAt, cam.eye);
    return b.pixelSize * std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
}

double scaleBarMillimetres(double mmPerPixel, uint32_t widthPx) {
    const double target = mmPerPixel * widthPx / 5;
    if (!(target > 0) || !std::isfinite(target)) return 0;
    const double p = std::pow(10.0, std::floor(std::log10(target)));
    double best = p;
    for (double m : {1.0, 2.0, 5.0, 10.0})
        if (m * p <= target * 1.25) best = m * p;
    return best;
}

void drawAnnotations(RenderImage& img, const Camera& cam, const Annotations& a,
                     const TransferFunction& tf) {
    if (!a.any() || img.width == 0 || img.height == 0) return;
    if (!std::filesystem::exists(kFont))
        throw Error(
            fmt::format("annotations: the font '{}' is missing (Debian fonts-dejavu-core; "
                        "tools/setup.sh installs it)",
                        kFont));
    const int w = int(img.width), h = int(img.height);
    const int size = std::max(10, std::min(w, h) / 28), margin = std::max(4, size / 2);
    OIIO::ImageBuf buf(OIIO::ImageSpec(w, h, 4, OIIO::TypeDesc::FLOAT), img.rgba.data());
    const float white[4] = {1, 1, 1, 1};
    auto text = [&](int x, int y, const std::string& s, OIIO::ImageBufAlgo::TextAlignX ax,
                    OIIO::ImageBufAlgo::TextAlignY ay) {
        if (!OIIO::ImageBufAlgo::render_text(buf, x, y, s, size, kFont, white, ax, ay, 1))
            throw Error(fmt::format("annotations: cannot draw text: {}", buf.geterror()));
    };
    using AX = OIIO::ImageBufAlgo::TextAlignX;
    using AY = OIIO::ImageBufAlgo::TextAlignY;
    if (a.orientation) {
        const auto l = edgeLetters(cam);
        text(margin, h / 2, l[0], AX::Left, AY::Center);
        text(w - margin, h / 2, l[1], AX::Right, AY::Center);
        text(w / 2, margin, l[2], AX::Center, AY::Top);
        text(w / 2, h - margin, l[3], AX::Center, AY::Bottom);
    }
    if (a.scaleBar) {
        const double mmpp = millimetresPerPixel(cam);
        const double mm = scaleBarMillimetres(mmpp, img.width);
        const int len = int(std::lround(mm / mmpp)), thick = std::max(2, size / 5);
        const int x0 = margin + size, y1 = h - margin;
        if (len > 0) {
            fillRect(img, x0 - 1, y1 - thick - 1, x0 + len + 1, y1 + 1, {0, 0, 0});
            fillRect(img, x0, y1 - thick, x0 + len, y1, {1, 1, 1});
            text(x0 + len / 2, y1 - thick - 2, numberText(mm) + " mm", AX::Center, AY::Bottom);
        }
    }
    if (a.colorBar && !tf.points.empty()) {
        const int bw = std::max(6, size / 2), bh = std::max(20, h * 2 / 5);
        const int x1 = w - margin - size, x0 = x1 - bw, y0 = (h - bh) / 2;
        fillRect(img, x0 - 1, y0 - 1, x1 + 1, y0 + bh + 1, {0, 0, 0});
        for (int y = 0; y < bh; ++y) {
            const double v = tf.lo() + (tf.hi() - tf.lo()) * (1 - (y + 0.5) / bh);
            const Rgba c = tf.eval(v);
            fillRect(img, x0, y0 + y, x1, y0 + y + 1, {float(c[0]), float(c[1]), float(c[2])});
        }
        text(x1, y0 - 2, numberText(tf.hi()), AX::Right, AY::Bottom);
        text(x1, y0 + bh + 2, numberText(tf.lo()), AX::Right, AY::Top);
    }
}

}  // namespace brickray
