#pragma once
/// How several stores paged together (fusion) share one host and one GPU budget.
#include <cstdint>
#include <vector>

#include "paging/gpu_pager.h"

namespace brickray {

/// Splits a budget between consumers by need: each gets at most what it needs, and what the
/// modest ones leave is shared among the rest equally (water filling). Sum <= budget.
std::vector<uint64_t> splitBudget(uint64_t budget, const std::vector<uint64_t>& needs);

/// One PagerOptions per store: opts with its host and GPU budgets split by need (GPU: the
/// store's fixed buffers plus a pool holding all its bricks; host: all its bricks), so the
/// pagers together never exceed opts' budgets.
std::vector<PagerOptions> shareBudgets(const PagerOptions& opts,
                                       const std::vector<const Store*>& stores);

}  // namespace brickray
