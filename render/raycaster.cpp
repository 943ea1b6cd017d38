#include "render/raycaster.h"

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>

#include "core/error.h"
#include "core/log.h"
#include "shaders/include/render_layout.h"
#include "shaders/raycast.spv.h"
#include "shaders/raycast_mesh.spv.h"

namespace brickray {

namespace {

gpu::vec4 v4(double x, double y, double z, double w) {
    return {float(x), float(y), float(z), float(w)};
}

int gpuMode(Mode m) {
    switch (m) {
        case Mode::Dvr:
            return BRICKRAY_MODE_DVR;
        case Mode::Mip:
            return BRICKRAY_MODE_MIP;
        case Mode::MinIp:
            return BRICKRAY_MODE_MINIP;
        case Mode::Average:
            return BRICKRAY_MODE_AVERAGE;
        case Mode::Drr:
            return BRICKRAY_MODE_DRR;
        case Mode::Iso:
            return BRICKRAY_MODE_ISO;
        case Mode::Cvp:
            return BRICKRAY_MODE_CVP;
        case Mode::Mida:
            return BRICKRAY_MODE_MIDA;
        case Mode::MipDvr:
            return BRICKRAY_MODE_MIPDVR;
        case Mode::Depth:
            return BRICKRAY_MODE_DEPTH;
    }
    return 0;
}

int gpuClassify(Classify c) {
    switch (c) {
        case Classify::None:
            return BRICKRAY_CLASSIFY_NONE;
        case Classify::Post:
            return BRICKRAY_CLASSIFY_POST;
        case Classify::PreIntegrated:
            return BRICKRAY_CLASSIFY_PREINT;
        case Classify::TwoD:
            return BRICKRAY_CLASSIFY_2D;
        case Classify::Pre:
            return BRICKRAY_CLASSIFY_PRE;
    }
    return 0;
}

/// The SHADE variant switch: iso shades its hit in every variant, so --shade adds nothing there
/// (a second, identical pipeline otherwise).
bool shaded(const ResolvedSettings& r) {
    return r.s.shade && shadingApplies(r.s.mode) && r.s.mode != Mode::Iso;
}

bool cued(const ResolvedSettings& r) { return r.s.depthCue > 0 && shadingApplies(r.s.mode); }

/// The ORTHO switch: the camera's projection (frameRays(camera).perspective is its negation).
bool orthographic(const ResolvedSettings& r) { return r.s.camera.orthoHalfHeight > 0; }

}  // namespace

uint64_t RenderImage::samples() const {
    uint64_t s = 0;
    for (size_t i = 3; i < aux.size(); i += 4) s += uint64_t(aux[i]);
    return s;
}

ImageError imageError(const RenderImage& a, const RenderImage& ref) {
    ImageError e;
    double se = 0;
    size_t n = 0;
    for (size_t i = 0; i < a.rgba.size() && i < ref.rgba.size(); ++i) {
        if (i % 4 == 3) continue;
        const double d = std::abs(double(a.rgba[i]) - double(ref.rgba[i]));
        e.maxAbs = std::max(e.maxAbs, d);
        se += d * d;
        ++n;
    }
    e.rmse = std::sqrt(se / double(std::max<size_t>(n, 1)));
    e.psnr = e.rmse > 0 ? 20 * std::log10(1 / e.rmse) : 200;
    return e;
}

namespace {
void checkRenderable(const Store& store) {
    if (!(store.meta().valueScale > 0))
        throw Error(
            fmt::format("'{}': negative or zero value scale is not supported by the "
                        "renderer",
                        store.path()));
}
}  // namespace

double imageSsim(const RenderImage& a, const RenderImage& ref) {
    const uint32_t w = std::min(a.width, ref.width), h = std::min(a.height, ref.height);
    const int win = 8;
    if (w < uint32_t(win) || h < uint32_t(win)) return imageError(a, ref).rmse == 0 ? 1 : 0;
    auto luma = [](const RenderImage& im, uint32_t x, uint32_t y) {
        return 0.299 * im.at(x, y, 0) + 0.587 * im.at(x, y, 1) + 0.114 * im.at(x, y, 2);
    };
    std::vector<double> la(size_t(w) * h), lb(size_t(w) * h);
    for (uint32_t y = 0; y < h; ++y)
        for (uint32_t x = 0; x < w; ++x) {
            la[size_t(y) * w + x] = luma(a, x, y);
            lb[size_t(y) * w + x] = luma(ref, x, y);
        }
    const double c1 = 0.01 * 0.01, c2 = 0.03 * 0.03;
    double sum = 0;
    size_t n = 0;
    for (uint32_t y = 0; y + win <= h; ++y)
        for (uint32_t x = 0; x + win <= w; ++x) {
            double ma = 0, mb = 0, va = 0, vb = 0, cov = 0;
            for (int j = 0; j < win; ++j)
                for (int i = 0; i < win; ++i) {
                    const size_t k = size_t(y + j) * w + x + i;
                    ma += la[k];
                    mb += lb[k];
                }
            ma /= win * win;
            mb /= win * win;
            for (int j = 0; j < win; ++j)
                for (int i = 0; i < win; ++i) {
                    const size_t k = size_t(y + j) * w + x + i;
                    va += (la[k] - ma) * (la[k] - ma);
                    vb += (lb[k] - mb) * (lb[k] - mb);
                    cov += (la[k] - ma) * (lb[k] - mb);
                }
            va /= win * win - 1;
            vb /= win * win - 1;
            cov /= win * win - 1;
            sum +=
                (2 * ma * mb + c1) * (2 * cov + c2) / ((ma * ma + mb * mb + c1) * (va + vb + c2));
            ++n;
        }
    return sum / double(n);
}

Raycaster::Raycaster(vk::Context& ctx, const Store& store, const PagerOptions& opts)
    : mCtx(ctx), mStore(&store), mRes(ctx) {
    checkRenderable(store);
    mOwnedPager = std::make_unique<GpuPager>(ctx, store, opts);
    mPager = mOwnedPager.get();
    init();
}

Raycaster::Raycaster(vk::Context& ctx, GpuPager& pager)
    : mCtx(ctx), mStore(&pager.store()), mPager(&pager), mRes(ctx) {
    checkRenderable(*mStore);
    init();
}

void Raycaster::init() {
    vk::Context& ctx = mCtx;
    const VkBufferUsageFlags storage =
        VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT;
    mParams = vk::Buffer(ctx, vk::BufferDesc{sizeof(gpu::RenderParams), storage,
                                             vk::MemoryUse::Upload, "render params"});
    mMeshes = std::make_unique<MeshLayers>(ctx);
}

Raycaster::~Raycaster() = default;

std::string Raycaster::variantName(const ResolvedSettings& r) {
    std::string v = fmt::format("{}/{}", modeName(r.s.mode), classifyName(r.classify));
    if (shaded(r)) v += "/shade";
    if (!r.s.clips.empty()) v += fmt::format("/clip{}", r.s.clips.size());
    if (cued(r)) v += "/cue";
    if (r.s.capPlane >= 0) v += "/cut";
    if (r.s.nearest) v += "/nearest";
    if (r.s.experiment) v += fmt::format("/x{}", r.s.experiment);
    if (r.s.region) v += "/region";
    if (r.s.shadows) v += "/shadows";
    if (r.s.ao) v += "/ao";
    if (!r.s.meshes.empty()) v += "/mesh";
    return v;
}

std::vector<vk::SpecConstant> Raycaster::specialization(const ResolvedSettings& r) {
    return {{0, uint32_t(gpuMode(r.s.mode))},
            {1, uint32_t(gpuClassify(r.classify))},
            {2, shaded(r) ? 1u : 0u},
            {3, uint32_t(r.s.clips.size())},
            {4, cued(r) ? 1u : 0u},
            {5, r.s.capPlane >= 0 ? 1u : 0u},
            {6, r.s.nearest ? 1u : 0u},
            {7, r.s.experiment},
            {8, r.s.region ? 1u : 0u},
            {9, r.lit() ? uint32_t(BRICKRAY_LIGHTING_LIT) : uint32_t(BRICKRAY_LIGHTING_NONE)},
            {10, orthographic(r) ? 1u : 0u}};
}

void Raycaster::bindShared(vk::ComputePipeline& p) const {
    p.bindBuffer(5, mRes.output());
    p.bindBuffer(7, mParams);
    p.bindTexels(8, mRes.tables());
    p.bindBuffer(9, mTiles);
    p.bindTexels(10, mPager->cellRanges());
    p.bindBuffer(11, mRes.front());
}

std::vector<vk::BindingType> Raycaster::bindingTypes() {
    using vk::BindingType;
    return {BindingType::StorageBuffer, BindingType::TexelBuffer,   BindingType::StorageBuffer,
            BindingType::StorageBuffer, BindingType::StorageBuffer, BindingType::StorageBuffer,
            BindingType::SampledImage,  BindingType::StorageBuffer, BindingType::TexelBuffer,
            BindingType::StorageBuffer, BindingType::TexelBuffer,   BindingType::StorageBuffer,
            BindingType::StorageBuffer, BindingType::SampledImage,  BindingType::StorageBuffer};
}

vk::ComputePipeline& Raycaster::pipeline(const ResolvedSettings& r, bool lightGrid) {
    // (The projection is a specialization too, but not part of the variant the stats name.)
    const std::string name =
        variantName(r) + (lightGrid ? "/lightgrid" : "") + (orthographic(r) ? "/ortho" : "");
    auto make = [&] {
        std::vector<vk::SpecConstant> spec = specialization(r);
        if (lightGrid) {
            // The grid pass samples values only: no gradients, cut face or depth cue.
            for (vk::SpecConstant& c : spec) {
                if (c.id == 2 || c.id == 4 || c.id == 5) c.value = 0;
                if (c.id == 9) c.value = BRICKRAY_LIGHTING_GRID;
            }
        }
        // Meshes: the SPIR-V compiled with them (its light grid pass needs none).
        const bool mesh = !r.s.meshes.empty() && !lightGrid;
        return vk::ComputePipelineDesc{"raycast " + name,
                                       mesh ? kRaycastMeshSpv : kRaycastSpv,
                                       mesh ? sizeof(kRaycastMeshSpv) : sizeof(kRaycastSpv),
                                       bindingTypes(),
                                       0,
                                       spec};
    };
    return mRes.pipeline(name, make, [&](vk::ComputePipeline& p) { mPager->bindTraversal(p); });
}

void Raycaster::prepare(const RenderSettings& settings) {
    const StoreMeta& m = store().meta();
    // The settings' defaults are resolved once for as long as the settings stay the same (a
    // progressive render calls this every frame).
    if (!mResolvedFor || !(*mResolvedFor == settings)) {
        mResolved = resolveSettings(settings, m);
        mResolvedFor = settings;
    }
    const ResolvedSettings& r = mResolved;
    auto toStored = [&](double v) { return (v - m.valueOffset) / m.valueScale; };
    const bool preint = r.classify == Classify::PreIntegrated;
    const bool twoD = r.classify == Classify::TwoD;
    // Tables and node marks are rebuilt only when what they depend on changes (pre-integration
    // alone is ~4M TF evaluations; frame() runs this every frame).
    // The pre-integrated table is for segments of the finest step: the step at level 0 along
    // the finest voxel axis (ds of a level-0 sample is at least this).
    const double voxelMm = mPager->finestVoxelMm();
    const double segmentMm = preint ? settings.camera.stepVoxels * voxelMm : 0;
    const std::string tablesKey =
        transferFunctionToJson(r.tf) + classifyName(r.classify) + fmt::format("|{}", segmentMm);
    if (!mRes.tablesCurrent(tablesKey)) {
        TfTables built = buildTfTables(r.tf, m, preint, twoD, 4096, 256, 64, segmentMm);
        // Then the running count of visible 1D entries, for the shader's cell test.
        mVisibleTable = appendVisibleCounts(built.data, 0, built.entries);
        mRes.uploadTables(tablesKey, built.data);
        built.data.clear();
        mTableLayout = built;
    }
    mTablesKeyUsed = tablesKey;
    const TfTables& t = mTableLayout;

    gpu::RenderParams p{};
    const double wlo = toStored(r.windowLo), whi = toStored(r.windowHi);
    p.windowLo = float(wlo);
    p.windowScale = float(1 / (whi - wlo));
    p.isoValue = float(toStored(r.iso));
    p.cvpThreshold = float(toStored(r.threshold));
    p.tfDomain =
        v4(t.storedLo, (t.entries - 1) / (t.storedHi - t.storedLo), t.entries, r.tf.distanceMm);
    p.background = v4(settings.background[0], settings.background[1], settings.background[2], 0);
    p.terminateOpacity = float(settings.terminateOpacity);
    p.light = v4(settings.ambient, settings.diffuse, settings.specular, settings.shininess);
    p.cueRate = float(settings.depthCue);
    p.cueOrigin = float(r.cueOrigin);
    p.midaGamma = float(settings.midaGamma);
    p.mipDvrWeight = float(settings.mipWeight);
    p.drrMuLow = float(wlo);
    p.drrMuScale = float(r.drrScale * m.valueScale / (r.windowHi - r.windowLo));
    p.depthOpacity = float(settings.depthOpacity);
    p.gradHigh = float(t.gradHi);
    p.isoColor = v4(settings.isoColor[0], settings.isoColor[1], settings.isoColor[2], 0);
    p.preintLengthMm = float(t.preintLengthMm > 0 ? t.preintLengthMm : r.tf.distanceMm);
    for (size_t i = 0; i < settings.clips.size(); ++i) {
        const ClipPlane& c = settings.clips[i];
        double l = std::sqrt(c.normal[0] * c.normal[0] + c.normal[1] * c.normal[1] +
                             c.normal[2] * c.normal[2]);
        p.clip[i] = v4(c.normal[0] / l, c.normal[1] / l, c.normal[2] / l, c.offset / l);
    }
    p.clipCount = uint32_t(settings.clips.size());
    p.capPlane = settings.capPlane >= 0 ? uint32_t(settings.capPlane) : 0xffffffffu;
    p.preintEntries = t.preintEntries;
    p.gradEntries = t.gradEntries;
    p.visibleTable = mVisibleTable;
    p.skipCells = settings.skipCells ? 1u : 0u;
    // MIP and MinIP classify only their extremum, so values past the TF's (or the grey
    // window's) clamped ends all give one colour: a ray stops once its extremum gets there,
    // and where that colour is transparent, subtrees wholly on that side are invisible (the
    // extremum is either there too, or elsewhere).
    const double inf = std::numeric_limits<double>::infinity();
    double clearBelow = -inf, clearAbove = inf;
    p.extremumStop = settings.mode == Mode::MinIp ? -3e38f : 3e38f;
    if (!settings.exactExtremum) {
        const ExtremumClamp c = extremumClamp(t, r.classify == Classify::None, wlo, whi);
        if (settings.mode == Mode::Mip) p.extremumStop = float(c.flatAbove);
        if (settings.mode == Mode::MinIp) p.extremumStop = float(c.flatBelow);
        clearBelow = c.clearBelow;
        clearAbove = c.clearAbove;
    }
    if (settings.region) {
        const RenderRegion& g = *settings.region;
        p.regionLo = {float(g.lo[0]), float(g.lo[1]), float(g.lo[2]), 0.f};
        p.regionHi = {float(g.hi[0]), float(g.hi[1]), float(g.hi[2]), 0.f};
    }
    // The opacity in front of each pixel (region renders behind others), for this image only.
    if (mRes.uploadFront(uint64_t(settings.camera.width) * settings.camera.height,
                         settings.region && settings.mode == Mode::Dvr))
        p.regionFront = 1u;

    // What cannot change the image under these settings (stored-unit subtree ranges).
    const double margin = (t.storedHi - t.storedLo) / (t.entries - 1);  // one table entry
    const double isoS = toStored(r.iso), thrS = toStored(r.threshold);
    const std::string invisibleKey =
        fmt::format("{}|{}|{}|{}|{}|{}|{}", modeName(settings.mode), tablesKey, isoS, thrS, wlo,
                    clearBelow, clearAbove);
    std::function<bool(float, float)> invisible;
    switch (settings.mode) {
        case Mode::Dvr:
        case Mode::Depth:
            invisible = [&, margin](float lo, float hi) {
                return r.tf.maxAlpha((lo - margin) * m.valueScale + m.valueOffset,
                                     (hi + margin) * m.valueScale + m.valueOffset) <= 0;
            };
            break;
        case Mode::Iso:
            // Wholly on one side of the iso value: no crossing inside (the shader knows the
            // side from the range; the apron puts a crossing at a box face in both boxes).
            invisible = [isoS](float lo, float hi) { return hi < isoS || lo >= isoS; };
            break;
        case Mode::Cvp:
            invisible = [thrS](float, float hi) { return hi < thrS; };
            break;
        case Mode::Drr:
            invisible = [wlo](float, float hi) { return hi <= wlo; };
            break;
        case Mode::Mip:  // and dynamically against the running extremum
            if (clearBelow > -inf)
                invisible = [clearBelow](float, float hi) { return hi <= clearBelow; };
            break;
        case Mode::MinIp:
            if (clearAbove < inf)
                invisible = [clearAbove](float lo, float) { return lo >= clearAbove; };
            break;
        default:
            break;  // average, MIDA and MIP-DVR see everything
    }
    mPager->setInvisible("raycast|" + invisibleKey, invisible);

    prepareLighting(r, p);
    const uint32_t meshLayers =
        mMeshes->prepare(settings.meshes, settings.meshLayers, frameRays(settings.camera));
    p.meshLayerCount = meshLayers;
    p.meshLayerPixels = settings.camera.width * settings.camera.height;
    std::memcpy(mParams.mapped(), &p, sizeof p);
    mParams.flush();

    mCurrent = &pipeline(r, false);
    mLightPass = mLightNodes > 0 ? &pipeline(r, true) : nullptr;
    const uint64_t pixels = uint64_t(settings.camera.width) * settings.camera.height;
    mRes.output(pixels);
    const uint32_t tiles = tileCount(settings.camera);
    if (tiles != mTileCount) {
        mTiles = vk::Buffer(
            mCtx, vk::BufferDesc{uint64_t(tiles) * 2 * 4, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
                                 vk::MemoryUse::Readback, "render tiles"});
        mTileCount = tiles;
    }
    bindShared(*mCurrent);
    mCurrent->bindBuffer(12, mLight);
    mCurrent->bindImage(13, mLightImage);
    mCurrent->bindBuffer(14, mMeshes->buffer());
    if (mLightPass) {
        bindShared(*mLightPass);
        mLightPass->bindBuffer(14, mMeshes->buffer());
        mLightPass->bindBuffer(12, mLight);
        mLightPass->bindImage(13, mLightImage);
    }
    setAllTiles();
}

void Raycaster::prepareLighting(const ResolvedSettings& r, gpu::RenderParams& p) {
    // Lit DVR has a grid; iso surfaces cast their rays from the hit.
    const bool grid = r.lit() && r.s.mode != Mode::Iso;
    uint64_t nodes = 1;
    if (r.lit()) {
        const StoreMeta& m = store().meta();
        const int level = r.lightLevel;
        const Vec3i d = levelDims(m.dims, level);
        if (grid) {
            mLightDims = {uint32_t(d[0]), uint32_t(d[1]), uint32_t(d[2])};
            nodes = uint64_t(d[0]) * d[1] * d[2];
        }
        // Steps of one grid cell: the level's finest voxel edge (mm).
        const double cellMm = mPager->finestVoxelMm() * std::ldexp(1.0, level);
        p.lightDir = v4(r.lightDir[0], r.lightDir[1], r.lightDir[2], 0);
        p.shadows = r.s.shadows ? 1u : 0u;
        p.lightLevel = level;
        p.lightCellVoxels = float(std::ldexp(1.0, level));
        p.shadowStepMm = float(cellMm);
        p.aoStrength = float(r.s.ao ? r.s.aoStrength : 0);
        // AO steps of about a cell from the inner radius (a finest voxel) to the radius.
        const double inner = mPager->finestVoxelMm(), span = r.aoRadiusMm - inner;
        const int aoSteps = std::clamp(int(std::ceil(span / cellMm)), 2, 32);
        p.aoInnerMm = float(inner);
        p.aoSteps = uint32_t(aoSteps);
        p.aoStepMm = float(span / aoSteps);
        p.aoDirections = r.s.ao ? uint32_t(r.s.aoDirections) : 0u;
        p.lightDims = {mLightDims[0], mLightDims[1], mLightDims[2], 0};
        // The clip planes in level-0 corner coordinates u: world x = W (u - 1/2).
        const Mat4& W = mPager->worldFromVoxel();
        for (size_t i = 0; i < r.s.clips.size(); ++i) {
            const gpu::vec4 c = p.clip[i];
            const double n[3] = {c.x, c.y, c.z};
            double nu[3], w = c.w;
            for (int a = 0; a < 3; ++a) {
                nu[a] = n[0] * W(0, a) + n[1] * W(1, a) + n[2] * W(2, a);
                w -= 0.5 * nu[a];
            }
            for (int b = 0; b < 3; ++b) w += n[b] * W(b, 3);
            p.clipVoxel[i] = v4(nu[0], nu[1], nu[2], w);
        }
    }
    const uint64_t bytes = 16 + 4 * nodes;
    if (mLight.handle() == VK_NULL_HANDLE || mLight.size() < bytes) {
        mLight = vk::Buffer(mCtx, vk::BufferDesc{bytes,
                                                 VK_BUFFER_USAGE_STORAGE_BUFFER_BIT |
                                                     VK_BUFFER_USAGE_TRANSFER_DST_BIT |
                                                     VK_BUFFER_USAGE_TRANSFER_SRC_BIT,
                                                 vk::MemoryUse::DeviceOnly, "light grid"});
        mLightKeyDrawn.clear();
    }
    // The texture: the grid's size when there is a grid; otherwise whatever is there (unlit and
    // iso variants never read it; an unlit frame between lit ones keeps the lit grid).
    const vk::Image3DDesc& id = mLightImage.desc();
    if (mLightImage.handle() == VK_NULL_HANDLE ||
        (grid &&
         (id.width != mLightDims[0] || id.height != mLightDims[1] || id.depth != mLightDims[2]))) {
        if (!grid) mLightDims = {1, 1, 1};
        vk::Image3DDesc desc;
        desc.width = mLightDims[0];
        desc.height = mLightDims[1];
        desc.depth = mLightDims[2];
        desc.format = VK_FORMAT_R16G16_UNORM;  // (T, occlusion) in [0, 1]; linear filtering
        desc.name = "light grid texture";
        mLightImage = vk::Image3D(mCtx, desc);
        mLightImageFresh = true;
        mLightKeyDrawn.clear();
    }
    if (mLightHeader.handle() == VK_NULL_HANDLE) {
        mLightHeader =
            vk::Buffer(mCtx, vk::BufferDesc{16, VK_BUFFER_USAGE_TRANSFER_DST_BIT,
                                            vk::MemoryUse::Readback, "light grid header"});
        std::memset(mLightHeader.mapped(), 0, 16);
        mLightHeader.flush();
    }
    mLightNodes = grid ? nodes : 0;  // 0: no grid pass
    // What the grid depends on: its parameters, the TF tables, the store and its pose.
    mLightKey.clear();
    if (r.lit()) {
        const char* b = reinterpret_cast<const char*>(&p.lightDir);
        const char* e = reinterpret_cast<const char*>(&p.clipVoxel[BRICKRAY_MAX_CLIP_PLANES]);
        mLightKey.assign(b, e);
        mLightKey += mTablesKeyUsed;
        mLightKey += fmt::format("|{}|{}", static_cast<const void*>(&store()), p.clipCount);
        const Mat4& W = mPager->worldFromVoxel();
        mLightKey.append(reinterpret_cast<const char*>(W.m.data()), sizeof(double) * 16);
    }
}

void Raycaster::setFrontOpacity(std::vector<float> alpha, std::vector<uint32_t> tiles) {
    mRes.setFrontOpacity(std::move(alpha));
    mFrontTiles = std::move(tiles);
}

uint32_t Raycaster::tileCount(const Camera& v) {
    return ((v.width + 7) / 8) * ((v.height + 7) / 8);
}

void Raycaster::setTiles(const std::vector<uint32_t>& list) {
    uint32_t* t = mTiles.as<uint32_t>();
    std::memcpy(t, list.data(), list.size() * 4);
    std::memset(t + mTileCount, 0, mTileCount * 4);  // no tile has missed anything yet
    mTiles.flush();
    mDispatchTiles = uint32_t(list.size());
}

void Raycaster::setAllTiles() { setTiles(allTiles(mTileCount)); }

std::vector<uint32_t> Raycaster::missedTiles(uint64_t frame) const {
    mTiles.invalidate();
    return tilesStamped(mTiles.as<uint32_t>() + mTileCount, mTileCount, uint32_t(frame));
}

void Raycaster::record(vk::Commands& cmd) const {
    if (mDispatchTiles == 0) return;
    if (mLightImageFresh) {
        cmd.imageToShaderRead(mLightImage, true);
        mLightImageFresh = false;
    }
    // The light grid first, unless the one drawn last is still what these settings make: it
    // met no missing brick (the header copied back after it says so) and its key is the same.
    bool gridPass = false;
    if (mLightPass) {
        mLightHeader.invalidate();
        const bool missed = mLightHeader.as<uint32_t>()[0] != 0;
        gridPass = missed || mLightKey != mLightKeyDrawn;
    }
    if (gridPass) {
        cmd.fillBuffer(mLight, 0, "light grid header", 0, 16);
        cmd.barrier();
        // 64 nodes per workgroup, rows of 1024 workgroups.
        const uint64_t groups = (mLightNodes + 63) / 64;
        const uint32_t x = uint32_t(std::min<uint64_t>(groups, 1024));
        cmd.dispatch(*mLightPass, x, uint32_t((groups + x - 1) / x), 1);
        cmd.barrier();
        cmd.imageToTransferDst(mLightImage);
        cmd.copyBufferToImage(mLight, 16, mLightImage, 0, 0, 0, mLightDims[0], mLightDims[1],
                              mLightDims[2]);
        cmd.imageToShaderRead(mLightImage, false);
        mLightKeyDrawn = mLightKey;
        ++mLightPasses;
    }
    mMeshes->record(cmd);
    cmd.dispatch(*mCurrent, mDispatchTiles, 1, 1);
    if (gridPass) {
        cmd.barrier();
        cmd.copyBuffer(mLight, mLightHeader, 16, "light grid header readback");
    }
}

RenderImage readRenderPixels(const vk::Buffer& pixels, uint32_t w, uint32_t h) {
    RenderImage img;
    img.width = w;
    img.height = h;
    pixels.invalidate();
    const float* o = pixels.as<float>();
    const size_t n = size_t(w) * h;
    img.rgba.resize(n * 4);
    img.aux.resize(n * 4);
    for (size_t i = 0; i < n; ++i) {
        std::memcpy(&img.rgba[i * 4], o + i * 8, 16);
        std::memcpy(&img.aux[i * 4], o + i * 8 + 4, 16);
    }
    return img;
}

RenderImage Raycaster::readOutput(uint32_t w, uint32_t h) {
    return readRenderPixels(mRes.output(), w, h);
}

RenderImage Raycaster::frame(const RenderSettings& settings, FrameStats* fsOut) {
    prepare(settings);
    const Camera& v = settings.camera;
    FrameStats fs = mPager->runFrame(frameRays(v), [&](vk::Commands& cmd) { record(cmd); });
    if (fsOut) *fsOut = fs;
    return readOutput(v.width, v.height);
}

Camera probeView(const Camera& v, uint32_t k) {
    Camera p = v;
    auto down = [k](uint32_t n) { return std::max(1u, (n + k - 1) / k); };
    p.width = down(v.width);
    p.height = down(v.height);
    if (v.fullWidth) {
        p.fullWidth = down(v.fullWidth);
        p.fullHeight = down(v.fullHeight);
        p.tileX = v.tileX / k;
        p.tileY = v.tileY / k;
    }
    // Pixels exactly k times larger, and the LOD bias k times smaller: the same levels.
    const double grow = double(k) * p.imageHeight() / v.imageHeight();
    if (v.orthoHalfHeight > 0)
        p.orthoHalfHeight = v.orthoHalfHeight * grow;
    else
        p.fovYDeg = 2 * std::atan(std::tan(v.fovYDeg * M_PI / 360) * grow) * 180 / M_PI;
    p.lodBias = v.lodBias / k;
    return p;
}

RenderImage Raycaster::render(const RenderSettings& settings, int maxFrames, RenderStats* stats) {
    auto t0 = std::chrono::steady_clock::now();
    double gpuTotal = 0;
    int probeFrames = 0;
    // Discovery: one ray per 8x8 pixels at the same levels asks for (nearly) every brick the
    // image needs for 1/64 of a frame; all of it is loaded and uploaded before the first full
    // frame. (Skipped when nothing is missing, e.g. a render after a render of the same view.)
    {
        RenderSettings probe = settings;
        probe.camera = probeView(settings.camera, 8);
        prepare(probe);
        FrameStats pf =
            mPager->runFrame(frameRays(probe.camera), [&](vk::Commands& cmd) { record(cmd); });
        gpuTotal += pf.gpuMs;
        ++probeFrames;
        logDebug("render: discovery frame {:.1f} ms, {} bricks asked for", pf.gpuMs, pf.requests);
        if (pf.requests > 0) mPager->uploadAllRequested();
    }
    prepare(settings);
    if (!mFrontTiles.empty() &&
        mRes.hasFront(uint64_t(settings.camera.width) * settings.camera.height))
        setTiles(mFrontTiles);
    const Camera& v = settings.camera;
    FrameStats last;
    // One full frame; then, with everything it asked for loaded and uploaded, only the tiles
    // whose rays met a missing brick are drawn again (the others are final).
    auto runOne = [&] {
        if (last.frame > 0) setTiles(missedTiles(last.frame));
        last = mPager->runFrame(frameRays(v), [&](vk::Commands& cmd) { record(cmd); });
        gpuTotal += last.gpuMs;
        logDebug("render: frame {} {:.1f} ms, {} bricks asked for, {} uploaded", last.frame,
                 last.gpuMs, last.requests, last.uploads);
        return last;
    };
    const int frames =
        probeFrames + mPager->runUntilConverged(runOne, std::max(1, maxFrames), true);
    RenderImage img = readOutput(v.width, v.height);
    if (stats) {
        RenderStats& s = *stats;
        s.variant = variantName(mResolved);
        s.frames = frames;
        s.converged = mPager->converged();
        s.saturated = mPager->saturated();
        s.totalMs = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                        .count();
        s.gpuMsTotal = gpuTotal;
        s.lastFrameGpuMs = last.gpuMs;
        s.lastFrameMs = last.frameMs;
        s.samples = img.samples();
        s.bricksUsed = mPager->slotsUsedLastFrame();
        s.bricksRequested.assign(size_t(store().meta().levelCount()), 0);
        for (const BrickKey& k : mPager->everRequested()) ++s.bricksRequested[k.level];
        s.pager = mPager->stats();
    }
    return img;
}

}  // namespace brickray
