// brickray bench render STORE: frame time and samples/s per compositing mode of the octree
// raycaster, against a dense single-3D-texture raycast of the same data, same shader code and
// settings, in the same run (the baseline lives only here), and the error of each against
// the CPU reference. Prints JSON (stdout). Medians over --repeats frames.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <nlohmann/json.hpp>
#include <sstream>

#include "commands.h"
#include "core/bytes.h"
#include "core/log.h"
#include "ingest/file_io.h"
#include "render/raycaster.h"
#include "render/reference.h"
#include "shaders/bare_fetch.spv.h"
#include "shaders/include/render_layout.h"
#include "shaders/raycast_dense_baseline.spv.h"
#include "tools/scene.h"
#include "vk/vk_error.h"

namespace brickray::cli {

namespace {

nlohmann::json errorJson(const ImageError& e) {
    return {{"max_abs", e.maxAbs}, {"rmse", e.rmse}, {"psnr_db", e.psnr}};
}

/// The whole level 0 in one 3D texture, with the pass that raycasts it.
struct DenseBaseline {
    vk::Image3D texture;
    vk::Buffer frameParams, dummy, dummyNodes;
    std::unique_ptr<vk::Commands> cmd;

    DenseBaseline(vk::Context& ctx, const Store& store) {
        const StoreMeta& m = store.meta();
        const uint32_t limit = ctx.properties().limits.maxImageDimension3D;
        for (int a = 0; a < 3; ++a)
            if (uint32_t(m.dims[a]) > limit)
                throw Error(
                    fmt::format("dense baseline: {} voxels exceed the device's 3D "
                                "texture limit {}",
                                m.dims[a], limit));
        const uint64_t n = uint64_t(m.dims[0]) * m.dims[1] * m.dims[2];
        const uint64_t bytes = n * dtypeBytes(m.dtype);
        vk::Buffer staging(ctx, vk::BufferDesc{bytes, VK_BUFFER_USAGE_TRANSFER_SRC_BIT,
                                               vk::MemoryUse::Upload, "dense staging"});
        store.readRegion(0, Box3{{0, 0, 0}, m.dims}, staging.mapped());
        toTexels(m.dtype, staging.mapped(), staging.mapped(), n);
        staging.flush();
        texture = vk::Image3D(ctx, {uint32_t(m.dims[0]), uint32_t(m.dims[1]), uint32_t(m.dims[2]),
                                    texelFormat(m.dtype),
                                    VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT,
                                    VK_FILTER_LINEAR, "dense volume"});
        cmd = std::make_unique<vk::Commands>(ctx);
        cmd->begin();
        cmd->imageToTransferDst(texture);
        cmd->copyBufferToImage(staging, 0, texture, 0, 0, 0, uint32_t(m.dims[0]),
                               uint32_t(m.dims[1]), uint32_t(m.dims[2]));
        cmd->imageToShaderRead(texture, false);
        cmd->submitAndWait();
        const VkBufferUsageFlags storage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT;
        frameParams = vk::Buffer(ctx, vk::BufferDesc{sizeof(gpu::FrameParams), storage,
                                                     vk::MemoryUse::Upload, "dense params"});
        dummy = vk::Buffer(
            ctx, vk::BufferDesc{256, storage, vk::MemoryUse::DeviceOnly, "dense unused buffers"});
        dummyNodes =
            vk::Buffer(ctx, vk::BufferDesc{256, storage, vk::MemoryUse::DeviceOnly,
                                           "dense unused nodes", VK_FORMAT_R32G32B32A32_UINT});
    }
};

/// Median GPU ms of `repeats` runs of a recorded pass (after one warm-up run).
double medianPassMs(vk::Commands& cmd, int repeats, const std::function<void()>& record) {
    std::vector<double> ms;
    for (int i = 0; i < repeats + 1; ++i) {
        cmd.begin();
        record();
        cmd.barrier();
        double t = 0;
        for (const auto& [name, v] : cmd.submitAndWait()) t += v;
        if (i > 0) ms.push_back(t);  // the first run warms the pipeline
    }
    return median(ms);
}

/// The bare-fetch ceiling: the same rays and level-0 lattice through the dense texture, only
/// fetching. Returns {median ms, samples}.
std::pair<double, uint64_t> bareFetch(vk::Context& ctx, DenseBaseline& dense,
                                      const gpu::FrameParams& fp, int repeats) {
    vk::ComputePipeline pipe(ctx, vk::ComputePipelineDesc{"bare fetch",
                                                          kBareFetchSpv,
                                                          sizeof(kBareFetchSpv),
                                                          {vk::BindingType::StorageBuffer,
                                                           vk::BindingType::StorageBuffer,
                                                           vk::BindingType::SampledImage},
                                                          0,
                                                          {}});
    vk::Buffer params(ctx, vk::BufferDesc{sizeof fp, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
                                          vk::MemoryUse::Upload, "bare fetch params"});
    std::memcpy(params.mapped(), &fp, sizeof fp);
    params.flush();
    const uint64_t pixels = uint64_t(fp.width) * fp.height;
    vk::Buffer out(ctx, vk::BufferDesc{pixels * 8, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
                                       vk::MemoryUse::Readback, "bare fetch output"});
    pipe.bindBuffer(0, params);
    pipe.bindBuffer(1, out);
    pipe.bindImage(2, dense.texture);
    const double ms = medianPassMs(*dense.cmd, repeats, [&] {
        dense.cmd->dispatch(pipe, (fp.width + 7) / 8, (fp.height + 7) / 8, 1);
    });
    out.invalidate();
    uint64_t samples = 0;
    for (uint64_t i = 0; i < pixels; ++i) samples += uint64_t(out.as<float>()[2 * i + 1]);
    return {ms, samples};
}

}  // namespace

Run addBenchRender(CLI::App& bench) {
    struct Opts {
        std::string store, modes = "dvr,mip,minip,average,drr,iso,cvp,mida,mip-dvr,depth";
        std::string tf, steps = "0.5";
        CameraFlags camera;
        BudgetFlags budgets;
        int repeats = 5;
        bool shade = false, reference = true, ab = false, lighting = false;
        uint32_t experiment = 1;
    };
    auto o = std::make_shared<Opts>();
    CLI::App* app = bench.add_subcommand(
        "render", "frame time per mode: octree vs a dense single-texture baseline (JSON)");
    app->add_option("store", o->store, "brick store")->required();
    addCameraFlags(*app, o->camera, "512x512");
    app->add_option("--modes", o->modes, "comma-separated modes")->capture_default_str();
    app->add_option("--tf", o->tf, "transfer function (default mri)");
    app->add_option("--steps", o->steps, "comma-separated steps (voxels) to measure")
        ->capture_default_str();
    app->add_option("--repeats", o->repeats, "timed frames per setting (median)")
        ->capture_default_str();
    app->add_flag("--shade", o->shade, "shaded DVR, iso, MIDA and MIP-DVR");
    app->add_flag("--lighting", o->lighting,
                  "DVR: also time --shadows, --ao and both against the unlit frame (frames "
                  "alternated), with the light grid kept and rebuilt every frame");
    app->add_flag("!--no-reference", o->reference, "skip the CPU reference (and the errors)");
    app->add_flag("--ab", o->ab,
                  "development: also time the shader path under evaluation against the "
                  "current one, frames alternated in this run (octree_lod.ab)");
    app->add_option("--experiment", o->experiment, "development: the path --ab evaluates")
        ->capture_default_str();
    addBudgetFlags(*app, o->budgets);
    return [o, app]() -> int {
        if (o->repeats < 1) throw UsageError("--repeats: at least 1");
        auto store = Store::open(o->store);
        const StoreMeta& m = store->meta();
        const Camera camera = cameraFrom(app, o->camera, m);
        std::vector<Mode> modes;
        {
            std::stringstream ss(o->modes);
            for (std::string t; std::getline(ss, t, ',');) modes.push_back(parseMode(t));
        }
        std::vector<double> steps;
        {
            std::stringstream ss(o->steps);
            for (std::string t; std::getline(ss, t, ',');) steps.push_back(std::stod(t));
        }
        const PagerOptions po = pagerOptions(o->budgets);
        vk::Context ctx;
        Raycaster rc(ctx, *store, po);
        DenseBaseline dense(ctx, *store);
        std::unique_ptr<DenseVolume> vol;
        if (o->reference) vol = std::make_unique<DenseVolume>(DenseVolume::load(*store));
        nlohmann::json out;
        out["store"] = o->store;
        out["device"] = ctx.deviceName();
        out["image"] = {camera.width, camera.height};
        out["repeats"] = o->repeats;
        out["results"] = nlohmann::json::array();
        out["ceiling"] = nlohmann::json::array();
        for (double step : steps)
            for (Mode mode : modes) {
                RenderSettings s;
                s.mode = mode;
                s.shade = o->shade;
                if (!o->tf.empty()) s.tf = loadTransferFunction(o->tf, m);
                s.camera = camera;
                s.camera.stepVoxels = step;
                // The bare-fetch ceiling of this camera and step (once per step).
                double ceilingRate = 0, ceilingMs = 0;
                {
                    gpu::FrameParams fp = rc.pager().frameParams(frameRays(s.camera));
                    auto [ms, samples] = bareFetch(ctx, dense, fp, o->repeats);
                    ceilingRate = samples / std::max(ms, 1e-9) * 1e3;
                    ceilingMs = ms;
                    if (mode == modes.front())
                        out["ceiling"].push_back({{"step", step},
                                                  {"frame_ms_median", ms},
                                                  {"samples", samples},
                                                  {"samples_per_second", ceilingRate}});
                }
                // One-shot render from a cold pager: frames, their GPU time summed, wall time.
                nlohmann::json oneShot;
                {
                    Raycaster cold(ctx, *store, po);
                    RenderStats st;
                    cold.render(s, 300, &st);
                    oneShot = {{"frames", st.frames},
                               {"gpu_ms_total", st.gpuMsTotal},
                               {"render_ms", st.totalMs},
                               {"converged", st.converged}};
                }
                std::unique_ptr<RenderImage> ref;
                if (vol) {
                    RenderSettings r = s;
                    r.camera.lodBias = 0;
                    ref = std::make_unique<RenderImage>(renderReference(*store, *vol, r));
                }
                nlohmann::json row;
                row["mode"] = modeName(mode);
                row["step"] = step;
                row["one_shot"] = oneShot;
                for (double bias : {0.0, 1.0}) {
                    s.camera.lodBias = bias;
                    RenderStats st;
                    rc.render(s, 300, &st);
                    RenderImage img;
                    const double med = medianFrameMs(
                        o->repeats, [&](FrameStats* fst) { return rc.frame(s, fst); }, img);
                    const uint64_t samples = img.samples();
                    nlohmann::json r = {{"frame_ms_median", med},
                                        {"samples", samples},
                                        {"samples_per_second", samples / std::max(med, 1e-9) * 1e3},
                                        {"variant", st.variant},
                                        {"converged", st.converged},
                                        {"bricks_used_per_level", st.bricksUsed}};
                    if (ref) r["error_vs_reference"] = errorJson(imageError(img, *ref));
                    r["samples_per_second_over_ceiling"] =
                        samples / std::max(med, 1e-9) * 1e3 / std::max(ceilingRate, 1e-9);
                    r["frame_ms_over_ceiling_ms"] = med / std::max(ceilingMs, 1e-9);
                    // (MIP-like modes test no cells: nothing to compare.)
                    if (bias > 0 && (mode == Mode::Dvr || mode == Mode::Drr)) {
                        // The same frame without in-brick cell skipping: its cost, and that
                        // skipping changes no pixel beyond filtering roundings.
                        RenderSettings off = s;
                        off.skipCells = false;
                        RenderImage all;
                        rc.render(off, 300, &st);
                        const double msOff = medianFrameMs(
                            o->repeats, [&](FrameStats* fst) { return rc.frame(off, fst); }, all);
                        r["no_cell_skip"] = {{"frame_ms_median", msOff},
                                             {"samples", all.samples()},
                                             {"skip_vs_no_skip", errorJson(imageError(img, all))}};
                    }
                    if (bias > 0 && mode == Mode::Dvr && o->lighting) {
                        // Lit frames against the unlit one, alternated so all see the same
                        // host load: with the light grid kept (a still view) and rebuilt each
                        // frame (a moving light or camera).
                        struct Lit {
                            const char* name;
                            bool shadows, ao;
                        };
                        nlohmann::json lj;
                        for (const Lit& x : {Lit{"shadows", true, false}, Lit{"ao", false, true},
                                             Lit{"shadows_ao", true, true}}) {
                            RenderSettings l = s;
                            l.shadows = x.shadows;
                            l.ao = x.ao;
                            rc.render(l, 300, &st);
                            std::vector<double> plain, kept, rebuilt;
                            for (int i = 0; i < o->repeats; ++i) {
                                FrameStats fs;
                                rc.frame(s, &fs);
                                plain.push_back(fs.gpuMs);
                                rc.frame(l, &fs);
                                kept.push_back(fs.gpuMs);
                                rc.invalidateLightGrid();
                                rc.frame(l, &fs);
                                rebuilt.push_back(fs.gpuMs);
                            }
                            const double p0 = median(plain);
                            lj[x.name] = {
                                {"unlit_ms", p0},
                                {"grid_kept_ms", median(kept)},
                                {"grid_rebuilt_ms", median(rebuilt)},
                                {"kept_over_unlit", median(kept) / std::max(p0, 1e-9)},
                                {"rebuilt_over_unlit", median(rebuilt) / std::max(p0, 1e-9)}};
                        }
                        r["lighting"] = lj;
                    }
                    if (bias > 0 && o->ab) {
                        // Alternate frames so both paths see the same host load.
                        RenderSettings b = s;
                        b.experiment = o->experiment;
                        std::vector<double> msA, msB;
                        RenderImage imgB;
                        rc.render(b, 300, &st);
                        for (int i = 0; i < o->repeats; ++i)
                            for (RenderSettings* x : {&s, &b}) {
                                FrameStats fs;
                                RenderImage im = rc.frame(*x, &fs);
                                (x == &s ? msA : msB).push_back(fs.gpuMs);
                                if (x == &b) imgB = std::move(im);
                            }
                        const double a = median(msA), bm = median(msB);
                        r["ab"] = {{"current_ms", a},
                                   {"experiment_ms", bm},
                                   {"experiment_over_current", bm / std::max(a, 1e-9)},
                                   {"experiment_samples", imgB.samples()},
                                   {"experiment_vs_current", errorJson(imageError(imgB, img))}};
                    }
                    row[bias == 0 ? "octree_level0" : "octree_lod"] = r;
                }
                // The dense baseline: the same shader with direct sampling of one texture. It
                // declares the raycaster's bindings 0-11 (11: bindShared binds the region
                // renders' front opacity there, unused by the baseline; a write past the
                // layout's last binding corrupted lavapipe's heap: an abort at exit).
                s.camera.lodBias = 0;
                rc.prepare(s);
                std::vector<vk::BindingType> types = Raycaster::bindingTypes();
                types.resize(12);
                vk::ComputePipeline pipe(
                    ctx, vk::ComputePipelineDesc{"dense baseline", kRaycastDenseBaselineSpv,
                                                 sizeof(kRaycastDenseBaselineSpv), types, 0,
                                                 Raycaster::specialization(rc.resolved())});
                gpu::FrameParams fp = rc.pager().frameParams(frameRays(s.camera));
                std::memcpy(dense.frameParams.mapped(), &fp, sizeof fp);
                dense.frameParams.flush();
                pipe.bindBuffer(0, dense.frameParams);
                pipe.bindTexels(1, dense.dummyNodes);  // (the nodes: unused)
                for (uint32_t b = 2; b <= 4; ++b) pipe.bindBuffer(b, dense.dummy);
                pipe.bindImage(6, dense.texture);
                rc.bindShared(pipe);
                const double med = medianPassMs(*dense.cmd, o->repeats, [&] {
                    dense.cmd->dispatch(pipe, Raycaster::tileCount(s.camera), 1, 1);  // all tiles
                });
                RenderImage img = rc.readOutput(s.camera.width, s.camera.height);
                const uint64_t samples = img.samples();
                nlohmann::json d = {{"frame_ms_median", med},
                                    {"samples", samples},
                                    {"samples_per_second", samples / std::max(med, 1e-9) * 1e3}};
                if (ref) d["error_vs_reference"] = errorJson(imageError(img, *ref));
                row["dense_baseline"] = d;
                row["octree_over_dense_time"] =
                    row["octree_level0"]["frame_ms_median"].get<double>() / std::max(med, 1e-9);
                row["lod_over_dense_time"] =
                    row["octree_lod"]["frame_ms_median"].get<double>() / std::max(med, 1e-9);
                logInfo("{:8s} step {:g}: octree L0 {:7.1f} ms, LOD {:7.1f} ms, dense {:7.1f} ms",
                        modeName(mode), step, row["octree_level0"]["frame_ms_median"].get<double>(),
                        row["octree_lod"]["frame_ms_median"].get<double>(), med);
                out["results"].push_back(row);
            }
        std::printf("%s\n", out.dump(2).c_str());
        return 0;
    };
}

}  // namespace brickray::cli
