#include "paging/budget_split.h"

#include <numeric>

namespace brickray {

std::vector<uint64_t> splitBudget(uint64_t budget, const std::vector<uint64_t>& needs) {
    std::vector<uint64_t> out(needs.size(), 0);
    std::vector<size_t> open(needs.size());
    std::iota(open.begin(), open.end(), 0);
    uint64_t left = budget;
    while (!open.empty() && left > 0) {
        const uint64_t share = left / open.size();
        std::vector<size_t> still;
        uint64_t given = 0;
        for (size_t i : open) {
            const uint64_t want = needs[i] - out[i];
            if (want <= share) {
                out[i] += want;
                given += want;
            } else {
                still.push_back(i);
            }
        }
        if (still.size() == open.size()) {  // nobody is satisfied: equal shares of the rest
            for (size_t i : open) out[i] += share;
            break;
        }
        left -= given;
        open.swap(still);
    }
    return out;
}

std::vector<PagerOptions> shareBudgets(const PagerOptions& opts,
                                       const std::vector<const Store*>& stores) {
    std::vector<uint64_t> gpuNeeds, hostNeeds;
    for (const Store* s : stores) {
        gpuNeeds.push_back(GpuPager::fixedBytes(*s, opts) + GpuPager::fullPoolBytes(*s));
        hostNeeds.push_back(GpuPager::fullPoolBytes(*s));
    }
    const std::vector<uint64_t> gpu = splitBudget(opts.gpuBudgetBytes, gpuNeeds);
    const std::vector<uint64_t> host = splitBudget(opts.hostBudgetBytes, hostNeeds);
    std::vector<PagerOptions> out(stores.size(), opts);
    for (size_t i = 0; i < stores.size(); ++i) {
        out[i].gpuBudgetBytes = gpu[i];
        out[i].hostBudgetBytes = host[i];
    }
    return out;
}

}  // namespace brickray
