#pragma once
// A BrickProvider for tests: deterministic contents per key, counted reads, optional delay
// and failing keys.
#include <atomic>
#include <chrono>
#include <cstring>
#include <map>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

#include "paging/brick_provider.h"

namespace brickray {

class TestProvider : public BrickProvider {
  public:
    explicit TestProvider(uint64_t bytes) : mBytes(bytes) {}
    uint64_t brickBytes() const override { return mBytes; }
    Result<Unit> read(const BrickKey& key, void* dst) override {
        {
            std::lock_guard<std::mutex> lock(mMutex);
            ++mReads[key];
            mOrder.push_back(key);
        }
        ++mTotalReads;
        if (mDelayUs) std::this_thread::sleep_for(std::chrono::microseconds(mDelayUs));
        if (mFailing.count(key)) return Result<Unit>::failure(ErrorCode::Corrupt, "injected");
        auto* p = static_cast<unsigned char*>(dst);
        for (uint64_t i = 0; i < mBytes; ++i) p[i] = pattern(key, i);
        return Unit{};
    }
    static unsigned char pattern(const BrickKey& k, uint64_t i) {
        return static_cast<unsigned char>(k.morton * 31 + k.level * 7 + i);
    }
    int reads(const BrickKey& k) {
        std::lock_guard<std::mutex> lock(mMutex);
        return mReads[k];
    }
    std::vector<BrickKey> order() {
        std::lock_guard<std::mutex> lock(mMutex);
        return mOrder;
    }
    uint64_t mBytes;
    uint32_t mDelayUs = 0;
    std::set<BrickKey> mFailing;
    std::atomic<uint64_t> mTotalReads{0};

  private:
    std::mutex mMutex;
    std::map<BrickKey, int> mReads;
    std::vector<BrickKey> mOrder;
};

}  // namespace brickray
