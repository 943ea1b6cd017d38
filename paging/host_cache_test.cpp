#include "paging/host_cache.h"

#include <gtest/gtest.h>

#include <random>
#include <thread>

#include "paging/test_provider.h"

namespace brickray {
namespace {

bool dataMatches(const HostCache::Handle& h) {
    for (size_t i = 0; i < h->data.size(); ++i)
        if (static_cast<unsigned char>(h->data[i]) != TestProvider::pattern(h->key, i))
            return false;
    return true;
}

TEST(HostCache, ResidentBytesNeverExceedBudgetUnderRandomConcurrentUse) {
    TestProvider provider(4096);
    const uint64_t budget = 4096 * 24;  // 24 bricks; the working set is 200
    HostCache cache(provider, budget);
    std::atomic<bool> stop{false};
    std::atomic<uint64_t> maxSeen{0}, badData{0}, ops{0};
    // A monitor samples the invariant continuously, besides the check after each operation.
    std::thread monitor([&] {
        while (!stop) {
            uint64_t r = cache.stats().residentBytes;
            uint64_t m = maxSeen.load();
            while (r > m && !maxSeen.compare_exchange_weak(m, r)) {
            }
        }
    });
    std::vector<std::thread> workers;
    for (int t = 0; t < 6; ++t)
        workers.emplace_back([&, t] {
            std::mt19937 rng{uint32_t(t)};
            std::uniform_int_distribution<int> key(0, 199), hold(0, 3);
            std::vector<HostCache::Handle> held;
            for (int n = 0; n < 3000; ++n) {
                BrickKey k{uint32_t(key(rng) % 3), uint64_t(key(rng))};
                if (rng() % 2) {
                    auto r = cache.getOrLoad(k);
                    if (r.ok()) {
                        if (!dataMatches(r.value())) ++badData;
                        held.push_back(r.value());
                    } else {
                        EXPECT_EQ(r.code(), ErrorCode::OverBudget);
                    }
                } else if (auto h = cache.tryGet(k)) {
                    if (!dataMatches(h)) ++badData;
                }
                while (held.size() > size_t(hold(rng))) held.erase(held.begin());
                EXPECT_LE(cache.stats().residentBytes, budget);
                ++ops;
            }
        });
    for (auto& w : workers) w.join();
    stop = true;
    monitor.join();
    HostCache::Stats s = cache.stats();
    EXPECT_LE(maxSeen.load(), budget);
    EXPECT_LE(s.peakResidentBytes, budget);
    EXPECT_EQ(badData.load(), 0u);
    EXPECT_GT(s.evictions, 0u);
    EXPECT_GT(s.hits, 0u);
    EXPECT_EQ(s.loads, provider.mTotalReads.load() - s.failures);
    EXPECT_EQ(s.residentBytes, s.residentBricks * 4096);
}

TEST(HostCache, ConcurrentRequestsForOneBrickLoadItOnce) {
    TestProvider provider(1024);
    provider.mDelayUs = 50000;
    HostCache cache(provider, 1 << 20);
    BrickKey k{2, 77};
    std::vector<std::thread> ts;
    std::atomic<int> ok{0};
    for (int t = 0; t < 8; ++t)
        ts.emplace_back([&] {
            auto r = cache.getOrLoad(k);
            if (r.ok() && dataMatches(r.value())) ++ok;
        });
    for (auto& t : ts) t.join();
    EXPECT_EQ(ok.load(), 8);
    EXPECT_EQ(provider.reads(k), 1);
    EXPECT_EQ(cache.stats().loads, 1u);
}

TEST(HostCache, PinnedBricksAreNotEvictedAndFullPinningRefuses) {
    TestProvider provider(1000);
    HostCache cache(provider, 3000);
    auto a = cache.getOrLoad({0, 1});
    auto b = cache.getOrLoad({0, 2});
    auto c = cache.getOrLoad({0, 3});
    ASSERT_TRUE(a.ok() && b.ok() && c.ok());
    auto d = cache.getOrLoad({0, 4});
    EXPECT_EQ(d.code(), ErrorCode::OverBudget);
    EXPECT_LE(cache.stats().residentBytes, 3000u);
    b = Result<HostCache::Handle>::failure(ErrorCode::Cancelled, "released");  // unpin {0,2}
    auto e = cache.getOrLoad({0, 4});
    ASSERT_TRUE(e.ok());
    EXPECT_FALSE(cache.contains({0, 2}));  // the only unpinned one went
    EXPECT_TRUE(cache.contains({0, 1}));
    EXPECT_TRUE(cache.contains({0, 3}));
    // Budget below one brick: everything is refused, nothing is resident.
    HostCache tiny(provider, 999);
    EXPECT_EQ(tiny.getOrLoad({0, 9}).code(), ErrorCode::OverBudget);
    EXPECT_EQ(tiny.stats().residentBytes, 0u);
}

TEST(HostCache, LeastRecentlyUsedIsEvictedFirst) {
    TestProvider provider(100);
    HostCache cache(provider, 300);
    for (uint64_t m : {1, 2, 3}) ASSERT_TRUE(cache.getOrLoad({0, m}).ok());
    ASSERT_TRUE(cache.tryGet({0, 1}));  // 1 is now the most recent; 2 the least
    ASSERT_TRUE(cache.getOrLoad({0, 4}).ok());
    EXPECT_FALSE(cache.contains({0, 2}));
    EXPECT_TRUE(cache.contains({0, 1}));
    EXPECT_TRUE(cache.contains({0, 3}));
}

TEST(HostCache, FailedLoadsReleaseTheirReservation) {
    TestProvider provider(100);
    provider.mFailing.insert({1, 5});
    HostCache cache(provider, 1000);
    auto r = cache.getOrLoad({1, 5});
    EXPECT_EQ(r.code(), ErrorCode::Corrupt);
    EXPECT_EQ(cache.stats().residentBytes, 0u);
    EXPECT_EQ(cache.stats().failures, 1u);
    EXPECT_FALSE(cache.contains({1, 5}));
}

}  // namespace
}  // namespace brickray
