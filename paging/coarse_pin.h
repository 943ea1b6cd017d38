#pragma once
/// Keeps the coarse top of the pyramid resident from the start, so every region of the volume
/// always has some resident ancestor to draw from while finer bricks stream in.
#include <vector>

#include "paging/host_cache.h"

namespace brickray {

struct CoarsePin {
    std::vector<HostCache::Handle> handles;  ///< pinned for as long as this object lives
    int finestCompleteLevel = -1;  ///< every stored brick of this level and above is pinned
    uint64_t bytes = 0;
};

/// Loads whole levels from the root down, at most maxLevels of them, while they fit in maxBytes
/// (and the cache's budget), pinning them. A level that does not fit completely is not started.
/// Corrupt bricks are skipped (their ancestors stand in).
CoarsePin pinCoarseLevels(HostCache& cache, const Store& store, uint64_t maxBytes,
                          int maxLevels = 1 << 20);

}  // namespace brickray
