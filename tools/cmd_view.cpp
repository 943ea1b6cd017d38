// brickray view STORE...: the streaming viewer (window, HUD, panel; see render/viewer.h), or a
// scripted session in the window or offscreen that writes per-frame statistics as JSON and
// screenshots. The scene options are render's (scene.cpp).
#include <algorithm>
#include <fstream>
#include <sstream>

#include "commands.h"
#include "core/log.h"
#include "ingest/store_reader.h"
#include "render/viewer.h"
#include "tools/scene.h"
#include "vk/window.h"

namespace brickray::cli {

Run addView(CLI::App& app) {
    struct Opts {
        SceneOptions scene;
        std::string script, frameStats;
        bool offscreen = false, noHud = false, series = false;
        uint32_t loaderDelayUs = 0;
        double movingLod = 2, movingStep = 2;
        int movingDivisor = 2;
        std::string layout = "3d", crosshair;
        bool noPlanes = false, noPipeline = false;
    };
    auto o = std::make_shared<Opts>();
    addSceneOptions(app, o->scene);
    o->scene.modeFixed = false;  // M cycles the modes: options of every mode may apply
    app.add_option("--script", o->script,
                   "scripted session (JSON: steps with eye/look_at/view, frames, hold, "
                   "screenshot, mode, tf, lod_bias, step, shade, hide, show, time, nudge, "
                   "register, layout, crosshair, click, scroll, window, planes)");
    app.add_option("--layout", o->layout,
                   "3d (the 3D view), quad (3D + axial, coronal, sagittal slices through one "
                   "crosshair) or slices (the three slices); V cycles them")
        ->capture_default_str();
    app.add_option("--crosshair", o->crosshair,
                   "X,Y,Z: the slices' crosshair point in world mm (default: the first volume's "
                   "centre)");
    app.add_flag("--no-planes", o->noPlanes,
                 "do not outline the slice planes in the 3D view (P toggles)");
    app.add_flag("--offscreen", o->offscreen, "run the script without a window");
    app.add_option("--frame-stats", o->frameStats,
                   "write per-frame statistics of a script as JSON ('-': stdout)");
    app.add_flag("--no-hud", o->noHud, "hide the HUD and panel");
    app.add_flag("--series", o->series,
                 "the stores are the time points of one series (e.g. OUT_t0.brk OUT_t1.brk ..., "
                 "from ingest --time all), shown one at a time: . and , step, the panel's slider "
                 "scrubs, a script step's \"time\" picks");
    app.add_option("--loader-delay-us", o->loaderDelayUs,
                   "artificial delay per brick read (a slow disk; tests and demos)");
    app.add_flag("--no-pipeline", o->noPipeline,
                 "present each frame before the next is submitted (default: the next frame is "
                 "drawn while the last is upscaled, annotated and presented)");
    app.add_option("--moving-resolution", o->movingDivisor,
                   "while the camera moves, render at 1/N of the resolution per axis "
                   "(upscaled; 1: full)")
        ->capture_default_str();
    app.add_option("--moving-lod", o->movingLod,
                   "LOD bias factor while the camera moves (on top of the reduced resolution)")
        ->capture_default_str();
    app.add_option("--moving-step", o->movingStep, "step factor while the camera moves")
        ->capture_default_str();
    return [o]() -> int {
        if (o->offscreen && o->script.empty())
            throw UsageError("--offscreen needs --script (there is nothing to interact with)");
        if (!(o->movingLod >= 1) || !(o->movingStep >= 1))
            throw UsageError("--moving-lod and --moving-step must be >= 1");
        if (o->movingDivisor < 1 || o->movingDivisor > 8)
            throw UsageError(
                fmt::format("--moving-resolution {}: 1 (full) to 8", o->movingDivisor));
        std::optional<ViewerScript> script;
        if (!o->script.empty()) {
            std::ifstream f(o->script);
            if (!f) throw UsageError(fmt::format("--script: cannot open '{}'", o->script));
            std::stringstream ss;
            ss << f.rdbuf();
            script = parseViewerScript(ss.str(), o->script);
        }
        // A series: the scene is built on the first time point; the others must match it.
        SceneOptions so = o->scene;
        std::vector<std::unique_ptr<Store>> later;
        if (o->series) {
            if (so.stores.size() < 2)
                throw UsageError("--series needs the stores of two or more time points");
            for (size_t i = 1; i < so.stores.size(); ++i)
                later.push_back(Store::open(so.stores[i]));
            so.stores.resize(1);
        }
        Scene sc = buildScene(so);
        if (o->series) {
            const StoreMeta& a = sc.stores[0]->meta();
            for (size_t i = 0; i < later.size(); ++i) {
                const StoreMeta& m = later[i]->meta();
                if (m.dims != a.dims || m.dtype != a.dtype || m.affine != a.affine)
                    throw UsageError(fmt::format(
                        "--series: '{}' is {}x{}x{} {} with another affine or size than the first "
                        "time point '{}' ({}x{}x{} {})",
                        o->scene.stores[i + 1], m.dims[0], m.dims[1], m.dims[2], dtypeName(m.dtype),
                        o->scene.stores[0], a.dims[0], a.dims[1], a.dims[2], dtypeName(a.dtype)));
            }
        }
        sc.pager.loaderDelayUs = o->loaderDelayUs;
        ViewerOptions vo;
        vo.annotations = sc.annotations;
        vo.annotationTf = sc.annotationTf;
        vo.hud = !o->noHud;
        if (o->series) {
            vo.series.push_back(sc.stores[0].get());
            for (const auto& s : later) vo.series.push_back(s.get());
        }
        try {
            vo.layout = parseViewerLayout(o->layout);
        } catch (const SettingError& e) {
            throw UsageError(fmt::format("--layout{}", e.detail()));
        }
        if (!o->crosshair.empty()) {
            const auto p = parseTriple(o->crosshair, "--crosshair");
            vo.crosshair = Vec3d{p[0], p[1], p[2]};
        }
        vo.showPlanes = !o->noPlanes;
        vo.movingLodFactor = o->movingLod;
        vo.movingDivisor = o->movingDivisor;
        vo.pipelined = !o->noPipeline;
        vo.movingStepFactor = o->movingStep;
        vk::ContextDesc cd;
        if (!o->offscreen) cd.instanceExtensions = vk::Window::instanceExtensions();
        vk::Context ctx(cd);
        std::unique_ptr<vk::Window> window;
        if (!o->offscreen)
            window = std::make_unique<vk::Window>(
                ctx, vk::Window::Desc{sc.fusion.base.camera.width, sc.fusion.base.camera.height,
                                      "brickray " + sc.paths[0]});
        Viewer viewer(ctx, sc.fusion, sc.pager, vo);
        if (!script) {
            viewer.run(*window);
            return 0;
        }
        std::vector<ViewerFrame> frames = viewer.runScript(*script, window.get());
        nlohmann::json out;
        out["device"] = ctx.deviceName();
        out["window"] = !o->offscreen;
        out["loader_delay_us"] = o->loaderDelayUs;
        std::vector<double> ms;
        uint64_t presented = 0;
        nlohmann::json list = nlohmann::json::array();
        for (const auto& f : frames) {
            list.push_back(f.toJson());
            ms.push_back(f.frameMs);
            presented += f.presented;
        }
        std::vector<double> sorted = ms;
        std::sort(sorted.begin(), sorted.end());
        out["summary"] = {{"frames", frames.size()},
                          {"presented", presented},
                          {"max_frame_ms", sorted.empty() ? 0 : sorted.back()},
                          {"median_frame_ms", sorted.empty() ? 0 : sorted[sorted.size() / 2]},
                          {"converged_at_end", !frames.empty() && frames.back().converged},
                          {"bytes_read", frames.empty() ? 0 : frames.back().bytesReadTotal}};
        out["frames"] = list;
        out["registrations"] = viewer.registrations();
        out["time_steps"] = viewer.timeSteps();
        logInfo("{} frames ({} presented), median {:.1f} ms, longest {:.1f} ms", frames.size(),
                presented, sorted.empty() ? 0.0 : sorted[sorted.size() / 2],
                sorted.empty() ? 0.0 : sorted.back());
        if (!o->frameStats.empty()) {
            writeStatsJson(o->frameStats, out);
        }
        return 0;
    };
}

}  // namespace brickray::cli
