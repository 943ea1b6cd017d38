#pragma once
/// The GPU side of paging: a brick pool (one 3D atlas of (B+2)^3 slots sized by the GPU budget),
/// an octree node pool (every recorded brick of the pyramid, with residency and slot), a
/// request buffer the traversal shader appends missing nodes to (deduplicated per frame) and
/// per-slot usage stamps. Each frame: traverse (and draw a MIP from whatever is resident), read
/// back requests, hand them to the loader threads, upload finished bricks within the per-frame
/// upload budget through a staging ring, evict the slots unused longest. The render loop never
/// waits on the disk: missing bricks are drawn from their nearest resident ancestor.
#include <functional>
#include <memory>
#include <unordered_map>
#include <vector>

#include "ingest/store_reader.h"
#include "paging/brick_loader.h"
#include "paging/coarse_pin.h"
#include "paging/frame_rays.h"
#include "shaders/include/paging_layout.h"
#include "vk/buffer.h"
#include "vk/command.h"
#include "vk/image.h"
#include "vk/pipeline.h"

namespace brickray {

/// The texture format voxels of a dtype are sampled as: uint8/uint16 normalised, int16 as
/// uint16 offset by 32768 (see toTexels), float32 as is. FrameParams::valueMap undoes it.
VkFormat texelFormat(DType t);
/// Copies `voxels` voxels of dtype t from src into dst in the texel layout of texelFormat
/// (src may equal dst: converts in place).
void toTexels(DType t, const void* src, void* dst, uint64_t voxels);
/// The min/max cells of one brick of dtype t (edge brickEdge + its apron, as stored): writes
/// (brickEdge / GpuPager::cellEdge)^3 ranges (see gpu::CellRange).
void computeCellRanges(DType t, const void* brick, uint32_t brickEdge, gpu::CellRange* out);

/// Steps a ray may take (a bound that also keeps a shader's loop finite), and the smallest
/// --step (level-0 voxels) with which a ray crosses a volume of dims0 within it.
constexpr double kMaxRaySteps = 4.0e6;
double minStepVoxels(const Vec3i& dims0);

/// The budgets every command and PagerOptions start from (README, "Budgets"): bricks decoded in
/// host memory, and the GPU's brick pool with the node, request and staging buffers.
constexpr uint64_t kDefaultHostBudgetBytes = uint64_t(1) << 30;
constexpr uint64_t kDefaultGpuBudgetBytes = uint64_t(512) << 20;

struct PagerOptions {
    uint64_t hostBudgetBytes = kDefaultHostBudgetBytes;
    uint64_t gpuBudgetBytes = kDefaultGpuBudgetBytes;
    uint32_t uploadBricksPerFrame = 64;
    int loaderThreads = 2;
    double coarseFraction = 0.25;  ///< at most this share of each budget is pinned coarse top
    int coarseLevels = 2;          ///< levels pinned from the root down (the fallback)
    uint32_t requestCapacity = 1 << 16;
    uint32_t loaderDelayUs = 0;  ///< artificial per-brick read delay (tests, demos)
    /// Fault injection (tests): see StoreBrickProvider::setFaults.
    std::function<ErrorCode(const BrickKey&)> faults;
    /// Read errors (Io) of one brick tolerated before it counts as unreadable.
    int readRetries = 3;
    /// Registration: a world -> world matrix applied after the store's affine (fusion's
    /// --transform), so the volume's world = registration * affine * voxel.
    Mat4 registration;
};

struct LevelCounters {
    uint64_t resident = 0, requested = 0, uploaded = 0, evicted = 0;
};

struct FrameStats {
    uint64_t frame = 0;
    uint32_t requests = 0;            ///< distinct nodes the shader asked for this frame
    uint32_t requestsOverflow = 0;    ///< requests beyond the buffer's capacity (dropped)
    uint32_t requestsUnreadable = 0;  ///< requests for bricks that cannot be read (not loaded)
    uint32_t uploads = 0, evictions = 0, uploadsDeferred = 0, uploadsNoSlot = 0;
    uint32_t uploadsStale = 0;  ///< finished loads no longer wanted (dropped, still cached)
    uint64_t bytesUploaded = 0;
    double gpuMs = 0, frameMs = 0;
    bool loaderIdle = false;
    /// The pool holds only bricks this frame used and more are wanted: the view is drawn at
    /// the finest detail the GPU budget allows (from ancestors where needed), and stays so.
    bool saturated = false;
};

struct PagerStats {
    uint64_t frames = 0, requests = 0, uploads = 0, evictions = 0, bytesUploaded = 0;
    uint64_t droppedUploads = 0;  ///< finished loads that found no slot (re-requested later)
    uint64_t slots = 0, residentSlots = 0, pinnedSlots = 0;
    uint64_t gpuBytes = 0, gpuBudgetBytes = 0;
    HostCache::Stats host;
    BrickLoader::Stats loader;
    uint64_t loadsPending = 0;  ///< bricks queued or being read now
    uint64_t readErrors = 0;    ///< failed reads (injected or real), retries included
    /// Loads that found the host cache full of bricks waiting for upload ("does not fit", not a
    /// read error): the brick is asked for again once room frees up.
    uint64_t loadsOverHostBudget = 0;
    /// Bricks that could not be read (corrupt, or read errors beyond the retries): never asked
    /// for again; the renderer draws their ancestors.
    std::vector<BrickKey> unreadable;
    uint64_t bytesRead = 0;
    std::vector<LevelCounters> levels;
};

class GpuPager {
  public:
    GpuPager(vk::Context& ctx, const Store& store, const PagerOptions& opts);
    ~GpuPager();
    /// GPU bytes a pager over store needs besides its brick pool (node pool, stamps, request
    /// buffer, staging, parameters), and the bytes of a pool holding every stored brick.
    static uint64_t fixedBytes(const Store& store, const PagerOptions& opts);
    static uint64_t fullPoolBytes(const Store& store);
    /// GPU bytes per brick-pool slot: the brick, its usage stamp and its cell ranges.
    static uint64_t slotBytes(const StoreMeta& m);
    /// Edge (voxels) of the min/max cells of a brick of edge B: 8 where it divides B, else B.
    static uint32_t cellEdge(int brickEdge);
    /// Each resident brick's cell value ranges (gpu::CellRange per cell, by slot): a storage
    /// buffer, and a uniform texel buffer of R32G32_SFLOAT (fusion reads it so).
    const vk::Buffer& cellRanges() const { return mCellRanges; }
    /// The smallest host budget a pager over store can render with: the root level's bricks
    /// and one brick in flight per loader thread and for upload (or every stored brick, if
    /// that is less).
    static uint64_t minHostBudgetBytes(const Store& store, const PagerOptions& opts);

