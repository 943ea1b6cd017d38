#include "tools/scene_render.h"

#include <sys/stat.h>

#include <chrono>
#include <functional>
#include <set>

#include "core/log.h"
#include "render/fusion.h"
#include "render/fusion_reference.h"
#include "render/raycaster.h"
#include "render/reference.h"
#include "render/tiles.h"
#include "tools/commands.h"
#include "vk/context.h"

namespace brickray::cli {

namespace {

/// Adds one tile's render statistics to the image's: frames, times and samples summed,
/// converged only if every tile did; the rest (paging counters, budgets) is the last tile's.
template <typename Stats>
void addTileStats(Stats& total, const Stats& tile) {
    Stats sum = tile;
    sum.converged = (total.frames == 0 || total.converged) && tile.converged;
    sum.saturated = total.saturated || tile.saturated;
    sum.frames += total.frames;
    sum.totalMs += total.totalMs;
    sum.gpuMsTotal += total.gpuMsTotal;
    sum.samples += total.samples;
    total = std::move(sum);
}

/// A file's identity: device, inode, size and modification time (a store replaced at the same
/// path, e.g. ingested again with --force, is another store).
std::string fileIdentity(const std::string& path) {
    struct stat st {};
    if (::stat(path.c_str(), &st) != 0) return "";
    return fmt::format("{}:{}:{}:{}.{}", st.st_dev, st.st_ino, st.st_size, st.st_mtim.tv_sec,
                       st.st_mtim.tv_nsec);
}

/// What a renderer is built for: a scene with the same key can reuse it.
struct SceneKey {
    std::vector<std::string> paths, files;
    std::vector<LayerRole> roles;
    std::vector<Mat4> registrations;
    bool fused = false;
    uint64_t host = 0, gpu = 0;
    bool operator==(const SceneKey&) const = default;
};

SceneKey keyOf(const Scene& sc) {
    SceneKey k;
    k.paths = sc.paths;
    for (const std::string& p : sc.paths) k.files.push_back(fileIdentity(p));
    for (const FusionLayer& l : sc.fusion.layers) {
        k.roles.push_back(l.role);
        k.registrations.push_back(l.registration);
    }
    k.fused = sc.fused;
    k.host = sc.pager.hostBudgetBytes;
    k.gpu = sc.pager.gpuBudgetBytes;
    return k;
}

}  // namespace

struct SceneRenderer::Cached {
    SceneKey key;
    std::vector<std::unique_ptr<Store>> stores;
    std::unique_ptr<Raycaster> raycaster;
    std::unique_ptr<FusionRenderer> fusion;
};

SceneRenderer::SceneRenderer() = default;
SceneRenderer::~SceneRenderer() {
    // The renderers before their stores and the device.
    if (mCached) {
        mCached->raycaster.reset();
        mCached->fusion.reset();
    }
    mCached.reset();
}

std::string SceneRenderer::deviceName() const { return mCtx ? mCtx->deviceName() : ""; }

RenderImage SceneRenderer::render(Scene&& sc, int maxFrames, bool reference,
                                  ProgressReporter& progress, nlohmann::json& st) {
    const RenderSettings& s = sc.fusion.base;
    const FusionSettings& fs = sc.fusion;
    const std::vector<FusionLayer>& layers = fs.layers;
    const bool fused = sc.fused;
    st["mode"] = modeName(s.mode);
    st["image"] = {s.camera.width, s.camera.height};
    RenderImage img;
    if (reference) {
        // Level 0 of every store drawn (hidden layers are not read), then the CPU render.
        auto t1 = std::chrono::steady_clock::now();
        std::vector<std::unique_ptr<DenseVolume>> vols(sc.stores.size());
        std::vector<const DenseVolume*> ptrs(sc.stores.size(), nullptr);
        for (size_t i = 0; i < sc.stores.size(); ++i)
            if (fused ? layers[i].visible : i == 0) {
                vols[i] = std::make_unique<DenseVolume>(DenseVolume::load(*sc.stores[i]));
                ptrs[i] = vols[i].get();
            }
        auto t2 = std::chrono::steady_clock::now();
        img = fused ? renderFusionReference(fs, ptrs) : renderReference(*sc.stores[0], *ptrs[0], s);
        auto t3 = std::chrono::steady_clock::now();
        st["renderer"] = "reference";
        st["variant"] =
            fused ? FusionRenderer::variantName(fs) : Raycaster::variantName(sc.resolved);
        st["load_ms"] = std::chrono::duration<double, std::milli>(t2 - t1).count();
        st["render_ms"] = std::chrono::duration<double, std::milli>(t3 - t2).count();
        drawAnnotations(img, s.camera, sc.annotations, sc.annotationTf);
        return img;
    }

    if (!mCtx) {
        vk::ContextDesc desc;
        desc.deviceRank = mDeviceRank;
        mCtx = std::make_unique<vk::Context>(desc);
    }
    vk::Context& ctx = *mCtx;
    const SceneKey key = keyOf(sc);
    FusionSettings settings = fs;
    if (mCached && mCached->key == key) {
        // The same stores: the scene's fresh handles give way to the ones the renderer pages.
        for (size_t i = 0; i < settings.layers.size(); ++i)
            settings.layers[i].store = mCached->stores[i].get();
    } else {
        mCached.reset();
        auto c = std::make_unique<Cached>();
        c->key = key;
        c->stores = std::move(sc.stores);
        if (fused)
            c->fusion = std::make_unique<FusionRenderer>(ctx, settings.layers, sc.pager);
        else
            c->raycaster = std::make_unique<Raycaster>(ctx, *c->stores[0], sc.pager);
        mCached = std::move(c);
    }
    const uint32_t edge = maxTileEdge(ctx.properties().limits.maxStorageBufferRange);
    // The statistics every GPU render reports (single or fused).
    auto gpuStats = [&](const auto& rs) {
        st["renderer"] = "gpu";
        st["device"] = ctx.deviceName();
        st["variant"] = rs.variant;
        st["frames"] = rs.frames;
        st["converged"] = rs.converged;
        st["saturated"] = rs.saturated;
        st["render_ms"] = rs.totalMs;
        st["gpu_ms_total"] = rs.gpuMsTotal;
        st["last_frame_gpu_ms"] = rs.lastFrameGpuMs;
        st["samples_last_frame"] = rs.samples;
        if (!rs.converged)
            logWarn("{} frames without completing every wanted brick{}", rs.frames,
                    rs.saturated ? " (GPU pool saturated: raise --gpu-budget)" : "");
    };
    if (fused) {
        FusionRenderer& fr = *mCached->fusion;
        FusionStats rs;
        FusionSettings tileSettings = settings;
        img = renderInTiles(s.camera, edge, progress, [&](const Camera& t) {
            tileSettings.base.camera = t;
            FusionStats ts;
            RenderImage ti = fr.render(tileSettings, maxFrames, &ts);
            addTileStats(rs, ts);
            return ti;
        });
        gpuStats(rs);
        if (rs.tiles) {
            st["tiles"] = rs.tiles;
            st["last_frame_tiles"] = rs.lastFrameTiles;
        }
        st["gpu_bytes"] = rs.gpuBytes;
        st["gpu_budget_bytes"] = rs.gpuBudgetBytes;
        st["host_peak_bytes_sum"] = rs.hostBytes;
        st["host_budget_bytes"] = rs.hostBudgetBytes;
        nlohmann::json ls = nlohmann::json::array();
        for (size_t i = 0; i < layers.size(); ++i)
            ls.push_back({{"name", layers[i].name},
                          {"role", layerRoleName(layers[i].role)},
                          {"visible", layers[i].visible},
                          {"overlay", layers[i].overlay ? modeName(*layers[i].overlay) : ""},
                          {"paging", pagerStatsJson(rs.layers[i])}});
        st["layers"] = ls;
    } else {
        Raycaster& rc = *mCached->raycaster;
        RenderStats rs;
        RenderSettings tileSettings = s;
        img = renderInTiles(s.camera, edge, progress, [&](const Camera& t) {
            tileSettings.camera = t;
            RenderStats ts;
            RenderImage ti = rc.render(tileSettings, maxFrames, &ts);
            addTileStats(rs, ts);
            return ti;
        });
        gpuStats(rs);
        st["last_frame_ms"] = rs.lastFrameMs;
        st["bricks_used_last_frame_per_level"] = rs.bricksUsed;
        st["bricks_requested_per_level"] = rs.bricksRequested;
        st["paging"] = pagerStatsJson(rs.pager);
    }
    drawAnnotations(img, s.camera, sc.annotations, sc.annotationTf);
    return img;
}

RenderImage SceneRenderer::renderBehind(const FusionSettings& fs, const std::vector<float>& front,
                                        int maxFrames, ProgressReporter& progress) {
    if (!mCached || (!mCached->raycaster && !mCached->fusion))
        throw Error("renderBehind: no render before");
    const RenderSettings& s = fs.base;
    const uint32_t edge = maxTileEdge(mCtx->properties().limits.maxStorageBufferRange);
    const uint32_t W = s.camera.width;
    FusionSettings tileSettings = fs;
    for (size_t i = 0; i < tileSettings.layers.size() && i < mCached->stores.size(); ++i)
        tileSettings.layers[i].store = mCached->stores[i].get();
    RenderImage img = renderInTiles(s.camera, edge, progress, [&](const Camera& t) {
        // This tile's part of the front opacities, and its 8x8 blocks that hold any.
        std::vector<float> a(size_t(t.width) * t.height, 0.f);
        std::set<uint32_t> blocks;
        const uint32_t blocksX = (t.width + 7) / 8;
        for (uint32_t y = 0; y < t.height; ++y)
            for (uint32_t x = 0; x < t.width; ++x) {
                const float f = front[size_t(t.tileY + y) * W + t.tileX + x];
                if (f < 0) continue;
                a[size_t(y) * t.width + x] = f;
                blocks.insert((y / 8) * blocksX + x / 8);
            }
        RenderImage ti;
        ti.width = t.width;
        ti.height = t.height;
        if (blocks.empty()) {
            ti.rgba.assign(a.size() * 4, 0.f);
            ti.aux.assign(a.size() * 4, 0.f);
            return ti;
        }
        tileSettings.base.camera = t;
        // The front applies to this render only, however it ends (the fused pass draws every
        // pixel of the tile; the raycaster the blocks that hold a front).
        auto setFront = [&](std::vector<float> f, std::vector<uint32_t> tiles) {
            if (mCached->fusion)
                mCached->fusion->setFrontOpacity(std::move(f));
            else
                mCached->raycaster->setFrontOpacity(std::move(f), std::move(tiles));
        };
        struct Clear {
            std::function<void()> f;
            ~Clear() { f(); }
        } clear{[&] { setFront({}, {}); }};
        setFront(std::move(a), std::vector<uint32_t>(blocks.begin(), blocks.end()));
        return mCached->fusion ? mCached->fusion->render(tileSettings, maxFrames)
                               : mCached->raycaster->render(tileSettings.base, maxFrames);
    });
    return img;
}

}  // namespace brickray::cli
