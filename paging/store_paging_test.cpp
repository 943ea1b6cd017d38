// Paging over a real store: the provider verifies checksums and reports a bad brick once; the
// coarse top is pinned within its byte limit.
#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>

#include "core/morton.h"
#include "ingest/pyramid_builder.h"
#include "ingest/synthetic_source.h"
#include "ingest/test_support.h"
#include "paging/brick_loader.h"
#include "paging/coarse_pin.h"

namespace brickray {
namespace {

std::string makeStore(const std::string& name) {
    auto src = makeSynthetic("synthetic:marschner-lobb?dims=100x90x80&dtype=uint16");
    // One thread: TBB's workers are not instrumented for TSan; build on this thread only.
    return testing_support::buildTestStore(*src, name, 16, 1);
}

TEST(StorePaging, CorruptBrickIsReportedOnceAndTreatedAsMissing) {
    std::string path = makeStore("corrupt.brk");
    BrickRecord victim;
    {
        auto s = Store::open(path);
        victim = s->records(0)[3];
    }
    {
        std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
        f.seekp(std::streamoff(victim.offset + 10));
        f.write("\x55\xAA", 2);
    }
    auto store = Store::open(path);  // the header is intact: it opens
    StoreBrickProvider provider(*store);
    HostCache cache(provider, 64 << 20);
    BrickLoader loader(cache, 2);
    std::vector<LoadRequest> reqs;
    for (const BrickRecord& r : store->records(0)) reqs.push_back({{0, r.morton}, 0});
    loader.submit(reqs);
    loader.waitIdle();
    auto failed = loader.takeFailed();
    ASSERT_EQ(failed.size(), 1u);
    EXPECT_EQ(failed[0].first.morton, victim.morton);
    EXPECT_EQ(failed[0].second, ErrorCode::Corrupt);
    EXPECT_EQ(loader.takeCompleted().size(), store->records(0).size() - 1);
    // Asking again does not touch the disk again, and still says corrupt.
    uint64_t before = provider.bytesRead();
    EXPECT_EQ(cache.getOrLoad({0, victim.morton}).code(), ErrorCode::Corrupt);
    EXPECT_EQ(provider.bytesRead(), before);
    EXPECT_EQ(provider.badBricks(), 1u);
    // Loaded data equals the store's own decode.
    auto h = cache.getOrLoad({0, store->records(0)[0].morton});
    ASSERT_TRUE(h.ok());
    std::vector<char> direct(store->meta().brickBytes());
    store->readBrick(0, store->records(0)[0], direct.data());
    EXPECT_EQ(h.value()->data, direct);
    std::remove(path.c_str());
}

TEST(StorePaging, CoarseLevelsArePinnedWithinTheirLimit) {
    std::string path = makeStore("pin.brk");
    auto store = Store::open(path);
    StoreBrickProvider provider(*store);
    const uint64_t bb = store->meta().brickBytes();
    HostCache cache(provider, 200 * bb);
    const int L = store->meta().levelCount();
    uint64_t top2 = 0;
    for (int l = L - 2; l < L; ++l)
        for (const auto& r : store->records(l)) top2 += r.flags == kBrickStored;
    CoarsePin pin = pinCoarseLevels(cache, *store, top2 * bb);
    EXPECT_EQ(pin.finestCompleteLevel, L - 2);
    EXPECT_EQ(pin.handles.size(), top2);
    EXPECT_LE(cache.stats().residentBytes, top2 * bb);
    // Pinned bricks survive pressure from other loads.
    for (const auto& r : store->records(0)) (void)cache.getOrLoad({0, r.morton});
    for (const auto& h : pin.handles) EXPECT_TRUE(cache.contains(h->key));
    EXPECT_LE(cache.stats().peakResidentBytes, 200 * bb);
    std::remove(path.c_str());
}

}  // namespace
}  // namespace brickray
