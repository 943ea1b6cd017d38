#include "render/image_io.h"

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/error.h"
#include "ingest/file_io.h"

namespace brickray {

void writeImage(const std::string& path, const RenderImage& img, int bits, ImageKind kind) {
    const bool exr = endsWith(path, ".exr");
    if (!exr && !endsWith(path, ".png"))
        throw UsageError(fmt::format("'{}': output must be .png or .exr", path));
    if (!exr && bits != 8 && bits != 16)
        throw SettingError("bits", fmt::format(" {}: PNG takes 8 or 16", bits));
    const size_t n = size_t(img.width) * img.height;
    std::vector<float> px;
    int channels = 3;
    if (exr) {
        channels = 5;
        px.resize(n * 5);
        for (size_t i = 0; i < n; ++i) {
            for (int c = 0; c < 4; ++c) px[i * 5 + c] = img.rgba[i * 4 + c];
            px[i * 5 + 4] = img.aux[i * 4];
        }
    } else if (kind == ImageKind::Depth) {
        float lo = INFINITY, hi = -INFINITY;
        for (size_t i = 0; i < n; ++i)
            if (img.aux[i * 4] >= 0)
                lo = std::min(lo, img.aux[i * 4]), hi = std::max(hi, img.aux[i * 4]);
        px.assign(n * 3, 0.f);
        for (size_t i = 0; i < n; ++i) {
            const float d = img.aux[i * 4];
            if (d < 0) continue;
            const float g = hi > lo ? 1 - 0.85f * (d - lo) / (hi - lo) : 1.f;
            px[i * 3] = px[i * 3 + 1] = px[i * 3 + 2] = g;
        }
    } else {
        px.resize(n * 3);
        for (size_t i = 0; i < n; ++i)
            for (int c = 0; c < 3; ++c) px[i * 3 + c] = std::clamp(img.rgba[i * 4 + c], 0.f, 1.f);
    }
    const std::string tmp = path + ".tmp" + (exr ? ".exr" : ".png");
    auto out = OIIO::ImageOutput::create(tmp);
    if (!out)
        throw IoError(fmt::format("'{}': cannot create image writer: {}", path, OIIO::geterror()));
    OIIO::ImageSpec spec(int(img.width), int(img.height), channels,
                         exr ? OIIO::TypeDesc::FLOAT
                             : (bits == 16 ? OIIO::TypeDesc::UINT16 : OIIO::TypeDesc::UINT8));
    if (exr) spec.channelnames = {"R", "G", "B", "A", "Z"};
    spec.attribute("Software", "brickray");
    if (!out->open(tmp, spec) || !out->write_image(OIIO::TypeDesc::FLOAT, px.data()) ||
        !out->close()) {
        std::string e = out->geterror();
        std::remove(tmp.c_str());
        throw IoError(fmt::format("'{}': cannot write image: {}", path, e));
    }
    if (std::rename(tmp.c_str(), path.c_str()) != 0) {
        std::remove(tmp.c_str());
        throw IoError(fmt::format("'{}': cannot rename the finished image into place", path));
    }
}

std::vector<float> readImageChannels(const std::string& path, uint32_t& width, uint32_t& height,
                                     int& channels) {
    auto in = OIIO::ImageInput::open(path);
    if (!in) throw IoError(fmt::format("'{}': cannot open image: {}", path, OIIO::geterror()));
    const OIIO::ImageSpec& spec = in->spec();
    width = uint32_t(spec.width);
    height = uint32_t(spec.height);
    channels = spec.nchannels;
    std::vector<float> all(size_t(spec.width) * spec.height * spec.nchannels);
    if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, all.data()))
        throw IoError(fmt::format("'{}': cannot read image: {}", path, in->geterror()));
    return all;
}

std::vector<float> readImageRgb(const std::string& path, uint32_t& width, uint32_t& height) {
    int n = 0;
    const std::vector<float> all = readImageChannels(path, width, height, n);
    std::vector<float> rgb(size_t(width) * height * 3);
    for (size_t i = 0; i < size_t(width) * height; ++i)
        for (int c = 0; c < 3; ++c)
            rgb[i * 3 + c] = all[i * size_t(n) + size_t(std::min(c, n - 1))];
    return rgb;
}

RenderImage resizeImage(const RenderImage& img, uint32_t width, uint32_t height) {
    RenderImage out;
    out.width = width;
    out.height = height;
    out.rgba.resize(size_t(width) * height * 4);
    out.aux.resize(out.rgba.size());
    if (img.width == 0 || img.height == 0) return out;
    const double sx = double(img.width) / width, sy = double(img.height) / height;
    auto clampTo = [](double v, uint32_t n) { return std::clamp(v, 0.0, double(n - 1)); };
    for (uint32_t y = 0; y < height; ++y) {
        const double fy = clampTo((y + 0.5) * sy - 0.5, img.height);
        const uint32_t y0 = uint32_t(fy), y1 = std::min(y0 + 1, img.height - 1);
        const float wy = float(fy - y0);
        for (uint32_t x = 0; x < width; ++x) {
            const double fx = clampTo((x + 0.5) * sx - 0.5, img.width);
            const uint32_t x0 = uint32_t(fx), x1 = std::min(x0 + 1, img.width - 1);
            const float wx = float(fx - x0);
            const size_t o = (size_t(y) * width + x) * 4;
            for (int c = 0; c < 4; ++c) {
                auto at = [&](uint32_t xx, uint32_t yy) {
                    return img.rgba[(size_t(yy) * img.width + xx) * 4 + c];
                };
                const float top = at(x0, y0) + (at(x1, y0) - at(x0, y0)) * wx;
                const float bottom = at(x0, y1) + (at(x1, y1) - at(x0, y1)) * wx;
                out.rgba[o + size_t(c)] = top + (bottom - top) * wy;
            }
            const uint32_t nx = std::min(uint32_t((x + 0.5) * sx), img.width - 1);
            const uint32_t ny = std::min(uint32_t((y + 0.5) * sy), img.height - 1);
            if (!img.aux.empty())
                for (int c = 0; c < 4; ++c)
                    out.aux[o + size_t(c)] = img.aux[(size_t(ny) * img.width + nx) * 4 + c];
        }
    }
    return out;
}

}  // namespace brickray
