#include "render/image_io.h"

#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "ingest/error.h"
#include "ingest/file_io.h"

namespace brickray {

void writeImage(const std::string& path, const RenderImage& img, int bits, ImageKind kind) {
    const bool exr = endsWith(path, ".exr");
    if (!exr && !endsWith(path, ".png"))
        throw UsageError(fmt::format("'{}': output must be .png or .exr", path));
    if (!exr && bits != 8 && bits != 16)
        throw UsageError(fmt::format("--bits {}: PNG takes 8 or 16", bits));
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

}  // namespace brickray
