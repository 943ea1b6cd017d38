// brickray bench error-time STORE: what each quality knob buys and costs. Sweeps the step, the
// LOD bias, the early-termination threshold, the interpolation, the classification and the GPU
// budget one at a time around a base setting; for each: median GPU frame time over repeats
// (after the view converged), error against the CPU double-precision reference at full
// resolution (RMSE, PSNR, SSIM, max abs), bricks and bytes read. Writes CSV, JSON and a PNG
// plot of error against time with the Pareto front marked.
#include <algorithm>
#include <fstream>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "core/bytes.h"
#include "core/log.h"
#include "ingest/file_io.h"
#include "render/raycaster.h"
#include "render/reference.h"
#include "tools/plot.h"
#include "tools/scene.h"

namespace brickray::cli {

namespace {

struct Knob {
    std::string knob, value;
    RenderSettings settings;
    uint64_t gpuBudget;
};

}  // namespace

Run addBenchErrorTime(CLI::App& bench) {
    struct Opts {
        std::string store, tf, out;
        CameraFlags camera;
        std::string mode = "dvr";
        BudgetFlags budgets;
        double referenceStep = 0.125;
        int repeats = 3;
        bool shade = false, shadows = false, ao = false;
    };
    auto o = std::make_shared<Opts>();
    CLI::App* app = bench.add_subcommand(
        "error-time", "error against run time of every quality knob (CSV, JSON, PNG plot)");
    app->add_option("store", o->store, "brick store")->required();
    app->add_option("--out", o->out, "output prefix: PREFIX.csv, PREFIX.json, PREFIX.png")
        ->required();
    addCameraFlags(*app, o->camera, "256x256");
    app->add_option("--mode", o->mode, "compositing mode")->capture_default_str();
    app->add_option("--tf", o->tf, "transfer function (default: the mode's)");
    app->add_flag("--shade", o->shade, "shaded");
    app->add_flag("--shadows", o->shadows,
                  "with shadows (dvr; adds the light grid's resolution as a knob)");
    app->add_flag("--ao", o->ao,
                  "with ambient occlusion (dvr; adds the light grid's resolution and the AO "
                  "directions as knobs; the reference takes 26 directions)");
    app->add_option("--repeats", o->repeats, "timed frames per setting (median)")
        ->capture_default_str();
    app->add_option("--reference-step", o->referenceStep,
                    "step (voxels) of the reference every setting is compared with")
        ->capture_default_str();
    addBudgetFlags(*app, o->budgets, " of the base setting");
    return [o, app]() -> int {
        if (o->repeats < 1) throw UsageError("--repeats: at least 1");
        if (!(o->referenceStep > 0)) throw UsageError("--reference-step: must be positive");
        auto store = Store::open(o->store);
        const StoreMeta& m = store->meta();
        RenderSettings base;
        base.mode = parseMode(o->mode);
        base.shade = o->shade;
        base.shadows = o->shadows;
        base.ao = o->ao;
        if ((o->shadows || o->ao) && base.mode != Mode::Dvr)
            throw UsageError("--shadows and --ao: --mode dvr only");
        if (!o->tf.empty()) base.tf = loadTransferFunction(o->tf, m);
        base.camera = cameraFrom(app, o->camera, m);
        base.camera.lodBias = 1;
        base.camera.stepVoxels = 0.5;
        (void)resolveSettings(base, m);
        const PagerOptions po = pagerOptions(o->budgets);

        // The truth: level 0, a fine step, no early termination, trilinear, post-classified.
        logInfo("reference (step {} voxels, level 0, no early termination)...", o->referenceStep);
        DenseVolume vol = DenseVolume::load(*store);
        RenderSettings truthSettings = base;
        truthSettings.camera.lodBias = 0;
        truthSettings.camera.stepVoxels = o->referenceStep;
        truthSettings.terminateOpacity = 1;
        truthSettings.aoDirections = 26;  // the finest angular quadrature (AO)
        const RenderImage truth = renderReference(*store, vol, truthSettings);

        std::vector<Knob> knobs;
        auto add = [&](const std::string& k, const std::string& v, RenderSettings s,
                       uint64_t budget) {
            knobs.push_back({k, v, std::move(s), budget});
        };
        for (double step : {0.125, 0.25, 0.5, 1.0, 2.0, 4.0}) {
            RenderSettings s = base;
            s.camera.stepVoxels = step;
            add("step", fmt::format("{}", step), s, po.gpuBudgetBytes);
        }
        for (double bias : {0.0, 0.5, 1.0, 2.0, 4.0, 8.0}) {
            RenderSettings s = base;
            s.camera.lodBias = bias;
            add("lod_bias", fmt::format("{}", bias), s, po.gpuBudgetBytes);
        }
        for (double ert : {0.8, 0.9, 0.95, 0.99, 1.0}) {
            RenderSettings s = base;
            s.terminateOpacity = ert;
            add("ert", fmt::format("{}", ert), s, po.gpuBudgetBytes);
        }
        for (bool nearest : {true, false}) {
            RenderSettings s = base;
            s.nearest = nearest;
            add("interp", nearest ? "nearest" : "linear", s, po.gpuBudgetBytes);
        }
        if (base.mode == Mode::Dvr)
            for (Classify c : {Classify::Pre, Classify::Post, Classify::PreIntegrated}) {
                RenderSettings s = base;
                s.classify = c;
                add("classify", classifyName(c), s, po.gpuBudgetBytes);
            }
        if (base.shadows || base.ao)
            for (uint32_t res : {24u, 48u, 96u, 128u, 192u}) {
                RenderSettings s = base;
                s.lightResolution = res;
                add("light_resolution", std::to_string(res), s, po.gpuBudgetBytes);
            }
        if (base.ao)
            for (uint32_t dirs : {6u, 14u, 26u}) {
                RenderSettings s = base;
                s.aoDirections = dirs;
                add("ao_directions", std::to_string(dirs), s, po.gpuBudgetBytes);
            }
        // Budgets relative to what the base view uses: 2x, 1x, 1/2, 1/4 of its bricks (below 1x
        // the pool saturates and coarser levels stand in).
        vk::Context ctx;
        uint64_t used = 0;
        {
            Raycaster rc(ctx, *store, po);
            RenderStats st;
            rc.render(base, 300, &st);
            for (uint64_t n : st.bricksUsed) used += n;
        }
        const uint64_t fixed = GpuPager::fixedBytes(*store, po), brick = m.brickBytes() + 4;
        for (double f : {2.0, 1.0, 0.5, 0.25}) {
            const uint64_t b = fixed + std::max<uint64_t>(uint64_t(double(used) * f), 16) * brick;
            add("gpu_budget", fmt::format("{}x", f), base, b);
        }

        struct Row {
            const Knob* k;
            std::string variant;
            double ms;
            ImageError e;
            double ssim;
            uint64_t bricks, bytes;
            int frames;
            bool converged, saturated, front = false;
        };
        std::vector<Row> rows;
        for (const Knob& k : knobs) {
            PagerOptions p = po;
            p.gpuBudgetBytes = k.gpuBudget;
            Raycaster rc(ctx, *store, p);
            RenderStats st;
            rc.render(k.settings, 300, &st);
            RenderImage img;
            const double med = medianFrameMs(
                o->repeats, [&](FrameStats* fst) { return rc.frame(k.settings, fst); }, img);
            const PagerStats ps = rc.pager().stats();
            Row r{&k,
                  st.variant,
                  med,
                  imageError(img, truth),
                  imageSsim(img, truth),
                  ps.host.loads,
                  ps.bytesRead,
                  st.frames,
                  st.converged,
                  st.saturated};
            logInfo("{:10s} {:>8s}: {:8.1f} ms  PSNR {:5.1f} dB  SSIM {:.4f}  {} bricks", k.knob,
                    k.value, r.ms, r.e.psnr, r.ssim, r.bricks);
            rows.push_back(r);
        }
        // Pareto front over (time, RMSE): nothing else is both faster and more accurate.
        for (auto& r : rows) {
            r.front = true;
            for (const auto& q : rows)
                if (&q != &r && q.ms <= r.ms && q.e.rmse <= r.e.rmse &&
                    (q.ms < r.ms || q.e.rmse < r.e.rmse)) {
                    r.front = false;
                    break;
                }
        }
        nlohmann::json out;
        out["store"] = o->store;
        out["device"] = ctx.deviceName();
        out["image"] = {base.camera.width, base.camera.height};
        out["mode"] = modeName(base.mode);
        out["repeats"] = o->repeats;
        out["reference"] = {{"step_voxels", o->referenceStep},
                            {"lod", 0},
                            {"early_termination", false},
                            {"interp", "linear"},
                            {"classify", "post"}};
        out["base"] = {
            {"step", 0.5},        {"lod_bias", 1},      {"ert", base.terminateOpacity},
            {"interp", "linear"}, {"classify", "post"}, {"gpu_budget_bytes", po.gpuBudgetBytes}};
        out["results"] = nlohmann::json::array();
        std::ofstream csv(o->out + ".csv");
        csv << "knob,value,variant,frame_ms_median,rmse,psnr_db,ssim,max_abs,bricks_read,"
               "bytes_read,frames,converged,saturated,pareto\n";
        std::vector<std::string> groups;
        std::vector<PlotPoint> pts;
        for (const auto& r : rows) {
            auto g = std::find(groups.begin(), groups.end(), r.k->knob);
            if (g == groups.end()) g = groups.insert(groups.end(), r.k->knob);
            pts.push_back({r.ms, r.e.psnr, int(g - groups.begin()), r.front});
            csv << fmt::format("{},{},{},{:.3f},{:.6g},{:.2f},{:.5f},{:.6g},{},{},{},{},{},{}\n",
                               r.k->knob, r.k->value, r.variant, r.ms, r.e.rmse, r.e.psnr, r.ssim,
                               r.e.maxAbs, r.bricks, r.bytes, r.frames, r.converged ? 1 : 0,
                               r.saturated ? 1 : 0, r.front ? 1 : 0);
            out["results"].push_back({{"knob", r.k->knob},
                                      {"value", r.k->value},
                                      {"variant", r.variant},
                                      {"frame_ms_median", r.ms},
                                      {"rmse", r.e.rmse},
                                      {"psnr_db", r.e.psnr},
                                      {"ssim", r.ssim},
                                      {"max_abs", r.e.maxAbs},
                                      {"bricks_read", r.bricks},
                                      {"bytes_read", r.bytes},
                                      {"frames", r.frames},
                                      {"converged", r.converged},
                                      {"saturated", r.saturated},
                                      {"pareto", r.front}});
        }
        if (!csv) throw IoError(fmt::format("'{}.csv': cannot write", o->out));
        csv.close();
        {
            std::ofstream j(o->out + ".json");
            j << out.dump(1) << "\n";
            if (!j) throw IoError(fmt::format("'{}.json': cannot write", o->out));
        }
        writeScatterPlot(o->out + ".png", pts, groups,
                         fmt::format("ERROR VS TIME  {} {}X{}", modeName(base.mode),
                                     base.camera.width, base.camera.height),
                         "GPU FRAME MS (LOG)", "PSNR DB", true);
        logInfo("wrote {0}.csv, {0}.json, {0}.png", o->out);
        return 0;
    };
}

}  // namespace brickray::cli
