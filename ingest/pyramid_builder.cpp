#include "pyramid_builder.h"

#include <tbb/enumerable_thread_specific.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <xxhash.h>

#include <atomic>
#include <chrono>
#include <ctime>
#include <limits>
#include <mutex>
#include <thread>

#include "brick_codec.h"
#include "brick_index.h"
#include "brick_layout.h"
#include "file_io.h"
#include "log.h"
#include "morton.h"
#include "progress.h"
#include "store_reader.h"

namespace brickray {

Downsample parseDownsample(const std::string& name) {
    if (name == "mean") return Downsample::Mean;
    if (name == "max") return Downsample::Max;
    if (name == "min") return Downsample::Min;
    throw UsageError(fmt::format("unknown downsample filter '{}' (mean, max, min)", name));
}

const char* downsampleName(Downsample d) {
    switch (d) {
        case Downsample::Mean:
            return "mean";
        case Downsample::Max:
            return "max";
        case Downsample::Min:
            return "min";
    }
    return "?";
}

namespace {

/// One level's bricks as they are written to the scratch file.
struct LevelState {
    Vec3i dims, bricks;
    std::vector<BrickRecord> records;  ///< offsets point into the scratch file until assembly
    BrickIndex index;
    std::mutex mutex;
    const BrickRecord* find(const Vec3i& b) const {
        for (int a = 0; a < 3; ++a)
            if (b[a] < 0 || b[a] >= bricks[a]) return nullptr;
        int64_t n = index.find(b);
        return n < 0 ? nullptr : &records[size_t(n)];
    }
};

/// Level l+1 seen as a VolumeSource, computed from level l's finished bricks.
class DownsampledLevel : public VolumeSource {
  public:
    DownsampledLevel(const LevelState& child, const VolumeInfo& base, int level, int brickEdge,
                     Downsample filter, const File& scratch)
        : mChild(child), mB(brickEdge), mFilter(filter), mScratch(scratch) {
        mInfo = base;
        mInfo.dims = levelDims(base.dims, level);
    }
    const VolumeInfo& info() const override { return mInfo; }
    bool threadSafe() const override { return true; }

    bool isBackground(const Box3& box) const override {
        Box3 cb = childBox(box);
        Box3 bricks = bricksOverlapping(cb, mB);
        for (int64_t k = bricks.lo[2]; k < bricks.hi[2]; ++k)
            for (int64_t j = bricks.lo[1]; j < bricks.hi[1]; ++j)
                for (int64_t i = bricks.lo[0]; i < bricks.hi[0]; ++i)
                    if (mChild.find({i, j, k})) return false;
        return true;
    }

    void read(const Box3& box, void* dst) override {
        Box3 cb = childBox(box);
        const size_t eb = dtypeBytes(mInfo.dtype);
        std::vector<char> child(cb.count() * eb);
        const uint64_t brickBytes = uint64_t(mB + 2) * (mB + 2) * (mB + 2) * eb;
        assembleRegion(
            mChild.dims, mB, mInfo.dtype, mInfo.background, cb, child.data(),
            [&](const Vec3i& b) { return mChild.find(b); },
            [&](const BrickRecord& r, void* out) {
                std::vector<char> buf(r.size);
                mScratch.readAt(buf.data(), r.size, r.offset, "scratch brick");
                decodeBrick(buf.data(), r.size, Codec(r.codec), out, brickBytes, "scratch brick");
            });
        dispatchDType(mInfo.dtype, [&](auto tag) {
            using T = decltype(tag);
            downsample<T>(static_cast<const T*>(static_cast<const void*>(child.data())), cb,
                          static_cast<T*>(dst), box);
        });
    }

