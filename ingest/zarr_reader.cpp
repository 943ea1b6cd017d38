// OME-Zarr (v0.4 multiscales over Zarr v2 arrays) and plain Zarr v2 arrays. The finest level is
// the source; it is read chunk by chunk (never whole), through a small cache of decoded chunks
// bounded by the memory budget. Codecs: none, zlib, gzip, zstd, blosc. dimension_separator "."
// or "/". Missing chunk files hold fill_value, so absent chunks are reported as background.
#include <blosc.h>
#include <sys/stat.h>
#include <zlib.h>
#include <zstd.h>

#include <filesystem>
#include <fstream>
#include <list>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <sstream>

#include "raster_source.h"
#include "readers.h"

namespace brickray {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::string slurp(const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    if (!f) throw IoError(fmt::format("open '{}': No such file or directory", path));
    std::stringstream ss;
    ss << f.rdbuf();
    return ss.str();
}

json parseJson(const std::string& path) {
    try {
        return json::parse(slurp(path));
    } catch (const json::exception& e) {
        throw FormatError(fmt::format("'{}': not valid JSON: {}", path, e.what()));
    }
}

/// Millimetres per unit of an OME axis unit (world space is mm).
double unitToMm(const std::string& unit) {
    if (unit.empty() || unit == "millimeter") return 1;
    if (unit == "micrometer") return 1e-3;
    if (unit == "nanometer") return 1e-6;
    if (unit == "centimeter") return 10;
    if (unit == "meter") return 1e3;
    if (unit == "angstrom") return 1e-7;
    return 1;
}

struct ZarrArray {
    std::string dir;
    std::vector<int64_t> shape, chunks;
    FileElem elem = FileElem::U8;
    bool bigEndian = false;
    std::string compressor;  // "", zlib, gzip, zstd, blosc
    double fill = 0;
    char separator = '.';
};

ZarrArray openArray(const std::string& dir) {
    const std::string meta = dir + "/.zarray";
    if (!fileExists(meta))
        throw FormatError(fmt::format("'{}': no .zarray (only Zarr v2 arrays are supported)", dir));
    json j = parseJson(meta);
    ZarrArray a;
    a.dir = dir;
    try {
        if (j.at("zarr_format").get<int>() != 2)
            throw FormatError(fmt::format("'{}': zarr_format {} is not supported", meta,
                                          j.at("zarr_format").dump()));
        a.shape = j.at("shape").get<std::vector<int64_t>>();
        a.chunks = j.at("chunks").get<std::vector<int64_t>>();
        std::string dt = j.at("dtype").get<std::string>();
        if (dt.size() < 3) throw FormatError(fmt::format("'{}': bad dtype '{}'", meta, dt));
        a.bigEndian = dt[0] == '>';
        std::string t = dt.substr(1);
        if (t == "u1")
            a.elem = FileElem::U8;
        else if (t == "i1")
            a.elem = FileElem::I8;
        else if (t == "u2")
            a.elem = FileElem::U16;
        else if (t == "i2")
            a.elem = FileElem::I16;
        else if (t == "u4")
            a.elem = FileElem::U32;
        else if (t == "i4")
            a.elem = FileElem::I32;
        else if (t == "f4")
            a.elem = FileElem::F32;
        else if (t == "f8")
            a.elem = FileElem::F64;
        else
            throw FormatError(fmt::format("'{}': unsupported dtype '{}'", meta, dt));
        if (j.value("order", "C") != "C")
            throw FormatError(fmt::format("'{}': only C order is supported", meta));
        if (j.contains("filters") && !j["filters"].is_null() && !j["filters"].empty())
            throw FormatError(fmt::format("'{}': filters are not supported", meta));
        if (j.contains("compressor") && !j["compressor"].is_null())
            a.compressor = j["compressor"].at("id").get<std::string>();
        if (!a.compressor.empty() && a.compressor != "zlib" && a.compressor != "gzip" &&
            a.compressor != "zstd" && a.compressor != "blosc")
            throw FormatError(
                fmt::format("'{}': unsupported compressor '{}' (zlib, gzip, zstd, "
                            "blosc)",
                            meta, a.compressor));
        if (j.contains("fill_value") && j["fill_value"].is_number())
            a.fill = j["fill_value"].get<double>();
        std::string sep = j.value("dimension_separator", ".");
        if (sep != "." && sep != "/")
            throw FormatError(fmt::format("'{}': bad dimension_separator '{}'", meta, sep));
        a.separator = sep[0];
    } catch (const json::exception& e) {
        throw FormatError(fmt::format("'{}': bad .zarray: {}", meta, e.what()));
    }
    if (a.shape.size() < 3 || a.shape.size() != a.chunks.size())
        throw FormatError(
            fmt::format("'{}': need at least 3 dimensions with matching chunks", meta));
    for (size_t i = 0; i < a.shape.size(); ++i)
        if (a.shape[i] <= 0 || a.chunks[i] <= 0)
            throw FormatError(fmt::format("'{}': shape and chunks must be positive", meta));
    return a;
}

class ZarrSource : public VolumeSource {
  public:
    ZarrSource(ZarrArray a, VolumeInfo info, std::vector<int64_t> fixedIndex, uint64_t cacheBytes)
        : mA(std::move(a)),
          mInfo(std::move(info)),
          mFixed(std::move(fixedIndex)),
          mCacheBytes(cacheBytes) {
        const size_t n = mA.shape.size();
        for (int k = 0; k < 3; ++k) mChunk[k] = mA.chunks[n - 1 - size_t(k)];
        mChunkVoxels = 1;
        for (int64_t c : mA.chunks) mChunkVoxels *= uint64_t(c);
    }
    const VolumeInfo& info() const override { return mInfo; }
    bool threadSafe() const override { return true; }

