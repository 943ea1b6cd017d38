#pragma once
/// Host RAM cache of decoded bricks under a byte budget. Resident bytes (decoded bricks plus
/// loads in flight, whose memory is reserved before the read) never exceed the budget. Least
/// recently used unpinned bricks are evicted; a brick is pinned while any Handle to it lives.
/// Concurrent requests for one brick load it once. Thread-safe.
#include <condition_variable>
#include <functional>
#include <list>
#include <memory>
#include <mutex>
#include <unordered_map>
#include <vector>

#include "paging/brick_provider.h"

namespace brickray {

class HostCache {
  public:
    /// A decoded brick; pinned in the cache for as long as a Handle to it exists.
    struct Brick {
        BrickKey key;
        std::vector<char> data;
    };
    using Handle = std::shared_ptr<const Brick>;

    struct Stats {
        uint64_t hits = 0, misses = 0, loads = 0, failures = 0, evictions = 0;
        uint64_t overBudget = 0;  ///< requests refused because everything resident was pinned
        uint64_t residentBytes = 0, peakResidentBytes = 0, budgetBytes = 0;
        uint64_t residentBricks = 0;
    };

    HostCache(BrickProvider& provider, uint64_t budgetBytes);
    ~HostCache();

    /// The brick if resident (a hit), else nullptr; never reads. Counts a hit or a miss.
    Handle tryGet(const BrickKey& key);
    /// The brick, reading it if needed (blocking this thread). If another thread is already
    /// reading it, waits for that read. Errors: the provider's (NotFound, Corrupt, Io) or
    /// OverBudget when no unpinned brick can be evicted to make room.
    Result<Handle> getOrLoad(const BrickKey& key);
    bool contains(const BrickKey& key) const;
    Stats stats() const;
    uint64_t budgetBytes() const { return mBudget; }
    uint64_t brickBytes() const { return mBrickBytes; }
    /// Evicts every unpinned brick (for tests and for budget changes).
    void clear();
    /// Evicts the unpinned bricks `drop` says no longer hold (e.g. bricks that differ in the
    /// next store of a series); returns how many were evicted.
    uint64_t evictIf(const std::function<bool(const BrickKey&)>& drop);

  private:
    struct Entry {
        enum class State { Loading, Ready } state = State::Loading;
        std::shared_ptr<Brick> brick;       ///< the cache's own reference
        std::list<BrickKey>::iterator lru;  ///< valid when Ready
    };
    /// Evicts the unpinned Ready bricks `drop` selects (nullptr: all); returns how many. Needs
    /// mMutex.
    uint64_t evictUnpinned(const std::function<bool(const BrickKey&)>& drop);
    /// Evicts LRU unpinned bricks until `bytes` more fit; false if impossible. Needs mMutex.
    bool makeRoom(uint64_t bytes);

    BrickProvider& mProvider;
    const uint64_t mBudget, mBrickBytes;
    mutable std::mutex mMutex;
    std::condition_variable mLoaded;
    std::unordered_map<BrickKey, Entry, BrickKeyHash> mEntries;
    std::list<BrickKey> mLru;  ///< front = most recently used (Ready entries only)
    Stats mStats;
};

}  // namespace brickray
