// Budgets shared by need: water filling, and the shares of real stores never summing past the
// budget.
#include "paging/budget_split.h"

#include <gtest/gtest.h>

#include "ingest/synthetic_source.h"
#include "ingest/test_support.h"

namespace brickray {
namespace {

TEST(SplitBudget, GivesEachItsNeedAndSharesTheRest) {
    auto s = splitBudget(100, {10, 80, 80});
    EXPECT_EQ(s[0], 10u);
    EXPECT_EQ(s[1], 45u);
    EXPECT_EQ(s[2], 45u);
    s = splitBudget(1000, {10, 20});
    EXPECT_EQ(s[0], 10u);
    EXPECT_EQ(s[1], 20u);
    s = splitBudget(9, {100, 100, 100, 100});
    uint64_t sum = 0;
    for (auto v : s) sum += v;
    EXPECT_LE(sum, 9u);
    EXPECT_EQ(s[0], 2u);
}

TEST(SplitBudget, SharesOfStoresFollowTheirNeedsAndNeverExceedTheBudget) {
    auto small = makeSynthetic("synthetic:sphere?dims=40x40x40");
    auto large = makeSynthetic("synthetic:marschner-lobb?dims=120x120x120");
    auto a = Store::open(testing_support::buildTestStore(*small, "share_small.brk", 16, 1));
    auto b = Store::open(testing_support::buildTestStore(*large, "share_large.brk", 16, 1));
    PagerOptions opts;
    const uint64_t needA = GpuPager::fixedBytes(*a, opts) + GpuPager::fullPoolBytes(*a);
    const uint64_t needB = GpuPager::fixedBytes(*b, opts) + GpuPager::fullPoolBytes(*b);
    ASSERT_LT(needA + 1, needB);
    // An equal share is the small one's need: it gets that, the large one the rest.
    opts.gpuBudgetBytes = 2 * needA + 1;
    opts.hostBudgetBytes = GpuPager::fullPoolBytes(*a) + 1000;
    opts.loaderThreads = 3;
    const std::vector<PagerOptions> s = shareBudgets(opts, {a.get(), b.get()});
    ASSERT_EQ(s.size(), 2u);
    EXPECT_EQ(s[0].gpuBudgetBytes, needA);
    EXPECT_EQ(s[1].gpuBudgetBytes, needA + 1);
    EXPECT_LE(s[0].hostBudgetBytes + s[1].hostBudgetBytes, opts.hostBudgetBytes);
    EXPECT_EQ(s[0].loaderThreads, 3);  // everything else is opts'
    // Room for both: each gets its need, no more.
    opts.gpuBudgetBytes = 10 * (needA + needB);
    const std::vector<PagerOptions> roomy = shareBudgets(opts, {a.get(), b.get()});
    EXPECT_EQ(roomy[0].gpuBudgetBytes, needA);
    EXPECT_EQ(roomy[1].gpuBudgetBytes, needB);
}

}  // namespace
}  // namespace brickray