    bool isBackground(const Box3& box) const override {
        if (castToDType(mInfo.dtype, mA.fill) != mInfo.background) return false;
        Box3 cb = chunkRange(box);
        for (int64_t z = cb.lo[2]; z < cb.hi[2]; ++z)
            for (int64_t y = cb.lo[1]; y < cb.hi[1]; ++y)
                for (int64_t x = cb.lo[0]; x < cb.hi[0]; ++x)
                    if (fileExists(chunkPath({x, y, z}))) return false;
        return true;
    }

    void read(const Box3& box, void* dst) override {
        const size_t eb = dtypeBytes(mInfo.dtype);
        Box3 cb = chunkRange(box);
        for (int64_t cz = cb.lo[2]; cz < cb.hi[2]; ++cz)
            for (int64_t cy = cb.lo[1]; cy < cb.hi[1]; ++cy)
                for (int64_t cx = cb.lo[0]; cx < cb.hi[0]; ++cx) {
                    std::shared_ptr<const std::vector<char>> chunk = getChunk({cx, cy, cz});
                    Box3 cbox{{cx * mChunk[0], cy * mChunk[1], cz * mChunk[2]},
                              {(cx + 1) * mChunk[0], (cy + 1) * mChunk[1], (cz + 1) * mChunk[2]}};
                    Box3 r = cbox.intersect(box);
                    for (int64_t z = r.lo[2]; z < r.hi[2]; ++z)
                        for (int64_t y = r.lo[1]; y < r.hi[1]; ++y) {
                            size_t src =
                                ((size_t(z - cbox.lo[2]) * mChunk[1] + size_t(y - cbox.lo[1])) *
                                     mChunk[0] +
                                 size_t(r.lo[0] - cbox.lo[0])) *
                                eb;
                            size_t d =
                                ((size_t(z - box.lo[2]) * box.extent(1) + size_t(y - box.lo[1])) *
                                     box.extent(0) +
                                 size_t(r.lo[0] - box.lo[0])) *
                                eb;
                            std::memcpy(static_cast<char*>(dst) + d, chunk->data() + src,
                                        size_t(r.extent(0)) * eb);
                        }
                }
    }