    /// Runs one frame for the view. mip (optional) receives width*height values: the maximum
    /// intensity along each ray (stored units), and finest the finest level sampled (-1: none).
    FrameStats frame(const FrameRays& view, std::vector<float>* mip = nullptr,
                     std::vector<float>* finest = nullptr);
    /// One frame of another traversal pass over the same tables (the raycaster): uploads,
    /// refreshes the node table and frame parameters, calls record(cmd) to record the pass's
    /// dispatches (bind the pager's resources with bindTraversal), submits, waits, then reads
    /// the requests back and hands them to the loader.
    FrameStats runFrame(const FrameRays& view, const std::function<void(vk::Commands&)>& record);
    /// runFrame in two halves, for a pass over several pagers in one submission (fusion):
    /// beginFrame records this pager's uploads into cmd and refreshes its tables; after the
    /// submission endFrame reads its requests back and hands them to the loader.
    FrameStats beginFrame(const FrameRays& view, vk::Commands& cmd);
    void endFrame(const FrameRays& view, FrameStats& fs);
    /// Binds the tables at the traversal bindings every pass shares: 0 frame params, 1 nodes,
    /// 2 requests, 3 node stamps, 4 slot stamps, 6 the brick atlas (array element `element`
    /// of each binding, for passes over several pagers, which may take the frame parameters
    /// from frameParams() instead: withParams false).
    void bindTraversal(vk::ComputePipeline& pipeline, uint32_t element = 0,
                       bool withParams = true) const;
    /// Marks nodes whose subtree value range [min, max] (stored units) cannot change the image
    /// (e.g. transparent under the transfer function): the shaders skip their boxes and never
    /// request them. nullptr clears the marks. `key` names what the marks depend on (the
    /// pass and its settings): marks already made under the same key are kept, so passes that
    /// share a pager need no bookkeeping of who marked it last. Returns whether it re-marked.
    bool setInvisible(const std::string& key,
                      const std::function<bool(float minValue, float maxValue)>& invisible);
    /// The key of the current node marks ("none" before any).
    const std::string& marksKey() const { return mMarksKey; }
    /// Frames until nothing is requested, loading or waiting for upload, or until maxFrames
    /// (returns the number of frames run; converged() tells which).
    int runUntilConverged(const FrameRays& view, int maxFrames);
    /// The same for another pass: runOne runs one frame (through runFrame).
    /// drainLoads (offline renders): between frames, wait for every load the frame asked for
    /// and upload them all, so the next frame sees them (else the per-frame upload budget
    /// applies and frames never wait for the disk: the viewer).
    int runUntilConverged(const std::function<FrameStats()>& runOne, int maxFrames,
                          bool drainLoads = false);
    /// Between frames of a converging loop: drainLoads uploadAllRequested, else waitForLoads.
    void afterFrame(const FrameStats& fs, bool drainLoads);
    /// Waits for the loader, then uploads every finished load (in batches of the staging
    /// ring), so the next frame has everything asked for so far.
    void uploadAllRequested();
    bool converged() const { return mConverged; }
    /// After a frame that asked for bricks and could upload none: blocks until the loader has
    /// finished what it has (converging loops only; interactive frames never call it).
    void waitForLoads(const FrameStats& fs);
    /// The last frame was saturated (see FrameStats::saturated).
    bool saturated() const { return mSaturated; }
    PagerStats stats() const;
    /// Nodes the shader requested at least once (level, morton), for tests.
    const std::vector<BrickKey>& everRequested() const { return mEverRequested; }
    /// Slots the last frame sampled (or had uploaded for it), per level.
    std::vector<uint64_t> slotsUsedLastFrame() const;
    /// Bricks resident in the pool now.
    std::vector<BrickKey> residentKeys() const;
    uint64_t slotCount() const { return mSlotCount; }
    /// The volume's voxel -> world matrix (registration * store affine).
    const Mat4& worldFromVoxel() const { return mWorldFromVoxel; }
    const Mat4& registration() const { return mOpts.registration; }
    /// Moves the volume in the world (a new registration): the next frame draws it there with
    /// the bricks it has (nothing is reloaded; the LOD rule re-evaluates what it wants).
    void setRegistration(const Mat4& registration);
    /// The shortest voxel edge of level 0 in world mm (the LOD rule's unit).
    double finestVoxelMm() const { return mFinestVoxelMm; }
    const Store& store() const { return *mStore; }
    /// Whether switchStore(next) can keep this pager: the same pyramid (levels, brick edge and
    /// apron, dtype, value mapping, and the same bricks recorded at every level), as the time
    /// points of a series have when their empty bricks agree. Else the reason, in words.
    std::string cannotSwitchTo(const Store& next) const;
    struct SwitchStats {
        uint64_t keptSlots = 0;     ///< resident bricks identical in both stores: kept on the GPU
        uint64_t droppedSlots = 0;  ///< resident bricks that differ: their slots freed
        uint64_t keptHost = 0, droppedHost = 0;  ///< the same for the host cache's bricks
    };
    /// Draws `next` from now on, keeping every resident brick whose stored bytes are the same
    /// in both (record size, codec and XXH3 checksum; constant bricks by value), on the GPU and
    /// in the host cache, and re-pinning the coarse top from `next`. The view converges anew
    /// from there. Throws Error when cannotSwitchTo(next) is not empty. `next` must outlive the
    /// pager (or the next switch).
    SwitchStats switchStore(const Store& next);
    /// The frame parameters the shader sees for a view (exposed for CPU references).
    gpu::FrameParams frameParams(const FrameRays& view) const;

