#include "paging/brick_loader.h"

#include <utility>

namespace brickray {

BrickLoader::BrickLoader(HostCache& cache, int threads) : mCache(cache) {
    for (int i = 0; i < std::max(1, threads); ++i) mThreads.emplace_back([this] { run(); });
}

BrickLoader::~BrickLoader() {
    {
        std::lock_guard<std::mutex> lock(mMutex);
        mStop = true;
    }
    mWake.notify_all();
    for (auto& t : mThreads) t.join();
}

void BrickLoader::submit(const std::vector<LoadRequest>& requests) {
    std::lock_guard<std::mutex> lock(mMutex);
    std::set<BrickKey> wanted;
    for (const LoadRequest& r : requests) wanted.insert(r.key);
    // Drop stale requests.
    for (auto it = mQueued.begin(); it != mQueued.end();) {
        if (!wanted.count(it->first)) {
            mQueue.erase(it->second);
            it = mQueued.erase(it);
            ++mStats.dropped;
        } else {
            ++it;
        }
    }
    for (const LoadRequest& r : requests) {
        ++mStats.submitted;
        if (mInFlight.count(r.key)) continue;
        auto q = mQueued.find(r.key);
        Priority p{r.key.level, r.distance};
        if (q != mQueued.end()) {  // re-prioritise
            mQueue.erase(q->second);
            q->second = mQueue.emplace(p, r.key);
            continue;
        }
        if (mCache.contains(r.key)) {
            ++mStats.alreadyResident;
            continue;
        }
        mQueued[r.key] = mQueue.emplace(p, r.key);
    }
    mWake.notify_all();
}

void BrickLoader::run() {
    std::unique_lock<std::mutex> lock(mMutex);
    while (true) {
        mWake.wait(lock, [&] { return mStop || !mQueue.empty(); });
        if (mStop) return;
        auto first = mQueue.begin();
        BrickKey key = first->second;
        mQueue.erase(first);
        mQueued.erase(key);
        mInFlight.insert(key);
        ++mStats.started;
        lock.unlock();
        Result<HostCache::Handle> r = mCache.getOrLoad(key);
        lock.lock();
        mInFlight.erase(key);
        if (r.ok()) {
            ++mStats.completed;
            mCompleted.push_back(std::move(r.value()));
        } else {
            ++mStats.failed;
            mFailed.emplace_back(key, r.code());
        }
        if (mQueue.empty() && mInFlight.empty()) mIdle.notify_all();
    }
}

std::vector<HostCache::Handle> BrickLoader::takeCompleted() {
    std::lock_guard<std::mutex> lock(mMutex);
    return std::exchange(mCompleted, {});
}

std::vector<std::pair<BrickKey, ErrorCode>> BrickLoader::takeFailed() {
    std::lock_guard<std::mutex> lock(mMutex);
    return std::exchange(mFailed, {});
}

bool BrickLoader::idle() const {
    std::lock_guard<std::mutex> lock(mMutex);
    return mQueue.empty() && mInFlight.empty();
}

uint64_t BrickLoader::pending() const {
    std::lock_guard<std::mutex> lock(mMutex);
    return mQueue.size() + mInFlight.size();
}

void BrickLoader::waitIdle() {
    std::unique_lock<std::mutex> lock(mMutex);
    mIdle.wait(lock, [&] { return mQueue.empty() && mInFlight.empty(); });
}

BrickLoader::Stats BrickLoader::stats() const {
    std::lock_guard<std::mutex> lock(mMutex);
    return mStats;
}

}  // namespace brickray