  private:
    Box3 chunkRange(const Box3& box) const {
        Box3 c;
        for (int k = 0; k < 3; ++k) {
            c.lo[k] = box.lo[k] / mChunk[k];
            c.hi[k] = (box.hi[k] + mChunk[k] - 1) / mChunk[k];
        }
        return c;
    }
    std::string chunkPath(const Vec3i& c) const {
        // Chunk index over all dimensions: fixed leading (t, c, ...) then z, y, x.
        std::string key;
        const size_t n = mA.shape.size();
        for (size_t i = 0; i < n; ++i) {
            int64_t idx = i + 3 < n ? mFixed[i] / mA.chunks[i] : c[n - 1 - i];
            if (i) key += mA.separator;
            key += std::to_string(idx);
        }
        return mA.dir + "/" + key;
    }
    /// Decoded chunk (spatial part for the fixed leading indices), converted to the stored type.
    std::shared_ptr<const std::vector<char>> getChunk(const Vec3i& c) {
        const std::string path = chunkPath(c);
        {
            std::lock_guard<std::mutex> lock(mMutex);
            auto it = mCache.find(path);
            if (it != mCache.end()) {
                mLru.splice(mLru.begin(), mLru, it->second.second);
                return it->second.first;
            }
        }
        const size_t fe = fileElemBytes(mA.elem);
        std::vector<char> raw(mChunkVoxels * fe);
        if (!fileExists(path)) {
            fillRaw(raw);
        } else {
            decompress(slurp(path), raw, path);
            if (mA.bigEndian && fe > 1) byteSwapInPlace(raw.data(), mChunkVoxels, fe);
        }
        // The spatial block for the fixed leading indices.
        const size_t n = mA.shape.size();
        uint64_t spatial = uint64_t(mChunk[0]) * mChunk[1] * mChunk[2];
        uint64_t offset = 0;
        for (size_t i = 0; i + 3 < n; ++i) {
            uint64_t stride = 1;
            for (size_t k = i + 1; k < n; ++k) stride *= uint64_t(mA.chunks[k]);
            offset += uint64_t(mFixed[i] % mA.chunks[i]) * stride;
        }
        auto out = std::make_shared<std::vector<char>>(spatial * dtypeBytes(mInfo.dtype));
        convert(raw.data() + offset * fe, out->data(), spatial);
        std::lock_guard<std::mutex> lock(mMutex);
        mLru.push_front(path);
        mCache[path] = {out, mLru.begin()};
        mCached += out->size();
        while (mCached > mCacheBytes && mLru.size() > 1) {
            auto victim = mCache.find(mLru.back());
            mCached -= victim->second.first->size();
            mCache.erase(victim);
            mLru.pop_back();
        }
        return out;
    }
    void fillRaw(std::vector<char>& raw) const {
        dispatchFile([&](auto tag) {
            using T = decltype(tag);
            T v = T(mA.fill);
            T* p = reinterpret_cast<T*>(raw.data());
            std::fill(p, p + mChunkVoxels, v);
        });
    }
    template <typename F>
    void dispatchFile(F&& f) const {
        dispatchFileElem(mA.elem, std::forward<F>(f));
    }
    void convert(const char* src, char* dst, uint64_t n) const {
        dispatchFile([&](auto tag) {
            using S = decltype(tag);
            const S* s = reinterpret_cast<const S*>(src);
            dispatchDType(mInfo.dtype, [&](auto t2) {
                using D = decltype(t2);
                D* d = reinterpret_cast<D*>(dst);
                for (uint64_t i = 0; i < n; ++i) d[i] = D(s[i]);
            });
        });
    }
    void decompress(const std::string& comp, std::vector<char>& raw,
                    const std::string& path) const {
        const size_t want = raw.size();
        auto bad = [&](const std::string& why) {
            return FormatError(fmt::format("'{}': chunk does not decode ({}): {}", path,
                                           mA.compressor.empty() ? "raw" : mA.compressor, why));
        };
        if (mA.compressor.empty()) {
            if (comp.size() != want)
                throw bad(fmt::format("{} bytes, expected {}", comp.size(), want));
            std::memcpy(raw.data(), comp.data(), want);
        } else if (mA.compressor == "zstd") {
            size_t r = ZSTD_decompress(raw.data(), want, comp.data(), comp.size());
            if (ZSTD_isError(r) || r != want)
                throw bad(ZSTD_isError(r) ? ZSTD_getErrorName(r) : "short");
        } else if (mA.compressor == "blosc") {
            int r = blosc_decompress_ctx(comp.data(), raw.data(), want, 1);
            if (r != int(want)) throw bad(fmt::format("blosc returned {}", r));
        } else {  // zlib or gzip
            z_stream zs{};
            if (inflateInit2(&zs, mA.compressor == "gzip" ? 16 + MAX_WBITS : MAX_WBITS) != Z_OK)
                throw bad("inflateInit");
            zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(comp.data()));
            zs.avail_in = uInt(comp.size());
            zs.next_out = reinterpret_cast<Bytef*>(raw.data());
            zs.avail_out = uInt(want);
            int r = inflate(&zs, Z_FINISH);
            size_t got = zs.total_out;
            inflateEnd(&zs);
            if (r != Z_STREAM_END || got != want)
                throw bad(fmt::format("zlib status {}, {} of {} bytes", r, got, want));
        }
    }