  private:
    Box3 childBox(const Box3& box) const {
        Box3 cb;
        for (int a = 0; a < 3; ++a) {
            cb.lo[a] = 2 * box.lo[a];
            cb.hi[a] = std::min(2 * box.hi[a], mChild.dims[a]);
        }
        return cb;
    }
    template <typename T>
    void downsample(const T* child, const Box3& cb, T* out, const Box3& box) const {
        const int64_t cx = cb.extent(0), cy = cb.extent(1);
        const Vec3i& cd = mChild.dims;
        tbb::parallel_for(box.lo[2], box.hi[2], [&](int64_t z) {
            int64_t zs[2] = {2 * z, std::min(2 * z + 1, cd[2] - 1)};
            for (int64_t y = box.lo[1]; y < box.hi[1]; ++y) {
                int64_t ys[2] = {2 * y, std::min(2 * y + 1, cd[1] - 1)};
                T* o = out + (size_t(z - box.lo[2]) * box.extent(1) + size_t(y - box.lo[1])) *
                                 box.extent(0);
                for (int64_t x = box.lo[0]; x < box.hi[0]; ++x) {
                    int64_t xs[2] = {2 * x, std::min(2 * x + 1, cd[0] - 1)};
                    double sum = 0;
                    int64_t isum = 0;
                    T mn = std::numeric_limits<T>::max(), mx = std::numeric_limits<T>::lowest();
                    for (int c = 0; c < 8; ++c) {
                        T v = child[(size_t(zs[c >> 2] - cb.lo[2]) * cy +
                                     size_t(ys[(c >> 1) & 1] - cb.lo[1])) *
                                        cx +
                                    size_t(xs[c & 1] - cb.lo[0])];
                        if constexpr (std::is_floating_point_v<T>)
                            sum += double(v);
                        else
                            isum += int64_t(v);
                        mn = std::min(mn, v);
                        mx = std::max(mx, v);
                    }
                    T r;
                    if (mFilter == Downsample::Max)
                        r = mx;
                    else if (mFilter == Downsample::Min)
                        r = mn;
                    else if constexpr (std::is_floating_point_v<T>)
                        r = T(sum / 8.0);
                    else
                        r = T(roundedMean(isum, 8));
                    o[x - box.lo[0]] = r;
                }
            }
        });
    }

