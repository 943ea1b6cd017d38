#include "paging/gpu_pager.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#include "core/bytes.h"
#include "core/log.h"
#include "core/morton.h"
#include "shaders/page_traverse.spv.h"
#include "vk/vk_error.h"

namespace brickray {

namespace {

gpu::vec4 v4(const Vec3d& a, double w) { return {float(a[0]), float(a[1]), float(a[2]), float(w)}; }

}  // namespace

VkFormat texelFormat(DType t) {
    switch (t) {
        case DType::UInt8:
            return VK_FORMAT_R8_UNORM;
        case DType::UInt16:
        case DType::Int16:
            return VK_FORMAT_R16_UNORM;
        case DType::Float32:
            return VK_FORMAT_R32_SFLOAT;
    }
    return VK_FORMAT_UNDEFINED;
}

void toTexels(DType t, const void* src, void* dst, uint64_t voxels) {
    if (t == DType::Int16) {
        const uint16_t* s16 = static_cast<const uint16_t*>(src);
        uint16_t* d16 = static_cast<uint16_t*>(dst);
        for (uint64_t i = 0; i < voxels; ++i) d16[i] = s16[i] ^ 0x8000u;
    } else if (src != dst) {
        std::memcpy(dst, src, voxels * dtypeBytes(t));
    }
}

double minStepVoxels(const Vec3i& d) {
    const double diag = norm({double(d[0]), double(d[1]), double(d[2])});
    return std::max(1e-3, (diag * 2 + 16) / kMaxRaySteps);
}

GpuPager::GpuPager(vk::Context& ctx, const Store& store, const PagerOptions& opts)
    : mCtx(ctx),
      mStore(&store),
      mOpts(opts),
      mWorldFromVoxel(opts.registration * store.meta().affine),
      mProvider(store),
      mCache(mProvider, opts.hostBudgetBytes),
      mLoader(mCache, opts.loaderThreads),
      mBrickBytes(store.meta().brickBytes()) {
    setFinestVoxel();
    mProvider.setDelayMicroseconds(opts.loaderDelayUs);
    if (opts.faults) mProvider.setFaults(opts.faults);
    buildNodes();
    const StoreMeta& m = store.meta();
    const uint64_t n = std::max<uint64_t>(mNodes.size(), 1);
    // Fixed GPU buffers count against the budget; the rest is brick pool.
    const uint64_t staging = uint64_t(opts.uploadBricksPerFrame) * mBrickBytes;
    const uint64_t fixed = fixedBytes(store, opts);
    if (opts.gpuBudgetBytes < fixed + slotBytes(m))
        throw SettingError(
            "gpuBudgetBytes",
            fmt::format(" {} is too small: the node pool, request buffer "
                        "and staging need {} plus at least one brick of {}",
                        formatBytes(double(opts.gpuBudgetBytes)), formatBytes(double(fixed)),
                        formatBytes(double(mBrickBytes))));
    const uint64_t minHost = minHostBudgetBytes(store, opts);
    if (opts.hostBudgetBytes < minHost)
        throw SettingError(
            "hostBudgetBytes",
            fmt::format(" {} is too small to render '{}': it needs at least {} (the "
                        "root brick and one brick per loader thread and upload, {} each)",
                        formatBytes(double(opts.hostBudgetBytes)), store.path(),
                        formatBytes(double(minHost)), formatBytes(double(mBrickBytes))));
    // The budget's slots, but no more than the store can fill (one per brick with voxels): a
    // small volume under a large budget takes only what it needs.
    uint64_t slots =
        std::min((opts.gpuBudgetBytes - fixed) / slotBytes(m), fullPoolBytes(store) / slotBytes(m));
    const uint32_t E = uint32_t(m.brickEdge + 2);
    const uint64_t perAxis = std::max<uint32_t>(1, ctx.properties().limits.maxImageDimension3D / E);
    // The fewest layers (z), then rows (y), that hold `slots`; x fills them, so at most y*z-1
    // slots of the budget go unused.
    auto ceilDiv = [](uint64_t a, uint64_t b) { return (a + b - 1) / b; };
    slots = std::max<uint64_t>(slots, 1);
    mSlotsZ = uint32_t(std::min<uint64_t>(perAxis, ceilDiv(slots, perAxis * perAxis)));
    mSlotsY = uint32_t(std::min<uint64_t>(perAxis, ceilDiv(slots, perAxis * mSlotsZ)));
    mSlotsX = uint32_t(
        std::min<uint64_t>(perAxis, std::max<uint64_t>(1, slots / (uint64_t(mSlotsY) * mSlotsZ))));
    mSlotCount = uint64_t(mSlotsX) * mSlotsY * mSlotsZ;
    mSlotNode.assign(mSlotCount, -1);
    mSlotPinned.assign(mSlotCount, false);
    for (uint64_t s = mSlotCount; s-- > 0;) mFreeSlots.push_back(uint32_t(s));

    using vk::BufferDesc;
    using vk::MemoryUse;
    const VkBufferUsageFlags storage =
        VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT;
    mAtlas = vk::Image3D(ctx, {mSlotsX * E, mSlotsY * E, mSlotsZ * E, texelFormat(m.dtype),
                               VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT,
                               VK_FILTER_LINEAR, "brick atlas"});
    mParams = vk::Buffer(
        ctx, BufferDesc{sizeof(gpu::FrameParams), storage, MemoryUse::Upload, "frame params"});
    // The shaders read nodes through a texel view (two RGBA32UI texels per node, GpuNode's 32
    // bytes: paging_layout.h asserts the size).
    mNodeBuf = vk::Buffer(ctx, BufferDesc{n * sizeof(gpu::GpuNode), storage, MemoryUse::Upload,
                                          "node pool", VK_FORMAT_R32G32B32A32_UINT});
    mRequests =
        vk::Buffer(ctx, BufferDesc{(opts.requestCapacity + BRICKRAY_REQUEST_HEADER_UINTS) * 4ull,
                                   storage, MemoryUse::Readback, "requests"});
    mNodeStamps = vk::Buffer(ctx, BufferDesc{n * 4, storage, MemoryUse::DeviceOnly, "node stamps"});
    mSlotStamps =
        vk::Buffer(ctx, BufferDesc{mSlotCount * 4, storage, MemoryUse::Readback, "slot stamps"});
    mStaging = vk::Buffer(
        ctx, BufferDesc{staging, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, MemoryUse::Upload, "staging"});
    std::memset(mSlotStamps.mapped(), 0, mSlotCount * 4);
    mCellEdge = cellEdge(m.brickEdge);
    mCellsPerAxis = uint32_t(m.brickEdge) / mCellEdge;
    mCellRanges = vk::Buffer(ctx, BufferDesc{mSlotCount * mCellsPerAxis * mCellsPerAxis *
                                                 mCellsPerAxis * sizeof(gpu::CellRange),
                                             VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, MemoryUse::Upload,
                                             "cell ranges", VK_FORMAT_R32G32_SFLOAT});
    mPipeline = std::make_unique<vk::ComputePipeline>(
        ctx,
        vk::ComputePipelineDesc{"page_traverse",
                                kPageTraverseSpv,
                                sizeof(kPageTraverseSpv),
                                {vk::BindingType::StorageBuffer, vk::BindingType::TexelBuffer,
                                 vk::BindingType::StorageBuffer, vk::BindingType::StorageBuffer,
                                 vk::BindingType::StorageBuffer, vk::BindingType::StorageBuffer,
                                 vk::BindingType::SampledImage},
                                0,
                                {}});
    mPipeline->bindBuffer(0, mParams);
    mPipeline->bindTexels(1, mNodeBuf);
    mPipeline->bindBuffer(2, mRequests);
    mPipeline->bindBuffer(3, mNodeStamps);
    mPipeline->bindBuffer(4, mSlotStamps);
    mPipeline->bindImage(6, mAtlas);
    mCmd = std::make_unique<vk::Commands>(ctx);
    mStats.levels.resize(size_t(m.levelCount()));
    mStats.slots = mSlotCount;
    mStats.gpuBudgetBytes = opts.gpuBudgetBytes;

    // The coarse top: loaded, uploaded and pinned before the first frame.
    mCmd->begin();
    mCmd->fillBuffer(mNodeStamps, 0, "clear node stamps");
    mCmd->imageToShaderRead(mAtlas, true);
    mAtlasInitialised = true;
    mCmd->submitAndWait();
    pinCoarseTop();
    logDebug(
        "GPU pager: {} nodes, {} slots ({}x{}x{}) of {}, coarse top to level {} pinned ({} "
        "slots)",
        mNodes.size(), mSlotCount, mSlotsX, mSlotsY, mSlotsZ, formatBytes(double(mBrickBytes)),
        mPin.finestCompleteLevel, mStats.pinnedSlots);
}

GpuPager::~GpuPager() = default;

void GpuPager::pinCoarseTop() {
    const uint64_t coarseBytes =
        uint64_t(double(std::min<uint64_t>(mOpts.hostBudgetBytes, mSlotCount * mBrickBytes)) *
                 mOpts.coarseFraction);
    mPin = pinCoarseLevels(mCache, *mStore, coarseBytes, mOpts.coarseLevels);
    std::vector<HostCache::Handle> batch = mPin.handles;
    while (!batch.empty()) {  // those not resident yet (upload skips the others)
        mCmd->begin();
        FrameStats fs;
        std::vector<HostCache::Handle> part;
        while (!batch.empty() && part.size() < mOpts.uploadBricksPerFrame) {
            part.push_back(batch.back());
            batch.pop_back();
        }
        upload(part, *mCmd, fs, false);
        mCmd->submitAndWait();
    }
    mStats.pinnedSlots = 0;
    for (const auto& h : mPin.handles) {
        auto it = mNodeIndex.find(h->key);
        if (it != mNodeIndex.end() && mNodes[it->second].slot != BRICKRAY_NO_SLOT) {
            mSlotPinned[mNodes[it->second].slot] = true;
            ++mStats.pinnedSlots;
        }
    }
}

std::string GpuPager::cannotSwitchTo(const Store& next) const {
    const StoreMeta &a = mStore->meta(), &b = next.meta();
    if (a.levelCount() != b.levelCount() || a.brickEdge != b.brickEdge || a.apron != b.apron ||
        a.dims != b.dims)
        return "another pyramid (size, levels or brick edge)";
    if (a.dtype != b.dtype || a.valueScale != b.valueScale || a.valueOffset != b.valueOffset)
        return "another voxel type or value mapping";
    for (int l = 0; l < a.levelCount(); ++l) {
        const auto &ra = mStore->records(l), &rb = next.records(l);
        if (ra.size() != rb.size()) return fmt::format("other bricks recorded at level {}", l);
        for (size_t i = 0; i < ra.size(); ++i)
            if (ra[i].morton != rb[i].morton)
                return fmt::format("other bricks recorded at level {}", l);
    }
    return "";
}

GpuPager::SwitchStats GpuPager::switchStore(const Store& next) {
    if (const std::string why = cannotSwitchTo(next); !why.empty())
        throw Error(fmt::format("'{}' cannot take the place of '{}': {}", next.path(),
                                mStore->path(), why));
    // Nothing in flight: loads finish, and what they brought is dropped or kept below.
    mLoader.waitIdle();
    for (auto& h : mLoader.takeCompleted()) (void)h;
    (void)mLoader.takeFailed();
    mPending.clear();
    mPin = CoarsePin{};
    const StoreMeta& m = mStore->meta();
    auto same = [](const BrickRecord& x, const BrickRecord& y) {
        if (x.flags != y.flags) return false;
        if (x.flags == kBrickConstant) return x.minValue == y.minValue;
        return x.size == y.size && x.codec == y.codec && x.checksum == y.checksum;
    };
    // Record i of a level is the same brick in both stores (the same records).
    std::unordered_map<BrickKey, bool, BrickKeyHash> differsByKey;
    SwitchStats st;
    for (int l = 0; l < m.levelCount(); ++l) {
        const auto &ra = mStore->records(l), &rb = next.records(l);
        for (size_t i = 0; i < ra.size(); ++i) {
            const BrickKey key{uint32_t(l), ra[i].morton};
            const bool differs = !same(ra[i], rb[i]);
            if (differs) differsByKey[key] = true;
            gpu::GpuNode& node = mNodes[mNodeIndex.at(key)];
            if (node.slot == BRICKRAY_NO_SLOT) continue;
            if (!differs) {
                ++st.keptSlots;
                continue;
            }
            mSlotNode[node.slot] = -1;
            mFreeSlots.push_back(node.slot);
            node.slot = BRICKRAY_NO_SLOT;
            ++st.droppedSlots;
        }
    }
    std::fill(mSlotPinned.begin(), mSlotPinned.end(), false);  // re-pinned below
    const uint64_t before = mCache.stats().residentBricks;
    st.droppedHost = mCache.evictIf([&](const BrickKey& k) { return differsByKey.count(k) > 0; });
    st.keptHost = before - st.droppedHost;
    // The nodes anew (subtree ranges, constants), with the slots kept.
    std::vector<uint32_t> slots(mNodes.size());
    for (size_t i = 0; i < mNodes.size(); ++i) slots[i] = mNodes[i].slot;
    mStore = &next;
    mProvider.setStore(next);
    mWorldFromVoxel = mOpts.registration * next.meta().affine;
    setFinestVoxel();
    mNodeIndex.clear();
    buildNodes();
    for (size_t i = 0; i < mNodes.size(); ++i) mNodes[i].slot = slots[i];
    mUnreadable.clear();
    mMarksKey = "none";
    mConverged = false;
    mSaturated = false;
    pinCoarseTop();
    logDebug("pager: switched to '{}': {} resident bricks kept, {} dropped ({} / {} on the host)",
             next.path(), st.keptSlots, st.droppedSlots, st.keptHost, st.droppedHost);
    return st;
}

uint64_t GpuPager::fixedBytes(const Store& store, const PagerOptions& opts) {
    const StoreMeta& m = store.meta();
    uint64_t nodes = 0;
    for (int l = 0; l < m.levelCount(); ++l) nodes += store.records(l).size();
    nodes = std::max<uint64_t>(nodes, 1);
    return nodes * sizeof(gpu::GpuNode) + nodes * 4 +
           (opts.requestCapacity + BRICKRAY_REQUEST_HEADER_UINTS) * 4ull +
           uint64_t(opts.uploadBricksPerFrame) * m.brickBytes() + sizeof(gpu::FrameParams);
}

uint64_t GpuPager::minHostBudgetBytes(const Store& store, const PagerOptions& opts) {
    const StoreMeta& m = store.meta();
    uint64_t root = 0, stored = 0;
    for (const BrickRecord& r : store.records(m.levelCount() - 1)) root += r.flags == kBrickStored;
    for (int l = 0; l < m.levelCount(); ++l)
        for (const BrickRecord& r : store.records(l)) stored += r.flags == kBrickStored;
    // (A budget that holds every stored brick always suffices.)
    return std::min(root + uint64_t(std::max(1, opts.loaderThreads)) + 1,
                    std::max<uint64_t>(stored, 1)) *
           m.brickBytes();
}

uint64_t GpuPager::fullPoolBytes(const Store& store) {
    const StoreMeta& m = store.meta();
    uint64_t bricks = 0;
    for (int l = 0; l < m.levelCount(); ++l)
        for (const BrickRecord& r : store.records(l))
            if (r.flags != kBrickConstant) ++bricks;
    return std::max<uint64_t>(bricks, 1) * slotBytes(m);
}

uint32_t GpuPager::cellEdge(int brickEdge) {
    return brickEdge % 8 == 0 ? 8u : uint32_t(std::max(brickEdge, 1));
}

uint64_t GpuPager::slotBytes(const StoreMeta& m) {
    const uint64_t c = uint64_t(m.brickEdge) / cellEdge(m.brickEdge);
    return m.brickBytes() + 4 + c * c * c * sizeof(gpu::CellRange);
}

namespace {

/// Cell value ranges of one brick ((B+2)^3 voxels of dtype t, apron included): cell c spans
/// stored voxels [c*e, (c+1)*e + 1] per axis (its voxels and one either side).
template <typename T>
void cellRangesOf(const T* v, uint32_t E, uint32_t e, uint32_t n, gpu::CellRange* out) {
    for (uint32_t cz = 0; cz < n; ++cz)
        for (uint32_t cy = 0; cy < n; ++cy)
            for (uint32_t cx = 0; cx < n; ++cx) {
                float lo = std::numeric_limits<float>::infinity(), hi = -lo;
                for (uint32_t z = cz * e; z <= (cz + 1) * e + 1; ++z)
                    for (uint32_t y = cy * e; y <= (cy + 1) * e + 1; ++y) {
                        const T* row = v + (uint64_t(z) * E + y) * E;
                        for (uint32_t x = cx * e; x <= (cx + 1) * e + 1; ++x) {
                            const float f = float(row[x]);
                            lo = std::min(lo, f);
                            hi = std::max(hi, f);
                        }
                    }
                // NaN voxels compare false above: a cell of only NaN keeps lo > hi and is
                // never skipped by the shaders' tests (which compare lo and hi separately).
                *out++ = {lo, hi};
            }
}

}  // namespace

void computeCellRanges(DType t, const void* brick, uint32_t brickEdge, gpu::CellRange* out) {
    const uint32_t E = brickEdge + 2, e = GpuPager::cellEdge(int(brickEdge)), n = brickEdge / e;
    switch (t) {
        case DType::UInt8:
            return cellRangesOf(static_cast<const uint8_t*>(brick), E, e, n, out);
        case DType::UInt16:
            return cellRangesOf(static_cast<const uint16_t*>(brick), E, e, n, out);
        case DType::Int16:
            return cellRangesOf(static_cast<const int16_t*>(brick), E, e, n, out);
        case DType::Float32:
            return cellRangesOf(static_cast<const float*>(brick), E, e, n, out);
    }
}

void GpuPager::setFinestVoxel() {
    mFinestVoxelMm = std::numeric_limits<double>::infinity();
    for (int c = 0; c < 3; ++c)
        mFinestVoxelMm = std::min(
            mFinestVoxelMm,
            std::hypot(mWorldFromVoxel(0, c), mWorldFromVoxel(1, c), mWorldFromVoxel(2, c)));
}

void GpuPager::setRegistration(const Mat4& registration) {
    if (registration == mOpts.registration) return;
    mOpts.registration = registration;
    mWorldFromVoxel = registration * mStore->meta().affine;
    setFinestVoxel();
    const int B = mStore->meta().brickEdge;
    for (size_t idx = 0; idx < mNodeKeys.size(); ++idx) {
        const uint32_t l = mNodeKeys[idx].level;
        const Vec3i b = mortonDecode(mNodeKeys[idx].morton);
        const double s = double(int64_t(1) << l);
        const Vec3d v{(B * (b[0] + 0.5)) * s - 0.5, (B * (b[1] + 0.5)) * s - 0.5,
                      (B * (b[2] + 0.5)) * s - 0.5};
        mNodeCentreWorld[idx] = mWorldFromVoxel.transformPoint(v);
    }
}

void GpuPager::buildNodes() {
    const StoreMeta& m = mStore->meta();
    const int L = m.levelCount();
    const int B = m.brickEdge;
    std::vector<uint64_t> base(size_t(L) + 1, 0);
    uint64_t total = 0;
    for (int l = L - 1; l >= 0; --l) {
        base[size_t(l)] = total;
        total += mStore->records(l).size();
    }
    mNodes.resize(total);
    mNodeKeys.resize(total);
    mNodeCentreWorld.resize(total);
    mNodeEverRequested.assign(total, false);
    mNodeRequestedFrame.assign(total, 0);
    mNodeReadErrors.assign(total, 0);
    mNodeUnreadable.assign(total, false);
    for (int l = L - 1; l >= 0; --l) {
        const auto& recs = mStore->records(l);
        const std::vector<BrickRecord>* child = l > 0 ? &mStore->records(l - 1) : nullptr;
        for (size_t n = 0; n < recs.size(); ++n) {
            const BrickRecord& r = recs[n];
            gpu::GpuNode g{};
            g.slot = BRICKRAY_NO_SLOT;
            g.level = uint32_t(l);
            g.subtreeMin = float(r.subtreeMin);
            g.subtreeMax = float(r.subtreeMax);
            g.morton = uint32_t(r.morton);
            if (r.flags == kBrickConstant) {
                g.childMask |= BRICKRAY_NODE_CONSTANT;
                g.constantValue = float(r.minValue);
            }
            if (child) {
                auto lo =
                    std::lower_bound(child->begin(), child->end(), r.morton * 8,
                                     [](const BrickRecord& c, uint64_t v) { return c.morton < v; });
                g.firstChild = uint32_t(base[size_t(l - 1)] + uint64_t(lo - child->begin()));
                for (auto it = lo; it != child->end() && it->morton < r.morton * 8 + 8; ++it)
                    g.childMask |= 1u << (it->morton - r.morton * 8);
            }
            const uint64_t idx = base[size_t(l)] + n;
            mNodes[idx] = g;
            mNodeKeys[idx] = {uint32_t(l), r.morton};
            mNodeIndex[mNodeKeys[idx]] = uint32_t(idx);
            Vec3i b = mortonDecode(r.morton);
            double s = double(int64_t(1) << l);
            Vec3d v{(B * (b[0] + 0.5)) * s - 0.5, (B * (b[1] + 0.5)) * s - 0.5,
                    (B * (b[2] + 0.5)) * s - 0.5};
            mNodeCentreWorld[idx] = mWorldFromVoxel.transformPoint(v);
        }
    }
}

uint32_t GpuPager::allocateSlot() {
    if (!mFreeSlots.empty()) {
        uint32_t s = mFreeSlots.back();
        mFreeSlots.pop_back();
        return s;
    }
    // Evict the slot unused longest among those not used by the last frame and not pinned.
    const uint32_t* stamps = mSlotStamps.as<uint32_t>();
    mSlotStamps.invalidate();
    uint32_t best = BRICKRAY_NO_SLOT, bestStamp = UINT32_MAX;
    for (uint32_t s = 0; s < mSlotCount; ++s) {
        if (mSlotPinned[s] || mSlotNode[s] < 0) continue;
        uint32_t st = stamps[s];
        if (st + 1 >= mFrame && mFrame > 0) continue;  // used by the frame just drawn
        if (st < bestStamp) best = s, bestStamp = st;
    }
    if (best == BRICKRAY_NO_SLOT) return best;
    int64_t old = mSlotNode[best];
    mNodes[size_t(old)].slot = BRICKRAY_NO_SLOT;
    mSlotNode[best] = -1;
    ++mStats.evictions;
    ++mStats.levels[mNodes[size_t(old)].level].evicted;
    return best;
}

void GpuPager::upload(std::vector<HostCache::Handle>& ready, vk::Commands& cmd, FrameStats& fs,
                      bool onlyWanted) {
    if (ready.empty()) return;
    // Coarse first, then by Morton order: one order whatever order the loads finished in, so
    // that the same bricks land in the same slots (slot positions enter texture coordinates,
    // whose roundings 8-bit filter weights can turn into a grey level: a render must not
    // depend on thread timing).
    std::sort(ready.begin(), ready.end(),
              [](const HostCache::Handle& a, const HostCache::Handle& b) {
                  if (a->key.level != b->key.level) return a->key.level > b->key.level;
                  return a->key.morton < b->key.morton;
              });
    const StoreMeta& m = mStore->meta();
    const uint32_t E = uint32_t(m.brickEdge + 2);
    char* staging = mStaging.as<char>();
    uint32_t used = 0;
    bool transitioned = false;
    std::vector<HostCache::Handle> keep;
    for (auto& h : ready) {
        auto it = mNodeIndex.find(h->key);
        if (it == mNodeIndex.end()) continue;
        gpu::GpuNode& node = mNodes[it->second];
        if (node.slot != BRICKRAY_NO_SLOT) continue;
        if (onlyWanted && mNodeRequestedFrame[it->second] + 1 != mFrame) {
            ++fs.uploadsStale;
            continue;
        }
        if (used >= mOpts.uploadBricksPerFrame) {
            keep.push_back(h);
            ++fs.uploadsDeferred;
            continue;
        }
        uint32_t slot = allocateSlot();
        if (slot == BRICKRAY_NO_SLOT) {
            ++fs.uploadsNoSlot;
            ++mStats.droppedUploads;
            continue;
        }
        // The slot's cell ranges are written now, from the host: frames are synchronous, so
        // no frame that could still read the slot's old ranges is in flight (two frames in
        // flight would need them double-buffered or copied on the GPU like the bricks).
        const uint64_t cells = uint64_t(mCellsPerAxis) * mCellsPerAxis * mCellsPerAxis;
        computeCellRanges(m.dtype, h->data.data(), uint32_t(m.brickEdge),
                          mCellRanges.as<gpu::CellRange>() + slot * cells);
        toTexels(m.dtype, h->data.data(), staging + uint64_t(used) * mBrickBytes, m.brickVoxels());
        if (!transitioned) {
            cmd.imageToTransferDst(mAtlas);
            transitioned = true;
        }
        uint32_t sx = slot % mSlotsX, sy = (slot / mSlotsX) % mSlotsY,
                 sz = slot / (mSlotsX * mSlotsY);
        cmd.copyBufferToImage(mStaging, uint64_t(used) * mBrickBytes, mAtlas, int32_t(sx * E),
                              int32_t(sy * E), int32_t(sz * E), E, E, E);
        node.slot = slot;
        mSlotNode[slot] = it->second;
        // A fresh slot counts as used now, so this frame's other uploads cannot evict it.
        mSlotStamps.as<uint32_t>()[slot] = uint32_t(mFrame);
        ++used;
        ++fs.uploads;
        fs.bytesUploaded += mBrickBytes;
        ++mStats.uploads;
        mStats.bytesUploaded += mBrickBytes;
        ++mStats.levels[node.level].uploaded;
    }
    mStaging.flush();
    mSlotStamps.flush();
    mCellRanges.flush();
    if (transitioned) cmd.imageToShaderRead(mAtlas, false);
    ready.swap(keep);
}

gpu::FrameParams GpuPager::frameParams(const FrameRays& v) const {
    const StoreMeta& m = mStore->meta();
    gpu::FrameParams p{};
    p.eyeWorld = v4(v.origin, 0);
    p.perspective = v.perspective ? 1 : 0;
    p.forwardWorld = v4(v.forward, 0);
    p.pixelSize = float(v.pixelSize);
    p.rightWorld = v4(v.rightPixel, 0);
    p.upWorld = v4(v.upPixel, 0);
    Mat4 inv = mWorldFromVoxel.inverseAffine();
    p.worldToVoxel0 = {float(inv(0, 0)), float(inv(0, 1)), float(inv(0, 2)), float(inv(0, 3))};
    p.worldToVoxel1 = {float(inv(1, 0)), float(inv(1, 1)), float(inv(1, 2)), float(inv(1, 3))};
    p.worldToVoxel2 = {float(inv(2, 0)), float(inv(2, 1)), float(inv(2, 2)), float(inv(2, 3))};
    p.dims0 = {float(m.dims[0]), float(m.dims[1]), float(m.dims[2]), 0};
    p.brickEdge = float(m.brickEdge);
    p.atlasSlots = {float(mSlotsX), float(mSlotsY), float(mSlotsZ), 0};
    p.slotEdge = float(m.brickEdge + 2);
    p.lodBias = float(v.lodBias);
    p.finestVoxelMm = float(mFinestVoxelMm);
    p.stepVoxels = float(v.stepVoxels);
    p.levels = float(m.levelCount());
    float sc = m.dtype == DType::UInt8 ? 255.f : m.dtype == DType::Float32 ? 1.f : 65535.f;
    float off = m.dtype == DType::Int16 ? -32768.f : 0.f;
    p.valueScale = sc;
    p.valueOffset = off;
    p.background = float(m.background);
    p.width = v.width;
    p.height = v.height;
    p.frame = uint32_t(mFrame);
    p.requestCapacity = mOpts.requestCapacity;
    p.nodeCount = uint32_t(mNodes.size());
    double diag = norm({double(m.dims[0]), double(m.dims[1]), double(m.dims[2])});
    p.maxSteps = uint32_t(std::min(kMaxRaySteps, diag / std::max(v.stepVoxels, 1e-3) * 2 + 16));
    p.cellEdge = mCellEdge;
    p.cellsPerAxis = mCellsPerAxis;
    return p;
}

void GpuPager::bindTraversal(vk::ComputePipeline& pipeline, uint32_t element,
                             bool withParams) const {
    if (withParams) pipeline.bindBuffer(0, mParams, element);
    pipeline.bindTexels(1, mNodeBuf, element);
    pipeline.bindBuffer(2, mRequests, element);
    pipeline.bindBuffer(3, mNodeStamps, element);
    pipeline.bindBuffer(4, mSlotStamps, element);
    pipeline.bindImage(6, mAtlas, element);
}

void GpuPager::waitForLoads(const FrameStats& fs) {
    if (fs.requests > 0 && fs.uploads == 0 && mPending.empty()) mLoader.waitIdle();
}

bool GpuPager::setInvisible(const std::string& key,
                            const std::function<bool(float, float)>& invisible) {
    if (key == mMarksKey) return false;
    mMarksKey = key;
    for (gpu::GpuNode& n : mNodes) {
        n.childMask &= ~BRICKRAY_NODE_INVISIBLE;
        if (invisible && invisible(n.subtreeMin, n.subtreeMax))
            n.childMask |= BRICKRAY_NODE_INVISIBLE;
    }
    return true;
}

FrameStats GpuPager::frame(const FrameRays& view, std::vector<float>* mip,
                           std::vector<float>* finest) {
    if (view.width == 0 || view.height == 0) throw UsageError("image size must be positive");
    const uint32_t pixels = view.width * view.height;
    if (pixels != mOutputPixels) {
        mOutput = vk::Buffer(
            mCtx, vk::BufferDesc{uint64_t(pixels) * 8, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
                                 vk::MemoryUse::Readback, "traversal output"});
        mPipeline->bindBuffer(5, mOutput);
        mOutputPixels = pixels;
    }
    FrameStats fs = runFrame(view, [&](vk::Commands& cmd) {
        cmd.dispatch(*mPipeline, (view.width + 7) / 8, (view.height + 7) / 8, 1);
    });
    if (mip || finest) {
        mOutput.invalidate();
        const float* out = mOutput.as<float>();
        if (mip) mip->resize(pixels);
        if (finest) finest->resize(pixels);
        for (uint32_t i = 0; i < pixels; ++i) {
            if (mip) (*mip)[i] = out[2 * i];
            if (finest) (*finest)[i] = out[2 * i + 1];
        }
    }
    return fs;
}

FrameStats GpuPager::runFrame(const FrameRays& view,
                              const std::function<void(vk::Commands&)>& record) {
    auto t0 = std::chrono::steady_clock::now();
    mCmd->begin();
    FrameStats fs = beginFrame(view, *mCmd);
    mCmd->barrier();
    record(*mCmd);
    mCmd->barrier();
    for (const auto& [name, ms] : mCmd->submitAndWait()) fs.gpuMs += ms;
    endFrame(view, fs);
    fs.frameMs =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return fs;
}

FrameStats GpuPager::beginFrame(const FrameRays& view, vk::Commands& cmd) {
    if (view.width == 0 || view.height == 0) throw UsageError("image size must be positive");
    ++mFrame;
    FrameStats fs;
    fs.frame = mFrame;
    // Finished loads join the upload queue; failures are drawn from ancestors for good.
    for (auto& h : mLoader.takeCompleted()) mPending.push_back(std::move(h));
    for (const auto& [key, code] : mLoader.takeFailed()) {
        auto it = mNodeIndex.find(key);
        if (it == mNodeIndex.end() || mNodeUnreadable[it->second]) continue;
        if (code == ErrorCode::OverBudget) {
            // Does not fit now (the host cache is full of bricks waiting for upload): not a
            // fault; the shader asks again and the load succeeds once uploads free room.
            if (mLoadsOverHostBudget++ == 0)
                logInfo(
                    "'{}': the host budget ({}) is full of bricks waiting for upload; loads "
                    "wait for room (a larger host budget converges in fewer frames)",
                    mStore->path(), formatBytes(double(mOpts.hostBudgetBytes)));
            continue;
        }
        ++mReadErrors;
        // Read errors may pass (retried when asked again); corrupt bricks stay corrupt.
        if (code == ErrorCode::Io && ++mNodeReadErrors[it->second] < mOpts.readRetries) continue;
        mNodeUnreadable[it->second] = true;
        mUnreadable.push_back(key);
        logWarn(
            "'{}': brick level {} morton {} is unreadable ({}); its ancestors are drawn "
            "instead",
            mStore->path(), key.level, key.morton, errorCodeName(code));
    }
    const uint64_t evictionsBefore = mStats.evictions;
    upload(mPending, cmd, fs, true);
    fs.evictions = uint32_t(mStats.evictions - evictionsBefore);
    std::memcpy(mNodeBuf.mapped(), mNodes.data(), mNodes.size() * sizeof(gpu::GpuNode));
    mNodeBuf.flush();
    gpu::FrameParams p = frameParams(view);
    std::memcpy(mParams.mapped(), &p, sizeof p);
    mParams.flush();
    std::memset(mRequests.mapped(), 0, BRICKRAY_REQUEST_HEADER_UINTS * 4);
    mRequests.flush();
    return fs;
}

void GpuPager::endFrame(const FrameRays& view, FrameStats& fs) {
    mRequests.invalidate();
    const uint32_t* req = mRequests.as<uint32_t>();
    const uint32_t count = req[0];
    const uint32_t n = std::min(count, mOpts.requestCapacity);
    fs.requests = count;
    fs.requestsOverflow = count - n;
    std::vector<LoadRequest> loads;
    loads.reserve(n);
    for (uint32_t i = 0; i < n; ++i) {
        uint32_t node = req[BRICKRAY_REQUEST_HEADER_UINTS + i];
        if (node >= mNodes.size()) continue;
        const BrickKey& key = mNodeKeys[node];
        if (mNodeUnreadable[node]) {
            ++fs.requestsUnreadable;
            continue;
        }
        mNodeRequestedFrame[node] = mFrame;
        // Already in host memory (e.g. dropped earlier for want of a slot): upload from there.
        if (auto h = mCache.tryGet(key))
            mPending.push_back(std::move(h));
        else
            loads.push_back({key, float(norm(sub(mNodeCentreWorld[node], view.eye)))});
        ++mStats.levels[key.level].requested;
        if (!mNodeEverRequested[node]) {
            mNodeEverRequested[node] = true;
            mEverRequested.push_back(key);
        }
    }
    mLoader.submit(loads);
    mStats.requests += count;
    ++mStats.frames;
    fs.loaderIdle = mLoader.idle();
    // Requests for unreadable bricks are answered: their ancestors are the best there is.
    const uint32_t wanted = count - std::min(count, fs.requestsUnreadable);
    mConverged = wanted == 0 && mPending.empty() && fs.loaderIdle;
    // Saturated: bricks are wanted but no slot is free or unused by this frame.
    uint64_t evictable = mFreeSlots.size();
    if (wanted > 0 && evictable == 0) {
        mSlotStamps.invalidate();
        const uint32_t* stamps = mSlotStamps.as<uint32_t>();
        for (uint64_t s = 0; s < mSlotCount && evictable == 0; ++s)
            if (!mSlotPinned[s] && mSlotNode[s] >= 0 && stamps[s] < mFrame) ++evictable;
    }
    fs.saturated = mSaturated = wanted > 0 && evictable == 0;
}

int GpuPager::runUntilConverged(const FrameRays& view, int maxFrames) {
    return runUntilConverged([&] { return frame(view); }, maxFrames);
}

int GpuPager::runUntilConverged(const std::function<FrameStats()>& runOne, int maxFrames,
                                bool drainLoads) {
    return brickray::runUntilConverged(
               {this}, [&] { return std::vector<FrameStats>{runOne()}; }, maxFrames, drainLoads)
        .frames;
}

void GpuPager::afterFrame(const FrameStats& fs, bool drainLoads) {
    if (drainLoads)
        uploadAllRequested();
    else
        waitForLoads(fs);
}

Convergence runUntilConverged(const std::vector<GpuPager*>& pagers,
                              const std::function<std::vector<FrameStats>()>& runOne, int maxFrames,
                              bool drainLoads) {
    Convergence c;
    int stuckRun = 0;
    for (int f = 1; f <= maxFrames; ++f) {
        const std::vector<FrameStats> s = runOne();
        if (s.size() != pagers.size())
            throw Error("runUntilConverged: runOne returned another number of frame stats");
        c.frames = f;
        c.converged = true;
        c.saturated = false;
        // Stuck: every unconverged pool is full of bricks this view uses and nothing more can
        // move in.
        bool stuck = true;
        for (size_t i = 0; i < pagers.size(); ++i) {
            if (pagers[i]->converged()) continue;
            c.converged = false;
            if (!(s[i].saturated && s[i].uploads == 0)) stuck = false;
            c.saturated = c.saturated || s[i].saturated;
        }
        if (c.converged) break;
        stuckRun = stuck ? stuckRun + 1 : 0;
        if (stuckRun >= 2) break;
        for (size_t i = 0; i < pagers.size(); ++i) pagers[i]->afterFrame(s[i], drainLoads);
    }
    return c;
}

void GpuPager::uploadAllRequested() {
    mLoader.waitIdle();
    for (auto& h : mLoader.takeCompleted()) mPending.push_back(std::move(h));
    // Every pending brick was asked for by the frame just drawn; batches of the staging ring.
    while (!mPending.empty()) {
        const size_t before = mPending.size();
        FrameStats fs;
        mCmd->begin();
        upload(mPending, *mCmd, fs, false);
        mCmd->submitAndWait();
        if (mPending.size() == before) break;  // no slot free: the next frame evicts
    }
}

std::vector<uint64_t> GpuPager::slotsUsedLastFrame() const {
    std::vector<uint64_t> used(size_t(mStore->meta().levelCount()), 0);
    mSlotStamps.invalidate();
    const uint32_t* stamps = mSlotStamps.as<uint32_t>();
    for (uint64_t s = 0; s < mSlotCount; ++s)
        if (mSlotNode[s] >= 0 && stamps[s] == uint32_t(mFrame))
            ++used[mNodes[size_t(mSlotNode[s])].level];
    return used;
}

std::vector<BrickKey> GpuPager::residentKeys() const {
    std::vector<BrickKey> out;
    for (uint64_t s = 0; s < mSlotCount; ++s)
        if (mSlotNode[s] >= 0) out.push_back(mNodeKeys[size_t(mSlotNode[s])]);
    std::sort(out.begin(), out.end());
    return out;
}

PagerStats GpuPager::stats() const {
    PagerStats s = mStats;
    s.host = mCache.stats();
    s.loader = mLoader.stats();
    s.loadsPending = mLoader.pending();
    s.readErrors = mReadErrors;
    s.loadsOverHostBudget = mLoadsOverHostBudget;
    s.unreadable = mUnreadable;
    s.bytesRead = mProvider.bytesRead();
    s.residentSlots = 0;
    for (auto& l : s.levels) l.resident = 0;
    for (uint64_t i = 0; i < mSlotCount; ++i)
        if (mSlotNode[i] >= 0) {
            ++s.residentSlots;
            ++s.levels[mNodes[size_t(mSlotNode[i])].level].resident;
        }
    s.gpuBytes = mSlotCount * mBrickBytes + mNodeBuf.size() + mNodeStamps.size() +
                 mRequests.size() + mSlotStamps.size() + mStaging.size() + mParams.size();
    return s;
}

}  // namespace brickray