  private:
    void buildNodes();
    /// Loads, uploads and pins the coarse top of the store (construction and switchStore).
    void pinCoarseTop();
    void setFinestVoxel();  ///< mFinestVoxelMm from mWorldFromVoxel
    uint32_t allocateSlot();
    /// Uploads ready bricks (coarse first) within the per-frame budget. With onlyWanted, bricks
    /// the last frame did not ask for are dropped (their loads finished too late to matter).
    void upload(std::vector<HostCache::Handle>& ready, vk::Commands& cmd, FrameStats& fs,
                bool onlyWanted);

    vk::Context& mCtx;
    const Store* mStore;
    PagerOptions mOpts;
    Mat4 mWorldFromVoxel;
    double mFinestVoxelMm = 0;
    StoreBrickProvider mProvider;
    HostCache mCache;
    BrickLoader mLoader;
    CoarsePin mPin;

    std::vector<gpu::GpuNode> mNodes;
    std::vector<BrickKey> mNodeKeys;
    std::unordered_map<BrickKey, uint32_t, BrickKeyHash> mNodeIndex;
    std::vector<Vec3d> mNodeCentreWorld;

    uint64_t mSlotCount = 0;
    uint32_t mSlotsX = 1, mSlotsY = 1, mSlotsZ = 1;
    std::vector<int64_t> mSlotNode;  ///< node in each slot, -1 free
    std::vector<bool> mSlotPinned;
    std::vector<uint32_t> mFreeSlots;
    uint64_t mBrickBytes;

