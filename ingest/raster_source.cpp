#include "raster_source.h"

#include <fcntl.h>
#include <unistd.h>
#include <zlib.h>

#include <cstring>
#include <vector>

#include "core/log.h"

namespace brickray {

size_t fileElemBytes(FileElem e) {
    switch (e) {
        case FileElem::U8:
        case FileElem::I8:
            return 1;
        case FileElem::U16:
        case FileElem::I16:
            return 2;
        case FileElem::U32:
        case FileElem::I32:
        case FileElem::F32:
            return 4;
        case FileElem::F64:
            return 8;
    }
    return 0;
}

const char* fileElemName(FileElem e) {
    switch (e) {
        case FileElem::U8:
            return "uint8";
        case FileElem::I8:
            return "int8";
        case FileElem::U16:
            return "uint16";
        case FileElem::I16:
            return "int16";
        case FileElem::U32:
            return "uint32";
        case FileElem::I32:
            return "int32";
        case FileElem::F32:
            return "float32";
        case FileElem::F64:
            return "float64";
    }
    return "?";
}

DType storedTypeFor(FileElem e) {
    switch (e) {
        case FileElem::U8:
            return DType::UInt8;
        case FileElem::I8:
            return DType::Int16;
        case FileElem::U16:
            return DType::UInt16;
        case FileElem::I16:
            return DType::Int16;
        default:
            return DType::Float32;
    }
}

RasterSource::RasterSource(VolumeInfo info, FileElem elem, bool swapBytes, ByteReader reader,
                           std::shared_ptr<void> keepAlive)
    : mInfo(std::move(info)),
      mElem(elem),
      mSwap(swapBytes),
      mReader(std::move(reader)),
      mKeepAlive(std::move(keepAlive)) {
    BRICKRAY_CHECK(mInfo.dtype == storedTypeFor(elem));
    if (elem == FileElem::I8) {
        mInfo.notes.push_back("int8 voxels widened to int16 (exact)");
    } else if (mInfo.dtype == DType::Float32 && elem != FileElem::F32) {
        mInfo.notes.push_back(fmt::format(
            "{} voxels converted to float32 (integers beyond 2^24 and values beyond the float "
            "range lose precision)",
            fileElemName(elem)));
    }
}

namespace {
template <typename In, typename Out>
void convertValues(const void* src, void* dst, size_t n) {
    const In* s = static_cast<const In*>(src);
    Out* d = static_cast<Out*>(dst);
    for (size_t i = 0; i < n; ++i) d[i] = Out(s[i]);
}
}  // namespace

void RasterSource::read(const Box3& box, void* dst) {
    const size_t eb = fileElemBytes(mElem);
    const size_t n = box.count();
    const bool direct = fileElemBytes(mElem) == dtypeBytes(mInfo.dtype) &&
                        !(mElem == FileElem::U32 || mElem == FileElem::I32);
    std::vector<char> tmp;
    void* raw = dst;
    if (!direct) {
        tmp.resize(n * eb);
        raw = tmp.data();
    }
    readBoxFromRaster(mInfo.dims, eb, box, raw, mReader);
    if (mSwap && eb > 1) byteSwapInPlace(raw, n, eb);
    if (direct) return;
    switch (mElem) {
        case FileElem::I8:
            convertValues<int8_t, int16_t>(raw, dst, n);
            break;
        case FileElem::U32:
            convertValues<uint32_t, float>(raw, dst, n);
            break;
        case FileElem::I32:
            convertValues<int32_t, float>(raw, dst, n);
            break;
        case FileElem::F64:
            convertValues<double, float>(raw, dst, n);
            break;
        default:
            BRICKRAY_CHECK(false);
    }
}

std::unique_ptr<VolumeSource> openRasterFile(VolumeInfo info, FileElem elem, bool swapBytes,
                                             const std::string& path, uint64_t dataOffset, bool gz,
                                             const SourceOptions& opts, uint64_t decodedSkip,
                                             int samples, int sample) {
    validateDims(info.dims, info.sourcePath);
    BRICKRAY_CHECK(samples >= 1 && sample >= 0 && sample < samples);
    const uint64_t voxels =
        uint64_t(info.dims[0]) * uint64_t(info.dims[1]) * uint64_t(info.dims[2]);
    const size_t eb = fileElemBytes(elem);
    const uint64_t bytes = voxels * eb * uint64_t(samples);
    info.dtype = storedTypeFor(elem);
    // Interleaved samples: a run of voxels is read whole and the one sample picked out.
    auto pick = [eb, samples, sample](RasterSource::ByteReader all) -> RasterSource::ByteReader {
        if (samples == 1) return all;
        return [=](uint64_t off, size_t n, void* dst) {
            std::vector<char> run(n * size_t(samples));
            all(off * uint64_t(samples), run.size(), run.data());
            char* out = static_cast<char*>(dst);
            for (size_t v = 0; v < n / eb; ++v)
                std::memcpy(out + v * eb, run.data() + (v * size_t(samples) + size_t(sample)) * eb,
                            eb);
        };
    };
    if (!gz) {
        auto file = std::make_shared<File>(File::openRead(path));
        uint64_t have = file->size();
        if (have < dataOffset + bytes)
            throw FormatError(fmt::format(
                "'{}': file has {} bytes but the header needs {} (offset {} + {} voxels of {}{})",
                path, have, dataOffset + bytes, dataOffset, voxels,
                samples > 1 ? fmt::format("{} x ", samples) : "", fileElemName(elem)));
        // pread, not mmap: mapped pages would count in the process's RSS and blur the
        // memory budget; page-cache pages read through pread do not.
        File* f = file.get();
        auto reader = [f, dataOffset](uint64_t off, size_t n, void* dst) {
            f->readAt(dst, n, dataOffset + off, "voxels");
        };
        return std::make_unique<RasterSource>(std::move(info), elem, swapBytes, pick(reader), file);
    }
    // gzip: decode once (memory when it fits a quarter of the budget, else a spill file).
    int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) throwErrno("open", path, errno);
    if (::lseek(fd, off_t(dataOffset), SEEK_SET) < 0) {
        ::close(fd);
        throwErrno("seek", path, errno);
    }
    gzFile gzf = gzdopen(fd, "rb");
    if (!gzf) {
        ::close(fd);
        throw IoError(fmt::format("gzdopen '{}' failed", path));
    }
    gzbuffer(gzf, 1 << 20);
    auto readFn = [&](void* dst, size_t n) -> size_t {
        int r = gzread(gzf, dst, unsigned(n));
        if (r < 0) {
            int err = 0;
            const char* msg = gzerror(gzf, &err);
            throw FormatError(fmt::format("'{}': corrupt gzip data: {}", path, msg ? msg : "?"));
        }
        return size_t(r);
    };
    std::shared_ptr<SpilledStream> stream;
    try {
        std::vector<char> skip(64 << 10);
        for (uint64_t left = decodedSkip; left > 0;) {
            size_t n = readFn(skip.data(), std::min<uint64_t>(left, skip.size()));
            if (n == 0)
                throw FormatError(fmt::format("'{}': gzip stream ends inside the header", path));
            left -= n;
        }
        stream = std::make_shared<SpilledStream>(bytes, opts.memoryBudgetBytes / 4, opts.tempDir,
                                                 path, readFn);
    } catch (...) {
        gzclose(gzf);
        throw;
    }
    gzclose(gzf);
    SpilledStream* s = stream.get();
    auto reader = [s](uint64_t off, size_t n, void* dst) { s->readAt(dst, n, off); };
    return std::make_unique<RasterSource>(std::move(info), elem, swapBytes, pick(reader), stream);
}

}  // namespace brickray
