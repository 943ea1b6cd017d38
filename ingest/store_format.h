#pragma once
/// In-memory form of the brick store format (ingest/FORMAT.md is the specification).
#include <cstdint>
#include <string>
#include <vector>

#include "types.h"

namespace brickray {

constexpr char kStoreMagic[8] = {'B', 'R', 'I', 'C', 'K', 'R', 'A', 'Y'};
constexpr char kTrailerMagic[8] = {'B', 'R', 'K', 'E', 'N', 'D', '\0', '\0'};
constexpr uint32_t kFormatMajor = 1;
constexpr uint32_t kFormatMinor = 5;
constexpr uint64_t kPreambleBytes = 64;
constexpr uint64_t kTrailerBytes = 16;
constexpr uint64_t kDataAlignment = 4096;
constexpr int kApron = 1;
constexpr int kDefaultBrickEdge = 32;
constexpr int kHistogramBins = 256;

/// Fixed 64-byte preamble at offset 0 (little-endian).
struct Preamble {
    char magic[8];
    uint32_t versionMajor;
    uint32_t versionMinor;
    uint64_t metadataOffset;
    uint64_t metadataSize;
    uint64_t indexOffset;
    uint64_t indexSize;
    uint64_t fileSize;
    uint64_t checksum;  ///< XXH3-64 over preamble bytes [0, 56), then metadata, then index
};
static_assert(sizeof(Preamble) == kPreambleBytes);

enum BrickFlags : uint8_t {
    kBrickStored = 1,    ///< voxel data present at offset/size
    kBrickConstant = 2,  ///< every voxel (apron too) equals minValue; no data
};
enum class Codec : uint8_t { None = 0, Lz4 = 1, Zstd = 2, Blosc = 3 };
const char* codecName(Codec c);
Codec parseCodec(const std::string& name);

/// One 64-byte index record. Bricks with no record are entirely background, and so is every
/// brick below them in the pyramid.
struct BrickRecord {
    uint64_t morton;    ///< Morton code of (i, j, k) within the level
    uint64_t offset;    ///< absolute file offset of the stored bytes (0 if constant)
    uint32_t size;      ///< stored bytes (0 if constant)
    uint8_t flags;      ///< BrickFlags: exactly one of stored / constant
    uint8_t codec;      ///< Codec of the stored bytes
    uint16_t reserved;  ///< 0
    double minValue;    ///< min over the brick's (B+2)^3 voxels, in stored units
    double maxValue;    ///< max over the same
    double subtreeMin;  ///< min over this brick and every stored descendant
    double subtreeMax;  ///< max over the same
    uint64_t checksum;  ///< XXH3-64 of the stored bytes (0 if constant)
};
static_assert(sizeof(BrickRecord) == 64);

struct LevelMeta {
    Vec3i dims{0, 0, 0};    ///< ceil(dims0 / 2^l)
    Vec3i bricks{0, 0, 0};  ///< ceil(dims / B)
    uint64_t recordCount = 0;
    uint64_t indexOffset = 0;  ///< absolute offset of the level's first record
    uint64_t storedBricks = 0, constantBricks = 0;
    uint64_t dataOffset = 0, dataBytes = 0;  ///< contiguous byte range of the level's bricks
};

struct Histogram {
    double lo = 0, hi = 0;         ///< bins cover [lo, hi] evenly
    std::vector<uint64_t> counts;  ///< kHistogramBins counts of level-0 voxels
};

struct StoreMeta {
    uint32_t versionMajor = kFormatMajor, versionMinor = kFormatMinor;
    Vec3i dims{0, 0, 0};
    DType dtype = DType::UInt8;
    Mat4 affine;
    double background = 0;
    double valueScale = 1, valueOffset = 0;
    double valueMin = 0, valueMax = 0;
    Histogram histogram;
    int brickEdge = kDefaultBrickEdge;
    int apron = kApron;
    std::string downsample = "mean";
    std::string compression = "lz4";
    std::vector<LevelMeta> levels;  ///< levels[l], l = 0 finest
    std::string sourcePath, sourceFormat, sourceFile;
    uint64_t sourceBytes = 0;
    std::string sourceChecksum;  ///< "xxh3-64:<16 hex>" of the source file bytes, or ""
    uint64_t nanCount = 0, infCount = 0;
    std::vector<std::string> notes;
    /// What the values are: "" (intensities), or "level_set" (signed distances in world mm,
    /// negative inside; the surface is the zero crossing). Format 1.1.
    std::string gridClass;
    /// Which channel and time point of a multi-channel or time-series input this store holds
    /// (counts 1: a single volume). Format 1.3.
    int64_t channel = 0, channelCount = 1, timePoint = 0, timeCount = 1;
    /// The channel's colour in its input (red, green, blue, alpha for RGB(A) inputs); empty
    /// when the input names none. Format 1.4.
    std::string channelName;
    std::string toolVersion;
    std::string created;

    uint64_t brickVoxels() const {
        uint64_t e = uint64_t(brickEdge + 2 * apron);
        return e * e * e;
    }
    uint64_t brickBytes() const { return brickVoxels() * dtypeBytes(dtype); }
    int levelCount() const { return int(levels.size()); }
};

/// Serialises to the JSON metadata block; parse throws FormatError naming path.
std::string metaToJson(const StoreMeta& m, int indent = -1);
StoreMeta metaFromJson(const std::string& json, const std::string& path);

std::string toolVersion();

}  // namespace brickray
