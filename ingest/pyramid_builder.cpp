// One read of the source:
//  1. Level 1 is built tile by tile from source regions, classifying and encoding the level-0
//     bricks they cover on the way (empty / constant / stored, min/max, histogram); each
//     coarser level is built from the one below it. Every stored brick goes into an unlinked
//     scratch file as it is encoded.
//  2. The store is written: header and index space, the coarse levels and then level 0 copied
//     from scratch in Morton order. The header, metadata and index are filled in last.
// Several processes (BuildOptions::group) split the work by Morton ranges of subtrees: each
// rank builds level 1 and level 0 for its own subtrees; rank 0 gathers level 1, builds the
// levels above it, and the ranks place their level 0 one after another in the store.
#include "pyramid_builder.h"

#include <tbb/enumerable_thread_specific.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <xxhash.h>

#include <array>
#include <atomic>
#include <chrono>
#include <ctime>
#include <limits>
#include <mutex>
#include <optional>
#include <thread>

#include "brick_codec.h"
#include "brick_index.h"
#include "brick_layout.h"
#include "core/bytes.h"
#include "core/log.h"
#include "core/morton.h"
#include "core/progress.h"
#include "file_io.h"
#include "store_reader.h"

namespace brickray {

Downsample parseDownsample(const std::string& name) {
    if (name == "mean") return Downsample::Mean;
    if (name == "max") return Downsample::Max;
    if (name == "min") return Downsample::Min;
    if (name == "mode") return Downsample::Mode;
    throw SettingError("downsample",
                       fmt::format(": unknown filter '{}' (mean, max, min, mode)", name));
}

const char* downsampleName(Downsample d) {
    switch (d) {
        case Downsample::Mean:
            return "mean";
        case Downsample::Max:
            return "max";
        case Downsample::Min:
            return "min";
        case Downsample::Mode:
            return "mode";
    }
    return "?";
}

namespace {

/// One level's bricks: records (scratch offsets until assembly) and their index.
struct LevelState {
    Vec3i dims, bricks;
    std::vector<BrickRecord> records;
    BrickIndex index;
    std::mutex mutex;
    const BrickRecord* find(const Vec3i& b) const {
        for (int a = 0; a < 3; ++a)
            if (b[a] < 0 || b[a] >= bricks[a]) return nullptr;
        int64_t n = index.find(b);
        return n < 0 ? nullptr : &records[size_t(n)];
    }
    void add(const BrickRecord& r) {
        std::lock_guard<std::mutex> lock(mutex);
        records.push_back(r);
    }
    void sortByMorton() {
        std::sort(records.begin(), records.end(),
                  [](const BrickRecord& a, const BrickRecord& b) { return a.morton < b.morton; });
    }
    /// Sorted and indexed (find) once every record is in.
    void finish() {
        sortByMorton();
        index.build(records);
    }
};

/// Level-(l-1) voxel box whose 2x2x2 means give the level-l box (clamped at the far faces).
Box3 childBox(const Box3& box, const Vec3i& childDims) {
    Box3 cb;
    for (int a = 0; a < 3; ++a) {
        cb.lo[a] = 2 * box.lo[a];
        cb.hi[a] = std::min(2 * box.hi[a], childDims[a]);
    }
    return cb;
}

/// The most frequent of 8 values; ties go to the largest (so labels win over a background
/// of 0).
template <typename T>
T modeOf8(const T (&v)[8]) {
    T best = v[0];
    int bestCount = 0;
    for (int i = 0; i < 8; ++i) {
        int n = 0;
        for (int j = 0; j < 8; ++j) n += v[j] == v[i];
        if (n > bestCount || (n == bestCount && v[i] > best)) best = v[i], bestCount = n;
    }
    return best;
}

/// Downsamples a child-level region (covering childBox(box)) into box (FORMAT.md section 4).
/// Every filter maps eight equal children to their value: a row whose four child rows hold only
/// `background` is background, found by a scan far cheaper than the filter (sparse volumes are
/// mostly such rows).
/// Computes `box` (inside outBox, the layout of `out`).
template <typename T>
void downsampleRegion(const T* child, const Box3& cb, const Vec3i& cd, Downsample filter, T* out,
                      const Box3& outBox, const Box3& box, T background) {
    const int64_t cx = cb.extent(0), cy = cb.extent(1);
    const int64_t xLo = 2 * box.lo[0], xHi = std::min(2 * box.hi[0], cd[0]);
    for (int64_t z = box.lo[2]; z < box.hi[2]; ++z) {
        int64_t zs[2] = {2 * z, std::min(2 * z + 1, cd[2] - 1)};
        for (int64_t y = box.lo[1]; y < box.hi[1]; ++y) {
            int64_t ys[2] = {2 * y, std::min(2 * y + 1, cd[1] - 1)};
            T* o = out +
                   (size_t(z - outBox.lo[2]) * outBox.extent(1) + size_t(y - outBox.lo[1])) *
                       outBox.extent(0) +
                   size_t(box.lo[0] - outBox.lo[0]);
            bool empty = true;
            for (int c = 0; c < 4 && empty; ++c) {
                const T* row =
                    child +
                    (size_t(zs[c >> 1] - cb.lo[2]) * cy + size_t(ys[c & 1] - cb.lo[1])) * cx;
                for (int64_t x = xLo; x < xHi && empty; ++x)
                    empty = row[x - cb.lo[0]] == background;
            }
            if (empty) {
                std::fill(o, o + box.extent(0), background);
                continue;
            }
            for (int64_t x = box.lo[0]; x < box.hi[0]; ++x) {
                int64_t xs[2] = {2 * x, std::min(2 * x + 1, cd[0] - 1)};
                double sum = 0;
                int64_t isum = 0;
                T mn = std::numeric_limits<T>::max(), mx = std::numeric_limits<T>::lowest();
                T kids[8];
                for (int c = 0; c < 8; ++c) {
                    T v = child[(size_t(zs[c >> 2] - cb.lo[2]) * cy +
                                 size_t(ys[(c >> 1) & 1] - cb.lo[1])) *
                                    cx +
                                size_t(xs[c & 1] - cb.lo[0])];
                    kids[c] = v;
                    if constexpr (std::is_floating_point_v<T>)
                        sum += double(v);
                    else
                        isum += int64_t(v);
                    mn = std::min(mn, v);
                    mx = std::max(mx, v);
                }
                T r;
                if (filter == Downsample::Mode)
                    r = modeOf8(kids);
                else if (filter == Downsample::Max)
                    r = mx;
                else if (filter == Downsample::Min)
                    r = mn;
                else if constexpr (std::is_floating_point_v<T>)
                    r = T(sum / 8.0);
                else
                    r = T(roundedMean(isum, 8));
                o[x - box.lo[0]] = r;
            }
        }
    }
}

/// What sanitizeFloats counts in the voxels a call owns: NaN and +-Inf replaced, and the range
/// of the finite input values (the clamped infinities left out), which the histogram spans.
struct FloatCensus {
    std::atomic<uint64_t> nans{0}, infs{0};
    std::mutex mutex;
    double finiteMin = std::numeric_limits<double>::infinity();
    double finiteMax = -std::numeric_limits<double>::infinity();
    void addRange(double lo, double hi) {
        if (!(lo <= hi)) return;
        std::lock_guard<std::mutex> lock(mutex);
        finiteMin = std::min(finiteMin, lo);
        finiteMax = std::max(finiteMax, hi);
    }
};

/// Replaces NaN by background and +-Inf by +-max float in region; counts them (and the finite
/// range) inside `owned` into census (nullptr: count nothing).
void sanitizeFloats(float* data, const Box3& region, const Box3& owned, float background,
                    FloatCensus* census) {
    const int64_t rx = region.extent(0), ry = region.extent(1);
    tbb::parallel_for(region.lo[2], region.hi[2], [&](int64_t z) {
        uint64_t nans = 0, infs = 0;
        float lo = std::numeric_limits<float>::infinity(), hi = -lo;
        for (int64_t y = region.lo[1]; y < region.hi[1]; ++y) {
            float* row = data + (size_t(z - region.lo[2]) * ry + size_t(y - region.lo[1])) * rx;
            bool rowInside =
                z >= owned.lo[2] && z < owned.hi[2] && y >= owned.lo[1] && y < owned.hi[1];
            for (int64_t x = 0; x < rx; ++x) {
                float& v = row[x];
                bool inside =
                    rowInside && x + region.lo[0] >= owned.lo[0] && x + region.lo[0] < owned.hi[0];
                if (std::isfinite(v)) {
                    if (inside) lo = std::min(lo, v), hi = std::max(hi, v);
                    continue;
                }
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
        if (!census) return;
        census->nans += nans;
        census->infs += infs;
        census->addRange(lo, hi);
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

/// Level-0 voxel statistics gathered while classifying bricks: exact per-value counts for
/// integer types (reduced to the stored bins at the end), bins over the range for floats.
class Level0Histogram {
  public:
    explicit Level0Histogram(DType t)
        : mType(t),
          mBins(t == DType::UInt8     ? 256
                : t == DType::Float32 ? 0
                                      : 65536),
          mBase(t == DType::Int16 ? 32768 : 0),
          mCounts(std::vector<uint64_t>(mBins, 0)) {}
    bool exactValues() const { return mType != DType::Float32; }
    /// Adds the interior voxels `in` (clipped to the level) of brick buffer p (E^3 voxels).
    void addInterior(const char* p, int E, const Box3& in, double constantValue, bool constant) {
        if (!exactValues()) return;
        auto& h = mCounts.local();
        mCounted += in.count();
        if (constant) {
            h[size_t(int64_t(constantValue) + mBase)] += in.count();
            return;
        }
        dispatchDType(mType, [&](auto tag) {
            using T = decltype(tag);
            if constexpr (!std::is_floating_point_v<T>) {
                const T* b = reinterpret_cast<const T*>(p);
                for (int64_t z = 0; z < in.extent(2); ++z)
                    for (int64_t y = 0; y < in.extent(1); ++y) {
                        const T* row = b + (size_t(z + 1) * E + size_t(y + 1)) * E + 1;
                        for (int64_t x = 0; x < in.extent(0); ++x)
                            ++h[size_t(int64_t(row[x]) + mBase)];
                    }
            }
        });
    }
    /// Float bins (known range) for stored and constant bricks, added in the second pass.
    void addFloat(const std::function<size_t(double)>& binOf, const float* p, int E, const Box3& in,
                  std::vector<uint64_t>& bins) {
        for (int64_t z = 0; z < in.extent(2); ++z)
            for (int64_t y = 0; y < in.extent(1); ++y) {
                const float* row = p + (size_t(z + 1) * E + size_t(y + 1)) * E + 1;
                for (int64_t x = 0; x < in.extent(0); ++x) ++bins[binOf(double(row[x]))];
            }
    }
    /// The per-value counts over all threads (empty for floats), and how many voxels they hold.
    std::vector<uint64_t> exactCounts() const {
        std::vector<uint64_t> out(mBins, 0);
        for (const auto& vc : mCounts)
            for (size_t v = 0; v < mBins; ++v) out[v] += vc[v];
        return out;
    }
    uint64_t counted() const { return mCounted; }
    /// Adds another process's exactCounts().
    void addCounts(const std::vector<uint64_t>& counts, uint64_t counted) {
        BRICKRAY_CHECK_EQ(counts.size(), mBins);
        auto& h = mCounts.local();
        for (size_t v = 0; v < mBins; ++v) h[v] += counts[v];
        mCounted += counted;
    }
    std::vector<uint64_t> reduce(const std::function<size_t(double)>& binOf, uint64_t& counted) {
        std::vector<uint64_t> out(kHistogramBins, 0);
        for (const auto& vc : mCounts)
            for (size_t v = 0; v < mBins; ++v)
                if (vc[v]) out[binOf(double(int64_t(v) - mBase))] += vc[v];
        counted = mCounted;
        return out;
    }

  private:
    DType mType;
    size_t mBins;
    int64_t mBase;
    tbb::enumerable_thread_specific<std::vector<uint64_t>> mCounts;
    std::atomic<uint64_t> mCounted{0};
};

/// Plain values and vectors of them as bytes, for BuildGroup's collectives.
class Packer {
  public:
    template <typename T>
    Packer& put(const T& v) {
        static_assert(std::is_trivially_copyable_v<T>);
        bytes.append(reinterpret_cast<const char*>(&v), sizeof v);
        return *this;
    }
    template <typename T>
    Packer& put(const std::vector<T>& v) {
        put(uint64_t(v.size()));
        if (!v.empty()) bytes.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
        return *this;
    }
    std::string bytes;
};

class Unpacker {
  public:
    explicit Unpacker(const std::string& bytes) : mBytes(bytes) {}
    template <typename T>
    T get() {
        static_assert(std::is_trivially_copyable_v<T>);
        T v;
        take(&v, sizeof v);
        return v;
    }
    template <typename T>
    std::vector<T> getVector() {
        std::vector<T> v(size_t(get<uint64_t>()));
        take(v.data(), v.size() * sizeof(T));
        return v;
    }

  private:
    void take(void* dst, size_t n) {
        if (n == 0) return;  // an empty vector's data() may be null
        BRICKRAY_CHECK_LE(mAt + n, mBytes.size());
        std::memcpy(dst, mBytes.data() + mAt, n);
        mAt += n;
    }
    const std::string& mBytes;
    size_t mAt = 0;
};

}  // namespace

namespace {

enum class Stage {
    ReadSource,
    ReadScratch,
    Sanitize,
    Downsample,
    Classify,
    Compress,
    Checksum,
    Write,
    HashSource,
    Count
};

/// Adds the time from construction to destruction to a stage's nanoseconds.
class StageTimer {
  public:
    explicit StageTimer(std::atomic<uint64_t>& ns)
        : mNs(ns), mStart(std::chrono::steady_clock::now()) {}
    StageTimer(const StageTimer&) = delete;
    StageTimer& operator=(const StageTimer&) = delete;
    ~StageTimer() {
        mNs += uint64_t(std::chrono::duration_cast<std::chrono::nanoseconds>(
                            std::chrono::steady_clock::now() - mStart)
                            .count());
    }

  private:
    std::atomic<uint64_t>& mNs;
    std::chrono::steady_clock::time_point mStart;
};

/// Counters of one coarse level under construction (tiles add to them from all threads).
struct LevelCounts {
    std::atomic<uint64_t> stored{0}, constant{0}, storedBytes{0};
    std::atomic<uint64_t> level0Stored{0}, level0Constant{0};  ///< level 1 classifies level 0
};

/// One ingest: what every pass shares (the source, the geometry, the output and scratch files,
/// the levels' records, counters and the summary), and one method per pass.
class StoreBuild {
  public:
    StoreBuild(VolumeSource& source, const std::string& outPath, const BuildOptions& opts);
    BuildSummary run();

  private:
    using Clock = std::chrono::steady_clock;
    static double secondsSince(Clock::time_point t) {
        return std::chrono::duration<double>(Clock::now() - t).count();
    }

    // Several processes: the units of work (Morton ranges of level-K subtrees, K = mUnitLevel)
    // and the files the ranks share.
    void planRanks();
    void connectRanks(const std::string& outPath);
    // Pass 1: the coarse levels into scratch (level 1 classifies level 0 on the way), over
    // boxes of the level's bricks.
    void buildCoarseLevel(int l, const std::vector<Box3>& boxes);
    void buildTile(int l, int64_t i0, int64_t i1, int64_t j0, int64_t j1, int64_t k,
                   LevelCounts& counts);
    void classifyWholeVolume();  ///< a volume of one brick (L == 1)
    /// BuildOptions::maxBelowOccupancy. Before pass 1: the max when the source's own empty
    /// regions (VolumeSource::isBackground) already bound the occupancy below the limit. After
    /// it (the exact count): level 1 is rebuilt with the max, from the source again and level 0
    /// as classified. Every rank decides alike.
    bool sparseRuleApplies() const;
    void maxWhenKnownSparse();
    void maxWhenSparse();
    void chooseMax(double occupancy, bool bound);
    /// Several processes: every rank's level 0 and 1 records, counts and histogram to rank 0
    /// (which takes their level-1 bricks into its scratch); the histogram span to all.
    void mergePass1();
    /// The level-0 value range and the histogram's span (FORMAT.md 2.3).
    void computeValueRange();
    // The layout: metadata reserved at its largest, index and data offsets.
    void planLayout();
    // Pass 2: the coarse levels, then level 0, copied from scratch in Morton order.
    void writeCoarseLevels();
    void writeLevel0();
    /// Each of the store writer's two buffers (one filled while the other is written): a
    /// sixteenth of the budget, 2 to 32 MiB.
    uint64_t writerBufferBytes() const {
        return std::min<uint64_t>(32 << 20,
                                  std::max<uint64_t>(mOpts.memoryBudgetBytes / 16, 2 << 20));
    }
    /// Several processes: the ranks' level 0 placed one after another in the store, and their
    /// records, histogram bins and times to rank 0.
    void placeLevel0();
    // Histogram, metadata, index, preamble, trailer; then the rename.
    void writeHeaderAndCommit();

    /// Classifies brick b of a level from a region buffer: false when it is empty (all
    /// background and no recorded children); fills rec's min/max/flags otherwise.
    bool classify(const char* region, const Box3& rb, const Vec3i& b, const Vec3i& ldims,
                  bool hasChildren, std::vector<char>& buf, BrickRecord& rec);
    /// Encodes a stored brick's buffer; returns the bytes to write (thread-local).
    std::vector<char>& encode(const std::vector<char>& buf, BrickRecord& rec);
    /// Appends an encoded brick to the scratch file (any thread); rec.offset is where. Readable
    /// after flushScratch() (called when a level is built).
    void writeScratch(const std::vector<char>& enc, BrickRecord& rec);
    void flushScratch();
    size_t binOf(double v) const;
    StageTimer timed(Stage s) { return StageTimer(mStageNs[size_t(s)]); }

    struct JoiningThread {
        std::thread t;
        ~JoiningThread() {
            if (t.joinable()) t.join();
        }
    };

    const BuildOptions& mOpts;
    Downsample mFilter =
        Downsample::Mean;            ///< the pyramid's filter (the sparse rule may make it Max)
    bool mLevel0Classified = false;  ///< pass 1 again: level 1 only, level 0 is known
    Clock::time_point mStart = Clock::now();
    std::string mBackgroundNote;
    std::optional<BackgroundOverride> mOverride;
    VolumeSource* mSrc = nullptr;  ///< the source, or its background override
    int B = 0, L = 0;
    DType mType = DType::UInt8;
    size_t eb = 0;  ///< bytes per voxel
    uint64_t E = 0, mBrickBytes = 0;
    size_t mBrickVoxels = 0;
    double mBackground = 0;
    std::optional<AtomicOutputFile> mOut;
    File mScratch;
    std::atomic<uint64_t> mScratchEnd{0};
    std::optional<ChunkedAppender> mScratchAppender;
    tbb::enumerable_thread_specific<ChunkedAppender::Chunk> mScratchChunks;
    std::string mSourceChecksum;
    uint64_t mSourceBytes = 0;
    std::exception_ptr mHashError;
    JoiningThread mHasher;
    BuildSummary mSummary;
    std::vector<std::unique_ptr<LevelState>> mLevels;
    FloatCensus mCensus;
    std::unique_ptr<Level0Histogram> mHist0;
    std::unique_ptr<ProgressReporter> mProgress;
    size_t mThreads = 1;
    std::unique_ptr<tbb::global_control> mThreadLimit;
    tbb::enumerable_thread_specific<std::vector<char>> mBrickBuf, mEncodeBuf;
    std::vector<char> mRegion, mChildRegion;  ///< pass 1's tile buffers
    // The layout (planLayout) and what pass 2 fills in.
    StoreMeta mMeta;
    uint64_t mTotalVoxels = 0, mTotalRecords = 0, mMetaReserved = 0;
    uint64_t mIndexOffset = 0, mDataOffset = 0, mDataEnd = 0;
    double mHistLo = 0, mHistHi = 0;
    std::optional<SequentialWriter> mWriter;
    std::vector<uint64_t> mFloatBins;
    uint64_t mFloatCounted = 0;
    Clock::time_point mWriteStart;
    std::array<std::atomic<uint64_t>, size_t(Stage::Count)> mStageNs{};
    std::atomic<uint64_t> mSourceRead{0};  ///< voxel bytes read from the source
    double mValueMin = 0, mValueMax = 0;   ///< level-0 value range
    // Several processes: this rank, the level whose bricks' subtrees are the units of work,
    // the level-1 bricks this rank builds, its own level-0 records, and the files shared.
    BuildGroup* mGroup = nullptr;
    int mRank = 0, mRanks = 1, mUnitLevel = 0;
    std::vector<Box3> mLevel1Boxes;
    std::vector<BrickRecord> mOwnLevel0;
    uint64_t mOwnLevel0Bytes = 0;
    uint64_t mLevel0Start = 0;  ///< where this rank's level 0 begins in the file it writes
    std::optional<TemporaryNames> mPartNames;  ///< rank 0: the part files' names, until opened
    std::vector<File> mPeerParts;              ///< rank 0: the part files of ranks 1..N-1
    File mSharedOut;                           ///< ranks > 0: the store rank 0 writes
};

StoreBuild::StoreBuild(VolumeSource& source, const std::string& outPath, const BuildOptions& opts)
    : mOpts(opts), mFilter(opts.downsample) {
    validateDims(source.info().dims, source.info().sourcePath);
    mGroup = opts.group;
    if (mGroup) {
        mRank = mGroup->rank();
        mRanks = mGroup->size();
        BRICKRAY_CHECK(mRanks >= 1 && mRank >= 0 && mRank < mRanks);
    }
    // The background: the user's, the format's own, or the value the volume's edges hold.
    std::optional<double> chosen = opts.background;
    if (chosen && !(std::isfinite(*chosen) && castToDType(source.info().dtype, *chosen) == *chosen))
        throw SettingError("background",
                           fmt::format(" {}: not a {} value of '{}'", *chosen,
                                       dtypeName(source.info().dtype), source.info().sourcePath));
    if (!chosen && !source.backgroundKnown()) {
        chosen = edgeBackground(source);
        if (chosen && *chosen != source.info().background)
            mBackgroundNote = fmt::format(
                "background {} (the value of most of the volume's edge "
                "voxels; a given background value overrides it)",
                castToDType(source.info().dtype, *chosen));
    }
    if (chosen && castToDType(source.info().dtype, *chosen) != source.info().background)
        mOverride.emplace(source, castToDType(source.info().dtype, *chosen));
    mSrc = mOverride ? static_cast<VolumeSource*>(&*mOverride) : &source;
    const VolumeInfo& info = mSrc->info();
    B = opts.brickEdge;
    if (B < 8 || B > 256)
        throw SettingError("brickEdge", fmt::format(" {} is out of range (8..256)", B));
    if (!std::isfinite(info.background))
        throw UsageError(fmt::format("'{}': background value must be finite", info.sourcePath));
    if (opts.threads > 0)
        mThreadLimit = std::make_unique<tbb::global_control>(
            tbb::global_control::max_allowed_parallelism, size_t(opts.threads));
    L = levelCount(info.dims, B);
    mType = info.dtype;
    eb = dtypeBytes(mType);
    E = uint64_t(B + 2);
    mBrickVoxels = E * E * E;
    mBrickBytes = mBrickVoxels * eb;
    mBackground = castToDType(mType, info.background);
    {
        Vec3i g = brickGridDims(info.dims, B);
        for (int a = 0; a < 3; ++a)
            if (g[a] > kMortonMaxCoord)
                throw UsageError(
                    fmt::format("'{}': {} bricks along axis {} exceed the Morton "
                                "limit; use a larger brick edge",
                                info.sourcePath, g[a], a));
    }

    // Encoded bricks go to scratch in chunks of up to 8 MiB per thread (a sixteenth of the
    // budget over the threads). The scratch holds about the whole store: in memory when that
    // fits easily (pass 2 then reads it from there, and it never reaches the disk), else a file
    // beside the output written around the page cache.
    mThreads = size_t(tbb::this_task_arena::max_concurrency());
    const Vec3i& d = info.dims;
    const double bound = double(d[0]) * double(d[1]) * double(d[2]) * double(eb) *
                         std::pow(double(E) / B, 3) * 8 / 7 / mRanks;
    const bool direct = opts.directScratch.value_or(bound > double(availableMemoryBytes()) / 4);

    // Output and scratch first, so an unwritable destination fails before any work. The other
    // ranks' scratch is a part file rank 0 reads their level 1 from.
    if (mRank == 0) {
        mOut.emplace(outPath, mRanks > 1);
        if (!direct) mScratch = File::createMemory(outPath + " (scratch)");
        if (!mScratch.isOpen())
            mScratch = File::createAnonymous(parentDirectory(outPath), outPath + " (scratch)");
        if (!mScratch.isOpen()) {
            std::string name = outPath + ".scratch-" + std::to_string(::getpid());
            mScratch = File::create(name);
            removeQuietly(name);  // unlinked: the open descriptor keeps it until we finish
        }
    }
    if (mRanks > 1) connectRanks(outPath);
    mScratchAppender.emplace(
        mScratch, mScratchEnd,
        std::clamp<uint64_t>(opts.memoryBudgetBytes / (16 * mThreads), 256 << 10, 8 << 20), direct);
    logDebug("scratch {} (up to {:.1f} GiB)", direct ? "around the page cache" : "in memory",
             bound / double(1 << 30));

    // Source checksum in the background (rank 0 writes the metadata).
    if (!info.sourceFile.empty() && mRank == 0)
        mHasher.t = std::thread([this, file = info.sourceFile] {
            try {
                auto t = timed(Stage::HashSource);
                mSourceChecksum = hashFile(file, mSourceBytes);
            } catch (...) {
                mHashError = std::current_exception();
            }
        });

    mSummary.levels.resize(size_t(L));
    mSummary.notes = info.notes;
    if (!mBackgroundNote.empty()) mSummary.notes.push_back(mBackgroundNote);
    for (int l = 0; l < L; ++l) {
        mLevels.push_back(std::make_unique<LevelState>());
        mLevels.back()->dims = levelDims(info.dims, l);
        mLevels.back()->bricks = brickGridDims(mLevels.back()->dims, B);
    }
    mHist0 = std::make_unique<Level0Histogram>(mType);
    mProgress = std::make_unique<ProgressReporter>(opts.progress, opts.onProgress);
    planRanks();
}

void StoreBuild::planRanks() {
    if (L == 1) {  // one brick: rank 0 classifies and writes it
        return;
    }
    const Box3 whole{{0, 0, 0}, mLevels[1]->bricks};
    if (mRanks == 1) {
        mLevel1Boxes = {whole};
        return;
    }
    // The units: the bricks of the coarsest level with at least 16 per rank (level 1 when none
    // has), in Morton order, cut into runs of equal weight (level-0 voxels, 1 for a unit the
    // source knows to be background). A run of units is a Morton range of bricks at every
    // finer level, so each rank's level 0 is one contiguous run of the store's.
    auto units = [&](int l) {
        const Vec3i& g = mLevels[size_t(l)]->bricks;
        return uint64_t(g[0]) * uint64_t(g[1]) * uint64_t(g[2]);
    };
    mUnitLevel = 1;
    for (int l = L - 1; l >= 1; --l)
        if (units(l) >= 16 * uint64_t(mRanks)) {
            mUnitLevel = l;
            break;
        }
    const Vec3i g = mLevels[size_t(mUnitLevel)]->bricks;
    const Vec3i dims0 = mLevels[0]->dims;
    const int64_t unitVoxels = int64_t(B) << mUnitLevel;  // level-0 voxels per unit edge
    int64_t side = 1;
    while (side < std::max({g[0], g[1], g[2]})) side *= 2;
    const uint64_t codes = uint64_t(side * side * side);
    std::vector<uint64_t> order;  // Morton codes of the units inside the grid
    std::vector<double> weight;
    for (uint64_t code = 0; code < codes; ++code) {
        Vec3i u = mortonDecode(code);
        if (u[0] >= g[0] || u[1] >= g[1] || u[2] >= g[2]) continue;
        Box3 box;
        for (int a = 0; a < 3; ++a) {
            box.lo[a] = u[a] * unitVoxels;
            box.hi[a] = std::min(box.lo[a] + unitVoxels, dims0[a]);
        }
        order.push_back(code);
        weight.push_back(mSrc->isBackground(box) ? 1.0 : double(box.count()));
    }
    double total = 0;
    for (double w : weight) total += w;
    // A unit goes to the rank whose share holds its middle: this rank owns the codes
    // [codeLo, codeHi).
    uint64_t codeLo = codes, codeHi = codes;
    double before = 0;
    for (size_t n = 0; n < order.size(); ++n) {
        const int owner = std::min(mRanks - 1, int((before + 0.5 * weight[n]) / total * mRanks));
        before += weight[n];
        if (owner == mRank && codeLo == codes) codeLo = order[n];
        if (owner > mRank) {
            codeHi = order[n];
            break;
        }
    }
    // Built as the largest aligned blocks of units inside the range (fewer, larger tiles: less
    // of the source read twice for the aprons).
    for (uint64_t c = codeLo; c < codeHi;) {
        int j = 0;
        while (mUnitLevel + j + 1 <= L - 1 && c % (uint64_t(1) << (3 * (j + 1))) == 0 &&
               c + (uint64_t(1) << (3 * (j + 1))) <= codeHi)
            ++j;
        const Vec3i block = mortonDecode(c >> (3 * j));
        const int64_t span = int64_t(1) << (mUnitLevel + j - 1);  // level-1 bricks per edge
        Box3 b;
        for (int a = 0; a < 3; ++a) {
            b.lo[a] = block[a] * span;
            b.hi[a] = std::min(b.lo[a] + span, whole.hi[a]);
        }
        if (!b.empty()) mLevel1Boxes.push_back(b);
        c += uint64_t(1) << (3 * j);
    }
}

void StoreBuild::connectRanks(const std::string& outPath) {
    // Rank 0 creates every rank's part file and opens it for reading; the others open theirs
    // and the store being written; then the names go. Only rank 0 ever holds names on disk, so
    // whichever other rank dies, the names go with rank 0 (its error path, or the SIGTERM mpirun
    // sends it): a crash leaves at most rank 0's own temporaries, when rank 0 is the one killed.
    const char* shared = "; the ranks must share the output's file system";
    try {
        std::string fromRoot;  // the store's temporary name, a NUL, the part files' prefix
        if (mRank == 0) {
            const std::string prefix = fmt::format("{}.part-{}.", outPath, ::getpid());
            mPartNames.emplace(prefix, mRanks - 1);
            for (int r = 1; r < mRanks; ++r)
                mPeerParts.push_back(File::create(mPartNames->path(r)));
            fromRoot = mOut->tempPath() + '\0' + prefix;
        }
        fromRoot = mGroup->allGather(fromRoot)[0];
        if (mRank > 0) {
            const size_t cut = fromRoot.find('\0');
            mScratch = File::openUpdate(fromRoot.substr(cut + 1) + std::to_string(mRank));
            mSharedOut = File::openWrite(fromRoot.substr(0, cut));
        }
    } catch (const IoError& e) {
        throw IoError(fmt::format("'{}' (rank {}): {}{}", outPath, mRank, e.what(), shared));
    }
    mGroup->allGather({});
    if (mRank == 0) mPartNames.reset();
}

bool StoreBuild::classify(const char* region, const Box3& rb, const Vec3i& b, const Vec3i& ldims,
                          bool hasChildren, std::vector<char>& buf, BrickRecord& rec) {
    auto t = timed(Stage::Classify);
    buf.resize(mBrickBytes);
    extractBrick(region, rb, eb, b, B, ldims, buf.data());
    rec = BrickRecord{};
    rec.morton = mortonEncode(uint64_t(b[0]), uint64_t(b[1]), uint64_t(b[2]));
    brickMinMax(mType, buf.data(), mBrickVoxels, rec.minValue, rec.maxValue);
    bool constant = rec.minValue == rec.maxValue;
    if (constant && rec.minValue == mBackground && !hasChildren) return false;
    rec.flags = constant ? kBrickConstant : kBrickStored;
    rec.subtreeMin = rec.minValue;
    rec.subtreeMax = rec.maxValue;
    return true;
}

std::vector<char>& StoreBuild::encode(const std::vector<char>& buf, BrickRecord& rec) {
    auto& enc = mEncodeBuf.local();
    {
        auto t = timed(Stage::Compress);
        rec.codec = uint8_t(
            encodeBrick(buf.data(), mBrickBytes, mOpts.compression, enc, dtypeBytes(mType)));
    }
    rec.size = uint32_t(enc.size());
    auto t = timed(Stage::Checksum);
    rec.checksum = checksum64(enc.data(), enc.size());
    return enc;
}

void StoreBuild::writeScratch(const std::vector<char>& enc, BrickRecord& rec) {
    auto t = timed(Stage::Write);
    rec.offset = mScratchAppender->append(mScratchChunks.local(), enc.data(), enc.size());
}

void StoreBuild::flushScratch() {
    auto t = timed(Stage::Write);
    for (ChunkedAppender::Chunk& c : mScratchChunks) mScratchAppender->flush(c);
}

size_t StoreBuild::binOf(double v) const {
    const double hmn = mHistLo, hmx = mHistHi;
    if (hmx <= hmn) return 0;
    double f = mType == DType::Float32 ? (v - hmn) / (hmx - hmn) : (v - hmn) / (hmx - hmn + 1);
    return std::min<size_t>(kHistogramBins - 1, size_t(std::max(0.0, f * kHistogramBins)));
}

BuildSummary StoreBuild::run() {
    // Pass 1: level 1 (this rank's part of it), classifying level 0 on the way.
    if (L == 1) {
        if (mRank == 0) classifyWholeVolume();
    } else {
        maxWhenKnownSparse();
        buildCoarseLevel(1, mLevel1Boxes);
        maxWhenSparse();
    }
    if (mRanks > 1) {
        mLevels[0]->sortByMorton();  // writeLevel0 visits them in order
        mOwnLevel0 = mLevels[0]->records;
        mergePass1();
    } else {
        computeValueRange();
    }
    // Level 0 is only ever walked in Morton order; level 1 is looked up to build level 2.
    mLevels[0]->sortByMorton();
    if (L > 1) mLevels[1]->finish();
    if (mRank == 0) {
        for (int l = 2; l < L; ++l)
            buildCoarseLevel(l, {Box3{{0, 0, 0}, mLevels[size_t(l)]->bricks}});
        planLayout();
        mWriteStart = Clock::now();
        writeCoarseLevels();
    }
    // Pass 2: level 0 (rank 0's into the store, the other ranks' into their part files first).
    writeLevel0();
    if (mRanks > 1) placeLevel0();
    if (mRank != 0) {
        mSummary.seconds = secondsSince(mStart);
        return mSummary;
    }
    {
        const uint64_t level0Bytes =
            mRanks > 1 ? mDataEnd - mMeta.levels[0].dataOffset : mOwnLevel0Bytes;
        if (mRanks == 1) mDataEnd = mWriter->position();
        BRICKRAY_CHECK_EQ(mDataEnd, mMeta.levels[0].dataOffset + level0Bytes);
        mSummary.levels[0].storedBytes = level0Bytes;
        mMeta.levels[0].dataBytes = level0Bytes;
        for (const LevelSummary& ls : mSummary.levels) mSummary.storedBytes += ls.storedBytes;
    }
    writeHeaderAndCommit();
    mSummary.denseBytes = mTotalVoxels * eb;
    mSummary.unitLevel = mUnitLevel;
    if (mRanks == 1) mSummary.sourceBytesRead = mSourceRead;
    mSummary.nanCount = mCensus.nans;
    mSummary.infCount = mCensus.infs;
    mSummary.seconds = secondsSince(mStart);
    mSummary.peakRssBytes = peakRssBytes();
    auto sec = [this](Stage s) { return double(mStageNs[size_t(s)]) * 1e-9; };
    StageSeconds& st = mSummary.stages;
    st.readSource = sec(Stage::ReadSource);
    st.readScratch = sec(Stage::ReadScratch);
    st.sanitize = sec(Stage::Sanitize);
    st.downsample = sec(Stage::Downsample);
    st.classify = sec(Stage::Classify);
    st.compress = sec(Stage::Compress);
    st.checksum = sec(Stage::Checksum);
    st.write = sec(Stage::Write);
    st.hashSource = sec(Stage::HashSource);
    logDebug(
        "stages (seconds over all threads): read source {:.2f}, read scratch {:.2f}, sanitize "
        "{:.2f}, downsample {:.2f}, classify {:.2f}, compress {:.2f}, checksum {:.2f}, write "
        "{:.2f}, source checksum {:.2f}; wall {:.2f}",
        st.readSource, st.readScratch, st.sanitize, st.downsample, st.classify, st.compress,
        st.checksum, st.write, st.hashSource, mSummary.seconds);
    return mSummary;
}

// ---- Pass 1 ------------------------------------------------------------------------------

void StoreBuild::buildCoarseLevel(int l, const std::vector<Box3>& boxes) {
    auto tLevel = Clock::now();
    LevelState& state = *mLevels[size_t(l)];
    // Tile plan: tx*ty bricks of one brick layer of a box; halve until region + child region
    // fit half the budget, rows (ty) first, so the source is read in whole rows while it can.
    int64_t tx = 1, ty = 1;
    uint64_t levelBricks = 0;
    for (const Box3& b : boxes) {
        tx = std::max(tx, b.extent(0));
        ty = std::max(ty, b.extent(1));
        levelBricks += b.count();
    }
    auto tileCost = [&](int64_t x, int64_t y) {
        uint64_t region = uint64_t(x * B + 2) * uint64_t(y * B + 2) * E * eb;
        uint64_t childRegion = uint64_t(2 * x * B + 4) * uint64_t(2 * y * B + 4) * (2 * E) * eb;
        return region + childRegion + mThreads * mBrickBytes * 4;
    };
    while (tileCost(tx, ty) > mOpts.memoryBudgetBytes / 2 && (tx > 1 || ty > 1)) {
        if (ty > 1)
            ty = (ty + 1) / 2;
        else
            tx = (tx + 1) / 2;
    }
    mSummary.workingSetBytes = std::max(mSummary.workingSetBytes, tileCost(tx, ty));
    mProgress->begin(fmt::format("level {}", l), levelBricks);
    LevelCounts counts;
    for (const Box3& box : boxes)
        for (int64_t k = box.lo[2]; k < box.hi[2]; ++k)
            for (int64_t j0 = box.lo[1]; j0 < box.hi[1]; j0 += ty)
                for (int64_t i0 = box.lo[0]; i0 < box.hi[0]; i0 += tx)
                    buildTile(l, i0, std::min(i0 + tx, box.hi[0]), j0, std::min(j0 + ty, box.hi[1]),
                              k, counts);
    flushScratch();  // the next level reads this one
    mProgress->end();
    if (l == 1 && !mLevel0Classified) {
        mSummary.levels[0].stored = counts.level0Stored;
        mSummary.levels[0].constant = counts.level0Constant;
    } else {
        state.finish();  // levels 0 and 1 once every rank's are in (run)
    }
    LevelSummary& ls = mSummary.levels[size_t(l)];
    ls.stored = counts.stored;
    ls.constant = counts.constant;
    ls.storedBytes = counts.storedBytes;
    ls.empty =
        uint64_t(state.bricks[0]) * state.bricks[1] * state.bricks[2] - ls.stored - ls.constant;
    ls.seconds = secondsSince(tLevel);
    logDebug("level {}: {} stored, {} constant in {:.2f} s (tiles of {}x{} bricks)", l, ls.stored,
             ls.constant, ls.seconds, tx, ty);
}

void StoreBuild::buildTile(int l, int64_t i0, int64_t i1, int64_t j0, int64_t j1, int64_t k,
                           LevelCounts& counts) {
    LevelState& state = *mLevels[size_t(l)];
    LevelState& child = *mLevels[size_t(l - 1)];
    VolumeSource& src = *mSrc;
    const bool fromSource = l == 1;
    const int64_t nTile = (i1 - i0) * (j1 - j0);
    Box3 interior{{i0 * B, j0 * B, k * B},
                  {std::min(i1 * B, state.dims[0]), std::min(j1 * B, state.dims[1]),
                   std::min((k + 1) * B, state.dims[2])}};
    Box3 rb;
    for (int a = 0; a < 3; ++a) {
        rb.lo[a] = std::max<int64_t>(interior.lo[a] - 1, 0);
        rb.hi[a] = std::min<int64_t>(interior.hi[a] + 1, state.dims[a]);
    }
    const Box3 cb = childBox(rb, child.dims);
    // The child level's region: from the source (level 1) or the scratch file.
    auto childIsBackground = [&](const Box3& box) {
        if (fromSource) return src.isBackground(box);
        Box3 bricks = bricksOverlapping(box, B);
        for (int64_t z = bricks.lo[2]; z < bricks.hi[2]; ++z)
            for (int64_t y = bricks.lo[1]; y < bricks.hi[1]; ++y)
                for (int64_t x = bricks.lo[0]; x < bricks.hi[0]; ++x)
                    if (child.find({x, y, z})) return false;
        return true;
    };
    if (childIsBackground(cb)) {
        mProgress->update(uint64_t(nTile), cb.count() * eb);
        return;
    }
    // One piece per brick of the tile (its interior, and the tile's apron on the tile's
    // faces): a piece whose children are background is background, with no filtering. A tile
    // with no such piece is filtered whole, plane by plane (long rows).
    auto pieceOf = [&](int64_t n) {
        const int64_t bx = i0 + n % (i1 - i0), by = j0 + n / (i1 - i0);
        return Box3{{bx == i0 ? rb.lo[0] : bx * B, by == j0 ? rb.lo[1] : by * B, rb.lo[2]},
                    {bx == i1 - 1 ? rb.hi[0] : (bx + 1) * B, by == j1 - 1 ? rb.hi[1] : (by + 1) * B,
                     rb.hi[2]}};
    };
    std::vector<char> pieceEmpty(size_t(nTile), 0);
    tbb::parallel_for(int64_t(0), nTile, [&](int64_t n) {
        pieceEmpty[size_t(n)] = childIsBackground(childBox(pieceOf(n), child.dims));
    });
    const bool someEmpty = std::find(pieceEmpty.begin(), pieceEmpty.end(), 1) != pieceEmpty.end();
    // The tile buffers are kept between tiles (tiles run one after another).
    std::vector<char>& childRegion = mChildRegion;
    childRegion.resize(cb.count() * eb);
    if (fromSource && !someEmpty) {
        {
            auto t = timed(Stage::ReadSource);
            src.read(cb, childRegion.data());
            mSourceRead += childRegion.size();
        }
        if (mType == DType::Float32) {
            auto t = timed(Stage::Sanitize);
            Box3 owned = childBox(interior, child.dims);
            sanitizeFloats(reinterpret_cast<float*>(childRegion.data()), cb, owned,
                           float(mBackground), &mCensus);
        }
    } else if (fromSource) {
        // Only the pieces with data are read (and sanitized); the rest is background.
        const Box3 owned = childBox(interior, child.dims);
        dispatchDType(mType, [&](auto tag) {
            using T = decltype(tag);
            T* region = reinterpret_cast<T*>(childRegion.data());
            std::fill(region, region + cb.count(), T(mBackground));
            std::vector<T> buf;
            for (int64_t n = 0; n < nTile; ++n) {
                if (pieceEmpty[size_t(n)]) continue;
                const Box3 pc = childBox(pieceOf(n), child.dims);
                buf.resize(size_t(pc.count()));
                {
                    auto t = timed(Stage::ReadSource);
                    src.read(pc, buf.data());
                    mSourceRead += buf.size() * sizeof(T);
                }
                if constexpr (std::is_same_v<T, float>) {
                    auto t = timed(Stage::Sanitize);
                    sanitizeFloats(buf.data(), pc, pc.intersect(owned), float(mBackground),
                                   &mCensus);
                }
                const int64_t w = pc.extent(0);
                for (int64_t z = pc.lo[2]; z < pc.hi[2]; ++z)
                    for (int64_t y = pc.lo[1]; y < pc.hi[1]; ++y)
                        std::copy_n(
                            buf.data() + ((z - pc.lo[2]) * pc.extent(1) + (y - pc.lo[1])) * w, w,
                            region +
                                ((z - cb.lo[2]) * cb.extent(1) + (y - cb.lo[1])) * cb.extent(0) +
                                (pc.lo[0] - cb.lo[0]));
            }
        });
    } else {
        auto t = timed(Stage::ReadScratch);
        assembleRegion(
            child.dims, B, mType, mBackground, cb, childRegion.data(),
            [&](const Vec3i& b) { return child.find(b); },
            [&](const BrickRecord& r, void* o) {
                std::vector<char> st(r.size);
                mScratch.readAt(st.data(), r.size, r.offset, "scratch brick");
                decodeBrick(st.data(), r.size, Codec(r.codec), o, mBrickBytes, "scratch brick");
            });
    }
    // Level 0: classify and encode the children of this tile (copied out in pass 2).
    // childInfo[n] = {recorded, subtreeMin, subtreeMax} by child position.
    const int64_t cx0 = 2 * i0, cy0 = 2 * j0, cz0 = 2 * k;
    const int64_t cnx = 2 * (i1 - i0), cny = 2 * (j1 - j0);
    struct ChildInfo {
        bool recorded = false;
        double lo = 0, hi = 0;
    };
    std::vector<ChildInfo> childInfo(size_t(cnx * cny * 2));
    if (fromSource && !mLevel0Classified) {
        tbb::parallel_for(int64_t(0), cnx * cny * 2, [&](int64_t n) {
            Vec3i c{cx0 + n % cnx, cy0 + (n / cnx) % cny, cz0 + n / (cnx * cny)};
            if (c[0] >= child.bricks[0] || c[1] >= child.bricks[1] || c[2] >= child.bricks[2])
                return;
            Box3 ab = brickApronBox(c, B, child.dims);
            if (src.isBackground(ab)) return;
            auto& buf = mBrickBuf.local();
            BrickRecord rec;
            if (!classify(childRegion.data(), cb, c, child.dims, false, buf, rec)) return;
            {
                auto t = timed(Stage::Classify);
                mHist0->addInterior(buf.data(), int(E), brickInteriorBox(c, B, child.dims),
                                    rec.minValue, rec.flags == kBrickConstant);
            }
            if (rec.flags == kBrickStored) {
                writeScratch(encode(buf, rec), rec);
                ++counts.level0Stored;
            } else {
                ++counts.level0Constant;
            }
            childInfo[size_t(n)] = {true, rec.minValue, rec.maxValue};
            child.add(rec);
        });
    }
    auto childOf = [&](const Vec3i& c) -> ChildInfo {
        if (fromSource && !mLevel0Classified) {
            int64_t n = ((c[2] - cz0) * cny + (c[1] - cy0)) * cnx + (c[0] - cx0);
            return childInfo[size_t(n)];
        }
        const BrickRecord* r = child.find(c);
        return r ? ChildInfo{true, r->subtreeMin, r->subtreeMax} : ChildInfo{};
    };
    std::vector<char>& region = mRegion;
    region.resize(rb.count() * eb);
    std::optional<StageTimer> tDown;
    tDown.emplace(mStageNs[size_t(Stage::Downsample)]);
    dispatchDType(mType, [&](auto tag) {
        using T = decltype(tag);
        const T* in = reinterpret_cast<const T*>(childRegion.data());
        T* out = reinterpret_cast<T*>(region.data());
        const T bg = T(mBackground);
        if (!someEmpty) {
            tbb::parallel_for(rb.lo[2], rb.hi[2], [&](int64_t z) {
                Box3 plane = rb;
                plane.lo[2] = z;
                plane.hi[2] = z + 1;
                downsampleRegion<T>(in, cb, child.dims, mFilter, out, rb, plane, bg);
            });
            return;
        }
        tbb::parallel_for(int64_t(0), nTile, [&](int64_t n) {
            const Box3 piece = pieceOf(n);
            if (!pieceEmpty[size_t(n)]) {
                downsampleRegion<T>(in, cb, child.dims, mFilter, out, rb, piece, bg);
                return;
            }
            for (int64_t z = piece.lo[2]; z < piece.hi[2]; ++z)
                for (int64_t y = piece.lo[1]; y < piece.hi[1]; ++y) {
                    T* o = out +
                           (size_t(z - rb.lo[2]) * rb.extent(1) + size_t(y - rb.lo[1])) *
                               rb.extent(0) +
                           size_t(piece.lo[0] - rb.lo[0]);
                    std::fill(o, o + piece.extent(0), bg);
                }
        });
    });
    tDown.reset();

    tbb::parallel_for(int64_t(0), nTile, [&](int64_t n) {
        Vec3i b{i0 + n % (i1 - i0), j0 + n / (i1 - i0), k};
        bool hasChildren = false;
        double cMin = std::numeric_limits<double>::infinity(), cMax = -cMin;
        for (int c = 0; c < 8; ++c) {
            Vec3i cc{2 * b[0] + (c & 1), 2 * b[1] + ((c >> 1) & 1), 2 * b[2] + (c >> 2)};
            if (cc[0] >= child.bricks[0] || cc[1] >= child.bricks[1] || cc[2] >= child.bricks[2])
                continue;
            ChildInfo ci = childOf(cc);
            if (!ci.recorded) continue;
            hasChildren = true;
            cMin = std::min(cMin, ci.lo);
            cMax = std::max(cMax, ci.hi);
        }
        if (!hasChildren &&
            childIsBackground(childBox(brickApronBox(b, B, state.dims), child.dims)))
            return;
        auto& buf = mBrickBuf.local();
        BrickRecord rec;
        if (!classify(region.data(), rb, b, state.dims, hasChildren, buf, rec)) return;
        if (rec.flags == kBrickStored) {
            writeScratch(encode(buf, rec), rec);
            ++counts.stored;
            counts.storedBytes += rec.size;
        } else {
            ++counts.constant;
        }
        rec.subtreeMin = std::min(rec.minValue, cMin);
        rec.subtreeMax = std::max(rec.maxValue, cMax);
        state.add(rec);
    });
    mProgress->update(uint64_t(nTile), cb.count() * eb);
}

bool StoreBuild::sparseRuleApplies() const {
    // (A level set keeps the mean: a max would move its surface.)
    return mOpts.maxBelowOccupancy > 0 && mFilter != Downsample::Max && L >= 2 &&
           mSrc->info().gridClass != "level_set";
}

void StoreBuild::maxWhenKnownSparse() {
    if (!sparseRuleApplies()) return;
    // Units of 2^s bricks per axis, at most about 2^21 of them; a unit the source cannot call
    // background counts all its bricks as holding data (an upper bound).
    const Vec3i& g = mLevels[0]->bricks;
    const double total = double(g[0]) * double(g[1]) * double(g[2]);
    int s = 0;
    while (total / std::exp2(3.0 * s) > double(1 << 21)) ++s;
    const int64_t u = int64_t(1) << s;
    const double limit = mOpts.maxBelowOccupancy * total;
    const Vec3i& dims = mSrc->info().dims;
    double withData = 0;
    for (int64_t z = 0; z < g[2] && withData < limit; z += u)
        for (int64_t y = 0; y < g[1] && withData < limit; y += u)
            for (int64_t x = 0; x < g[0] && withData < limit; x += u) {
                Box3 box;
                const int64_t lo[3] = {x, y, z};
                double bricks = 1;
                for (int a = 0; a < 3; ++a) {
                    const int64_t hi = std::min(lo[a] + u, g[a]);
                    bricks *= double(hi - lo[a]);
                    box.lo[a] = std::max<int64_t>(lo[a] * B - 1, 0);
                    box.hi[a] = std::min<int64_t>(hi * B + 1, dims[a]);
                }
                if (!mSrc->isBackground(box)) withData += bricks;
            }
    if (withData < limit) chooseMax(withData / total, true);
}

void StoreBuild::chooseMax(double occupancy, bool bound) {
    mFilter = Downsample::Max;
    const std::string note = fmt::format(
        "sparse: {}{:.3g}% of the level-0 bricks hold data, so each coarse voxel is the max of "
        "its children (small features stay visible at every level; --downsample mean averages)",
        bound ? "at most " : "", 100 * occupancy);
    mSummary.notes.push_back(note);
    logDebug("{}", note);
}

void StoreBuild::maxWhenSparse() {
    if (!sparseRuleApplies()) return;
    uint64_t withData = mSummary.levels[0].stored + mSummary.levels[0].constant;
    if (mRanks > 1) {
        Packer p;
        p.put(withData);
        withData = 0;
        for (const std::string& part : mGroup->allGather(p.bytes))
            withData += Unpacker(part).get<uint64_t>();
    }
    const Vec3i& g = mLevels[0]->bricks;
    const double occupancy = double(withData) / (double(g[0]) * double(g[1]) * double(g[2]));
    if (occupancy >= mOpts.maxBelowOccupancy) return;
    chooseMax(occupancy, false);
    // Level 1 again, with the max; level 0's records (and scratch bricks) stay as they are.
    mLevels[0]->finish();
    mLevels[1]->records.clear();
    mSummary.levels[1] = LevelSummary{};
    mLevel0Classified = true;
    buildCoarseLevel(1, mLevel1Boxes);
}

void StoreBuild::classifyWholeVolume() {
    LevelState& l0 = *mLevels[0];
    const VolumeInfo& info = mSrc->info();
    Box3 all{{0, 0, 0}, info.dims};
    std::vector<char> region(all.count() * eb);
    {
        auto t = timed(Stage::ReadSource);
        mSrc->read(all, region.data());
        mSourceRead += region.size();
    }
    if (mType == DType::Float32) {
        auto t = timed(Stage::Sanitize);
        sanitizeFloats(reinterpret_cast<float*>(region.data()), all, all, float(mBackground),
                       &mCensus);
    }
    std::vector<char> buf;
    BrickRecord rec;
    if (classify(region.data(), all, {0, 0, 0}, info.dims, false, buf, rec)) {
        mHist0->addInterior(buf.data(), int(E), all, rec.minValue, rec.flags == kBrickConstant);
        if (rec.flags == kBrickStored) writeScratch(encode(buf, rec), rec);
        flushScratch();
        ++(rec.flags == kBrickStored ? mSummary.levels[0].stored : mSummary.levels[0].constant);
        l0.add(rec);
    }
}

void StoreBuild::computeValueRange() {
    const LevelState& l0 = *mLevels[0];
    const uint64_t level0Bricks = uint64_t(l0.bricks[0]) * l0.bricks[1] * l0.bricks[2];
    mSummary.levels[0].empty =
        level0Bricks - mSummary.levels[0].stored - mSummary.levels[0].constant;
    double mn = std::numeric_limits<double>::infinity(), mx = -mn;
    for (const auto& r : l0.records) {
        mn = std::min(mn, r.minValue);
        mx = std::max(mx, r.maxValue);
    }
    const bool someBackground = mSummary.levels[0].empty > 0 || l0.records.empty();
    if (someBackground) {
        mn = std::min(mn, mBackground);
        mx = std::max(mx, mBackground);
    }
    mValueMin = mHistLo = mn;
    mValueMax = mHistHi = mx;
    // The histogram (and so every default window and TF placed by it) spans the finite
    // input values: one clamped +-Inf voxel must not squeeze the data into one bin. The
    // clamped voxels count in the end bins.
    if (mCensus.infs > 0 && mCensus.finiteMin <= mCensus.finiteMax) {
        double lo = mCensus.finiteMin, hi = mCensus.finiteMax;
        if (someBackground) lo = std::min(lo, mBackground), hi = std::max(hi, mBackground);
        mHistLo = lo;
        mHistHi = hi;
    }
}

void StoreBuild::mergePass1() {
    LevelState& l0 = *mLevels[0];
    const std::vector<BrickRecord> none;
    const std::vector<BrickRecord>& level1 = L > 1 ? mLevels[1]->records : none;
    const LevelSummary& s0 = mSummary.levels[0];
    const LevelSummary s1 = L > 1 ? mSummary.levels[1] : LevelSummary{};
    if (mRank > 0) mScratch.sync();  // rank 0 reads this rank's level 1 from it
    Packer p;
    p.put(l0.records).put(level1).put(s0.stored).put(s0.constant);
    p.put(s1.stored).put(s1.constant).put(s1.storedBytes);
    p.put(uint64_t(mCensus.nans)).put(uint64_t(mCensus.infs));
    p.put(mCensus.finiteMin).put(mCensus.finiteMax);
    p.put(mHist0->exactCounts()).put(mHist0->counted());
    std::vector<std::string> parts = mGroup->gather(p.bytes);
    Packer span;
    if (mRank == 0) {
        LevelSummary& m0 = mSummary.levels[0];
        for (int r = 1; r < mRanks; ++r) {
            Unpacker u(parts[size_t(r)]);
            for (const BrickRecord& rec : u.getVector<BrickRecord>()) l0.records.push_back(rec);
            std::vector<BrickRecord> theirs = u.getVector<BrickRecord>();
            const File& part = mPeerParts[size_t(r - 1)];
            for (BrickRecord& rec : theirs) {
                if (rec.flags == kBrickStored) {
                    auto t = timed(Stage::ReadScratch);
                    const uint64_t at = mScratchEnd.fetch_add(rec.size);
                    mScratch.copyFrom(part, rec.offset, rec.size, at);
                    rec.offset = at;
                }
                mLevels[1]->records.push_back(rec);
            }
            m0.stored += u.get<uint64_t>();
            m0.constant += u.get<uint64_t>();
            const uint64_t stored1 = u.get<uint64_t>(), constant1 = u.get<uint64_t>();
            const uint64_t bytes1 = u.get<uint64_t>();
            if (L > 1) {
                LevelSummary& m1 = mSummary.levels[1];
                m1.stored += stored1;
                m1.constant += constant1;
                m1.storedBytes += bytes1;
            }
            mCensus.nans += u.get<uint64_t>();
            mCensus.infs += u.get<uint64_t>();
            const double lo = u.get<double>(), hi = u.get<double>();
            mCensus.addRange(lo, hi);
            const std::vector<uint64_t> counts = u.getVector<uint64_t>();
            mHist0->addCounts(counts, u.get<uint64_t>());
        }
        mPeerParts.clear();  // their level 1 is in this rank's scratch now
        if (L > 1) {
            LevelSummary& m1 = mSummary.levels[1];
            const Vec3i& g = mLevels[1]->bricks;
            m1.empty = uint64_t(g[0]) * g[1] * g[2] - m1.stored - m1.constant;
        }
        computeValueRange();
        span.put(mHistLo).put(mHistHi);
    }
    // The histogram's span, for the float bins every rank counts while it writes level 0.
    std::vector<std::string> all = mGroup->allGather(span.bytes);
    Unpacker u(all[0]);
    mHistLo = u.get<double>();
    mHistHi = u.get<double>();
}

// ---- Layout ------------------------------------------------------------------------------

void StoreBuild::planLayout() {
    // Metadata (sizes reserved now, values final after pass 2).
    if (mHasher.t.joinable()) mHasher.t.join();
    if (mHashError) std::rethrow_exception(mHashError);
    const VolumeInfo& info = mSrc->info();
    const LevelState& l0 = *mLevels[0];
    StoreMeta& meta = mMeta;
    meta.dims = info.dims;
    meta.dtype = mType;
    meta.affine = info.affine;
    meta.background = mBackground;
    meta.valueScale = info.valueScale;
    meta.valueOffset = info.valueOffset;
    meta.brickEdge = B;
    meta.downsample = downsampleName(mFilter);
    meta.compression = codecName(mOpts.compression);
    meta.sourcePath = info.sourcePath;
    meta.sourceFormat = info.sourceFormat;
    meta.sourceFile = info.sourceFile;
    meta.sourceChecksum = mSourceChecksum;
    meta.sourceBytes = mSourceBytes;
    meta.notes = mSummary.notes;
    meta.gridClass = info.gridClass;
    meta.channel = info.channel;
    meta.channelCount = info.channels;
    meta.channelName = info.channelName;
    meta.timePoint = info.timePoint;
    meta.timeCount = info.timePoints;
    meta.toolVersion = toolVersion();
    meta.created = isoNow();
    meta.valueMin = mValueMin;
    meta.valueMax = mValueMax;
    meta.histogram.lo = mHistLo;
    meta.histogram.hi = mHistHi;
    mTotalVoxels = uint64_t(info.dims[0]) * info.dims[1] * info.dims[2];
    meta.levels.resize(size_t(L));
    mTotalRecords = 0;
    for (int l = 0; l < L; ++l) {
        LevelMeta& lm = meta.levels[size_t(l)];
        lm.dims = mLevels[size_t(l)]->dims;
        lm.bricks = mLevels[size_t(l)]->bricks;
        lm.recordCount = mLevels[size_t(l)]->records.size();
        lm.storedBricks = mSummary.levels[size_t(l)].stored;
        lm.constantBricks = mSummary.levels[size_t(l)].constant;
        lm.dataBytes = mSummary.levels[size_t(l)].storedBytes;
        mTotalRecords += lm.recordCount;
    }
    // Reserve the metadata at its largest: every number that pass 2 fills in at its bound.
    meta.histogram.counts.assign(kHistogramBins, mTotalVoxels);
    meta.levels[0].dataBytes = l0.records.size() * mBrickBytes;
    meta.nanCount = meta.infCount = mTotalVoxels;
    mMetaReserved = (metaToJson(meta).size() + 64 + 63) / 64 * 64;
    mIndexOffset = kPreambleBytes + mMetaReserved;
    mDataOffset =
        (mIndexOffset + mTotalRecords * 64 + kDataAlignment - 1) / kDataAlignment * kDataAlignment;
    uint64_t ro = mIndexOffset, dofs = mDataOffset;
    for (int l = L - 1; l >= 0; --l) {
        meta.levels[size_t(l)].indexOffset = ro;
        meta.levels[size_t(l)].dataOffset = dofs;
        ro += meta.levels[size_t(l)].recordCount * 64;
        dofs += meta.levels[size_t(l)].dataBytes;  // level 0 is last: its bound is harmless
    }
}

// ---- Pass 2 ------------------------------------------------------------------------------

void StoreBuild::writeCoarseLevels() {
    File& f = mOut->file();
    if (mDataOffset > mIndexOffset) {
        auto t = timed(Stage::Write);
        std::vector<char> zeros(mDataOffset - mIndexOffset, 0);
        f.writeAt(zeros.data(), zeros.size(), mIndexOffset);
    }
    mWriter.emplace(f, mDataOffset, writerBufferBytes());
    std::vector<char> stored;
    for (int l = L - 1; l >= 1; --l) {
        for (BrickRecord& r : mLevels[size_t(l)]->records) {
            if (r.flags != kBrickStored) continue;
            stored.resize(r.size);
            {
                auto t = timed(Stage::ReadScratch);
                mScratch.readAt(stored.data(), r.size, r.offset, "scratch brick");
            }
            r.offset = mWriter->position();
            auto t = timed(Stage::Write);
            mWriter->append(stored.data(), r.size);
        }
    }
}

void StoreBuild::writeLevel0() {
    // Pass 1 encoded level 0 into scratch in the order its tiles ran; here it is copied out in
    // Morton order (the records are sorted), in batches that fit one writer buffer (a sixteenth
    // of the budget), read by all threads. Float bins need the histogram's span, known only now:
    // float bricks are decoded on the way and binned. Several processes: this rank's records (a
    // Morton range), into its part file after its scratch, or (rank 0) into the store.
    LevelState& l0 = *mLevels[0];
    std::vector<BrickRecord>& records = mRanks > 1 ? mOwnLevel0 : l0.records;
    const uint64_t bufferBytes = writerBufferBytes();
    if (mRank > 0) {
        mLevel0Start = (mScratchEnd + kDataAlignment - 1) / kDataAlignment * kDataAlignment;
        mWriter.emplace(mScratch, mLevel0Start, bufferBytes);
    } else {
        mLevel0Start = mWriter->position();
    }
    const bool isFloat = mType == DType::Float32;
    mFloatBins.assign(kHistogramBins, 0);
    std::mutex floatMutex;
    uint64_t level0Bytes = 0;
    auto tLevel0 = Clock::now();
    mProgress->begin("level 0", records.size());
    // The batches: runs of records, their bricks' places in the batch; a batch fits the
    // writer's buffer beside the unaligned tail it keeps (SequentialWriter).
    const uint64_t batchLimit = bufferBytes / 4096 * 4096 - 4096;
    std::vector<size_t> batchStart{0};
    std::vector<uint64_t> at(records.size());
    for (size_t n = 0, bytes = 0; n < records.size(); ++n) {
        const uint64_t size = records[n].flags == kBrickStored ? records[n].size : 0;
        if (n > batchStart.back() && bytes + size > batchLimit) {
            batchStart.push_back(n);
            bytes = 0;
        }
        at[n] = bytes;
        bytes += size;
    }
    if (records.empty()) batchStart.clear();
    batchStart.push_back(records.size());
    // The next batch's bricks are asked for while this one is copied: where the scratch went
    // around the page cache the disk reads ahead of the copy (in the cache it costs nothing).
    auto prefetch = [&](size_t b) {
        if (b + 1 >= batchStart.size()) return;
        for (size_t n = batchStart[b]; n < batchStart[b + 1]; ++n)
            if (records[n].flags == kBrickStored)
                mScratch.willNeed(records[n].offset, records[n].size);
    };
    prefetch(0);
    std::vector<char> batch;
    for (size_t b = 0; b + 1 < batchStart.size(); ++b) {
        const size_t begin = batchStart[b], end = batchStart[b + 1];
        prefetch(b + 1);
        const BrickRecord& last = records[end - 1];
        const uint64_t bytes = at[end - 1] + (last.flags == kBrickStored ? last.size : 0);
        // Read straight into the writer's buffer where the batch fits there.
        char* dst = mWriter->reserve(bytes);
        if (!dst) {
            batch.resize(bytes);
            dst = batch.data();
        }
        tbb::parallel_for(begin, end, [&](size_t n) {
            const BrickRecord& r = records[n];
            const Box3 in = brickInteriorBox(mortonDecode(r.morton), B, l0.dims);
            if (r.flags == kBrickConstant) {
                if (isFloat) {
                    std::lock_guard<std::mutex> lock(floatMutex);
                    mFloatBins[binOf(r.minValue)] += in.count();
                    mFloatCounted += in.count();
                }
                return;
            }
            char* stored = dst + at[n];
            {
                auto t = timed(Stage::ReadScratch);
                mScratch.readAt(stored, r.size, r.offset, "scratch brick");
            }
            if (!isFloat) return;
            auto t = timed(Stage::Classify);
            auto& buf = mBrickBuf.local();
            buf.resize(mBrickBytes);
            decodeBrick(stored, r.size, Codec(r.codec), buf.data(), mBrickBytes, "scratch brick");
            std::vector<uint64_t> local(kHistogramBins, 0);
            mHist0->addFloat([this](double v) { return binOf(v); },
                             reinterpret_cast<const float*>(buf.data()), int(E), in, local);
            std::lock_guard<std::mutex> lock(floatMutex);
            for (int i = 0; i < kHistogramBins; ++i) mFloatBins[size_t(i)] += local[size_t(i)];
            mFloatCounted += in.count();
        });
        auto tWrite = timed(Stage::Write);
        const uint64_t start = mWriter->position();
        for (size_t n = begin; n < end; ++n)
            if (records[n].flags == kBrickStored) records[n].offset = start + at[n];
        if (dst == batch.data())
            mWriter->append(dst, bytes);
        else
            mWriter->commit(bytes);
        level0Bytes += bytes;
        mProgress->update(end - begin, bytes);
    }
    BRICKRAY_CHECK_EQ(mWriter->position(), mLevel0Start + level0Bytes);
    {
        auto t = timed(Stage::Write);
        mWriter->finish();
    }
    mProgress->end();
    if (mRank == 0) {  // every brick is in place; release the scratch space
        mScratchAppender.reset();
        mScratch = File();
    }
    mOwnLevel0Bytes = level0Bytes;
    mSummary.levels[0].seconds = secondsSince(tLevel0);
    logDebug("level 0: {} bricks copied from scratch in Morton order", records.size());
}

void StoreBuild::placeLevel0() {
    // Rank 0 places the ranks' level 0 one after another: their Morton ranges in rank order.
    std::vector<std::string> sizes = mGroup->gather(Packer().put(mOwnLevel0Bytes).bytes);
    Packer plan;
    if (mRank == 0) {
        std::vector<uint64_t> at;
        uint64_t next = mMeta.levels[0].dataOffset;
        for (const std::string& b : sizes) {
            at.push_back(next);
            next += Unpacker(b).get<uint64_t>();
        }
        mDataEnd = next;
        plan.put(at);
    }
    const std::vector<uint64_t> at =
        Unpacker(mGroup->allGather(plan.bytes)[0]).getVector<uint64_t>();
    if (mRank > 0) {
        const uint64_t mine = at[size_t(mRank)];
        for (BrickRecord& r : mOwnLevel0)
            if (r.flags == kBrickStored) r.offset = r.offset - mLevel0Start + mine;
        auto t = timed(Stage::Write);
        if (mOwnLevel0Bytes) mSharedOut.copyFrom(mScratch, mLevel0Start, mOwnLevel0Bytes, mine);
        mSharedOut.sync();
        mSharedOut.close();
        mScratchAppender.reset();
        mScratch = File();
    }
    // Every rank's records, histogram bins, times and share to rank 0 (after its bytes are
    // synced: rank 0 commits the store when this returns).
    RankSummary share;
    share.seconds = secondsSince(mStart);
    share.sourceBytesRead = mSourceRead;
    for (const BrickRecord& r : mOwnLevel0) share.level0Stored += r.flags == kBrickStored;
    share.level0Bytes = mOwnLevel0Bytes;
    std::vector<uint64_t> stageNs;
    for (const auto& ns : mStageNs) stageNs.push_back(ns);
    Packer p;
    p.put(mOwnLevel0).put(mFloatBins).put(mFloatCounted).put(stageNs).put(share);
    std::vector<std::string> parts = mGroup->gather(p.bytes);
    if (mRank != 0) return;
    LevelState& l0 = *mLevels[0];
    l0.records.clear();
    mFloatBins.assign(kHistogramBins, 0);
    mFloatCounted = 0;
    for (size_t n = 0; n < size_t(Stage::Count); ++n) mStageNs[n] = 0;
    for (const std::string& b : parts) {
        Unpacker u(b);
        for (const BrickRecord& r : u.getVector<BrickRecord>()) l0.records.push_back(r);
        const std::vector<uint64_t> bins = u.getVector<uint64_t>();
        for (size_t i = 0; i < bins.size(); ++i) mFloatBins[i] += bins[i];
        mFloatCounted += u.get<uint64_t>();
        const std::vector<uint64_t> ns = u.getVector<uint64_t>();
        for (size_t n = 0; n < ns.size(); ++n) mStageNs[n] += ns[n];
        mSummary.ranks.push_back(u.get<RankSummary>());
        mSummary.sourceBytesRead += mSummary.ranks.back().sourceBytesRead;
    }
    l0.sortByMorton();  // the index is written from the records; nothing looks them up now
}

void StoreBuild::writeHeaderAndCommit() {
    StoreMeta& meta = mMeta;
    {
        uint64_t counted = 0;
        if (mType == DType::Float32) {
            meta.histogram.counts = mFloatBins;
            counted = mFloatCounted;
        } else {
            meta.histogram.counts = mHist0->reduce([this](double v) { return binOf(v); }, counted);
        }
        meta.histogram.counts[binOf(mBackground)] += mTotalVoxels - counted;
    }
    meta.nanCount = mCensus.nans;
    meta.infCount = mCensus.infs;
    std::string metaText = metaToJson(meta);
    BRICKRAY_CHECK_LE(metaText.size(), mMetaReserved);
    metaText.append(mMetaReserved - metaText.size(), ' ');
    std::vector<BrickRecord> index;
    index.reserve(mTotalRecords);
    for (int l = L - 1; l >= 0; --l)
        for (const BrickRecord& r : mLevels[size_t(l)]->records) index.push_back(r);
    Preamble pre{};
    std::memcpy(pre.magic, kStoreMagic, 8);
    pre.versionMajor = kFormatMajor;
    pre.versionMinor = kFormatMinor;
    pre.metadataOffset = kPreambleBytes;
    pre.metadataSize = metaText.size();
    pre.indexOffset = mIndexOffset;
    pre.indexSize = mTotalRecords * 64;
    pre.fileSize = mDataEnd + kTrailerBytes;
    XXH3_state_t* st = XXH3_createState();
    XXH3_64bits_reset(st);
    XXH3_64bits_update(st, &pre, offsetof(Preamble, checksum));
    XXH3_64bits_update(st, metaText.data(), metaText.size());
    XXH3_64bits_update(st, index.data(), index.size() * 64);
    pre.checksum = XXH3_64bits_digest(st);
    XXH3_freeState(st);
    File& f = mOut->file();
    auto tWrite = timed(Stage::Write);
    f.writeAt(metaText.data(), metaText.size(), kPreambleBytes);
    f.writeAt(index.data(), index.size() * 64, mIndexOffset);
    char trailer[kTrailerBytes];
    std::memcpy(trailer, kTrailerMagic, 8);
    std::memcpy(trailer + 8, &pre.checksum, 8);
    f.writeAt(trailer, kTrailerBytes, mDataEnd);
    f.writeAt(&pre, sizeof pre, 0);
    mOut->commit();
    mSummary.writeSeconds = secondsSince(mWriteStart);
    mSummary.fileBytes = pre.fileSize;
    logDebug("pass 2 (write) {:.2f} s", mSummary.writeSeconds);
}

}  // namespace

BuildSummary buildStore(VolumeSource& source, const std::string& outPath,
                        const BuildOptions& opts) {
    return StoreBuild(source, outPath, opts).run();
}

}  // namespace brickray
