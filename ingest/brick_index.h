#pragma once
/// Per-level brick index in memory: an OpenVDB tree keyed by brick coordinate whose values
/// are positions in the level's record array. Memory grows with stored bricks, not with the
/// level's extent. The only ingest file that includes OpenVDB's tree headers.
#include <memory>
#include <vector>

#include "store_format.h"

namespace brickray {

class BrickIndex {
  public:
    BrickIndex();
    ~BrickIndex();
    BrickIndex(BrickIndex&&) noexcept;
    BrickIndex& operator=(BrickIndex&&) noexcept;

    /// Replaces the contents with the given records (brick coordinates from their Morton codes).
    void build(const std::vector<BrickRecord>& records);
    /// Position of brick (i, j, k)'s record, or -1 when the brick has no record. Thread-safe.
    int64_t find(const Vec3i& brick) const;
    /// Bytes used by the tree.
    uint64_t memoryBytes() const;

  private:
    struct Impl;
    std::unique_ptr<Impl> mImpl;
};

}  // namespace brickray
