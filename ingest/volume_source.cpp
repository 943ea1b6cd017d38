#include "volume_source.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>

#include "core/bytes.h"
#include "core/log.h"

namespace brickray {

void validateDims(const Vec3i& dims, const std::string& path) {
    for (int a = 0; a < 3; ++a) {
        if (dims[a] <= 0)
            throw FormatError(fmt::format("'{}': dims {}x{}x{} must all be positive", path, dims[0],
                                          dims[1], dims[2]));
        if (dims[a] > kMaxDim)
            throw FormatError(fmt::format("'{}': dims {}x{}x{} exceed the limit of {} per axis",
                                          path, dims[0], dims[1], dims[2], kMaxDim));
    }
}

std::optional<double> edgeBackground(VolumeSource& src, double minFraction) {
    const VolumeInfo& vi = src.info();
    const Vec3i& d = vi.dims;
    std::map<double, uint64_t> counts;
    uint64_t total = 0;
    std::vector<char> buf;
    // The four lines along each axis through the volume's corners.
    for (int axis = 0; axis < 3; ++axis)
        for (int corner = 0; corner < 4; ++corner) {
            Box3 line;
            for (int a = 0, bit = 0; a < 3; ++a) {
                if (a == axis) {
                    line.lo[a] = 0, line.hi[a] = d[a];
                    continue;
                }
                const int64_t at = (corner >> bit++) & 1 ? d[a] - 1 : 0;
                line.lo[a] = at, line.hi[a] = at + 1;
            }
            buf.resize(line.count() * dtypeBytes(vi.dtype));
            src.read(line, buf.data());
            dispatchDType(vi.dtype, [&](auto tag) {
                using T = decltype(tag);
                const T* v = reinterpret_cast<const T*>(buf.data());
                for (uint64_t i = 0; i < line.count(); ++i) {
                    if constexpr (std::is_floating_point_v<T>)
                        if (!std::isfinite(v[i])) continue;
                    ++counts[double(v[i])];
                    ++total;
                }
            });
        }
    if (total == 0) return std::nullopt;
    auto best = std::max_element(counts.begin(), counts.end(),
                                 [](const auto& a, const auto& b) { return a.second < b.second; });
    if (double(best->second) < minFraction * double(total)) return std::nullopt;
    return best->first;
}

BackgroundOverride::BackgroundOverride(VolumeSource& src, double background)
    : mSrc(src), mInfo(src.info()) {
    mInfo.background = background;
}

SpilledStream::SpilledStream(uint64_t expectedBytes, uint64_t budgetBytes,
                             const std::string& tempDir, const std::string& sourcePath,
                             const ReadFn& read) {
    const size_t kChunk = 4 << 20;
    uint64_t done = 0;
    if (expectedBytes <= budgetBytes) {
        mMemory.resize(expectedBytes);
        while (done < expectedBytes) {
            size_t n =
                read(mMemory.data() + done, std::min<uint64_t>(kChunk, expectedBytes - done));
            if (n == 0) break;
            done += n;
        }
    } else {
        mTempPath = tempDir + "/.brickray-spill-" + std::to_string(::getpid()) + "-" +
                    std::to_string(reinterpret_cast<uintptr_t>(this));
        mFile = File::create(mTempPath);
        ::unlink(mTempPath.c_str());  // anonymous: vanishes even if we are killed
        logInfo("decompressing '{}' to a temporary file ({} > memory budget)", sourcePath,
                formatBytes(double(expectedBytes)));
        std::vector<char> buf(kChunk);
        while (done < expectedBytes) {
            size_t n = read(buf.data(), std::min<uint64_t>(kChunk, expectedBytes - done));
            if (n == 0) break;
            mFile.writeAt(buf.data(), n, done);
            done += n;
        }
    }
    if (done != expectedBytes)
        throw FormatError(fmt::format("'{}': voxel data ends after {} bytes, header says {}",
                                      sourcePath, done, expectedBytes));
}

SpilledStream::~SpilledStream() = default;

void SpilledStream::readAt(void* dst, size_t n, uint64_t offset) const {
    if (mFile.isOpen()) {
        mFile.readAt(dst, n, offset, "spilled voxels");
    } else {
        std::memcpy(dst, mMemory.data() + offset, n);
    }
}

void readBoxFromRaster(const Vec3i& dims, size_t elemBytes, const Box3& box, void* dst,
                       const std::function<void(uint64_t, size_t, void*)>& read) {
    auto* out = static_cast<char*>(dst);
    const uint64_t rowBytes = uint64_t(box.extent(0)) * elemBytes;
    const bool fullRows = box.lo[0] == 0 && box.hi[0] == dims[0];
    const bool fullPlanes = fullRows && box.lo[1] == 0 && box.hi[1] == dims[1];
    for (int64_t z = box.lo[2]; z < box.hi[2]; ++z) {
        uint64_t planeBase = uint64_t(z) * uint64_t(dims[1]) * uint64_t(dims[0]);
        if (fullPlanes) {
            // Whole planes: one read for the rest of the box.
            uint64_t n = uint64_t(box.hi[2] - z) * uint64_t(dims[1]) * rowBytes;
            read(planeBase * elemBytes, n, out);
            return;
        }
        if (fullRows) {
            uint64_t n = uint64_t(box.extent(1)) * rowBytes;
            read((planeBase + uint64_t(box.lo[1]) * uint64_t(dims[0])) * elemBytes, n, out);
            out += n;
            continue;
        }
        for (int64_t y = box.lo[1]; y < box.hi[1]; ++y) {
            uint64_t idx = planeBase + uint64_t(y) * uint64_t(dims[0]) + uint64_t(box.lo[0]);
            read(idx * elemBytes, rowBytes, out);
            out += rowBytes;
        }
    }
}

void byteSwapInPlace(void* data, size_t count, size_t elemBytes) {
    auto* p = static_cast<unsigned char*>(data);
    for (size_t i = 0; i < count; ++i, p += elemBytes) std::reverse(p, p + elemBytes);
}

std::string labelListBeside(const std::string& volumePath) {
    namespace fs = std::filesystem;
    fs::path p(volumePath);
    if (p.extension() == ".gz") p.replace_extension();
    for (const fs::path& t : {fs::path(p).concat(".txt"), fs::path(p).replace_extension(".txt")}) {
        std::error_code ec;
        if (fs::is_regular_file(t, ec)) return t.string();
    }
    return "";
}

}  // namespace brickray
