// brickray render STORE... -o image.png: the octree raycaster (or, with --reference, the CPU
// double-precision reference) in any compositing mode, with transfer functions, shading,
// clipping and a camera in world millimetres; several stores are fused (intermixed per sample,
// label volumes and masks, overlays). --stats writes the time breakdown, bricks per level and
// the pipeline variant as JSON. The scene options live in scene.cpp (shared with `view`).
#include <chrono>

#include "commands.h"
#include "core/bytes.h"
#include "core/log.h"
#include "ingest/file_io.h"
#include "render/diagnostics.h"
#include "render/fusion.h"
#include "render/fusion_reference.h"
#include "render/image_io.h"
#include "render/raycaster.h"
#include "render/reference.h"
#include "render/tiles.h"
#include "tools/scene.h"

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

}  // namespace

Run addRender(CLI::App& app) {
    struct Opts {
        SceneOptions scene;
        std::string output, stats;
        bool reference = false;
        int bits = 8, maxFrames = 200;
    };
    auto o = std::make_shared<Opts>();
    addSceneOptions(app, o->scene);
    app.add_option("-o,--output", o->output, "output image (.png or .exr)")->required();
    app.add_option("--bits", o->bits, "PNG bits per channel (8 or 16)")->capture_default_str();
    app.add_option("--stats", o->stats, "write timing and paging statistics as JSON ('-': stdout)");
    app.add_flag("--reference", o->reference,
                 "CPU double-precision reference renderer (level 0, no paging)");
    app.add_option("--max-frames", o->maxFrames, "progressive frames at most")
        ->capture_default_str();
    return [o, &app]() -> int {
        auto t0 = std::chrono::steady_clock::now();
        if (!endsWith(o->output, ".png") && !endsWith(o->output, ".exr"))
            throw UsageError(fmt::format("'{}': output must be .png or .exr", o->output));
        if (o->bits != 8 && o->bits != 16) throw UsageError("--bits: 8 or 16");
        if (o->maxFrames < 1) throw UsageError("--max-frames must be at least 1");
        // (GPU knobs stay allowed with --reference: "the same scene on the CPU" is the use.)
        refuseUnless(app, "--bits", endsWith(o->output, ".png"), "to EXR output (always float)");
        Scene sc = buildScene(o->scene);
        const Store* store = sc.stores[0].get();
        const RenderSettings& s = sc.fusion.base;
        const ResolvedSettings& resolved = sc.resolved;
        const FusionSettings& fs = sc.fusion;
        const std::vector<FusionLayer>& layers = fs.layers;
        const bool fused = sc.fused;
        const auto& stores = sc.stores;

        // The image must fit host memory; on the GPU it is drawn in tiles that fit the device.
        const uint64_t imageBytes = imageHostBytes(s.camera.width, s.camera.height);
        if (imageBytes > physicalMemoryBytes() / 2)
            throw UsageError(fmt::format(
                "--size {}x{}: the image needs {} of host memory, more than half of this "
                "machine's {}",
                s.camera.width, s.camera.height, formatBytes(double(imageBytes)),
                formatBytes(double(physicalMemoryBytes()))));
        ProgressReporter progress(logLevel() <= LogLevel::Info);
        auto tileEdge = [](const vk::Context& ctx) {
            return maxTileEdge(ctx.properties().limits.maxStorageBufferRange);
        };
        RenderImage img;
        nlohmann::json st;
        st["store"] = o->scene.stores.size() == 1 ? nlohmann::json(o->scene.stores[0])
                                                  : nlohmann::json(o->scene.stores);
        st["mode"] = modeName(s.mode);
        // The statistics every GPU render reports (single or fused).
        auto gpuStats = [&](const vk::Context& ctx, const auto& rs) {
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
        st["image"] = {s.camera.width, s.camera.height};
        if (o->reference) {
            // Level 0 of every store drawn (hidden layers are not read), then the CPU render.
            auto t1 = std::chrono::steady_clock::now();
            std::vector<std::unique_ptr<DenseVolume>> vols(stores.size());
            std::vector<const DenseVolume*> ptrs(stores.size(), nullptr);
            for (size_t i = 0; i < stores.size(); ++i)
                if (fused ? layers[i].visible : i == 0) {
                    vols[i] = std::make_unique<DenseVolume>(DenseVolume::load(*stores[i]));
                    ptrs[i] = vols[i].get();
                }
            auto t2 = std::chrono::steady_clock::now();
            img = fused ? renderFusionReference(fs, ptrs) : renderReference(*store, *ptrs[0], s);
            auto t3 = std::chrono::steady_clock::now();
            st["renderer"] = "reference";
            st["variant"] =
                fused ? FusionRenderer::variantName(fs) : Raycaster::variantName(resolved);
            st["load_ms"] = std::chrono::duration<double, std::milli>(t2 - t1).count();
            st["render_ms"] = std::chrono::duration<double, std::milli>(t3 - t2).count();
        } else if (fused) {
            vk::Context ctx;
            FusionRenderer fr(ctx, layers, sc.pager);
            FusionStats rs;
            FusionSettings tileSettings = fs;
            img = renderInTiles(s.camera, tileEdge(ctx), progress, [&](const Camera& t) {
                tileSettings.base.camera = t;
                FusionStats ts;
                RenderImage ti = fr.render(tileSettings, o->maxFrames, &ts);
                addTileStats(rs, ts);
                return ti;
            });
            gpuStats(ctx, rs);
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
            vk::Context ctx;
            Raycaster rc(ctx, *store, sc.pager);
            RenderStats rs;
            RenderSettings tileSettings = s;
            img = renderInTiles(s.camera, tileEdge(ctx), progress, [&](const Camera& t) {
                tileSettings.camera = t;
                RenderStats ts;
                RenderImage ti = rc.render(tileSettings, o->maxFrames, &ts);
                addTileStats(rs, ts);
                return ti;
            });
            gpuStats(ctx, rs);
            st["last_frame_ms"] = rs.lastFrameMs;
            st["bricks_used_last_frame_per_level"] = rs.bricksUsed;
            st["bricks_requested_per_level"] = rs.bricksRequested;
            st["paging"] = pagerStatsJson(rs.pager);
        }
        if (imageIsEmpty(img))
            logWarn("'{}': the image shows nothing: {}", o->output,
                    emptyImageReason(resolved, store->meta(), img.samples()));
        auto tw = std::chrono::steady_clock::now();
        writeImage(o->output, img, o->bits,
                   s.mode == Mode::Depth ? ImageKind::Depth : ImageKind::Colour);
        auto te = std::chrono::steady_clock::now();
        st["write_ms"] = std::chrono::duration<double, std::milli>(te - tw).count();
        st["total_ms"] = std::chrono::duration<double, std::milli>(te - t0).count();
        logInfo("{}: {} {}x{} ({}) in {:.0f} ms", o->output, modeName(s.mode), img.width,
                img.height, st["variant"].get<std::string>(), st["total_ms"].get<double>());
        if (!o->stats.empty()) {
            writeStatsJson(o->stats, st);
        }
        return 0;
    };
}

}  // namespace brickray::cli
