#include "paging/coarse_pin.h"

namespace brickray {

CoarsePin pinCoarseLevels(HostCache& cache, const Store& store, uint64_t maxBytes, int maxLevels) {
    CoarsePin pin;
    const uint64_t brick = cache.brickBytes();
    maxBytes = std::min(maxBytes, cache.budgetBytes());
    const int top = store.meta().levelCount() - 1;
    for (int l = top; l >= 0 && top - l < maxLevels; --l) {
        const auto& recs = store.records(l);
        uint64_t stored = 0;
        for (const BrickRecord& r : recs) stored += r.flags == kBrickStored;
        if (pin.bytes + stored * brick > maxBytes) break;
        for (const BrickRecord& r : recs) {
            if (r.flags != kBrickStored) continue;
            auto h = cache.getOrLoad({uint32_t(l), r.morton});
            if (h.ok()) {
                pin.handles.push_back(std::move(h.value()));
                pin.bytes += brick;
            }
        }
        pin.finestCompleteLevel = l;
    }
    return pin;
}

}  // namespace brickray
