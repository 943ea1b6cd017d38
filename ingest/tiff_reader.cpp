// TIFF stacks through OpenImageIO: a folder of single-page files (sorted by name) or one
// multi-page file. Each page is one z plane; pages must agree in size, channels and type. A
// multi-channel (RGB, RGBA, ...) stack is read one channel at a time (SourceOptions::channelIndex).
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <filesystem>
#include <mutex>
#include <vector>

#include "readers.h"

namespace brickray {

namespace {

bool isTiffName(const std::string& name) {
    std::string ext = std::filesystem::path(name).extension().string();
    for (auto& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
    return ext == ".tif" || ext == ".tiff";
}

DType dtypeFor(const OIIO::TypeDesc& t, const std::string& path) {
    if (t == OIIO::TypeDesc::UINT8) return DType::UInt8;
    if (t == OIIO::TypeDesc::UINT16) return DType::UInt16;
    if (t == OIIO::TypeDesc::INT16) return DType::Int16;
    if (t == OIIO::TypeDesc::FLOAT) return DType::Float32;
    throw FormatError(
        fmt::format("'{}': unsupported TIFF sample type {} (uint8, uint16, int16, "
                    "float32 are supported)",
                    path, t.c_str()));
}

class TiffSource : public VolumeSource {
  public:
    TiffSource(std::vector<std::string> files, bool multiPage, const std::string& path,
               const SourceOptions& opts)
        : mFiles(std::move(files)), mMultiPage(multiPage) {
        auto in = OIIO::ImageInput::open(mFiles[0]);
        if (!in)
            throw FormatError(
                fmt::format("'{}': cannot open TIFF: {}", mFiles[0], OIIO::geterror()));
        const OIIO::ImageSpec& spec = in->spec();
        mInfo.channels = spec.nchannels;
        if (opts.channelIndex < 0 || opts.channelIndex >= spec.nchannels)
            throw SettingError(
                "channelIndex",
                fmt::format(" {}: '{}' has {} channel{} (0..{})", opts.channelIndex, mFiles[0],
                            spec.nchannels, spec.nchannels == 1 ? "" : "s", spec.nchannels - 1));
        mInfo.channel = opts.channelIndex;
        if (spec.nchannels > 1) {
            const std::string name = spec.channel_name(int(mInfo.channel));
            for (auto [code, colour] :
                 {std::pair{"R", "red"}, {"G", "green"}, {"B", "blue"}, {"A", "alpha"}})
                if (name == code) mInfo.channelName = colour;
            mInfo.notes.push_back(fmt::format("channel {} ({}) of {}", mInfo.channel,
                                              name.empty() ? "unnamed" : name, spec.nchannels));
        }
        if (spec.depth > 1)
            throw FormatError(fmt::format("'{}': volume TIFFs (depth {}) are not supported",
                                          mFiles[0], spec.depth));
        mType = spec.format;
        mInfo.dtype = dtypeFor(spec.format, mFiles[0]);
        int64_t depth = int64_t(mFiles.size());
        if (mMultiPage) {
            depth = 0;
            while (in->seek_subimage(int(depth), 0)) ++depth;
        }
        mInfo.dims = {spec.width, spec.height, depth};
        validateDims(mInfo.dims, path);
        Vec3d sp = opts.spacing;
        for (auto& s : sp)
            if (!(s > 0)) s = 1;
        mInfo.affine = Mat4::scale(sp[0], sp[1], sp[2]);
        mInfo.sourcePath = path;
        mInfo.sourceFormat = "tiff";
        mInfo.sourceFile = mMultiPage ? mFiles[0] : "";
        if (!(opts.spacing[0] > 0)) mInfo.notes.push_back("TIFF spacing not given; using 1 mm");
        // Decode every page once, in order, into memory or a spill file within the budget:
        // the builder reads boxes in Morton order, which would otherwise decode each page many
        // times.
        const uint64_t planeBytes =
            uint64_t(mInfo.dims[0]) * mInfo.dims[1] * dtypeBytes(mInfo.dtype);
        int64_t nextPlane = 0;
        std::vector<char> plane(planeBytes);
        size_t planeUsed = planeBytes;
        auto readFn = [&](void* dst, size_t n) -> size_t {
            size_t done = 0;
            auto* out = static_cast<char*>(dst);
            while (done < n) {
                if (planeUsed == planeBytes) {
                    if (nextPlane >= mInfo.dims[2]) break;
                    readPlane(nextPlane++, plane.data());
                    planeUsed = 0;
                }
                size_t c = std::min<size_t>(n - done, planeBytes - planeUsed);
                std::memcpy(out + done, plane.data() + planeUsed, c);
                planeUsed += c;
                done += c;
            }
            return done;
        };
        mPlanes =
            std::make_unique<SpilledStream>(planeBytes * uint64_t(mInfo.dims[2]),
                                            opts.memoryBudgetBytes / 4, opts.tempDir, path, readFn);
        mInput.reset();
    }
    const VolumeInfo& info() const override { return mInfo; }

    bool threadSafe() const override { return true; }
    void read(const Box3& box, void* dst) override {
        readBoxFromRaster(mInfo.dims, dtypeBytes(mInfo.dtype), box, dst,
                          [&](uint64_t off, size_t n, void* d) { mPlanes->readAt(d, n, off); });
    }

  private:
    void readPlane(int64_t z, void* dst) {
        const std::string& file = mMultiPage ? mFiles[0] : mFiles[size_t(z)];
        if (!mInput || mOpenFile != file) {
            mInput = OIIO::ImageInput::open(file);
            if (!mInput)
                throw FormatError(
                    fmt::format("'{}': cannot open TIFF: {}", file, OIIO::geterror()));
            mOpenFile = file;
        }
        int sub = mMultiPage ? int(z) : 0;
        if (!mInput->seek_subimage(sub, 0))
            throw FormatError(fmt::format("'{}': cannot read page {}", file, sub));
        const OIIO::ImageSpec& spec = mInput->spec();
        if (spec.width != mInfo.dims[0] || spec.height != mInfo.dims[1] ||
            spec.nchannels != mInfo.channels || spec.format != mType)
            throw FormatError(
                fmt::format("'{}': page {} is {}x{}x{}ch {} but the stack is {}x{}x{}ch {}", file,
                            sub, spec.width, spec.height, spec.nchannels, spec.format.c_str(),
                            mInfo.dims[0], mInfo.dims[1], mInfo.channels, mType.c_str()));
        const int c = int(mInfo.channel);
        if (!mInput->read_image(sub, 0, c, c + 1, mType, dst))
            throw FormatError(
                fmt::format("'{}': reading page {} failed: {}", file, sub, mInput->geterror()));
    }

    std::vector<std::string> mFiles;
    bool mMultiPage;
    OIIO::TypeDesc mType;
    VolumeInfo mInfo;
    std::unique_ptr<OIIO::ImageInput> mInput;
    std::string mOpenFile;
    std::unique_ptr<SpilledStream> mPlanes;
};

}  // namespace

std::unique_ptr<VolumeSource> openTiff(const std::string& path, const SourceOptions& opts) {
    namespace fs = std::filesystem;
    std::error_code ec;
    if (fs::is_directory(path, ec)) {
        std::vector<std::string> files;
        for (const auto& e : fs::directory_iterator(path, ec))
            if (e.is_regular_file() && isTiffName(e.path().filename().string()))
                files.push_back(e.path().string());
        if (files.empty())
            throw FormatError(fmt::format("'{}': folder holds no .tif/.tiff files", path));
        std::sort(files.begin(), files.end());
        return std::make_unique<TiffSource>(std::move(files), false, path, opts);
    }
    if (!fileExists(path)) throw IoError(fmt::format("open '{}': No such file or directory", path));
    return std::make_unique<TiffSource>(std::vector<std::string>{path}, true, path, opts);
}

}  // namespace brickray
