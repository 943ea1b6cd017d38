#include "store_reader.h"

#include <tbb/parallel_for.h>
#include <xxhash.h>

#include <cstring>

#include "brick_codec.h"
#include "brick_layout.h"
#include "core/morton.h"

namespace brickray {

std::unique_ptr<Store> Store::open(const std::string& path) {
    auto s = std::unique_ptr<Store>(new Store());
    s->mPath = path;
    s->mFile = File::openRead(path);
    s->mFileSize = s->mFile.size();
    auto bad = [&](const std::string& what) {
        return FormatError(fmt::format("'{}': not a valid brick store: {}", path, what));
    };
    if (s->mFileSize < kPreambleBytes + kTrailerBytes)
        throw bad(fmt::format("file is {} bytes, too short for a store", s->mFileSize));
    Preamble pre{};
    s->mFile.readAt(&pre, sizeof pre, 0, "preamble");
    if (std::memcmp(pre.magic, kStoreMagic, 8) != 0) throw bad("wrong magic (not a .brk file)");
    if (pre.versionMajor != kFormatMajor)
        throw bad(fmt::format("format version {}.{} is not supported (this reader: {}.x)",
                              pre.versionMajor, pre.versionMinor, kFormatMajor));
    if (pre.fileSize != s->mFileSize)
        throw bad(fmt::format("file is {} bytes but its header says {} (truncated or incomplete)",
                              s->mFileSize, pre.fileSize));
    char trailer[kTrailerBytes];
    s->mFile.readAt(trailer, kTrailerBytes, s->mFileSize - kTrailerBytes, "trailer");
    uint64_t trailerSum;
    std::memcpy(&trailerSum, trailer + 8, 8);
    if (std::memcmp(trailer, kTrailerMagic, 8) != 0 || trailerSum != pre.checksum)
        throw bad("trailer missing or mismatched (incomplete write)");
    if (pre.metadataOffset != kPreambleBytes || pre.metadataSize > (64u << 20) ||
        pre.indexOffset != pre.metadataOffset + pre.metadataSize || pre.indexSize % 64 != 0 ||
        pre.indexOffset + pre.indexSize > s->mFileSize - kTrailerBytes)
        throw bad("section offsets are inconsistent");
    std::string metaText(pre.metadataSize, '\0');
    s->mFile.readAt(metaText.data(), metaText.size(), pre.metadataOffset, "metadata");
    std::vector<BrickRecord> all(pre.indexSize / 64);
    s->mFile.readAt(all.data(), pre.indexSize, pre.indexOffset, "brick index");
    XXH3_state_t* st = XXH3_createState();
    XXH3_64bits_reset(st);
    XXH3_64bits_update(st, &pre, offsetof(Preamble, checksum));
    XXH3_64bits_update(st, metaText.data(), metaText.size());
    XXH3_64bits_update(st, all.data(), pre.indexSize);
    uint64_t sum = XXH3_64bits_digest(st);
    XXH3_freeState(st);
    if (sum != pre.checksum) throw bad("header checksum mismatch (metadata or index corrupt)");

    StoreMeta& m = s->mMeta;
    m = metaFromJson(metaText, path);
    for (int a = 0; a < 3; ++a)
        if (m.dims[a] <= 0 || m.dims[a] > (int64_t(1) << 40)) throw bad("bad dims");
    if (m.brickEdge < 4 || m.brickEdge > 512 || m.apron != kApron)
        throw bad("bad brick edge/apron");
    int L = levelCount(m.dims, m.brickEdge);
    if (m.levelCount() != L)
        throw bad(fmt::format("{} levels, expected {} for these dims", m.levelCount(), L));
    uint64_t total = 0;
    const uint64_t dataEnd = s->mFileSize - kTrailerBytes;
    s->mRecords.resize(size_t(L));
    s->mIndex.resize(size_t(L));
    for (int l = 0; l < L; ++l) {
        const LevelMeta& lm = m.levels[size_t(l)];
        if (lm.dims != levelDims(m.dims, l) || lm.bricks != brickGridDims(lm.dims, m.brickEdge))
            throw bad(fmt::format("level {} dims disagree with the format's rule", l));
        if (lm.indexOffset < pre.indexOffset ||
            lm.indexOffset + lm.recordCount * 64 > pre.indexOffset + pre.indexSize ||
            (lm.indexOffset - pre.indexOffset) % 64 != 0)
            throw bad(fmt::format("level {} index range is outside the index", l));
        total += lm.recordCount;
        auto first = all.begin() + int64_t((lm.indexOffset - pre.indexOffset) / 64);
        std::vector<BrickRecord>& recs = s->mRecords[size_t(l)];
        recs.assign(first, first + int64_t(lm.recordCount));
        uint64_t stored = 0, constant = 0;
        for (size_t n = 0; n < recs.size(); ++n) {
            const BrickRecord& r = recs[n];
            Vec3i c = mortonDecode(r.morton);
            if (c[0] >= lm.bricks[0] || c[1] >= lm.bricks[1] || c[2] >= lm.bricks[2])
                throw bad(fmt::format("level {} record {} is outside the brick grid", l, n));
            if (n > 0 && r.morton <= recs[n - 1].morton)
                throw bad(fmt::format("level {} records are not in Morton order", l));
            if (r.flags == kBrickStored) {
                ++stored;
                if (r.size == 0 || r.offset < lm.dataOffset ||
                    r.offset + r.size > lm.dataOffset + lm.dataBytes || r.offset + r.size > dataEnd)
                    throw bad(fmt::format("level {} record {} has a bad data range", l, n));
                if (r.codec > uint8_t(Codec::Blosc))
                    throw bad(
                        fmt::format("level {} record {} has unknown codec {} (this build "
                                    "reads codecs 0-{}; written by a newer brickray?)",
                                    l, n, r.codec, uint8_t(Codec::Blosc)));
            } else if (r.flags == kBrickConstant) {
                ++constant;
                if (r.size != 0 || r.minValue != r.maxValue)
                    throw bad(fmt::format("level {} record {} is a bad constant brick", l, n));
            } else {
                throw bad(fmt::format("level {} record {} has bad flags {}", l, n, r.flags));
            }
        }
        if (stored != lm.storedBricks || constant != lm.constantBricks)
            throw bad(fmt::format("level {} brick counts disagree with the index", l));
        s->mIndex[size_t(l)].build(recs);
    }
    if (total * 64 != pre.indexSize) throw bad("index size disagrees with the level counts");
    return s;
}

const BrickRecord* Store::find(int level, const Vec3i& brick) const {
    const LevelMeta& lm = mMeta.levels.at(size_t(level));
    for (int a = 0; a < 3; ++a)
        if (brick[a] < 0 || brick[a] >= lm.bricks[a]) return nullptr;
    int64_t n = mIndex[size_t(level)].find(brick);
    return n < 0 ? nullptr : &mRecords[size_t(level)][size_t(n)];
}

std::string Store::describeBrick(int level, const BrickRecord& rec) const {
    Vec3i c = mortonDecode(rec.morton);
    return fmt::format("brick (level {}, {},{},{}, morton {:#x}) of '{}'", level, c[0], c[1], c[2],
                       rec.morton, mPath);
}

void Store::readStored(const BrickRecord& rec, std::vector<char>& out) const {
    out.resize(rec.size);
    mFile.readAt(out.data(), rec.size, rec.offset, "brick");
}

void Store::readBrick(int level, const BrickRecord& rec, void* dst) const {
    const size_t n = mMeta.brickVoxels();
    if (rec.flags == kBrickConstant) {
        dispatchDType(mMeta.dtype, [&](auto tag) {
            using T = decltype(tag);
            std::fill(static_cast<T*>(dst), static_cast<T*>(dst) + n, T(rec.minValue));
        });
        return;
    }
    std::vector<char> buf;
    readStored(rec, buf);
    if (checksum64(buf.data(), buf.size()) != rec.checksum)
        throw FormatError(
            fmt::format("read {}: checksum mismatch (data corrupt)", describeBrick(level, rec)));
    decodeBrick(buf.data(), buf.size(), Codec(rec.codec), dst, mMeta.brickBytes(),
                describeBrick(level, rec));
}

void Store::readRegion(int level, const Box3& box, void* dst) const {
    const LevelMeta& lm = mMeta.levels.at(size_t(level));
    assembleRegion(
        lm.dims, mMeta.brickEdge, mMeta.dtype, mMeta.background, box, dst,
        [&](const Vec3i& b) { return find(level, b); },
        [&](const BrickRecord& r, void* out) { readBrick(level, r, out); });
}

void assembleRegion(const Vec3i& levelDims, int brickEdge, DType dtype, double background,
                    const Box3& box, void* dst,
                    const std::function<const BrickRecord*(const Vec3i&)>& lookup,
                    const std::function<void(const BrickRecord&, void*)>& decode) {
    Box3 lvl{{0, 0, 0}, levelDims};
    if (!lvl.contains(box) || box.empty())
        throw UsageError(fmt::format("region [{},{},{})-[{},{},{}) is outside the level ({}x{}x{})",
                                     box.lo[0], box.lo[1], box.lo[2], box.hi[0], box.hi[1],
                                     box.hi[2], levelDims[0], levelDims[1], levelDims[2]));
    Box3 bricks = bricksOverlapping(box, brickEdge);
    const size_t eb = dtypeBytes(dtype);
    const int64_t nbx = bricks.extent(0), nby = bricks.extent(1);
    const int64_t total = int64_t(bricks.count());
    const uint64_t E = uint64_t(brickEdge + 2);
    tbb::parallel_for(int64_t(0), total, [&](int64_t n) {
        Vec3i b{bricks.lo[0] + n % nbx, bricks.lo[1] + (n / nbx) % nby,
                bricks.lo[2] + n / (nbx * nby)};
        const BrickRecord* r = lookup(b);
        if (!r) {
            fillBrickInRegion(background, dtype, b, brickEdge, box, dst);
        } else if (r->flags == kBrickConstant) {
            fillBrickInRegion(r->minValue, dtype, b, brickEdge, box, dst);
        } else {
            std::vector<char> brick(E * E * E * eb);
            decode(*r, brick.data());
            copyBrickToRegion(brick.data(), b, brickEdge, eb, box, dst);
        }
    });
}

}  // namespace brickray
