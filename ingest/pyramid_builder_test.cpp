// Property tests of the pyramid builder and the store it writes, against an independent dense
// reference pyramid computed here.
#include "ingest/pyramid_builder.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <thread>

#include "core/morton.h"
#include "ingest/brick_codec.h"
#include "ingest/brick_layout.h"
#include "ingest/file_io.h"
#include "ingest/store_reader.h"
#include "ingest/synthetic_source.h"
#include "ingest/test_support.h"
#include "ingest/volume_source.h"
#include "ingest/volume_writer.h"

namespace brickray {
namespace {

using testing_support::tempPath;

/// A dense in-memory volume.
class MemorySource : public testing_support::FunctionSource {
  public:
    MemorySource(Vec3i dims, DType t, std::vector<double> v)
        : FunctionSource(
              dims, t,
              [dims, v = std::move(v)](int64_t x, int64_t y, int64_t z) {
                  return v[size_t((z * dims[1] + y) * dims[0] + x)];
              },
              "memory") {}
};

/// Every record of a store, level by level, with stored offsets taken from the first brick's
/// (the metadata, which names the source, may differ in length between two builds).
std::vector<BrickRecord> recordsFromFirstBrick(const Store& store) {
    std::vector<BrickRecord> all;
    const uint64_t base = store.meta().levels.back().dataOffset;
    for (int l = 0; l < store.meta().levelCount(); ++l)
        for (BrickRecord r : store.records(l)) {
            if (r.flags == kBrickStored) r.offset -= base;
            all.push_back(r);
        }
    return all;
}

/// The records (recordsFromFirstBrick) of a store built from src with opts, then removed.
std::vector<BrickRecord> builtRecords(VolumeSource& src, const BuildOptions& opts) {
    const std::string path = tempPath("records.brk");
    buildStore(src, path, opts);
    const std::vector<BrickRecord> all = recordsFromFirstBrick(*Store::open(path));
    std::remove(path.c_str());
    return all;
}

struct Level {
    Vec3i dims;
    std::vector<double> v;
    double at(int64_t x, int64_t y, int64_t z) const {
        x = std::clamp<int64_t>(x, 0, dims[0] - 1);
        y = std::clamp<int64_t>(y, 0, dims[1] - 1);
        z = std::clamp<int64_t>(z, 0, dims[2] - 1);
        return v[size_t((z * dims[1] + y) * dims[0] + x)];
    }
};

/// The documented rule: mean of the 2x2x2 children with indices clamped at the far edge;
/// integers rounded to nearest with ties toward +infinity; floats as float(mean).
Level downsampleRef(const Level& c, DType t) {
    Level p;
    for (int a = 0; a < 3; ++a) p.dims[a] = (c.dims[a] + 1) / 2;
    p.v.resize(size_t(p.dims[0] * p.dims[1] * p.dims[2]));
    for (int64_t z = 0; z < p.dims[2]; ++z)
        for (int64_t y = 0; y < p.dims[1]; ++y)
            for (int64_t x = 0; x < p.dims[0]; ++x) {
                double s = 0;
                for (int d = 0; d < 8; ++d)
                    s += c.at(2 * x + (d & 1), 2 * y + ((d >> 1) & 1), 2 * z + (d >> 2));
                double m = t == DType::Float32 ? double(float(s / 8)) : std::floor(s / 8 + 0.5);
                p.v[size_t((z * p.dims[1] + y) * p.dims[0] + x)] = m;
            }
    return p;
}

std::vector<double> readAll(const Store& s, int level) {
    const Vec3i d = s.meta().levels[size_t(level)].dims;
    Box3 box{{0, 0, 0}, d};
    std::vector<char> buf(box.count() * dtypeBytes(s.meta().dtype));
    s.readRegion(level, box, buf.data());
    std::vector<double> out(box.count());
    dispatchDType(s.meta().dtype, [&](auto tag) {
        using T = decltype(tag);
        const T* p = reinterpret_cast<const T*>(buf.data());
        for (size_t i = 0; i < out.size(); ++i) out[i] = double(p[i]);
    });
    return out;
}

void checkStoreAgainstReference(const Vec3i& dims, DType t, int B, uint64_t budget, Codec codec,
                                const std::function<double(int64_t, int64_t, int64_t)>& f) {
    SCOPED_TRACE(fmt::format("{}x{}x{} {} B={} budget={} codec={}", dims[0], dims[1], dims[2],
                             dtypeName(t), B, budget, codecName(codec)));
    std::vector<double> v(size_t(dims[0] * dims[1] * dims[2]));
    for (int64_t z = 0; z < dims[2]; ++z)
        for (int64_t y = 0; y < dims[1]; ++y)
            for (int64_t x = 0; x < dims[0]; ++x)
                v[size_t((z * dims[1] + y) * dims[0] + x)] = castToDType(t, f(x, y, z));
    MemorySource src(dims, t, v);
    BuildOptions opts;
    opts.brickEdge = B;
    opts.memoryBudgetBytes = budget;
    opts.compression = codec;
    opts.progress = false;
    std::string path = tempPath("ref.brk");
    BuildSummary sum = buildStore(src, path, opts);
    auto store = Store::open(path);
    const StoreMeta& m = store->meta();

    // Level dims follow ceil(dims0 / 2^l), up to a single-brick root.
    const int L = m.levelCount();
    ASSERT_EQ(L, levelCount(dims, B));
    for (int l = 0; l < L; ++l)
        for (int a = 0; a < 3; ++a)
            EXPECT_EQ(m.levels[size_t(l)].dims[a],
                      int64_t(std::ceil(double(dims[a]) / std::pow(2.0, l))));
    for (int a = 0; a < 3; ++a) {
        EXPECT_LE(m.levels[size_t(L - 1)].dims[a], B);
    }
    // Every level equals the reference pyramid exactly; every stored brick (apron included)
    // equals the clamped reference voxels; absent bricks are background with no descendants.
    std::vector<Level> ref{{dims, v}};
    for (int l = 1; l < L; ++l) ref.push_back(downsampleRef(ref.back(), t));
    const int E = B + 2;
    std::vector<char> brick(m.brickBytes()), refBrick(m.brickBytes()), encoded;
    for (int l = 0; l < L; ++l) {
        std::vector<double> got = readAll(*store, l);
        ASSERT_EQ(got.size(), ref[size_t(l)].v.size());
        size_t mismatches = 0;
        for (size_t i = 0; i < got.size(); ++i) mismatches += got[i] != ref[size_t(l)].v[i];
        EXPECT_EQ(mismatches, 0u) << "level " << l;
        const Vec3i g = m.levels[size_t(l)].bricks;
        for (int64_t k = 0; k < g[2]; ++k)
            for (int64_t j = 0; j < g[1]; ++j)
                for (int64_t i = 0; i < g[0]; ++i) {
                    const BrickRecord* r = store->find(l, {i, j, k});
                    if (!r) {
                        for (int64_t z = -1; z <= B; ++z)
                            for (int64_t y = -1; y <= B; ++y)
                                for (int64_t x = -1; x <= B; ++x)
                                    ASSERT_EQ(ref[size_t(l)].at(i * B + x, j * B + y, k * B + z),
                                              m.background);
                        for (int c = 0; l > 0 && c < 8; ++c) {
                            EXPECT_EQ(store->find(l - 1, {2 * i + (c & 1), 2 * j + ((c >> 1) & 1),
                                                          2 * k + (c >> 2)}),
                                      nullptr);
                        }
                        continue;
                    }
                    store->readBrick(l, *r, brick.data());
                    dispatchDType(t, [&](auto tag) {
                        using T = decltype(tag);
                        const T* p = reinterpret_cast<const T*>(brick.data());
                        T* q = reinterpret_cast<T*>(refBrick.data());
                        size_t bad = 0;
                        for (int z = 0; z < E; ++z)
                            for (int y = 0; y < E; ++y)
                                for (int x = 0; x < E; ++x) {
                                    const size_t n = size_t((z * E + y) * E + x);
                                    q[n] = T(ref[size_t(l)].at(i * B + x - 1, j * B + y - 1,
                                                               k * B + z - 1));
                                    bad += double(p[n]) != double(q[n]);
                                }
                        EXPECT_EQ(bad, 0u)
                            << "brick level " << l << " " << i << "," << j << "," << k;
                    });
                    // Brick for brick the bytes any build of these voxels writes: the
                    // reference brick encoded here has the record's codec, size and checksum.
                    if (r->flags == kBrickStored) {
                        const Codec c = encodeBrick(refBrick.data(), refBrick.size(), codec,
                                                    encoded, dtypeBytes(t));
                        EXPECT_EQ(uint8_t(c), r->codec);
                        EXPECT_EQ(encoded.size(), r->size);
                        EXPECT_EQ(checksum64(encoded.data(), encoded.size()), r->checksum)
                            << "brick level " << l << " " << i << "," << j << "," << k;
                    }
                }
    }

    // On disk: coarse levels first, Morton order within each level, bricks contiguous.
    uint64_t lastEnd = 0;
    for (int l = L - 1; l >= 0; --l) {
        uint64_t prevMorton = 0;
        bool first = true;
        for (const BrickRecord& r : store->records(l)) {
            if (!first) {
                EXPECT_GT(r.morton, prevMorton);
            }
            first = false;
            prevMorton = r.morton;
            if (r.flags != kBrickStored) continue;
            if (lastEnd) {
                EXPECT_EQ(r.offset, lastEnd) << "level " << l;
            }
            lastEnd = r.offset + r.size;
        }
    }
    if (lastEnd) {
        EXPECT_EQ(lastEnd + kTrailerBytes, store->fileSize());
    }
    EXPECT_EQ(sum.fileBytes, store->fileSize());
    // One read of the source: every voxel once, plus the tiles' one-voxel aprons (reading it
    // again for level 0, as a second pass would, makes this at least 2).
    const double dense = double(dims[0] * dims[1] * dims[2]) * double(dtypeBytes(t));
    EXPECT_LT(double(sum.sourceBytesRead), 1.8 * dense) << sum.sourceBytesRead << " bytes read";
    EXPECT_GE(double(sum.sourceBytesRead), dense);
    std::remove(path.c_str());
}

double noiseAt(int64_t x, int64_t y, int64_t z) {
    uint64_t h = uint64_t(x * 73856093 ^ y * 19349663 ^ z * 83492791);
    h ^= h >> 13;
    h *= 0x9E3779B97F4A7C15ULL;
    return double(h >> 40) / double(1 << 24);
}

TEST(PyramidBuilder, MatchesReferenceAllTypesOddDims) {
    auto f = [](double scale, double offset) {
        return [=](int64_t x, int64_t y, int64_t z) {
            // Smooth part + noise + an empty corner, so stored, constant and empty bricks occur.
            if (x < 9 && y < 9 && z < 9) return 0.0;
            if (x > 30 && y > 30) return offset + 7 * scale / 255;
            return offset + scale * (0.5 + 0.4 * std::sin(x * 0.3) * std::cos(y * 0.2 + z * 0.1) +
                                     0.1 * noiseAt(x, y, z));
        };
    };
    for (Codec codec : {Codec::Lz4, Codec::None, Codec::Zstd, Codec::Blosc}) {
        checkStoreAgainstReference({37, 50, 29}, DType::UInt8, 8, uint64_t(2) << 30, codec,
                                   f(255, 0));
    }
    checkStoreAgainstReference({41, 33, 45}, DType::UInt16, 8, 1 << 20, Codec::Lz4, f(65535, 0));
    checkStoreAgainstReference({41, 33, 45}, DType::Int16, 8, 1 << 20, Codec::Lz4,
                               f(60000, -30000));
    checkStoreAgainstReference({23, 31, 47}, DType::Float32, 8, 1 << 20, Codec::Lz4, f(1e3, -5e2));
    // Blosc shuffles by the voxel size: 2- and 4-byte voxels.
    checkStoreAgainstReference({41, 33, 45}, DType::UInt16, 8, 1 << 20, Codec::Blosc, f(65535, 0));
    checkStoreAgainstReference({41, 33, 45}, DType::Int16, 8, 1 << 20, Codec::Blosc,
                               f(60000, -30000));
    checkStoreAgainstReference({23, 31, 47}, DType::Float32, 8, 1 << 20, Codec::Blosc,
                               f(1e3, -5e2));
    checkStoreAgainstReference({70, 9, 3}, DType::UInt16, 16, uint64_t(2) << 30, Codec::Lz4,
                               f(4095, 0));
    checkStoreAgainstReference({1, 1, 1}, DType::UInt8, 8, uint64_t(2) << 30, Codec::Lz4,
                               [](int64_t, int64_t, int64_t) { return 42.0; });
}

TEST(PyramidBuilder, NiftiRawAndSyntheticInputsOfOneVolumeGiveTheSameBricks) {
    // The same voxels through three readers (in memory, a .nii.gz and a raw file read in whole
    // rows), with the scratch in the page cache and around it: the stores' records are
    // identical, brick for brick (offsets and checksums too).
    const Vec3i dims{77, 58, 41};
    std::vector<double> v(size_t(dims[0] * dims[1] * dims[2]));
    for (int64_t z = 0; z < dims[2]; ++z)
        for (int64_t y = 0; y < dims[1]; ++y)
            for (int64_t x = 0; x < dims[0]; ++x)
                v[size_t((z * dims[1] + y) * dims[0] + x)] =
                    x < 10 ? 0.0 : std::floor(1000 + 900 * std::sin(0.1 * x + 0.2 * y - 0.3 * z));
    auto slab = [&](int64_t z0, int64_t nz, void* dst) {
        auto* o = static_cast<uint16_t*>(dst);
        const size_t plane = size_t(dims[0] * dims[1]);
        for (size_t i = 0; i < size_t(nz) * plane; ++i) o[i] = uint16_t(v[size_t(z0) * plane + i]);
    };
    const std::string nii = tempPath("same.nii.gz"), raw = tempPath("same.raw");
    writeVolume(nii, dims, DType::UInt16, Mat4{}, 1, 0, slab);
    writeVolume(raw, dims, DType::UInt16, Mat4{}, 1, 0, slab);
    BuildOptions opts;
    opts.brickEdge = 16;
    opts.memoryBudgetBytes = 4 << 20;
    opts.progress = false;
    auto records = [&](VolumeSource& src) { return builtRecords(src, opts); };
    MemorySource memory(dims, DType::UInt16, v);
    opts.directScratch = false;  // through the page cache, and around it for the others
    const std::vector<BrickRecord> want = records(memory);
    opts.directScratch = true;
    SourceOptions so;
    auto fromNifti = openSource(nii, so);
    so.rawDims = dims;
    so.rawDType = "uint16";
    auto fromRaw = openSource(raw, so);
    for (VolumeSource* src :
         {static_cast<VolumeSource*>(&memory), fromNifti.get(), fromRaw.get()}) {
        SCOPED_TRACE(src->info().sourceFormat);
        const std::vector<BrickRecord> got = records(*src);
        ASSERT_EQ(got.size(), want.size());
        EXPECT_GT(got.size(), 20u);
        for (size_t i = 0; i < got.size(); ++i)
            EXPECT_EQ(std::memcmp(&got[i], &want[i], sizeof(BrickRecord)), 0) << "record " << i;
    }
    std::remove(nii.c_str());
    std::remove(raw.c_str());
}

TEST(PyramidBuilder, KnowingItsEmptyRegionsChangesNoBrick) {
    // A source that tells its background regions is read only where they have data (and,
    // float, sanitized there): the bricks equal those of the same voxels from a source that
    // cannot tell, for float32 and uint16, mean and max, and tiles of several bricks.
    for (const char* dtype : {"float32", "uint16"}) {
        SCOPED_TRACE(dtype);
        auto blobs = makeSynthetic(
            fmt::format("synthetic:blobs?dims=141x120x97&count=7&radius=9&seed=5&dtype={}", dtype));
        const VolumeInfo& vi = blobs->info();
        const Vec3i dims = vi.dims;
        std::vector<double> v(size_t(dims[0] * dims[1] * dims[2]));
        {
            std::vector<char> raw(v.size() * dtypeBytes(vi.dtype));
            blobs->read(Box3{{0, 0, 0}, dims}, raw.data());
            for (size_t i = 0; i < v.size(); ++i)
                v[i] = vi.dtype == DType::Float32
                           ? double(reinterpret_cast<float*>(raw.data())[i])
                           : double(reinterpret_cast<uint16_t*>(raw.data())[i]);
        }
        MemorySource memory(dims, vi.dtype, v);
        for (Downsample f : {Downsample::Mean, Downsample::Max}) {
            BuildOptions opts;
            opts.brickEdge = 8;
            opts.memoryBudgetBytes = 4 << 20;
            opts.progress = false;
            opts.downsample = f;
            const std::vector<BrickRecord> want = builtRecords(memory, opts),
                                           got = builtRecords(*blobs, opts);
            ASSERT_EQ(got.size(), want.size());
            EXPECT_GT(got.size(), 30u);
            for (size_t i = 0; i < got.size(); ++i)
                EXPECT_EQ(std::memcmp(&got[i], &want[i], sizeof(BrickRecord)), 0) << "record " << i;
        }
    }
}

TEST(PyramidBuilder, ASparseVolumeKeepsTheMaxOfItsChildrenAtCoarseLevels) {
    // A few small blobs (about 3% of the bricks hold data) under the sparse rule: the coarse
    // levels take the max, whether the source knows its empty regions (synthetic: decided
    // before pass 1) or not (in memory: decided after it, level 1 rebuilt), brick for brick as
    // an explicit max pyramid. The brightest voxel survives to the coarsest level.
    auto blobs = makeSynthetic("synthetic:blobs?dims=150x130x110&count=5&radius=8&seed=3");
    const Vec3i dims = blobs->info().dims;
    std::vector<uint8_t> u8(size_t(dims[0] * dims[1] * dims[2]));
    blobs->read(Box3{{0, 0, 0}, dims}, u8.data());
    MemorySource memory(dims, DType::UInt8, std::vector<double>(u8.begin(), u8.end()));
    BuildOptions opts;
    opts.brickEdge = 16;
    opts.memoryBudgetBytes = 4 << 20;
    opts.progress = false;
    struct Built {
        std::vector<BrickRecord> records;
        std::string downsample, note;
        double topMax = 0, valueMax = 0;
    };
    auto build = [&](VolumeSource& src) {
        const std::string path = tempPath("sparse.brk");
        const BuildSummary sum = buildStore(src, path, opts);
        Built b;
        auto store = Store::open(path);
        const StoreMeta& m = store->meta();
        b.downsample = m.downsample;
        for (const std::string& n : sum.notes)
            if (n.rfind("sparse", 0) == 0) b.note = n;
        b.valueMax = m.valueMax;
        for (const BrickRecord& r : store->records(m.levelCount() - 1))
            b.topMax = std::max(b.topMax, double(r.maxValue));
        b.records = recordsFromFirstBrick(*store);
        std::remove(path.c_str());
        return b;
    };
    opts.downsample = Downsample::Max;
    const Built want = build(memory);
    opts.downsample = Downsample::Mean;
    opts.maxBelowOccupancy = kSparseOccupancy;
    const Built known = build(*blobs), found = build(memory);
    EXPECT_EQ(known.downsample, "max");
    EXPECT_EQ(found.downsample, "max");
    EXPECT_NE(known.note.find("at most"), std::string::npos) << known.note;
    EXPECT_NE(found.note, "");
    EXPECT_EQ(found.note.find("at most"), std::string::npos) << found.note;
    for (const Built* b : {&known, &found}) {
        ASSERT_EQ(b->records.size(), want.records.size());
        for (size_t i = 0; i < want.records.size(); ++i)
            EXPECT_EQ(std::memcmp(&b->records[i], &want.records[i], sizeof(BrickRecord)), 0)
                << "record " << i;
    }
    EXPECT_EQ(want.topMax, want.valueMax);
    EXPECT_GT(want.valueMax, 100);
    // The mean loses the peak; the rule leaves a dense volume's mean alone.
    opts.maxBelowOccupancy = 0;
    EXPECT_LT(build(memory).topMax, 0.5 * want.valueMax);
    opts.maxBelowOccupancy = kSparseOccupancy;
    auto dense = makeSynthetic("synthetic:marschner-lobb?dims=70x60x50");
    const Built d = build(*dense);
    EXPECT_EQ(d.downsample, "mean");
    EXPECT_EQ(d.note, "");
}

TEST(PyramidBuilder, EveryBrickEdgeWritesTheReferenceBricksFromOneRead) {
    // Odd dims, each brick edge, a budget small enough that level 1 is built in several tiles
    // per brick layer (so tile aprons are read twice, and nothing else is).
    auto f = [](int64_t x, int64_t y, int64_t z) {
        if (x + y < 20) return 0.0;
        return 3000 + 2000 * std::sin(x * 0.11) * std::cos(y * 0.07 - z * 0.05) +
               500 * noiseAt(x, y, z);
    };
    for (int B : {8, 16, 32, 64})
        checkStoreAgainstReference({131, 97, 75}, DType::UInt16, B, uint64_t(12) << 20, Codec::Lz4,
                                   f);
}

TEST(PyramidBuilder, RoundedMeanTiesTowardPlusInfinity) {
    EXPECT_EQ(roundedMean(4, 8), 1);     // 0.5 -> 1
    EXPECT_EQ(roundedMean(3, 8), 0);     // 0.375 -> 0
    EXPECT_EQ(roundedMean(-4, 8), 0);    // -0.5 -> 0
    EXPECT_EQ(roundedMean(-5, 8), -1);   // -0.625 -> -1
    EXPECT_EQ(roundedMean(-12, 8), -1);  // -1.5 -> -1
    EXPECT_EQ(roundedMean(8 * 65535, 8), 65535);
    for (int64_t s = -300; s <= 300; ++s)
        EXPECT_EQ(roundedMean(s, 8), int64_t(std::floor(double(s) / 8 + 0.5))) << s;
}

/// Float cubes of value 1 on a zero background, with an exact emptiness hint: lets a test
/// predict exactly which bricks of each level must exist.
class CubesSource : public VolumeSource {
  public:
    CubesSource(Vec3i dims, std::vector<Box3> cubes) : mCubes(std::move(cubes)) {
        mInfo.dims = dims;
        mInfo.dtype = DType::Float32;
        mInfo.sourcePath = "cubes";
        mInfo.sourceFormat = "test";
    }
    const VolumeInfo& info() const override { return mInfo; }
    bool threadSafe() const override { return true; }
    bool backgroundKnown() const override { return true; }
    bool isBackground(const Box3& box) const override {
        for (const Box3& c : mCubes)
            if (!c.intersect(box).empty()) return false;
        return true;
    }
    void read(const Box3& box, void* dst) override {
        float* o = static_cast<float*>(dst);
        std::fill(o, o + box.count(), 0.f);
        for (const Box3& c : mCubes) {
            Box3 r = c.intersect(box);
            for (int64_t z = r.lo[2]; z < r.hi[2]; ++z)
                for (int64_t y = r.lo[1]; y < r.hi[1]; ++y)
                    for (int64_t x = r.lo[0]; x < r.hi[0]; ++x)
                        o[size_t(((z - box.lo[2]) * box.extent(1) + (y - box.lo[1])) *
                                     box.extent(0) +
                                 (x - box.lo[0]))] = 1.f;
        }
    }
    VolumeInfo mInfo;
    std::vector<Box3> mCubes;
};

TEST(PyramidBuilder, Sparse1024StoresOnlyOccupiedBricksAndAncestors) {
    const Vec3i dims{1024, 1024, 1024};
    const int B = 32;
    std::mt19937_64 rng(11);
    std::uniform_int_distribution<int64_t> pos(0, 1000), size(1, 20);
    std::vector<Box3> cubes;
    for (int n = 0; n < 12; ++n) {
        Vec3i lo{pos(rng), pos(rng), pos(rng)}, hi;
        for (int a = 0; a < 3; ++a) hi[a] = std::min<int64_t>(lo[a] + size(rng), 1024);
        cubes.push_back({lo, hi});
    }
    cubes.push_back({{1023, 0, 511}, {1024, 1, 513}});  // at a face and a brick boundary
    CubesSource src(dims, cubes);
    BuildOptions opts;
    opts.brickEdge = B;
    opts.memoryBudgetBytes = 64 << 20;
    opts.progress = false;
    std::string path = tempPath("sparse.brk");
    buildStore(src, path, opts);
    auto store = Store::open(path);
    const StoreMeta& m = store->meta();
    ASSERT_EQ(m.levelCount(), 6);

    // Expected: a level-l brick is occupied iff the level-0 footprint of its apron box meets a
    // cube (means of positive floats stay positive); the stored set is occupied plus ancestors.
    std::set<std::pair<int, uint64_t>> expected;
    for (int l = 0; l < m.levelCount(); ++l) {
        const LevelMeta& lm = m.levels[size_t(l)];
        for (int64_t k = 0; k < lm.bricks[2]; ++k)
            for (int64_t j = 0; j < lm.bricks[1]; ++j)
                for (int64_t i = 0; i < lm.bricks[0]; ++i) {
                    Box3 ab = brickApronBox({i, j, k}, B, lm.dims);
                    Box3 fp;
                    for (int a = 0; a < 3; ++a) {
                        fp.lo[a] = ab.lo[a] << l;
                        fp.hi[a] = std::min(ab.hi[a] << l, dims[a]);
                    }
                    if (!src.isBackground(fp)) expected.insert({l, mortonEncode(i, j, k)});
                }
    }
    for (int l = 0; l + 1 < m.levelCount(); ++l)
        for (auto it = expected.begin(); it != expected.end(); ++it)
            if (it->first == l) expected.insert({l + 1, it->second >> 3});
    std::set<std::pair<int, uint64_t>> got;
    for (int l = 0; l < m.levelCount(); ++l)
        for (const BrickRecord& r : store->records(l)) got.insert({l, r.morton});
    EXPECT_EQ(got, expected);
    const uint64_t total0 = 32 * 32 * 32;
    EXPECT_LT(store->records(0).size(), total0 / 100);
    // The store is small: nothing like the dense 4 GiB.
    EXPECT_LT(store->fileSize(), uint64_t(64) << 20);
    std::remove(path.c_str());
}

}  // namespace
}  // namespace brickray

