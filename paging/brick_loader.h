#pragma once
/// Background loader threads feeding the host cache. The render loop submits the bricks it
/// wants each frame (with a priority: coarse before fine, near before far) and never waits:
/// requests still queued when a newer frame's set arrives are dropped as stale unless the new
/// set asks for them again. Finished bricks are handed back pinned, for upload.
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

#include "paging/host_cache.h"

namespace brickray {

struct LoadRequest {
    BrickKey key;
    float distance = 0;  ///< camera distance (world mm); nearer first within a level
};

class BrickLoader {
  public:
    struct Stats {
        uint64_t submitted = 0, started = 0, completed = 0, failed = 0, dropped = 0;
        uint64_t alreadyResident = 0;
    };

    BrickLoader(HostCache& cache, int threads);
    ~BrickLoader();

    /// Replaces the wanted set: queued requests not in `requests` are dropped (stale); new ones
    /// are queued by priority (higher level first, then smaller distance). Never blocks on I/O.
    void submit(const std::vector<LoadRequest>& requests);
    /// Bricks loaded since the last call, pinned until the caller drops the handles.
    std::vector<HostCache::Handle> takeCompleted();
    /// Keys that failed (corrupt, I/O) since the last call.
    std::vector<std::pair<BrickKey, ErrorCode>> takeFailed();
    /// True when nothing is queued or being read.
    bool idle() const;
    /// Requests queued or being read now.
    uint64_t pending() const;
    /// Blocks until idle (tests and offline rendering only).
    void waitIdle();
    Stats stats() const;

  private:
    struct Priority {
        uint32_t level;
        float distance;
        bool operator<(const Priority& o) const {  // "sooner" sorts first
            return level != o.level ? level > o.level : distance < o.distance;
        }
    };
    void run();

    HostCache& mCache;
    mutable std::mutex mMutex;
    std::condition_variable mWake, mIdle;
    std::multimap<Priority, BrickKey> mQueue;
    std::map<BrickKey, std::multimap<Priority, BrickKey>::iterator> mQueued;
    std::set<BrickKey> mInFlight;
    std::vector<HostCache::Handle> mCompleted;
    std::vector<std::pair<BrickKey, ErrorCode>> mFailed;
    Stats mStats;
    bool mStop = false;
    std::vector<std::thread> mThreads;
};

}  // namespace brickray
