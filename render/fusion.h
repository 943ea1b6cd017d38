#pragma once
/// Fusion: several co-registered volumes in one world (each with its own dims, spacing, affine,
/// an optional registration matrix, transfer function, weight and visibility) rendered under
/// one paging budget. Intensity, label and label-mask layers are intermixed per sample along
/// the ray (shaders/fuse.comp); overlay layers are rendered in their own mode (e.g. MIP or iso
/// of a PET over DVR of an MRI) and composed over the fused image. One intensity layer and
/// nothing else renders through the single-volume Raycaster (the same pipeline variant).
///
/// Intermixing rule, per sample, over the layers that contribute there: each intensity layer
/// gives colour c_i and opacity a_i = correct(min(1, w_i * tf_i(v).a), ds) (its TF and
/// weight); each label layer the colour and opacity of its lookup table at the id of the
/// nearest voxel (hidden and unselected ids are transparent; with outlines only voxels with a
/// different face neighbour count). The sample's opacity is 1 - prod(1 - a_i) and its colour
/// the opacity-weighted mean sum(a_i c_i) / sum(a_i). A mask layer hides every intensity and
/// label layer where its nearest id is not selected (and outside its box). MIP: each intensity
/// layer's maximum (inside the mask) through its TF, mixed by the same rule (no correction).
/// Overlays, in order: C = w C_o + (1 - w A_o) C, A = w A_o + (1 - w A_o) A (premultiplied
/// "over", the overlay drawn on top with weight w); the background is added last.
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "render/labels.h"
#include "render/raycaster.h"
#include "render/reference.h"
#include "shaders/include/render_layout.h"

namespace brickray {

enum class LayerRole { Intensity, Label, Mask };
const char* layerRoleName(LayerRole r);

struct FusionLayer {
    const Store* store = nullptr;
    std::string name;  ///< for options and stats: the store's file stem
    LayerRole role = LayerRole::Intensity;
    Mat4 registration;                   ///< world -> world, applied after the store's affine
    std::optional<TransferFunction> tf;  ///< default: the mode's (first layer), "hot" (others)
    double weight = 1;                   ///< opacity factor (overlays: the "over" weight)
    bool visible = true;
    // Labels and masks.
    LabelTable labels;                ///< names and colours (ids only when empty)
    std::vector<std::string> select;  ///< names or ids; empty: every non-zero id
    double labelOpacity = 0.5;        ///< opacity of a 1 mm slab of a visible label
    bool outline = false;             ///< draw only voxels on a label boundary
    // Image-level overlay in its own mode (any single-volume mode), with its own settings.
    std::optional<Mode> overlay;
    std::optional<double> overlayIso;
    bool operator==(const FusionLayer&) const = default;
};

struct FusionSettings {
    /// Camera, mode (dvr or mip when layers intermix), step, LOD bias, shading, lights,
    /// clipping, early termination and background; its tf applies to no layer (see layers).
    RenderSettings base;
    std::vector<FusionLayer> layers;
    bool operator==(const FusionSettings&) const = default;
};

struct FusionStats {
    std::string variant;  ///< the fused pass ("fuse3/dvr/shade"), or the single pipeline's
    int frames = 0;
    bool converged = false, saturated = false;
    double totalMs = 0, gpuMsTotal = 0, lastFrameGpuMs = 0;
    uint64_t samples = 0;
    /// The fused pass's 8x8 tiles, and how many the last frame drew (after the first full
    /// frame only those whose rays met a missing brick; 0 when no fused pass ran).
    uint32_t tiles = 0, lastFrameTiles = 0;
    uint64_t gpuBytes = 0, gpuBudgetBytes = 0, hostBytes = 0, hostBudgetBytes = 0;
    std::vector<PagerStats> layers;  ///< per layer, in the order given
};

class FusionRenderer {
  public:
    /// One pager per layer; the host and GPU budgets of opts are shared by all layers (split
    /// by need, see shareBudgets), so their sum never exceeds them. Registrations come from
    /// the layers.
    FusionRenderer(vk::Context& ctx, const std::vector<FusionLayer>& layers,
                   const PagerOptions& opts);
    ~FusionRenderer();