namespace brickray {
namespace {

TEST(PyramidBuilder, StageTimesAccountForTheWork) {
    // A noisy float volume: every stage has work (reads, NaN clean-up, downsampling, stored
    // bricks to classify, compress, checksum and write, scratch reads for level 2 and up).
    testing_support::FunctionSource src(
        {150, 140, 130}, DType::Float32,
        [](int64_t x, int64_t y, int64_t z) { return std::sin(0.3 * x) * std::cos(0.2 * y) + z; });
    BuildOptions opts;
    opts.brickEdge = 16;
    opts.progress = false;
    opts.threads = 2;
    opts.compression = Codec::Zstd;
    const auto t0 = std::chrono::steady_clock::now();
    const BuildSummary s = buildStore(src, testing_support::tempPath("stages.brk"), opts);
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const StageSeconds& st = s.stages;
    for (double v : {st.readSource, st.downsample, st.classify, st.compress, st.checksum, st.write,
                     st.readScratch, st.sanitize})
        EXPECT_GT(v, 0);
    // Seconds over threads: at most the threads (plus the hasher) times the wall time.
    const double sum = st.readSource + st.readScratch + st.sanitize + st.downsample + st.classify +
                       st.compress + st.checksum + st.write;
    EXPECT_LE(sum, 3 * wall) << sum << " s of stages in " << wall << " s";
    EXPECT_LE(st.hashSource, wall);
}

}  // namespace
}  // namespace brickray