    ZarrArray mA;
    VolumeInfo mInfo;
    std::vector<int64_t> mFixed;
    int64_t mChunk[3];
    uint64_t mChunkVoxels = 1;
    uint64_t mCacheBytes;
    std::mutex mMutex;
    std::list<std::string> mLru;
    std::map<std::string,
             std::pair<std::shared_ptr<const std::vector<char>>, std::list<std::string>::iterator>>
        mCache;
    uint64_t mCached = 0;
};

}  // namespace

bool isZarr(const std::string& path) {
    return fileExists(path + "/.zarray") || fileExists(path + "/.zattrs") ||
           fileExists(path + "/.zgroup");
}

std::unique_ptr<VolumeSource> openZarr(const std::string& path, const SourceOptions& opts) {
    std::string arrayDir = path;
    std::vector<std::string> axisNames;
    std::vector<std::string> axisUnits;
    std::vector<double> scale, translation;
    if (!fileExists(path + "/.zarray")) {
        // OME-Zarr group: multiscales[0].datasets[0] is the finest level.
        if (!fileExists(path + "/.zattrs"))
            throw FormatError(
                fmt::format("'{}': neither .zarray nor .zattrs (not a Zarr v2 store)", path));
        json attrs = parseJson(path + "/.zattrs");
        try {
            const json& ms = attrs.at("multiscales").at(0);
            for (const auto& ax : ms.value("axes", json::array())) {
                if (ax.is_string()) {
                    axisNames.push_back(ax.get<std::string>());
                    axisUnits.push_back("");
                } else {
                    axisNames.push_back(ax.value("name", ""));
                    axisUnits.push_back(ax.value("unit", ""));
                }
            }
            const json& ds = ms.at("datasets").at(0);
            arrayDir = path + "/" + ds.at("path").get<std::string>();
            auto applyTransforms = [&](const json& list) {
                for (const auto& t : list) {
                    std::string type = t.value("type", "");
                    if (type == "scale") {
                        auto s = t.at("scale").get<std::vector<double>>();
                        if (scale.empty()) scale.assign(s.size(), 1.0);
                        for (size_t i = 0; i < s.size() && i < scale.size(); ++i) scale[i] *= s[i];
                    } else if (type == "translation") {
                        auto tr = t.at("translation").get<std::vector<double>>();
                        if (translation.empty()) translation.assign(tr.size(), 0.0);
                        for (size_t i = 0; i < tr.size() && i < translation.size(); ++i)
                            translation[i] += tr[i];
                    }
                }
            };
            if (ds.contains("coordinateTransformations"))
                applyTransforms(ds["coordinateTransformations"]);
            if (ms.contains("coordinateTransformations"))
                applyTransforms(ms["coordinateTransformations"]);
        } catch (const json::exception& e) {
            throw FormatError(fmt::format("'{}': bad OME-Zarr multiscales metadata: {}",
                                          path + "/.zattrs", e.what()));
        }
    }
    ZarrArray a = openArray(arrayDir);
    const size_t n = a.shape.size();
    if (!axisNames.empty() && axisNames.size() != n)
        throw FormatError(fmt::format("'{}': {} axes in .zattrs but {} dimensions in the array",
                                      path, axisNames.size(), n));
    // Leading (non-spatial) axes: time and channel are chosen; others must have size 1.
    std::vector<int64_t> fixed(n, 0);
    int64_t channels = 1, timePoints = 1;
    for (size_t i = 0; i + 3 < n; ++i) {
        std::string name = axisNames.empty() ? "" : axisNames[i];
        int64_t pick = 0;
        const bool isTime = name == "t" || (axisNames.empty() && i + 5 == n);
        const bool isChannel = name == "c" || (axisNames.empty() && i + 4 == n);
        if (isTime) {
            pick = opts.timeIndex;
            timePoints = a.shape[i];
        } else if (isChannel) {
            pick = opts.channelIndex;
            channels = a.shape[i];
        }
        if (pick < 0 || pick >= a.shape[i])
            throw UsageError(fmt::format("'{}': axis '{}' has {} entries; asked for index {}", path,
                                         name.empty() ? std::to_string(i) : name, a.shape[i],
                                         pick));
        fixed[i] = pick;
    }
    VolumeInfo info;
    info.channels = channels;
    info.timePoints = timePoints;
    info.channel = channels > 1 ? opts.channelIndex : 0;
    info.timePoint = timePoints > 1 ? opts.timeIndex : 0;
    info.dims = {a.shape[n - 1], a.shape[n - 2], a.shape[n - 3]};
    validateDims(info.dims, path);
    info.dtype = storedTypeFor(a.elem);
    info.background = castToDType(info.dtype, a.fill);
    info.sourcePath = path;
    info.sourceFormat = "zarr";
    Vec3d sp{1, 1, 1}, org{0, 0, 0};
    for (int k = 0; k < 3; ++k) {
        size_t axis = n - 1 - size_t(k);
        double mm = axisUnits.empty() ? 1.0 : unitToMm(axisUnits[axis]);
        if (scale.size() == n) sp[k] = scale[axis] * mm;
        if (translation.size() == n) org[k] = translation[axis] * mm;
        if (opts.spacing[k] > 0) sp[k] = opts.spacing[k];
    }
    info.affine = Mat4::translate(org[0], org[1], org[2]) * Mat4::scale(sp[0], sp[1], sp[2]);
    if (a.elem != FileElem::U8 && a.elem != FileElem::U16 && a.elem != FileElem::I16 &&
        a.elem != FileElem::F32)
        info.notes.push_back(
            fmt::format("{} voxels converted to {}", fileElemName(a.elem), dtypeName(info.dtype)));
    uint64_t chunkBytes = 1;
    for (int64_t c : a.chunks) chunkBytes *= uint64_t(c);
    chunkBytes *= fileElemBytes(a.elem);
    uint64_t cache = std::max<uint64_t>(opts.memoryBudgetBytes / 8, 4 * chunkBytes);
    return std::make_unique<ZarrSource>(std::move(a), std::move(info), std::move(fixed), cache);
}

}  // namespace brickray