    vk::Image3D mAtlas;
    vk::Buffer mParams, mNodeBuf, mRequests, mNodeStamps, mSlotStamps, mOutput, mStaging;
    vk::Buffer mCellRanges;
    std::string mMarksKey = "none";  ///< what the node marks were made for (setInvisible)
    uint32_t mCellEdge = 1, mCellsPerAxis = 1;
    std::unique_ptr<vk::ComputePipeline> mPipeline;
    std::unique_ptr<vk::Commands> mCmd;
    uint32_t mOutputPixels = 0;
    bool mAtlasInitialised = false;

    std::vector<HostCache::Handle> mPending;  ///< loaded, waiting for an upload slot
    uint64_t mFrame = 0;
    bool mConverged = false, mSaturated = false;
    PagerStats mStats;
    std::vector<BrickKey> mEverRequested;
    std::vector<bool> mNodeEverRequested;
    std::vector<uint64_t> mNodeRequestedFrame;  ///< last frame that asked for each node
    std::vector<uint8_t> mNodeReadErrors;       ///< failed reads per node
    std::vector<bool> mNodeUnreadable;
    std::vector<BrickKey> mUnreadable;
    uint64_t mReadErrors = 0;
    uint64_t mLoadsOverHostBudget = 0;
};

/// How a converging loop ended.
struct Convergence {
    int frames = 0;
    bool converged = false;  ///< every pager converged
    bool saturated = false;  ///< some unconverged pager was full of bricks in use
};

/// The converging loop of a pass that draws from several pagers (one for a single volume):
/// frames until every pager has converged, or until every unconverged one has been saturated
/// (full of bricks the view uses, nothing uploaded) two frames running, or maxFrames. runOne
/// draws one frame and returns each pager's FrameStats in the order of `pagers`; between
/// frames each pager's afterFrame(drainLoads) runs.
Convergence runUntilConverged(const std::vector<GpuPager*>& pagers,
                              const std::function<std::vector<FrameStats>()>& runOne, int maxFrames,
                              bool drainLoads);

}  // namespace brickray