namespace brickray {
namespace {

TEST(PyramidBuilder, ModeDownsamplingKeepsTheMostFrequentId) {
    // Label ids in blobs of odd sizes on a background of 0, odd dims (clamped edges): every
    // coarse voxel is the most frequent of its 8 children, ties to the largest id.
    const Vec3i dims{45, 38, 29};
    testing_support::FunctionSource src(dims, DType::UInt16, [](int64_t x, int64_t y, int64_t z) {
        const int64_t cell = (x / 3) * 7 + (y / 5) * 3 + (z / 2);
        return double(cell % 5 == 0 ? 0 : 100 + cell % 13);
    });
    BuildOptions opts;
    opts.brickEdge = 8;
    opts.progress = false;
    opts.downsample = Downsample::Mode;
    const std::string path = testing_support::tempPath("mode.brk");
    buildStore(src, path, opts);
    auto store = Store::open(path);
    const StoreMeta& m = store->meta();
    EXPECT_EQ(m.downsample, "mode");
    ASSERT_GE(m.levelCount(), 3);
    std::vector<uint16_t> child(size_t(dims[0] * dims[1] * dims[2]));
    store->readRegion(0, Box3{{0, 0, 0}, dims}, child.data());
    for (int l = 1; l < m.levelCount(); ++l) {
        const Vec3i cd = m.levels[size_t(l - 1)].dims, d = m.levels[size_t(l)].dims;
        std::vector<uint16_t> level(size_t(d[0] * d[1] * d[2]));
        store->readRegion(l, Box3{{0, 0, 0}, d}, level.data());
        size_t bad = 0;
        for (int64_t z = 0; z < d[2]; ++z)
            for (int64_t y = 0; y < d[1]; ++y)
                for (int64_t x = 0; x < d[0]; ++x) {
                    std::map<uint16_t, int> count;
                    for (int c = 0; c < 8; ++c) {
                        const int64_t cx = std::min(2 * x + (c & 1), cd[0] - 1);
                        const int64_t cy = std::min(2 * y + ((c >> 1) & 1), cd[1] - 1);
                        const int64_t cz = std::min(2 * z + (c >> 2), cd[2] - 1);
                        ++count[child[size_t((cz * cd[1] + cy) * cd[0] + cx)]];
                    }
                    uint16_t want = 0;
                    int best = 0;
                    for (const auto& [id, n] : count)
                        if (n >= best) want = id, best = n;  // ascending ids: ties go up
                    bad += level[size_t((z * d[1] + y) * d[0] + x)] != want;
                }
        EXPECT_EQ(bad, 0u) << "level " << l;
        child.swap(level);
    }
}

}  // namespace
}  // namespace brickray

