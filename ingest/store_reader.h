#pragma once
/// Opening and reading a brick store (format: ingest/FORMAT.md). Opening validates the whole
/// structure (preamble, trailer, metadata, index, header checksum); brick data is verified
/// against its checksum when read. Reads are thread-safe (pread).
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "brick_index.h"
#include "file_io.h"
#include "store_format.h"

namespace brickray {

class Store {
  public:
    /// Opens and validates; throws FormatError/IoError naming the file and the problem. A store
    /// that opens is complete (its trailer and checksums match).
    static std::unique_ptr<Store> open(const std::string& path);

    const StoreMeta& meta() const { return mMeta; }
    const std::string& path() const { return mPath; }
    uint64_t fileSize() const { return mFileSize; }
    /// Records of a level, sorted by Morton code.
    const std::vector<BrickRecord>& records(int level) const { return mRecords.at(size_t(level)); }
    /// Record of brick (i, j, k) of a level, or nullptr if the brick is background.
    const BrickRecord* find(int level, const Vec3i& brick) const;
    /// Reads, verifies (checksum) and decodes a brick into dst ((B+2)^3 voxels of the dtype).
    /// Constant bricks are filled with their value. Throws FormatError naming the brick.
    void readBrick(int level, const BrickRecord& rec, void* dst) const;
    /// Reads the stored bytes of a brick without decoding (for verify and copies).
    void readStored(const BrickRecord& rec, std::vector<char>& out) const;
    /// Assembles the voxels of a box of level voxel space (inside the level) into dst.
    void readRegion(int level, const Box3& box, void* dst) const;
    /// "brick (level L, i,j,k, morton 0x...) of 'path'" for messages.
    std::string describeBrick(int level, const BrickRecord& rec) const;

  private:
    std::string mPath;
    File mFile;
    uint64_t mFileSize = 0;
    StoreMeta mMeta;
    std::vector<std::vector<BrickRecord>> mRecords;
    std::vector<BrickIndex> mIndex;
};

/// Assembles a region of a level from bricks given by a lookup and a decoder; shared by the
/// store reader and the pyramid builder (which reads its own partial output).
/// lookup(brick) returns the record or nullptr; decode(record, dst) fills (B+2)^3 voxels.
void assembleRegion(const Vec3i& levelDims, int brickEdge, DType dtype, double background,
                    const Box3& box, void* dst,
                    const std::function<const BrickRecord*(const Vec3i&)>& lookup,
                    const std::function<void(const BrickRecord&, void*)>& decode);

}  // namespace brickray