    const LevelState& mChild;
    VolumeInfo mInfo;
    int mB;
    Downsample mFilter;
    const File& mScratch;
};

template <typename T>
bool allEqual(const T* p, size_t n, T v) {
    for (size_t i = 0; i < n; ++i)
        if (!(p[i] == v)) return false;
    return true;
}

/// Replaces NaN by background and +-Inf by +-max float inside region; counts them in interior.
void sanitizeFloats(float* data, const Box3& region, const Box3& interior, float background,
                    std::atomic<uint64_t>& nanCount, std::atomic<uint64_t>& infCount) {
    const int64_t rx = region.extent(0), ry = region.extent(1);
    tbb::parallel_for(region.lo[2], region.hi[2], [&](int64_t z) {
        uint64_t nans = 0, infs = 0;
        for (int64_t y = region.lo[1]; y < region.hi[1]; ++y) {
            float* row = data + (size_t(z - region.lo[2]) * ry + size_t(y - region.lo[1])) * rx;
            bool rowInside = z >= interior.lo[2] && z < interior.hi[2] && y >= interior.lo[1] &&
                             y < interior.hi[1];
            for (int64_t x = 0; x < rx; ++x) {
                float& v = row[x];
                if (std::isfinite(v)) continue;
                bool inside = rowInside && x + region.lo[0] >= interior.lo[0] &&
                              x + region.lo[0] < interior.hi[0];
                if (std::isnan(v)) {
                    v = background;
                    nans += inside;
                } else {
                    v = v > 0 ? std::numeric_limits<float>::max()
                              : std::numeric_limits<float>::lowest();
                    infs += inside;
                }
            }
        }
        nanCount += nans;
        infCount += infs;
    });
}

std::string isoNow() {
    std::time_t t = std::time(nullptr);
    char buf[32];
    std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", std::gmtime(&t));
    return buf;
}

/// XXH3-64 of a whole file, read in the background while the pyramid builds.
std::string hashFile(const std::string& path, uint64_t& bytes) {
    File f = File::openRead(path);
    XXH3_state_t* st = XXH3_createState();
    XXH3_64bits_reset(st);
    std::vector<char> buf(4 << 20);
    uint64_t off = 0;
    while (true) {
        size_t n = f.readSomeAt(buf.data(), buf.size(), off);
        if (n == 0) break;
        XXH3_64bits_update(st, buf.data(), n);
        off += n;
    }
    uint64_t h = XXH3_64bits_digest(st);
    XXH3_freeState(st);
    bytes = off;
    return fmt::format("xxh3-64:{:016x}", h);
}

}  // namespace

BuildSummary buildStore(VolumeSource& src, const std::string& outPath, const BuildOptions& opts) {
    auto t0 = std::chrono::steady_clock::now();
    const VolumeInfo& info = src.info();
    validateDims(info.dims, info.sourcePath);
    const int B = opts.brickEdge;
    if (B < 8 || B > 256) throw UsageError(fmt::format("--brick {} is out of range (8..256)", B));
    if (!std::isfinite(info.background))
        throw UsageError(fmt::format("'{}': background value must be finite", info.sourcePath));
    std::unique_ptr<tbb::global_control> threadLimit;
    if (opts.threads > 0)
        threadLimit = std::make_unique<tbb::global_control>(
            tbb::global_control::max_allowed_parallelism, size_t(opts.threads));
    const int L = levelCount(info.dims, B);
    const size_t eb = dtypeBytes(info.dtype);
    const uint64_t E = uint64_t(B + 2);
    const uint64_t brickBytes = E * E * E * eb;
    {
        Vec3i g = brickGridDims(info.dims, B);
        for (int a = 0; a < 3; ++a)
            if (g[a] > kMortonMaxCoord)
                throw UsageError(
                    fmt::format("'{}': {} bricks along axis {} exceed the Morton "
                                "limit; use a larger --brick",
                                info.sourcePath, g[a], a));
    }

    // Output first, so an unwritable destination fails before any work.
    AtomicOutputFile out(outPath);
    File scratch = File::createAnonymous(parentDirectory(outPath), outPath + " (scratch)");
    std::string scratchName;
    if (!scratch.isOpen()) {
        scratchName = outPath + ".scratch-" + std::to_string(::getpid());
        scratch = File::create(scratchName);
        removeQuietly(scratchName);  // unlinked: the open descriptor keeps it until we finish
    }
    std::atomic<uint64_t> scratchEnd{0};

    // Source checksum in the background.
    std::string sourceChecksum;
    uint64_t sourceBytes = 0;
    std::exception_ptr hashError;
    std::thread hasher;
    if (!info.sourceFile.empty())
        hasher = std::thread([&] {
            try {
                sourceChecksum = hashFile(info.sourceFile, sourceBytes);
            } catch (...) {
                hashError = std::current_exception();
            }
        });
    struct Join {
        std::thread& t;
        ~Join() {
            if (t.joinable()) t.join();
        }
    } joinHasher{hasher};

    BuildSummary summary;
    summary.levels.resize(size_t(L));
    summary.notes = info.notes;
    std::vector<std::unique_ptr<LevelState>> levels;
    std::atomic<uint64_t> nanCount{0}, infCount{0};
    ProgressReporter progress(opts.progress);
    // Integer types: exact per-value counts of level-0 interiors, gathered while bricking.
    const bool isFloat = info.dtype == DType::Float32;
    const size_t valueBins = info.dtype == DType::UInt8 ? 256 : isFloat ? 0 : 65536;
    const int64_t valueBase = info.dtype == DType::Int16 ? 32768 : 0;
    tbb::enumerable_thread_specific<std::vector<uint64_t>> valueCounts(
        std::vector<uint64_t>(valueBins, 0));
    std::atomic<uint64_t> countedVoxels{0};
    const size_t threads = size_t(tbb::this_task_arena::max_concurrency());

    for (int l = 0; l < L; ++l) {
        auto state = std::make_unique<LevelState>();
        state->dims = levelDims(info.dims, l);
        state->bricks = brickGridDims(state->dims, B);
        std::unique_ptr<DownsampledLevel> down;
        VolumeSource* source = &src;
        if (l > 0) {
            down = std::make_unique<DownsampledLevel>(*levels.back(), info, l, B, opts.downsample,
                                                      scratch);
            source = down.get();
        }

        // Tile plan: a tile is tx*ty bricks of one brick layer; halve until it fits the budget.
        int64_t tx = state->bricks[0], ty = state->bricks[1];
        auto tileCost = [&](int64_t x, int64_t y) {
            uint64_t region = uint64_t(x * B + 2) * uint64_t(y * B + 2) * E * eb;
            uint64_t child =
                l > 0 ? uint64_t(2 * x * B + 4) * uint64_t(2 * y * B + 4) * (2 * E) * eb : 0;
            return region + child + threads * brickBytes * 4;
        };
        while (tileCost(tx, ty) > opts.memoryBudgetBytes / 2 && (tx > 1 || ty > 1)) {
            if (tx >= ty)
                tx = (tx + 1) / 2;
            else
                ty = (ty + 1) / 2;
        }
        summary.workingSetBytes = std::max(summary.workingSetBytes, tileCost(tx, ty));
        const uint64_t levelBricks =
            uint64_t(state->bricks[0]) * state->bricks[1] * state->bricks[2];
        progress.begin(fmt::format("level {}", l), levelBricks);

        std::vector<char> region;
        LevelSummary& ls = summary.levels[size_t(l)];
        std::atomic<uint64_t> storedCount{0}, constantCount{0}, storedBytes{0};
        tbb::enumerable_thread_specific<std::vector<char>> brickBuf, encodeBuf;
        const LevelState* childLevel = l > 0 ? levels.back().get() : nullptr;

        for (int64_t k = 0; k < state->bricks[2]; ++k)
            for (int64_t j0 = 0; j0 < state->bricks[1]; j0 += ty)
                for (int64_t i0 = 0; i0 < state->bricks[0]; i0 += tx) {
                    const int64_t i1 = std::min(i0 + tx, state->bricks[0]);
                    const int64_t j1 = std::min(j0 + ty, state->bricks[1]);
                    const int64_t nTile = (i1 - i0) * (j1 - j0);
                    Box3 interior{
                        {i0 * B, j0 * B, k * B},
                        {std::min(i1 * B, state->dims[0]), std::min(j1 * B, state->dims[1]),
                         std::min((k + 1) * B, state->dims[2])}};
                    Box3 rb;
                    for (int a = 0; a < 3; ++a) {
                        rb.lo[a] = std::max<int64_t>(interior.lo[a] - 1, 0);
                        rb.hi[a] = std::min<int64_t>(interior.hi[a] + 1, state->dims[a]);
                    }
                    if (source->isBackground(rb)) {
                        progress.update(uint64_t(nTile), rb.count() * eb);
                        continue;
                    }
                    region.resize(rb.count() * eb);
                    source->read(rb, region.data());
                    if (l == 0 && info.dtype == DType::Float32)
                        sanitizeFloats(reinterpret_cast<float*>(region.data()), rb, interior,
                                       float(info.background), nanCount, infCount);

                    tbb::parallel_for(int64_t(0), nTile, [&](int64_t n) {
                        Vec3i b{i0 + n % (i1 - i0), j0 + n / (i1 - i0), k};
                        Box3 ab = brickApronBox(b, B, state->dims);
                        // Children (for the "parent of a stored brick is recorded" rule).
                        bool hasChildren = false;
                        double cMin = std::numeric_limits<double>::infinity(), cMax = -cMin;
                        if (childLevel) {
                            for (int c = 0; c < 8; ++c) {
                                const BrickRecord* cr =
                                    childLevel->find({2 * b[0] + (c & 1), 2 * b[1] + ((c >> 1) & 1),
                                                      2 * b[2] + (c >> 2)});
                                if (!cr) continue;
                                hasChildren = true;
                                cMin = std::min(cMin, cr->subtreeMin);
                                cMax = std::max(cMax, cr->subtreeMax);
                            }
                        }
                        if (!hasChildren && source->isBackground(ab)) return;
                        auto& buf = brickBuf.local();
                        buf.resize(brickBytes);
                        extractBrick(region.data(), rb, eb, b, B, state->dims, buf.data());
                        BrickRecord rec{};
                        rec.morton = mortonEncode(uint64_t(b[0]), uint64_t(b[1]), uint64_t(b[2]));
                        bool constant = false;
                        dispatchDType(info.dtype, [&](auto tag) {
                            using T = decltype(tag);
                            const T* p = reinterpret_cast<const T*>(buf.data());
                            const size_t nv = E * E * E;
                            T mn = p[0], mx = p[0];
                            for (size_t v = 1; v < nv; ++v) {
                                mn = p[v] < mn ? p[v] : mn;
                                mx = p[v] > mx ? p[v] : mx;
                            }
                            rec.minValue = double(mn);
                            rec.maxValue = double(mx);
                            constant = mn == mx;
                            if constexpr (!std::is_floating_point_v<T>) {
                                if (l != 0) return;
                                Box3 in = brickInteriorBox(b, B, state->dims);
                                countedVoxels += in.count();
                                auto& h = valueCounts.local();
                                if (constant) {
                                    h[size_t(int64_t(mn) + valueBase)] += in.count();
                                    return;
                                }
                                for (int64_t z = 0; z < in.extent(2); ++z)
                                    for (int64_t y = 0; y < in.extent(1); ++y) {
                                        const T* row =
                                            p + (size_t(z + 1) * E + size_t(y + 1)) * E + 1;
                                        for (int64_t x = 0; x < in.extent(0); ++x)
                                            ++h[size_t(int64_t(row[x]) + valueBase)];
                                    }
                            }
                        });
                        if (constant && rec.minValue == castToDType(info.dtype, info.background) &&
                            !hasChildren)
                            return;  // empty: no record
                        if (constant) {
                            rec.flags = kBrickConstant;
                            ++constantCount;
                        } else {
                            auto& enc = encodeBuf.local();
                            rec.codec =
                                uint8_t(encodeBrick(buf.data(), brickBytes, opts.compression, enc));
                            rec.size = uint32_t(enc.size());
                            rec.checksum = checksum64(enc.data(), enc.size());
                            rec.offset = scratchEnd.fetch_add(enc.size());
                            scratch.writeAt(enc.data(), enc.size(), rec.offset);
                            rec.flags = kBrickStored;
                            ++storedCount;
                            storedBytes += enc.size();
                        }
                        rec.subtreeMin = std::min(rec.minValue, cMin);
                        rec.subtreeMax = std::max(rec.maxValue, cMax);
                        std::lock_guard<std::mutex> lock(state->mutex);
                        state->records.push_back(rec);
                    });
                    progress.update(uint64_t(nTile), rb.count() * eb);
                }
        progress.end();
        std::sort(state->records.begin(), state->records.end(),
                  [](const BrickRecord& a, const BrickRecord& b) { return a.morton < b.morton; });
        state->index.build(state->records);
        ls.stored = storedCount;
        ls.constant = constantCount;
        ls.storedBytes = storedBytes;
        ls.empty = levelBricks - ls.stored - ls.constant;
        summary.storedBytes += ls.storedBytes;
        levels.push_back(std::move(state));
    }

    // Metadata (the source checksum must be finished first).
    if (hasher.joinable()) hasher.join();
    if (hashError) std::rethrow_exception(hashError);
    StoreMeta meta;
    meta.sourceChecksum = sourceChecksum;
    meta.sourceBytes = sourceBytes;
    meta.dims = info.dims;
    meta.dtype = info.dtype;
    meta.affine = info.affine;
    meta.background = castToDType(info.dtype, info.background);
    meta.valueScale = info.valueScale;
    meta.valueOffset = info.valueOffset;
    meta.brickEdge = B;
    meta.downsample = downsampleName(opts.downsample);
    meta.compression = codecName(opts.compression);
    meta.sourcePath = info.sourcePath;
    meta.sourceFormat = info.sourceFormat;
    meta.sourceFile = info.sourceFile;
    meta.nanCount = nanCount;
    meta.infCount = infCount;
    meta.notes = info.notes;
    meta.toolVersion = toolVersion();
    meta.created = isoNow();

    // Value range and histogram of level 0 (from its bricks' interiors).
    const LevelState& l0 = *levels[0];
    {
        double mn = std::numeric_limits<double>::infinity(), mx = -mn;
        for (const auto& r : l0.records) {
            mn = std::min(mn, r.minValue);
            mx = std::max(mx, r.maxValue);
        }
        if (summary.levels[0].empty > 0 || l0.records.empty()) {
            mn = std::min(mn, meta.background);
            mx = std::max(mx, meta.background);
        }
        meta.valueMin = mn;
        meta.valueMax = mx;
        meta.histogram.lo = mn;
        meta.histogram.hi = mx;
        auto binOf = [&](double v) -> size_t {
            if (mx <= mn) return 0;
            double f = isFloat ? (v - mn) / (mx - mn) : (v - mn) / (mx - mn + 1);
            return std::min<size_t>(kHistogramBins - 1, size_t(std::max(0.0, f * kHistogramBins)));
        };
        tbb::enumerable_thread_specific<std::vector<uint64_t>> hist(
            std::vector<uint64_t>(kHistogramBins, 0));
        std::atomic<uint64_t> counted{0};
        if (!isFloat) {
            // Reduce the exact per-value counts to the stored bins.
            auto& h = hist.local();
            for (const auto& vc : valueCounts)
                for (size_t v = 0; v < valueBins; ++v)
                    if (vc[v]) h[binOf(double(int64_t(v) - valueBase))] += vc[v];
            counted = countedVoxels.load();
        } else
            tbb::parallel_for(size_t(0), l0.records.size(), [&](size_t n) {
                const BrickRecord& r = l0.records[n];
                Vec3i b = mortonDecode(r.morton);
                Box3 in = brickInteriorBox(b, B, info.dims);
                auto& h = hist.local();
                counted += in.count();
                if (r.flags == kBrickConstant) {
                    h[binOf(r.minValue)] += in.count();
                    return;
                }
                std::vector<char> st(r.size), raw(brickBytes);
                scratch.readAt(st.data(), r.size, r.offset, "scratch brick");
                decodeBrick(st.data(), r.size, Codec(r.codec), raw.data(), brickBytes,
                            "scratch brick");
                dispatchDType(info.dtype, [&](auto tag) {
                    using T = decltype(tag);
                    const T* p = reinterpret_cast<const T*>(raw.data());
                    for (int64_t z = in.lo[2]; z < in.hi[2]; ++z)
                        for (int64_t y = in.lo[1]; y < in.hi[1]; ++y)
                            for (int64_t x = in.lo[0]; x < in.hi[0]; ++x)
                                ++h[binOf(double(
                                    p[(size_t(z - in.lo[2] + 1) * E + size_t(y - in.lo[1] + 1)) *
                                          E +
                                      size_t(x - in.lo[0] + 1)]))];
                });
            });
        meta.histogram.counts.assign(kHistogramBins, 0);
        for (const auto& h : hist)
            for (int i = 0; i < kHistogramBins; ++i)
                meta.histogram.counts[size_t(i)] += h[size_t(i)];
        uint64_t total = uint64_t(info.dims[0]) * info.dims[1] * info.dims[2];
        meta.histogram.counts[binOf(meta.background)] += total - counted;
    }

    // Layout: preamble, metadata, index (coarsest level first), aligned data in the same order.
    meta.levels.resize(size_t(L));
    uint64_t totalRecords = 0;
    for (int l = 0; l < L; ++l) {
        LevelMeta& lm = meta.levels[size_t(l)];
        lm.dims = levels[size_t(l)]->dims;
        lm.bricks = levels[size_t(l)]->bricks;
        lm.recordCount = levels[size_t(l)]->records.size();
        lm.storedBricks = summary.levels[size_t(l)].stored;
        lm.constantBricks = summary.levels[size_t(l)].constant;
        lm.dataBytes = summary.levels[size_t(l)].storedBytes;
        totalRecords += lm.recordCount;
    }
    // The metadata's size depends on the offsets it holds; iterate until it is stable.
    std::string metaText;
    uint64_t indexOffset = 0, dataOffset = 0;
    for (int iter = 0; iter < 8; ++iter) {
        metaText = metaToJson(meta);
        // Pad so small offset changes do not change the size.
        metaText.append(64 - metaText.size() % 64, ' ');
        uint64_t newIndexOffset = kPreambleBytes + metaText.size();
        uint64_t newDataOffset = (newIndexOffset + totalRecords * 64 + kDataAlignment - 1) /
                                 kDataAlignment * kDataAlignment;
        if (newIndexOffset == indexOffset && newDataOffset == dataOffset) break;
        indexOffset = newIndexOffset;
        dataOffset = newDataOffset;
        uint64_t ro = indexOffset, dofs = dataOffset;
        for (int l = L - 1; l >= 0; --l) {
            meta.levels[size_t(l)].indexOffset = ro;
            meta.levels[size_t(l)].dataOffset = dofs;
            ro += meta.levels[size_t(l)].recordCount * 64;
            dofs += meta.levels[size_t(l)].dataBytes;
        }
    }
    std::vector<BrickRecord> index;
    index.reserve(totalRecords);
    std::vector<std::pair<uint64_t, uint64_t>> copies;  // scratch offset, final offset (by rec)
    for (int l = L - 1; l >= 0; --l) {
        uint64_t dofs = meta.levels[size_t(l)].dataOffset;
        for (BrickRecord r : levels[size_t(l)]->records) {
            if (r.flags == kBrickStored) {
                copies.emplace_back(r.offset, dofs);
                r.offset = dofs;
                dofs += r.size;
            }
            index.push_back(r);
        }
    }
    uint64_t dataEnd = dataOffset + summary.storedBytes;
    Preamble pre{};
    std::memcpy(pre.magic, kStoreMagic, 8);
    pre.versionMajor = kFormatMajor;
    pre.versionMinor = kFormatMinor;
    pre.metadataOffset = kPreambleBytes;
    pre.metadataSize = metaText.size();
    pre.indexOffset = indexOffset;
    pre.indexSize = totalRecords * 64;
    pre.fileSize = dataEnd + kTrailerBytes;
    XXH3_state_t* st = XXH3_createState();
    XXH3_64bits_reset(st);
    XXH3_64bits_update(st, &pre, offsetof(Preamble, checksum));
    XXH3_64bits_update(st, metaText.data(), metaText.size());
    XXH3_64bits_update(st, index.data(), index.size() * 64);
    pre.checksum = XXH3_64bits_digest(st);
    XXH3_freeState(st);

    // Write: header, index, bricks (coarse levels first, Morton within a level), trailer.
    File& f = out.file();
    progress.begin("write", copies.size());
    f.writeAt(&pre, sizeof pre, 0);
    f.writeAt(metaText.data(), metaText.size(), kPreambleBytes);
    f.writeAt(index.data(), index.size() * 64, indexOffset);
    if (dataOffset > indexOffset + index.size() * 64) {
        std::vector<char> pad(dataOffset - indexOffset - index.size() * 64, 0);
        f.writeAt(pad.data(), pad.size(), indexOffset + index.size() * 64);
    }
    {
        size_t n = 0;
        for (const BrickRecord& r : index) {
            if (r.flags != kBrickStored) continue;
            f.copyFrom(scratch, copies[n].first, r.size, copies[n].second);
            ++n;
            if ((n & 1023) == 0) progress.update(1024, 0);
        }
    }
    char trailer[kTrailerBytes];
    std::memcpy(trailer, kTrailerMagic, 8);
    std::memcpy(trailer + 8, &pre.checksum, 8);
    f.writeAt(trailer, kTrailerBytes, dataEnd);
    progress.end();
    out.commit();

    summary.fileBytes = pre.fileSize;
    summary.denseBytes = uint64_t(info.dims[0]) * info.dims[1] * info.dims[2] * eb;
    summary.nanCount = nanCount;
    summary.infCount = infCount;
    if (summary.nanCount || summary.infCount)
        summary.notes.push_back(
            fmt::format("{} NaN voxels set to the background value, {} "
                        "infinite voxels clamped to the float range",
                        summary.nanCount, summary.infCount));
    summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    summary.peakRssBytes = peakRssBytes();
    return summary;
}

}  // namespace brickray