namespace brickray {
namespace {

/// The ranks of a multi-process ingest as threads of this process: collectives meet at a
/// barrier (generation-counted, so one group serves every collective in turn).
class ThreadGroup {
  public:
    explicit ThreadGroup(int n) : mN(n), mSlots(size_t(n)) {}
    std::vector<std::string> exchange(int rank, const std::string& mine, bool toAll) {
        std::unique_lock<std::mutex> lock(mMutex);
        const uint64_t gen = mGeneration;
        mSlots[size_t(rank)] = mine;
        if (++mArrived == mN) {
            mResult = mSlots;
            mArrived = 0;
            ++mGeneration;
            mCv.notify_all();
        } else {
            mCv.wait(lock, [&] { return mGeneration != gen; });
        }
        if (!toAll && rank != 0) return {};
        return mResult;
    }
    int size() const { return mN; }

  private:
    int mN;
    std::mutex mMutex;
    std::condition_variable mCv;
    std::vector<std::string> mSlots, mResult;
    int mArrived = 0;
    uint64_t mGeneration = 0;
};

class ThreadRank final : public BuildGroup {
  public:
    ThreadRank(ThreadGroup& g, int rank) : mGroup(g), mRank(rank) {}
    int rank() const override { return mRank; }
    int size() const override { return mGroup.size(); }
    std::vector<std::string> allGather(const std::string& mine) override {
        return mGroup.exchange(mRank, mine, true);
    }
    std::vector<std::string> gather(const std::string& mine) override {
        return mGroup.exchange(mRank, mine, false);
    }

