#pragma once
/// The GPU octree raycaster: draws a store through a GpuPager (brick pool + node table +
/// ray-guided requests) with shaders/raycast.comp. One pipeline variant per feature set
/// (mode, classification, shading, clip count, depth cueing, cut face) as specialization
/// constants, compiled on first use and kept. Before each render the node table is marked
/// with what cannot change the image under the settings (transparent under the TF, below the
/// iso value...), so those bricks are skipped and never requested.
#include <array>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "paging/gpu_pager.h"
#include "render/mesh_layers.h"
#include "render/pass_resources.h"
#include "render/render_settings.h"
#include "vk/context.h"
#include "vk/image.h"

namespace brickray {

namespace gpu {
struct RenderParams;
}

/// A rendered image: premultiplied colour over the background (alpha = coverage), and per
/// pixel aux = (first-hit distance mm or -1, finest level sampled or -1, mode scalar, samples).
struct RenderImage {
    uint32_t width = 0, height = 0;
    std::vector<float> rgba;
    std::vector<float> aux;
    float at(uint32_t x, uint32_t y, int c) const { return rgba[(size_t(y) * width + x) * 4 + c]; }
    float auxAt(uint32_t x, uint32_t y, int c) const {
        return aux[(size_t(y) * width + x) * 4 + c];
    }
    /// Samples taken over all pixels.
    uint64_t samples() const;
};

/// An image from a buffer of gpu::RenderPixel (colour, aux) written by a render pass.
RenderImage readRenderPixels(const vk::Buffer& pixels, uint32_t width, uint32_t height);

/// Colour (RGB) error of an image against a reference: the largest absolute difference, RMSE
/// and PSNR (dB for a peak of 1; 200 when equal).
struct ImageError {
    double maxAbs = 0, rmse = 0, psnr = 0;
};
ImageError imageError(const RenderImage& a, const RenderImage& ref);
/// Structural similarity (Wang et al. 2004) of the luminance, 8x8 windows at every pixel,
/// C1 = 0.01^2, C2 = 0.03^2 for values in [0, 1]; 1 when equal.
double imageSsim(const RenderImage& a, const RenderImage& ref);

struct RenderStats {
    std::string variant;
    int frames = 0;
    bool converged = false, saturated = false;
    double totalMs = 0, gpuMsTotal = 0, lastFrameGpuMs = 0, lastFrameMs = 0;
    uint64_t samples = 0;  ///< samples taken by the last frame
    /// Bricks (slots) the last frame sampled, per level.
    std::vector<uint64_t> bricksUsed;
    std::vector<uint64_t> bricksRequested;  ///< nodes ever requested, per level
    PagerStats pager;
};

/// The view with one ray per k x k pixels of v, at the levels v's rays choose (pixels k times
/// larger, LOD bias k times smaller): a cheap frame that asks for the bricks v will want.
Camera probeView(const Camera& v, uint32_t k);

class Raycaster {
  public:
    Raycaster(vk::Context& ctx, const Store& store, const PagerOptions& opts);
    /// Over a pager someone else owns (fusion's overlays share the fused volumes' pagers).
    Raycaster(vk::Context& ctx, GpuPager& pager);
    ~Raycaster();

    /// Frames until every brick the view wants is resident (or the pool is saturated, or
    /// maxFrames), returning the last frame's image.
    RenderImage render(const RenderSettings& settings, int maxFrames = 200,
                       RenderStats* stats = nullptr);
    /// Region renders behind other regions (distributed DVR): the opacity already in front of
    /// each pixel of the image (row-major), so that rays start there and terminate where the
    /// whole ray would; the next render draws only `tiles` (all when empty) and leaves the
    /// other pixels as the last render left them. Empty alpha: none (applies to images of
    /// alpha's size only).
    void setFrontOpacity(std::vector<float> alpha, std::vector<uint32_t> tiles = {});
    /// One progressive frame (draws from whatever is resident, requests the rest).
    RenderImage frame(const RenderSettings& settings, FrameStats* fs = nullptr);
    GpuPager& pager() { return *mPager; }
    /// The variant name for settings, e.g. "dvr/post/shade/clip2".
    static std::string variantName(const ResolvedSettings& r);

