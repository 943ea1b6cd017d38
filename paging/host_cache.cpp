#include "paging/host_cache.h"

#include "core/error.h"

namespace brickray {

HostCache::HostCache(BrickProvider& provider, uint64_t budgetBytes)
    : mProvider(provider), mBudget(budgetBytes), mBrickBytes(provider.brickBytes()) {
    mStats.budgetBytes = budgetBytes;
}

HostCache::~HostCache() = default;

bool HostCache::makeRoom(uint64_t bytes) {
    if (bytes > mBudget) return false;
    auto it = mLru.end();
    while (mStats.residentBytes + bytes > mBudget && it != mLru.begin()) {
        --it;
        auto e = mEntries.find(*it);
        BRICKRAY_CHECK(e != mEntries.end() && e->second.state == Entry::State::Ready);
        // Handles are only created under mMutex, so a count of 1 (ours) cannot grow now.
        if (e->second.brick.use_count() > 1) continue;
        mStats.residentBytes -= e->second.brick->data.size();
        --mStats.residentBricks;
        ++mStats.evictions;
        it = mLru.erase(it);
        mEntries.erase(e);
    }
    return mStats.residentBytes + bytes <= mBudget;
}

HostCache::Handle HostCache::tryGet(const BrickKey& key) {
    std::lock_guard<std::mutex> lock(mMutex);
    auto it = mEntries.find(key);
    if (it == mEntries.end() || it->second.state != Entry::State::Ready) {
        ++mStats.misses;
        return nullptr;
    }
    ++mStats.hits;
    mLru.splice(mLru.begin(), mLru, it->second.lru);
    return it->second.brick;
}

bool HostCache::contains(const BrickKey& key) const {
    std::lock_guard<std::mutex> lock(mMutex);
    auto it = mEntries.find(key);
    return it != mEntries.end() && it->second.state == Entry::State::Ready;
}

Result<HostCache::Handle> HostCache::getOrLoad(const BrickKey& key) {
    std::unique_lock<std::mutex> lock(mMutex);
    while (true) {
        auto it = mEntries.find(key);
        if (it == mEntries.end()) break;
        if (it->second.state == Entry::State::Ready) {
            ++mStats.hits;
            mLru.splice(mLru.begin(), mLru, it->second.lru);
            return Handle(it->second.brick);
        }
        // Another thread is reading it: wait for that read (one load per brick).
        mLoaded.wait(lock);
        if (!mEntries.count(key)) {
            // That read failed: try it ourselves (a corrupt brick fails fast in the provider).
            break;
        }
    }
    ++mStats.misses;
    if (!makeRoom(mBrickBytes)) {
        ++mStats.overBudget;
        return Result<Handle>::failure(ErrorCode::OverBudget,
                                       "host cache budget is full of pinned bricks");
    }
    // Reserve the bytes before reading so concurrent loads cannot overshoot the budget.
    mStats.residentBytes += mBrickBytes;
    ++mStats.residentBricks;
    mStats.peakResidentBytes = std::max(mStats.peakResidentBytes, mStats.residentBytes);
    mEntries[key] = Entry{};
    lock.unlock();

    auto brick = std::make_shared<Brick>();
    brick->key = key;
    Result<Unit> r = Result<Unit>::failure(ErrorCode::Internal, "allocation failed");
    try {
        brick->data.resize(mBrickBytes);
        r = mProvider.read(key, brick->data.data());
    } catch (const std::exception& e) {
        r = Result<Unit>::failure(ErrorCode::Internal, e.what());
    }

    lock.lock();
    auto it = mEntries.find(key);
    BRICKRAY_CHECK(it != mEntries.end());
    if (!r.ok()) {
        mStats.residentBytes -= mBrickBytes;
        --mStats.residentBricks;
        ++mStats.failures;
        mEntries.erase(it);
        mLoaded.notify_all();
        return Result<Handle>(r.error());
    }
    ++mStats.loads;
    it->second.state = Entry::State::Ready;
    it->second.brick = brick;
    mLru.push_front(key);
    it->second.lru = mLru.begin();
    mLoaded.notify_all();
    return Handle(brick);
}

HostCache::Stats HostCache::stats() const {
    std::lock_guard<std::mutex> lock(mMutex);
    return mStats;
}

uint64_t HostCache::evictUnpinned(const std::function<bool(const BrickKey&)>& drop) {
    uint64_t n = 0;
    for (auto it = mLru.begin(); it != mLru.end();) {
        auto e = mEntries.find(*it);
        if (e->second.brick.use_count() > 1 || (drop && !drop(*it))) {
            ++it;
            continue;
        }
        mStats.residentBytes -= e->second.brick->data.size();
        --mStats.residentBricks;
        ++mStats.evictions;
        ++n;
        it = mLru.erase(it);
        mEntries.erase(e);
    }
    return n;
}

uint64_t HostCache::evictIf(const std::function<bool(const BrickKey&)>& drop) {
    std::lock_guard<std::mutex> lock(mMutex);
    return evictUnpinned(drop);
}

void HostCache::clear() {
    std::lock_guard<std::mutex> lock(mMutex);
    makeRoom(mBudget);
    evictUnpinned(nullptr);
}

}  // namespace brickray