    /// Frames until every layer converged (or saturated, or maxFrames); the last image.
    RenderImage render(const FusionSettings& settings, int maxFrames = 200,
                       FusionStats* stats = nullptr);
    /// Region renders behind other regions (distributed DVR of several intermixed volumes):
    /// the opacity in front of each pixel, as Raycaster::setFrontOpacity (all tiles drawn).
    void setFrontOpacity(std::vector<float> alpha);
    /// One progressive frame over all layers (one submission).
    RenderImage frame(const FusionSettings& settings, FrameStats* fs = nullptr);
    /// frame() in two halves, so the CPU works while the device draws (the viewer presents
    /// the last frame meanwhile): beginFrame uploads, records and submits; endFrame waits and
    /// returns the image. Between them nothing else may be called on the renderer.
    void beginFrame(const FusionSettings& settings);
    RenderImage endFrame(FrameStats* fs = nullptr);
    GpuPager& pager(size_t layer) { return *mPagers[layer]; }
    /// Layer `layer` draws `next` from now on (a series' next time point): its pager keeps
    /// the bricks identical in both (GpuPager::switchStore). nullopt, changing nothing, when
    /// the stores' pyramids differ (the caller makes a new renderer).
    std::optional<GpuPager::SwitchStats> switchStore(size_t layer, const Store& next);
    /// After frame(): every layer it drew has all it wants resident (or its pool is full).
    bool converged() const { return mConverged; }
    bool saturated() const { return mSaturated; }
    size_t layerCount() const { return mPagers.size(); }
    /// The pass name for settings, e.g. "fuse3/dvr/shade+mip" ("dvr/post" for one layer).
    static std::string variantName(const FusionSettings& settings);
    /// Whether shadows and AO can light the scene: one intensity volume drawn by the
    /// raycaster, no overlays (the fused pass and overlays are unlit).
    static bool lightable(const FusionSettings& settings);

    /// Which layers intermix, which are overlays, their resolved settings (validates).
    struct Plan {
        std::vector<size_t> fused;             ///< layers intermixed by fuse.comp (masks first)
        std::vector<size_t> overlays;          ///< layers drawn in their own mode on top
        bool single = false;                   ///< one intensity layer, no labels: the Raycaster
        std::vector<RenderSettings> settings;  ///< per layer (intensity and overlays)
        std::vector<ResolvedSettings> resolved;
        bool masked = false;
        std::vector<size_t> used() const {
            std::vector<size_t> u = fused;
            u.insert(u.end(), overlays.begin(), overlays.end());
            return u;
        }
    };
    static Plan plan(const FusionSettings& settings);

  private:
    /// plan(settings), made again only when the settings change (frames repeat them).
    const Plan& planFor(const FusionSettings& settings);
    void prepare(const FusionSettings& settings, const Plan& plan);
    /// Each fused volume's kind (2 bits per volume) and outline flag (bit 16 + volume): the
    /// fused pass's specialization constant 8.
    static uint32_t fusedKinds(const FusionSettings& settings, const Plan& plan);
    vk::ComputePipeline& pipeline(const Plan& plan, const RenderSettings& base, uint32_t kinds);
    RenderImage compose(const FusionSettings& settings, const Plan& plan);
    std::vector<FrameStats> runOne(const FusionSettings& settings, const Plan& plan);
    /// runOne's halves: record and submit; wait and finish the pagers' frames.
    void submitOne(const FusionSettings& settings, const Plan& plan);
    std::vector<FrameStats> finishOne(const Plan& plan);
    /// The tiles the fused pass draws from the next frame on (prepare: all of them).
    void setTiles(std::vector<uint32_t> tiles);
    /// The tiles whose rays met a missing brick in the last frame.
    std::vector<uint32_t> missedTiles() const;

    vk::Context& mCtx;
    std::vector<FusionLayer> mLayers;
    std::vector<std::unique_ptr<GpuPager>> mPagers;
    std::vector<std::unique_ptr<Raycaster>> mSingle;  ///< per layer, for overlays and 1 layer
    std::unique_ptr<vk::Commands> mCmd;
    PassResources mRes;  ///< pipeline variants, tables, output
    vk::Buffer mParams;  ///< FuseParams, then the tiles drawn (binding 7)
    gpu::FuseParams mFuse{};
    vk::Buffer mTileStamps;  ///< per tile, the frame whose rays met a missing brick (binding 11)
    std::vector<uint32_t> mDrawTiles;
    uint32_t mTileCount = 0, mTileFrame = 0;
    vk::ComputePipeline* mCurrent = nullptr;
    std::unique_ptr<MeshLayers> mMeshes;  ///< hybrid rendering's layers (fused pass binding 10)
    uint64_t mHostBudget = 0, mGpuBudget = 0;
    bool mConverged = false, mSaturated = false;
    Plan mPlan;
    std::optional<FusionSettings> mPlanFor;
    /// The frame submitted and not yet finished (submitOne to finishOne): its rays and the
    /// pagers' stats so far; and the settings of beginFrame's frame until endFrame.
    FrameRays mRays;
    std::vector<FrameStats> mSubmitted;
    std::optional<FusionSettings> mInFlight;
};

/// The overlay rule, in place: C = w Co + (1 - w Ao) C, A = w Ao + (1 - w Ao) A
/// (premultiplied).
void composeOver(RenderImage& img, const RenderImage& over, double weight);
/// Adds the background colour behind a premultiplied image.
void addBackground(RenderImage& img, const std::array<double, 3>& background);
/// Per id of a label or mask layer: its RGBA (alpha: opacity per mm for labels; 1 = selected
/// for masks).
std::vector<std::array<float, 4>> labelLut(const FusionLayer& layer);

}  // namespace brickray
