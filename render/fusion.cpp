#include "render/fusion.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <numeric>
#include <thread>

#include "core/bytes.h"
#include "core/error.h"
#include "paging/budget_split.h"
#include "shaders/fuse.spv.h"
#include "shaders/fuse_mesh.spv.h"
#include "shaders/include/render_layout.h"

namespace brickray {

const char* layerRoleName(LayerRole r) {
    switch (r) {
        case LayerRole::Intensity:
            return "intensity";
        case LayerRole::Label:
            return "labels";
        case LayerRole::Mask:
            return "mask";
    }
    return "?";
}

/// The overlay rule: C = w Co + (1 - w Ao) C, A = w Ao + (1 - w Ao) A (premultiplied).
void composeOver(RenderImage& img, const RenderImage& o, double weight) {
    const float w = float(std::clamp(weight, 0.0, 1.0));
    for (size_t i = 0; i < img.rgba.size(); i += 4) {
        const float ao = w * o.rgba[i + 3];
        for (int c = 0; c < 3; ++c)
            img.rgba[i + c] = w * o.rgba[i + c] + (1 - ao) * img.rgba[i + c];
        img.rgba[i + 3] = ao + (1 - ao) * img.rgba[i + 3];
    }
}

void addBackground(RenderImage& img, const std::array<double, 3>& bg) {
    for (size_t i = 0; i < img.rgba.size(); i += 4)
        for (int c = 0; c < 3; ++c) img.rgba[i + c] += (1 - img.rgba[i + 3]) * float(bg[c]);
}

std::vector<std::array<float, 4>> labelLut(const FusionLayer& l) {
    const StoreMeta& m = l.store->meta();
    const uint32_t maxId = uint32_t(std::clamp(m.valueMax, 0.0, 65535.0));
    std::vector<std::array<float, 4>> lut(size_t(maxId) + 1, {0, 0, 0, 0});
    std::set<uint32_t> ids = l.labels.resolve(l.select);
    const bool all = l.select.empty();
    const double a = l.role == LayerRole::Mask ? 1.0 : std::clamp(l.labelOpacity, 0.0, 1.0);
    for (uint32_t id = 0; id <= maxId; ++id) {
        if (!(all ? id != 0 : ids.count(id) > 0)) continue;
        const auto c = l.labels.color(id);
        const double la = l.role == LayerRole::Mask ? a : a * l.labels.opacity(id);
        lut[id] = {float(c[0]), float(c[1]), float(c[2]), float(la)};
    }
    return lut;
}

namespace {

/// The grey window in stored units (reversed when the value scale is negative).
std::pair<double, double> storedWindow(const ResolvedSettings& r, const StoreMeta& m) {
    return {(r.windowLo - m.valueOffset) / m.valueScale,
            (r.windowHi - m.valueOffset) / m.valueScale};
}

gpu::vec4 v4(double x, double y, double z, double w) {
    return {float(x), float(y), float(z), float(w)};
}

bool integerLabels(const StoreMeta& m) {
    return m.dtype != DType::Float32 && m.valueScale == 1 && m.valueOffset == 0;
}

/// The per-layer settings of an intensity layer: the base with the layer's TF (default: the
/// mode's for the first intensity layer, "hot" for the others).
RenderSettings layerSettings(const FusionSettings& fs, size_t i, bool first) {
    const FusionLayer& l = fs.layers[i];
    RenderSettings s = fs.base;
    s.tf = l.tf;
    if (!s.tf && !first) s.tf = loadTransferFunction("hot", l.store->meta());
    s.clips = fs.base.clips;
    return s;
}

}  // namespace

FusionRenderer::FusionRenderer(vk::Context& ctx, const std::vector<FusionLayer>& layers,
                               const PagerOptions& opts)
    : mCtx(ctx), mLayers(layers), mRes(ctx) {
    if (layers.empty()) throw UsageError("fusion: no volumes");
    std::vector<const Store*> stores;
    for (const FusionLayer& l : layers) {
        if (!l.store) throw UsageError("fusion: a layer has no store");
        const StoreMeta& m = l.store->meta();
        if (!(m.valueScale > 0))
            throw Error(
                fmt::format("'{}': negative or zero value scale is not supported by "
                            "the renderer",
                            l.store->path()));
        if (l.role != LayerRole::Intensity && !integerLabels(m))
            throw UsageError(
                fmt::format("'{}': a label volume must hold integer ids (uint8, "
                            "uint16 or int16 without scaling), not {}",
                            l.store->path(), dtypeName(m.dtype)));
        stores.push_back(l.store);
    }
    const std::vector<PagerOptions> shares = shareBudgets(opts, stores);
    mGpuBudget = opts.gpuBudgetBytes;
    mHostBudget = opts.hostBudgetBytes;
    for (size_t i = 0; i < layers.size(); ++i) {
        PagerOptions o = shares[i];
        o.registration = layers[i].registration;
        try {
            mPagers.push_back(std::make_unique<GpuPager>(ctx, *layers[i].store, o));
        } catch (const UsageError& e) {
            throw UsageError(fmt::format("'{}' (its share {} of the budget): {}",
                                         layers[i].store->path(),
                                         formatBytes(double(o.gpuBudgetBytes)), e.what()));
        }
        mSingle.emplace_back();
    }
    mCmd = std::make_unique<vk::Commands>(ctx);
    mParams =
        vk::Buffer(ctx, vk::BufferDesc{sizeof(gpu::FuseParams), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
                                       vk::MemoryUse::Upload, "fuse params"});
}

FusionRenderer::~FusionRenderer() {
    // A frame still in flight reads the buffers freed below: let it finish.
    if (mCmd) mCmd->wait();
}

const FusionRenderer::Plan& FusionRenderer::planFor(const FusionSettings& fs) {
    if (!mPlanFor || !(*mPlanFor == fs)) {
        mPlan = plan(fs);
        mPlanFor = fs;
    }
    return mPlan;
}

FusionRenderer::Plan FusionRenderer::plan(const FusionSettings& fs) {
    checkClipPlanes(fs.base.clips);
    Plan p;
    p.settings.resize(fs.layers.size());
    p.resolved.resize(fs.layers.size());
    std::vector<size_t> masks, others;
    bool firstIntensity = true;
    for (size_t i = 0; i < fs.layers.size(); ++i) {
        const FusionLayer& l = fs.layers[i];
        if (!l.visible) continue;
        if (l.overlay) {
            if (l.role != LayerRole::Intensity)
                throw SettingError("overlay", fmt::format(" {}: only intensity volumes can be "
                                                          "overlays",
                                                          l.name));
            RenderSettings s = fs.base;
            s.mode = *l.overlay;
            s.tf = l.tf;
            if (l.overlayIso) s.iso = l.overlayIso;
            if (!s.tf && !firstIntensity && *l.overlay != Mode::Iso)
                s.tf = loadTransferFunction("hot", l.store->meta());
            s.background = {0, 0, 0};
            s.meshes.clear();  // drawn by the fused pass (or the single layer), under overlays
            p.settings[i] = s;
            p.resolved[i] = resolveSettings(s, l.store->meta());
            p.overlays.push_back(i);
            continue;
        }
        if (l.role == LayerRole::Mask) {
            masks.push_back(i);
            continue;
        }
        if (l.role == LayerRole::Intensity) {
            p.settings[i] = layerSettings(fs, i, firstIntensity);
            p.settings[i].background = {0, 0, 0};
            p.resolved[i] = resolveSettings(p.settings[i], l.store->meta());
            firstIntensity = false;
        }
        others.push_back(i);
    }
    p.masked = !masks.empty();
    p.fused = masks;
    p.fused.insert(p.fused.end(), others.begin(), others.end());
    if (others.empty() && p.overlays.empty())
        throw UsageError("fusion: nothing visible (every volume is hidden, or only masks)");
    if (others.empty()) p.fused.clear();  // masks alone hide nothing
    p.single = p.fused.size() == 1 && fs.layers[p.fused[0]].role == LayerRole::Intensity;
    if (p.fused.size() > BRICKRAY_MAX_FUSED)
        throw UsageError(fmt::format("fusion: at most {} volumes intermix in one pass ({} given)",
                                     BRICKRAY_MAX_FUSED, p.fused.size()));
    if (!p.fused.empty() && !p.single && fs.base.mode != Mode::Dvr && fs.base.mode != Mode::Mip)
        throw SettingError("mode",
                           fmt::format(" {}: fused volumes intermix in dvr or mip; draw others "
                                       "as overlays",
                                       modeName(fs.base.mode)),
                           "overlay");
    if (!p.fused.empty() && !p.single &&
        (fs.base.classify && *fs.base.classify != Classify::Post &&
         *fs.base.classify != Classify::None))
        throw SettingError("classify", ": fused volumes use post-classification");
    if (fs.base.capPlane >= 0 && !p.single)
        throw SettingError("capPlane", ": not available with several volumes");
    return p;
}

std::string FusionRenderer::variantName(const FusionSettings& settings) {
    const Plan p = plan(settings);
    std::string v;
    if (p.single) {
        v = Raycaster::variantName(p.resolved[p.fused[0]]);
    } else if (!p.fused.empty()) {
        v = fmt::format("fuse{}/{}", p.fused.size(), modeName(settings.base.mode));
        if (settings.base.shade && settings.base.mode == Mode::Dvr) v += "/shade";
        if (!settings.base.clips.empty()) v += fmt::format("/clip{}", settings.base.clips.size());
        if (p.masked) v += "/mask";
        if (!settings.base.meshes.empty()) v += "/mesh";
    }
    for (size_t i : p.overlays) {
        if (!v.empty()) v += '+';
        v += Raycaster::variantName(p.resolved[i]);
    }
    return v;
}

bool FusionRenderer::lightable(const FusionSettings& settings) {
    const Plan p = plan(settings);
    return p.single && p.overlays.empty();
}

uint32_t FusionRenderer::fusedKinds(const FusionSettings& fs, const Plan& p) {
    uint32_t kinds = 0;
    for (size_t e = 0; e < p.fused.size(); ++e) {
        const FusionLayer& l = fs.layers[p.fused[e]];
        const uint32_t kind = l.role == LayerRole::Intensity ? BRICKRAY_FUSED_INTENSITY
                              : l.role == LayerRole::Label   ? BRICKRAY_FUSED_LABEL
                                                             : BRICKRAY_FUSED_MASK;
        kinds |= kind << (2 * e);
        if (l.role != LayerRole::Intensity && l.outline) kinds |= 1u << (16 + e);
        // A mode pyramid holds ids at every level: the labels follow the LOD rule.
        if (l.role != LayerRole::Intensity && l.store->meta().downsample == "mode")
            kinds |= 1u << (24 + e);
    }
    return kinds;
}

vk::ComputePipeline& FusionRenderer::pipeline(const Plan& p, const RenderSettings& base,
                                              uint32_t kinds) {
    const bool shade = base.shade && base.mode == Mode::Dvr;
    const size_t clips = base.clips.size();
    const std::string name =
        fmt::format("fuse{}/{}{}/clip{}{}/kinds{:x}{}{}", p.fused.size(), modeName(base.mode),
                    shade ? "/shade" : "", clips, p.masked ? "/mask" : "", kinds,
                    base.region ? "/region" : "", base.meshes.empty() ? "" : "/mesh");
    return mRes.pipeline(name, [&] {
        using vk::BindingType;
        const uint32_t V = BRICKRAY_MAX_FUSED;
        return vk::ComputePipelineDesc{
            name,
            base.meshes.empty() ? kFuseSpv : kFuseMeshSpv,
            base.meshes.empty() ? sizeof(kFuseSpv) : sizeof(kFuseMeshSpv),
            {BindingType::StorageBuffer, BindingType::TexelBuffer, BindingType::StorageBuffer,
             BindingType::StorageBuffer, BindingType::StorageBuffer, BindingType::StorageBuffer,
             BindingType::SampledImage, BindingType::StorageBuffer, BindingType::TexelBuffer,
             BindingType::TexelBuffer, BindingType::TexelBuffer, BindingType::StorageTexelBuffer},
            0,
            {{0, uint32_t(base.mode == Mode::Mip ? BRICKRAY_MODE_MIP : BRICKRAY_MODE_DVR)},
             {2, shade ? 1u : 0u},
             {3, uint32_t(clips)},
             {6, uint32_t(p.fused.size())},
             {7, p.masked ? 1u : 0u},
             {8, kinds},
             {9, base.region ? 1u : 0u}},
            {1, V, V, V, V, 1, V, 1, 1, V, 1, 1}};
    });
}

void FusionRenderer::prepare(const FusionSettings& fs, const Plan& p) {
    const RenderSettings& base = fs.base;
    // Overlays and the single layer: the Raycaster over the layer's pager.
    std::vector<size_t> singles = p.overlays;
    if (p.single) singles.push_back(p.fused[0]);
    // (A layer that moves between the fused pass and a Raycaster, e.g. when a neighbour is
    // hidden, is marked afresh: the marks' keys name the pass.)
    for (size_t i : singles) {
        if (!mSingle[i]) mSingle[i] = std::make_unique<Raycaster>(mCtx, *mPagers[i]);
        mSingle[i]->prepare(p.settings[i]);
    }
    const uint64_t pixels = uint64_t(base.camera.width) * base.camera.height;
    if (p.single || p.fused.empty()) return;

    // What the tables and node marks depend on: each fused layer (which one, its TF or label
    // selection, weight, role) and the mode. Unchanged frames rebuild nothing.
    const std::string modeKey =
        std::string(modeName(base.mode)) + (base.exactExtremum ? "|exact" : "");
    std::string key = modeKey;
    std::map<size_t, std::string> layerKeys;  // what each layer's node marks depend on
    for (size_t i : p.fused) {
        const FusionLayer& l = fs.layers[i];
        std::string k = fmt::format("{}:{}:{}:", layerRoleName(l.role), l.weight, l.outline);
        if (l.role == LayerRole::Intensity) {
            const ResolvedSettings& r = p.resolved[i];
            k += transferFunctionToJson(r.tf);
            if (r.classify == Classify::None) k += fmt::format("w{},{}", r.windowLo, r.windowHi);
        } else {
            k += fmt::format("L{}", l.labelOpacity);
            for (const auto& sel : l.select) k += "," + sel;
        }
        key += fmt::format("|{}:", i) + k;
        layerKeys[i] = "fusion|" + modeKey + "|" + k;
    }
    std::map<size_t, std::vector<std::array<float, 4>>> luts;  // built at most once here
    auto lutOf = [&](size_t i) -> const std::vector<std::array<float, 4>>& {
        auto it = luts.find(i);
        return it != luts.end() ? it->second
                                : luts.emplace(i, labelLut(fs.layers[i])).first->second;
    };

    // Tables: per fused layer its 1D TF (intensity) or lookup table (labels, masks).
    if (!mRes.tablesCurrent(key)) {
        std::vector<std::array<float, 4>> tables;
        for (size_t e = 0; e < p.fused.size(); ++e) {
            const size_t i = p.fused[e];
            const FusionLayer& l = fs.layers[i];
            const StoreMeta& m = l.store->meta();
            gpu::FusedVolume& fv = mFuse.vol[e];
            fv = gpu::FusedVolume{};
            const uint32_t first = uint32_t(tables.size());
            if (l.role == LayerRole::Intensity) {
                const ResolvedSettings& r = p.resolved[i];
                TfTables t = buildTfTables(r.tf, m, false, false);
                tables.insert(tables.end(), t.data.begin(), t.data.end());
                fv.tfDomain = v4(t.storedLo, (t.entries - 1) / (t.storedHi - t.storedLo), t.entries,
                                 r.tf.distanceMm);
                fv.weight = float(l.weight);
                fv.firstEntry = first;
                fv.visibleTable = appendVisibleCounts(tables, first, t.entries);
                const bool grey = base.mode == Mode::Mip && r.classify == Classify::None;
                const auto [lo, hi] = storedWindow(r, m);
                if (grey) {
                    fv.greyWindow = 1;
                    fv.windowLo = float(lo);
                    fv.windowScale = float(1 / (hi - lo));
                }
                fv.extremumStop = base.mode == Mode::Mip && !base.exactExtremum
                                      ? float(extremumClamp(t, grey, lo, hi).flatAbove)
                                      : 3e38f;
            } else {
                const auto& lut = lutOf(i);
                tables.insert(tables.end(), lut.begin(), lut.end());
                fv.tfDomain = v4(0, 1, double(lut.size()), 1);
                fv.weight = float(l.weight);
                fv.firstEntry = first;  // kind and outline: specialization constant 8
                fv.visibleTable = appendVisibleCounts(tables, first, uint32_t(lut.size()));
            }
        }
        mRes.uploadTables(key, tables);
    }
    // Per-frame parameters (the pagers' frames are added by runOne).
    mFuse.terminateOpacity = float(base.terminateOpacity);
    mFuse.light = v4(base.ambient, base.diffuse, base.specular, base.shininess);
    for (size_t c = 0; c < base.clips.size(); ++c) {
        const ClipPlane& cp = base.clips[c];
        const double l = norm(cp.normal);  // > 0: plan checked it
        mFuse.clip[c] = v4(cp.normal[0] / l, cp.normal[1] / l, cp.normal[2] / l, cp.offset / l);
    }
    mFuse.clipCount = uint32_t(base.clips.size());
    mFuse.volumeCount = uint32_t(p.fused.size());
    mFuse.skipCells = base.skipCells ? 1u : 0u;
    // Meshes: their layers for this view (drawn by runOne before the pass).
    if (!mMeshes) mMeshes = std::make_unique<MeshLayers>(mCtx, true);
    // (A fused pass reads them as a texel buffer: more than the device's maxTexelBufferElements
    // throws, naming the limit.)
    const uint32_t meshLayers =
        mMeshes->prepare(base.meshes, base.meshLayers, frameRays(base.camera));
    mFuse.meshLayerCount = meshLayers;
    mFuse.meshLayerPixels = uint32_t(pixels);
    // Tiles: every one is drawn until render() narrows them to those that missed a brick.
    // The stamps buffer only grows (the probe's image is smaller): a stamp is a frame number,
    // and older frames' stamps never equal the current one.
    const uint32_t tiles = Raycaster::tileCount(base.camera);
    if (mTileStamps.size() < uint64_t(tiles) * 4) {
        mTileStamps =
            vk::Buffer(mCtx, vk::BufferDesc{uint64_t(tiles) * 4, 0, vk::MemoryUse::Readback,
                                            "fuse tiles", VK_FORMAT_R32_UINT, true});
        std::memset(mTileStamps.mapped(), 0, size_t(tiles) * 4);
        mTileStamps.flush();
    }
    mTileCount = tiles;
    const uint64_t paramBytes = sizeof(gpu::FuseParams) + uint64_t(tiles) * 4;
    if (mParams.size() < paramBytes)
        mParams = vk::Buffer(mCtx, vk::BufferDesc{paramBytes, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
                                                  vk::MemoryUse::Upload, "fuse params"});
    mFuse.tilesX = (base.camera.width + 7) / 8;
    setTiles(allTiles(tiles));
    // A region render (distributed): the box in the first fused volume's corner coordinates,
    // and the opacity in front of each pixel when set for this image.
    mFuse.regionLo = mFuse.regionHi = v4(0, 0, 0, 0);
    mFuse.regionFront = mFuse.regionVolume = 0;
    const bool front = mRes.uploadFront(pixels, base.region && base.mode == Mode::Dvr);
    if (base.region) {
        // The box is in the first layer's voxel space: that layer must be intermixed.
        const auto e = std::find(p.fused.begin(), p.fused.end(), size_t(0));
        if (e == p.fused.end())
            throw UsageError(
                "fusion: a region render needs the first store among the "
                "intermixed volumes (not hidden, not an overlay)");
        const RenderRegion& g = *base.region;
        mFuse.regionLo = v4(g.lo[0], g.lo[1], g.lo[2], 0);
        mFuse.regionHi = v4(g.hi[0], g.hi[1], g.hi[2], 0);
        mFuse.regionFront = front ? 1u : 0u;
        mFuse.regionVolume = uint32_t(e - p.fused.begin());
    }

    // Node marks: what cannot change the image, per layer (never requested); a pager already
    // marked under its layer's key keeps its marks.
    for (size_t i : p.fused) {
        const FusionLayer& l = fs.layers[i];
        const StoreMeta& m = l.store->meta();
        GpuPager& pager = *mPagers[i];
        const std::string& k = layerKeys[i];
        if (pager.marksKey() == k) continue;
        if (l.role == LayerRole::Intensity) {
            if (base.mode == Mode::Mip) {
                // A subtree whose values all map to a transparent colour adds nothing to the
                // volume's maximum's colour (see ExtremumClamp).
                double clear = -std::numeric_limits<double>::infinity();
                const ResolvedSettings& r = p.resolved[i];
                if (!base.exactExtremum) {
                    const auto [lo, hi] = storedWindow(r, m);
                    const bool grey = r.classify == Classify::None;
                    clear = extremumClamp(grey ? TfTables{} : buildTfTables(r.tf, m, false, false),
                                          grey, lo, hi)
                                .clearBelow;
                }
                const double w = l.weight;
                pager.setInvisible(
                    k, std::function<bool(float, float)>(
                           [w, clear](float, float hi) { return w <= 0 || hi <= clear; }));
                continue;
            }
            const TransferFunction tf = p.resolved[i].tf;
            // One table entry of the stored range (the finite data the histogram spans).
            const double margin = (m.histogram.hi - m.histogram.lo) / 4095;
            const double w = l.weight;
            pager.setInvisible(k, [tf, margin, w, m](float lo, float hi) {
                return w <= 0 || tf.maxAlpha((lo - margin) * m.valueScale + m.valueOffset,
                                             (hi + margin) * m.valueScale + m.valueOffset) <= 0;
            });
        } else {
            // No visible (selected) id in the subtree's range.
            const auto& lut = lutOf(i);
            std::vector<uint32_t> prefix(lut.size() + 1, 0);
            for (size_t id = 0; id < lut.size(); ++id)
                prefix[id + 1] = prefix[id] + (lut[id][3] > 0 ? 1 : 0);
            const bool none = l.role == LayerRole::Label && l.weight <= 0;
            pager.setInvisible(k, [prefix, none](float lo, float hi) {
                if (none) return true;
                const double n = double(prefix.size() - 1);
                const double a = std::clamp(std::ceil(double(lo) - 1e-3), 0.0, n);
                const double b = std::clamp(std::floor(double(hi) + 1e-3) + 1, 0.0, n);
                return b <= a || prefix[size_t(b)] == prefix[size_t(a)];
            });
        }
    }

    mCurrent = &pipeline(p, base, fusedKinds(fs, p));
    for (uint32_t e = 0; e < BRICKRAY_MAX_FUSED; ++e) {
        const GpuPager& pager = *mPagers[p.fused[e < p.fused.size() ? e : 0]];
        pager.bindTraversal(*mCurrent, e, false);
        mCurrent->bindTexels(9, pager.cellRanges(), e);
    }
    mCurrent->bindBuffer(
        0, mRes.front());  // region renders: the opacity in front (frames: FuseParams)
    mCurrent->bindBuffer(5, mRes.output(pixels));
    mCurrent->bindTexels(10, mMeshes->buffer());
    mCurrent->bindBuffer(7, mParams);
    mCurrent->bindTexels(8, mRes.tables());
    mCurrent->bindStorageTexels(11, mTileStamps);
}

void FusionRenderer::setTiles(std::vector<uint32_t> tiles) { mDrawTiles = std::move(tiles); }

std::vector<uint32_t> FusionRenderer::missedTiles() const {
    mTileStamps.invalidate();
    return tilesStamped(mTileStamps.as<uint32_t>(), mTileCount, mTileFrame);
}

void FusionRenderer::setFrontOpacity(std::vector<float> alpha) {
    mRes.setFrontOpacity(std::move(alpha));
}

std::vector<FrameStats> FusionRenderer::runOne(const FusionSettings& fs, const Plan& p) {
    submitOne(fs, p);
    return finishOne(p);
}

void FusionRenderer::submitOne(const FusionSettings& fs, const Plan& p) {
    const Camera& v = fs.base.camera;
    mRays = frameRays(v);
    const std::vector<size_t> used = p.used();
    mSubmitted.assign(mPagers.size(), FrameStats{});
    mCmd->begin();
    for (size_t i : used) mSubmitted[i] = mPagers[i]->beginFrame(mRays, *mCmd);
    if (!p.single && !p.fused.empty()) {
        for (size_t e = 0; e < p.fused.size(); ++e)
            mFuse.frame[e] = mPagers[p.fused[e]]->frameParams(mRays);
        mFuse.tileFrame = ++mTileFrame;
        std::memcpy(mParams.mapped(), &mFuse, sizeof mFuse);
        std::memcpy(static_cast<uint8_t*>(mParams.mapped()) + sizeof mFuse, mDrawTiles.data(),
                    mDrawTiles.size() * 4);
        mParams.flush();
    }
    mCmd->barrier();
    if (!p.single && !p.fused.empty()) {
        mMeshes->record(*mCmd);
        if (!mDrawTiles.empty()) mCmd->dispatch(*mCurrent, uint32_t(mDrawTiles.size()), 1, 1);
    }
    if (p.single) mSingle[p.fused[0]]->record(*mCmd);
    for (size_t i : p.overlays) mSingle[i]->record(*mCmd);
    mCmd->barrier();
    mCmd->submit();
}

std::vector<FrameStats> FusionRenderer::finishOne(const Plan& p) {
    double gpuMs = 0;
    for (const auto& [name, ms] : mCmd->wait()) gpuMs += ms;
    std::vector<FrameStats> stats = std::move(mSubmitted);
    for (size_t i : p.used()) {
        mPagers[i]->endFrame(mRays, stats[i]);
        stats[i].gpuMs = gpuMs;
    }
    return stats;
}

RenderImage FusionRenderer::compose(const FusionSettings& fs, const Plan& p) {
    const Camera& v = fs.base.camera;
    RenderImage img;
    if (p.single) {
        img = mSingle[p.fused[0]]->readOutput(v.width, v.height);
    } else if (!p.fused.empty()) {
        img = readRenderPixels(mRes.output(), v.width, v.height);
    } else {
        img.width = v.width;
        img.height = v.height;
        img.rgba.assign(size_t(v.width) * v.height * 4, 0.f);
        img.aux.assign(size_t(v.width) * v.height * 4, 0.f);
        for (size_t i = 0; i < img.aux.size(); i += 4) img.aux[i] = img.aux[i + 1] = -1;
    }
    for (size_t li : p.overlays)
        composeOver(img, mSingle[li]->readOutput(v.width, v.height), fs.layers[li].weight);
    addBackground(img, fs.base.background);
    return img;
}

std::optional<GpuPager::SwitchStats> FusionRenderer::switchStore(size_t layer, const Store& next) {
    GpuPager& p = *mPagers.at(layer);
    if (!p.cannotSwitchTo(next).empty()) return std::nullopt;
    const GpuPager::SwitchStats st = p.switchStore(next);
    mLayers[layer].store = &next;
    mPlanFor.reset();
    mConverged = false;
    return st;
}

RenderImage FusionRenderer::frame(const FusionSettings& fs, FrameStats* out) {
    beginFrame(fs);
    return endFrame(out);
}

void FusionRenderer::beginFrame(const FusionSettings& fs) {
    if (mInFlight) throw UsageError("fusion: a frame is in flight (endFrame first)");
    if (fs.layers.size() != mLayers.size())
        throw UsageError("fusion: the settings name another number of volumes");
    // A volume moved (the viewer's nudges and registrations): its pager places it anew.
    for (size_t i = 0; i < fs.layers.size(); ++i)
        mPagers[i]->setRegistration(fs.layers[i].registration);
    const Plan& p = planFor(fs);
    prepare(fs, p);
    submitOne(fs, p);
    mInFlight = fs;
}

RenderImage FusionRenderer::endFrame(FrameStats* out) {
    if (!mInFlight) throw UsageError("fusion: no frame in flight (beginFrame first)");
    const FusionSettings fs = std::move(*mInFlight);
    mInFlight.reset();
    const Plan& p = mPlan;
    std::vector<FrameStats> stats = finishOne(p);
    mConverged = true;
    mSaturated = false;
    for (size_t i : p.used()) {
        if (!mPagers[i]->converged()) mConverged = false;
        if (stats[i].saturated) mSaturated = true;
    }
    if (out) {
        FrameStats sum;
        for (size_t i : p.used()) {
            const FrameStats& s = stats[i];
            sum.frame = s.frame;
            sum.requests += s.requests;
            sum.uploads += s.uploads;
            sum.evictions += s.evictions;
            sum.bytesUploaded += s.bytesUploaded;
            sum.gpuMs = s.gpuMs;
        }
        *out = sum;
    }
    return compose(fs, p);
}

RenderImage FusionRenderer::render(const FusionSettings& fs, int maxFrames, FusionStats* stats) {
    auto t0 = std::chrono::steady_clock::now();
    if (fs.layers.size() != mLayers.size())
        throw UsageError("fusion: the settings name another number of volumes");
    for (size_t i = 0; i < fs.layers.size(); ++i)
        mPagers[i]->setRegistration(fs.layers[i].registration);
    double gpuTotal = 0, lastGpu = 0;
    int probeFrames = 0;
    {
        // Discovery, as Raycaster::render: one ray per 8x8 pixels at the same levels asks every
        // layer for (nearly) every brick the image needs, for 1/64 of a frame; all of it is
        // loaded and uploaded before the first full frame.
        FusionSettings probe = fs;
        probe.base.camera = probeView(fs.base.camera, 8);
        const Plan& pp = planFor(probe);
        prepare(probe, pp);
        const std::vector<FrameStats> s = runOne(probe, pp);
        ++probeFrames;
        for (size_t i : pp.used()) {
            if (s[i].requests > 0) mPagers[i]->uploadAllRequested();
            gpuTotal = s[i].gpuMs;  // one submission for all layers
        }
    }
    const Plan& p = planFor(fs);
    prepare(fs, p);
    const std::vector<size_t> used = p.used();
    std::vector<GpuPager*> pagers;
    for (size_t i : used) pagers.push_back(mPagers[i].get());
    // After one full frame only the fused pass's tiles whose rays met a missing brick are drawn
    // again (the others are final). Overlays draw whole frames, so with them every tile is.
    const bool retile = !p.single && !p.fused.empty() && p.overlays.empty();
    bool first = true;
    // Offline: everything a frame asked for is loaded and uploaded before the next.
    const Convergence c = runUntilConverged(
        pagers,
        [&] {
            if (!first && retile) setTiles(missedTiles());
            first = false;
            const std::vector<FrameStats> s = runOne(fs, p);
            lastGpu = s[used[0]].gpuMs;
            gpuTotal += lastGpu;
            std::vector<FrameStats> out;
            for (size_t i : used) out.push_back(s[i]);
            return out;
        },
        std::max(1, maxFrames), true);
    mConverged = c.converged;
    mSaturated = c.saturated;
    const int frames = probeFrames + c.frames;
    const bool converged = c.converged, saturated = c.saturated;
    RenderImage img = compose(fs, p);
    if (stats) {
        FusionStats& st = *stats;
        st.variant = variantName(fs);
        st.frames = frames;
        st.converged = converged;
        st.saturated = saturated;
        st.gpuMsTotal = gpuTotal;
        st.lastFrameGpuMs = lastGpu;
        st.samples = img.samples();
        const bool fusedPass = !p.single && !p.fused.empty();
        st.tiles = fusedPass ? mTileCount : 0;
        st.lastFrameTiles = fusedPass ? uint32_t(mDrawTiles.size()) : 0;
        st.layers.clear();
        st.gpuBytes = st.hostBytes = 0;
        for (auto& pg : mPagers) {
            st.layers.push_back(pg->stats());
            st.gpuBytes += st.layers.back().gpuBytes;
            st.hostBytes += st.layers.back().host.peakResidentBytes;
        }
        st.gpuBudgetBytes = mGpuBudget;
        st.hostBudgetBytes = mHostBudget;
        st.totalMs =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                .count();
    }
    return img;
}

}  // namespace brickray
