#include "paging/brick_loader.h"

#include <gtest/gtest.h>

#include <thread>

#include "paging/test_provider.h"

namespace brickray {
namespace {

TEST(BrickLoader, CoarseBeforeFineThenNearBeforeFar) {
    TestProvider provider(64);
    HostCache cache(provider, 1 << 20);
    BrickLoader loader(cache, 1);
    provider.mDelayUs = 20000;
    // The first request occupies the single thread while the rest queue up.
    loader.submit({{{0, 999}, 0}});
    while (provider.order().empty()) std::this_thread::yield();
    loader.submit(
        {{{0, 999}, 0}, {{0, 1}, 50}, {{0, 2}, 10}, {{2, 3}, 500}, {{1, 4}, 1}, {{2, 5}, 100}});
    loader.waitIdle();
    std::vector<BrickKey> order = provider.order();
    std::vector<BrickKey> expect{{0, 999}, {2, 5}, {2, 3}, {1, 4}, {0, 2}, {0, 1}};
    EXPECT_EQ(order, expect);
    EXPECT_EQ(loader.takeCompleted().size(), 6u);
}

TEST(BrickLoader, StaleRequestsAreDroppedAndTheRenderLoopNeverWaits) {
    TestProvider provider(64);
    provider.mDelayUs = 30000;
    HostCache cache(provider, 1 << 20);
    BrickLoader loader(cache, 1);
    std::vector<LoadRequest> frame1;
    for (uint64_t m = 0; m < 20; ++m) frame1.push_back({{0, m}, float(m)});
    loader.submit(frame1);
    // A new frame wants other bricks: what frame 1 queued and did not start is stale.
    loader.submit({{{0, 100}, 0}, {{0, 101}, 1}});
    // submit() returned while reads (30 ms each) are still under way: it did not wait.
    EXPECT_FALSE(loader.idle()) << "submit must not wait for reads";
    EXPECT_LT(provider.mTotalReads.load(), 3u);
    loader.waitIdle();
    BrickLoader::Stats s = loader.stats();
    EXPECT_GE(s.dropped, 18u);
    EXPECT_LE(provider.mTotalReads.load(), 4u);  // at most 1-2 of frame 1 started, then 100, 101
    EXPECT_TRUE(cache.contains({0, 100}));
    EXPECT_TRUE(cache.contains({0, 101}));
}

TEST(BrickLoader, FailuresAreReportedNotRetriedForever) {
    TestProvider provider(64);
    provider.mFailing.insert({0, 7});
    HostCache cache(provider, 1 << 20);
    BrickLoader loader(cache, 2);
    loader.submit({{{0, 7}, 0}, {{0, 8}, 0}});
    loader.waitIdle();
    auto failed = loader.takeFailed();
    ASSERT_EQ(failed.size(), 1u);
    EXPECT_EQ(failed[0].first, (BrickKey{0, 7}));
    EXPECT_EQ(failed[0].second, ErrorCode::Corrupt);
    EXPECT_EQ(loader.takeCompleted().size(), 1u);
}

}  // namespace
}  // namespace brickray