    /// Records this render's dispatch (after prepare and the pager's beginFrame): the tiles
    /// set last (setAllTiles after prepare).
    void record(vk::Commands& cmd) const;
    /// The 8x8 tiles the next dispatch draws (indices row-major over the image), or all.
    void setTiles(const std::vector<uint32_t>& tiles);
    void setAllTiles();
    /// Tiles whose rays met a missing brick in frame `frame` (read back after it).
    std::vector<uint32_t> missedTiles(uint64_t frame) const;
    static uint32_t tileCount(const Camera& v);
    /// Light-grid passes recorded so far (shadows and AO; a grid is kept while it stays valid).
    uint64_t lightGridPasses() const { return mLightPasses; }
    /// The next lit frame rebuilds the light grid (benchmarks: the cost of a moving light).
    void invalidateLightGrid() { mLightKeyDrawn.clear(); }
    /// Mesh layer draws recorded so far (hybrid rendering; kept while the view stays).
    uint64_t meshDraws() const { return mMeshes->draws(); }

    /// For another pass over the same settings (the benchmark's dense baseline): resolves
    /// settings, fills the render parameters and tables, sizes the output; then bindShared
    /// binds them (7 params, 8 tables, 5 output) and readOutput reads the output back.
    void prepare(const RenderSettings& settings);
    void bindShared(vk::ComputePipeline& p) const;
    RenderImage readOutput(uint32_t w, uint32_t h);
    const ResolvedSettings& resolved() const { return mResolved; }
    /// Spec constants of the variant for settings (ids 0-5 of raycast.comp).
    static std::vector<vk::SpecConstant> specialization(const ResolvedSettings& r);
    /// The descriptor types of raycast.comp's bindings 0, 1, ... (the dense baseline declares
    /// the first 12 the same way).
    static std::vector<vk::BindingType> bindingTypes();

  private:
    void init();
    /// The variant for r; lightGrid: its light-grid pass (LIGHTING_GRID).
    vk::ComputePipeline& pipeline(const ResolvedSettings& r, bool lightGrid);
    /// Fills p's lighting fields and sizes the light grid (a node when unlit: binding 12 is
    /// always bound).
    void prepareLighting(const ResolvedSettings& r, gpu::RenderParams& p);

    vk::Context& mCtx;
    const Store* mStore;  ///< the pager's store when there is a pager (it can switch)
    const Store& store() const { return mPager ? mPager->store() : *mStore; }
    std::unique_ptr<GpuPager> mOwnedPager;
    GpuPager* mPager = nullptr;
    PassResources mRes;  ///< pipeline variants, tables, output
    vk::Buffer mParams, mTiles;
    std::vector<uint32_t> mFrontTiles;  ///< the tiles a render behind others draws
    uint32_t mTileCount = 0, mDispatchTiles = 0;
    ResolvedSettings mResolved;
    std::optional<RenderSettings> mResolvedFor;  ///< the settings mResolved was resolved from
    TfTables mTableLayout;       ///< the uploaded tables' layout (data dropped after upload)
    uint32_t mVisibleTable = 0;  ///< where the visible-entry counts follow the TF tables
    vk::ComputePipeline* mCurrent = nullptr;
    vk::ComputePipeline* mLightPass = nullptr;  ///< the light grid's pass when lit
    vk::Buffer mLight;                          ///< gpu light grid (raycast.comp binding 12)
    vk::Buffer mLightHeader;                    ///< its header, copied back after a grid pass
    vk::Image3D mLightImage;  ///< the grid's nodes as a texture (binding 13; 1 texel unlit)
    mutable bool mLightImageFresh = false;  ///< created, not yet in the shader-read layout
    uint64_t mLightNodes = 0;
    std::string mTablesKeyUsed;  ///< the key of the tables this render uses
    /// What the light grid depends on now, and what the grid last drawn was drawn for.
    std::string mLightKey;
    mutable std::string mLightKeyDrawn;
    mutable uint64_t mLightPasses = 0;  ///< grid passes recorded (tests: the cache holds)
    std::array<uint32_t, 3> mLightDims{0, 0, 0};
    std::unique_ptr<MeshLayers> mMeshes;  ///< hybrid rendering's layers (binding 14)
};

}  // namespace brickray
