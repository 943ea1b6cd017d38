#pragma once
/// Where paging gets decoded bricks: a brick store, or a test double. Thread-safe.
#include <atomic>
#include <cstdint>
#include <functional>
#include <mutex>
#include <set>
#include <variant>

#include "ingest/store_reader.h"
#include "paging/result.h"

namespace brickray {

/// A brick of one store: level (0 finest) and Morton code of its brick coordinate.
struct BrickKey {
    uint32_t level = 0;
    uint64_t morton = 0;
    bool operator==(const BrickKey&) const = default;
    bool operator<(const BrickKey& o) const {
        return level != o.level ? level < o.level : morton < o.morton;
    }
};
struct BrickKeyHash {
    size_t operator()(const BrickKey& k) const {
        return std::hash<uint64_t>()(k.morton * 0x9E3779B97F4A7C15ULL ^ uint64_t(k.level) << 58);
    }
};

using Unit = std::monostate;

class BrickProvider {
  public:
    virtual ~BrickProvider() = default;
    /// Bytes of one decoded brick ((B+2)^3 voxels).
    virtual uint64_t brickBytes() const = 0;
    /// Reads and decodes one brick into dst (brickBytes()). Errors: NotFound (no stored data),
    /// Corrupt (checksum/decode), Io. Must be thread-safe.
    virtual Result<Unit> read(const BrickKey& key, void* dst) = 0;
};

/// Reads bricks from a Store, verifying checksums. A bad brick is reported once (a warning
/// naming it) and then always answered Corrupt without touching the disk again, so renderers
/// fall back to its ancestors. An optional per-read delay simulates slow storage.
class StoreBrickProvider : public BrickProvider {
  public:
    explicit StoreBrickProvider(const Store& store) : mStore(&store) {}
    uint64_t brickBytes() const override { return mStore->meta().brickBytes(); }
    /// Reads from another store of the same layout from now on (no read may be running);
    /// forgets the bricks found corrupt.
    void setStore(const Store& store);
    Result<Unit> read(const BrickKey& key, void* dst) override;
    void setDelayMicroseconds(uint32_t us) { mDelayUs = us; }
    /// Fault injection (tests): called before each read; a failure code other than Ok makes
    /// the read fail with it (Io: a read error, retried by the pager; Corrupt: a bad brick).
    void setFaults(std::function<ErrorCode(const BrickKey&)> faults) {
        mFaults = std::move(faults);
    }
    uint64_t bytesRead() const { return mBytesRead; }
    uint64_t badBricks() const;

  private:
    const Store* mStore;
    std::atomic<uint32_t> mDelayUs{0};
    std::function<ErrorCode(const BrickKey&)> mFaults;
    std::atomic<uint64_t> mBytesRead{0};
    mutable std::mutex mBadMutex;
    std::set<BrickKey> mBad;
};

}  // namespace brickray
