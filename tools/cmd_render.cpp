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
#include "render/image_io.h"
#include "render/tiles.h"
#include "tools/distributed.h"
#include "tools/scene.h"
#include "tools/scene_render.h"

namespace brickray::cli {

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
        // EXR's Z channel is the depth of MIP's maximum (MinIP's minimum): march to it.
        if (endsWith(o->output, ".exr")) sc.fusion.base.exactExtremum = true;
        const RenderSettings s = sc.fusion.base;
        const ResolvedSettings resolved = sc.resolved;
        const StoreMeta meta0 = sc.stores[0]->meta();

        // The image must fit host memory; on the GPU it is drawn in tiles that fit the device.
        const uint64_t imageBytes = imageHostBytes(s.camera.width, s.camera.height);
        if (imageBytes > physicalMemoryBytes() / 2)
            throw UsageError(fmt::format(
                "--size {}x{}: the image needs {} of host memory, more than half of this "
                "machine's {}",
                s.camera.width, s.camera.height, formatBytes(double(imageBytes)),
                formatBytes(double(physicalMemoryBytes()))));
        nlohmann::json st;
        st["store"] = o->scene.stores.size() == 1 ? nlohmann::json(o->scene.stores[0])
                                                  : nlohmann::json(o->scene.stores);
        SceneRenderer renderer;
        RenderImage img;
#ifdef BRICKRAY_HAVE_MPI
        if (dist::active()) {
            // mpirun: every rank renders its region, rank 0 composites and writes.
            if (o->reference)
                throw UsageError("--reference renders on one process (not under mpirun)");
            ProgressReporter progress(logLevel() <= LogLevel::Info && dist::rank() == 0);
            img = dist::render(std::move(sc), renderer, o->maxFrames, progress, st);
            if (dist::rank() != 0) return 0;
        } else
#endif
        {
            ProgressReporter progress(logLevel() <= LogLevel::Info);
            img = renderer.render(std::move(sc), o->maxFrames, o->reference, progress, st);
        }
        if (imageIsEmpty(img))
            logWarn("'{}': the image shows nothing: {}", o->output,
                    emptyImageReason(resolved, meta0, img.samples()));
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