  private:
    ThreadGroup& mGroup;
    int mRank;
};

/// A store's bytes with the creation time and the two checksums that cover it blanked.
std::string storeBytesButCreation(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    std::string b((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_GT(b.size(), 80u) << path;
    const size_t at = b.find("\"created\"");
    EXPECT_NE(at, std::string::npos);
    const size_t end = b.find(',', at);
    std::fill(b.begin() + long(at), b.begin() + long(end), 'x');
    std::fill(b.begin() + 56, b.begin() + 64, 0);
    std::fill(b.end() - 8, b.end(), 0);
    return b;
}

TEST(PyramidBuilder, SeveralRanksWriteTheOneProcessStore) {
    // Every dtype path that the ranks merge (exact integer histograms, float bins, the NaN and
    // infinity census), an empty corner, small bricks for several levels, budgets that cut
    // tiles, and rank counts up to more ranks than units.
    auto f = [](double scale) {
        return [=](int64_t x, int64_t y, int64_t z) {
            if (x < 20 && y < 20 && z < 12) return 0.0;
            if (x == 30 && y == 31 && z == 17) return std::nan("");
            if (x == 5 && y == 40 && z == 30) return std::numeric_limits<double>::infinity();
            return scale * (0.5 + 0.4 * std::sin(x * 0.3) * std::cos(y * 0.2 + z * 0.1) +
                            0.1 * noiseAt(x, y, z));
        };
    };
    struct Case {
        Vec3i dims;
        DType type;
        int brick;
        Codec codec;
        uint64_t budget;
        std::vector<int> ranks;
        bool sparse = false;  ///< two small balls: the sparse rule rebuilds level 1 on each rank
    };
    auto balls = [](int64_t x, int64_t y, int64_t z) {
        const double a = (x - 20) * (x - 20) + (y - 50) * (y - 50) + (z - 30) * (z - 30);
        const double b = (x - 71) * (x - 71) + (y - 12) * (y - 12) + (z - 44) * (z - 44);
        return a < 16 ? 250 - 10 * a : b < 9 ? 120.0 : 0.0;
    };
    const std::vector<Case> cases = {
        {{90, 70, 60}, DType::UInt8, 8, Codec::Lz4, 1 << 20, {2, 3}, true},
        {{61, 47, 39}, DType::Float32, 8, Codec::Lz4, 1 << 20, {2, 3}},
        {{61, 47, 39}, DType::UInt16, 8, Codec::Zstd, uint64_t(64) << 20, {4}},
        {{70, 9, 33}, DType::UInt8, 16, Codec::None, uint64_t(64) << 20, {2}},
        {{12, 10, 9}, DType::Int16, 16, Codec::Lz4, uint64_t(64) << 20, {3}},  // one brick
    };
    for (const Case& c : cases) {
        const double scale = c.type == DType::Float32 ? 1e3 : c.type == DType::UInt8 ? 255 : 3e4;
        BuildOptions opts;
        opts.brickEdge = c.brick;
        opts.progress = false;
        opts.threads = 1;
        opts.compression = c.codec;
        opts.memoryBudgetBytes = c.budget;
        opts.maxBelowOccupancy = kSparseOccupancy;
        auto fn = c.sparse ? std::function<double(int64_t, int64_t, int64_t)>(balls)
                           : std::function<double(int64_t, int64_t, int64_t)>(f(scale));
        const std::string one = tempPath("one_rank.brk");
        testing_support::FunctionSource src(c.dims, c.type, fn);
        const BuildSummary s1 = buildStore(src, one, opts);
        EXPECT_EQ(Store::open(one)->meta().downsample, c.sparse ? "max" : "mean");
        const std::string ref = storeBytesButCreation(one);
        for (int n : c.ranks) {
            SCOPED_TRACE(fmt::format("{} {}x{}x{} brick {} at {} ranks", dtypeName(c.type),
                                     c.dims[0], c.dims[1], c.dims[2], c.brick, n));
            const std::string out = tempPath("ranks.brk");
            ThreadGroup group(n);
            std::vector<BuildSummary> summaries(static_cast<size_t>(n));
            std::vector<std::string> errors(static_cast<size_t>(n));
            std::vector<std::thread> threads;
            for (int r = 0; r < n; ++r)
                threads.emplace_back([&, r] {
                    try {
                        testing_support::FunctionSource mine(c.dims, c.type, fn);
                        ThreadRank rank(group, r);
                        BuildOptions o = opts;
                        o.group = &rank;
                        summaries[size_t(r)] = buildStore(mine, out, o);
                    } catch (const std::exception& e) {
                        errors[size_t(r)] = e.what();
                    }
                });
            for (auto& t : threads) t.join();
            for (const std::string& e : errors) EXPECT_EQ(e, "");
            const std::string got = storeBytesButCreation(out);
            const auto diff = std::mismatch(got.begin(), got.end(), ref.begin(), ref.end());
            EXPECT_TRUE(got == ref) << "sizes " << got.size() << " and " << ref.size()
                                    << ", first difference at byte " << (diff.first - got.begin());
            const BuildSummary& s = summaries[0];
            ASSERT_EQ(s.ranks.size(), size_t(n));
            EXPECT_EQ(s.nanCount, s1.nanCount);
            EXPECT_EQ(s.infCount, s1.infCount);
            EXPECT_EQ(s.fileBytes, s1.fileBytes);
            uint64_t level0 = 0, read = 0;
            for (const RankSummary& r : s.ranks)
                level0 += r.level0Stored, read += r.sourceBytesRead;
            EXPECT_EQ(level0, s1.levels[0].stored);
            EXPECT_EQ(read, s.sourceBytesRead);
            EXPECT_NO_THROW(Store::open(out));
            // Nothing but the store remains in its folder.
            for (const auto& e : std::filesystem::directory_iterator(parentDirectory(out)))
                EXPECT_NE(e.path().string().rfind(out + ".", 0), 0u) << e.path();
            removeQuietly(out);
        }
        removeQuietly(one);
    }
}

}  // namespace
}  // namespace brickray
