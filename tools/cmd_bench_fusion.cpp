// brickray bench fusion STORE...: frame time of fused renders of the first 1, 2, 4... stores
// (one world, one budget), relative to one volume, measured in one run; the error of each
// against the CPU fusion reference. Prints JSON (stdout). Medians over --repeats frames.
#include <algorithm>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "commands.h"
#include "core/bytes.h"
#include "core/log.h"
#include "ingest/file_io.h"
#include "render/fusion.h"
#include "render/fusion_reference.h"
#include "tools/scene.h"

namespace brickray::cli {

namespace {}  // namespace

Run addBenchFusion(CLI::App& bench) {
    struct Opts {
        std::vector<std::string> stores, labels;
        std::string counts = "1,2,4", mode = "dvr";
        CameraFlags camera;
        BudgetFlags budgets;
        int repeats = 5;
        double lodBias = 1;
        bool reference = true, shade = false, skipCells = true;
    };
    auto o = std::make_shared<Opts>();
    CLI::App* app = bench.add_subcommand(
        "fusion", "frame time of 1, 2, 4... fused volumes relative to one (JSON)");
    app->add_option("stores", o->stores, "brick stores, fused in this order")->required();
    app->add_option("--labels", o->labels, "store file stems drawn as label volumes")->take_all();
    app->add_option("--counts", o->counts, "numbers of volumes to fuse")->capture_default_str();
    app->add_option("--mode", o->mode, "dvr or mip")->capture_default_str();
    addCameraFlags(*app, o->camera, "512x512");  // --view: of the first store
    addLodBiasFlag(*app, o->lodBias);
    app->add_option("--repeats", o->repeats, "timed frames per count (median)")
        ->capture_default_str();
    app->add_flag("--shade", o->shade, "shaded DVR");
    app->add_flag("!--no-skip-cells", o->skipCells,
                  "sample every cell of a brick (no in-brick empty-space skipping)");
    app->add_flag("!--no-reference", o->reference, "skip the CPU reference (and the errors)");
    addBudgetFlags(*app, o->budgets, " shared by all stores");
    return [o, app]() -> int {
        if (o->repeats < 1) throw UsageError("--repeats: at least 1");
        std::vector<std::unique_ptr<Store>> stores;
        std::vector<FusionLayer> all;
        for (const auto& path : o->stores) {
            stores.push_back(Store::open(path));
            FusionLayer l;
            l.store = stores.back().get();
            l.name = std::filesystem::path(path).stem().string();
            if (std::find(o->labels.begin(), o->labels.end(), l.name) != o->labels.end()) {
                l.role = LayerRole::Label;
                const std::string list = LabelTable::findBeside(l.store->meta().sourcePath);
                l.labels = list.empty() ? LabelTable::generated(uint32_t(
                                              std::clamp(l.store->meta().valueMax, 0.0, 65535.0)))
                                        : LabelTable::load(list);
            }
            all.push_back(l);
        }
        std::vector<size_t> counts;
        {
            std::stringstream ss(o->counts);
            for (std::string t; std::getline(ss, t, ',');) {
                const int n = std::atoi(t.c_str());
                if (n < 1 || size_t(n) > all.size())
                    throw UsageError(fmt::format("--counts: {} is not in 1..{} (the stores given)",
                                                 t, all.size()));
                counts.push_back(size_t(n));
            }
        }
        const Camera camera = cameraFrom(app, o->camera, stores[0]->meta());
        const PagerOptions po = pagerOptions(o->budgets);
        vk::Context ctx;
        std::vector<std::unique_ptr<DenseVolume>> vols;
        if (o->reference)
            for (auto& s : stores)
                vols.push_back(std::make_unique<DenseVolume>(DenseVolume::load(*s)));
        nlohmann::json out;
        out["stores"] = o->stores;
        out["device"] = ctx.deviceName();
        out["image"] = {camera.width, camera.height};
        out["mode"] = o->mode;
        out["repeats"] = o->repeats;
        out["results"] = nlohmann::json::array();
        double oneMs = 0;
        for (size_t n : counts) {
            FusionSettings fs;
            fs.base.mode = parseMode(o->mode);
            fs.base.shade = o->shade;
            fs.base.skipCells = o->skipCells;
            fs.base.camera = camera;
            fs.base.camera.lodBias = o->lodBias;
            fs.layers.assign(all.begin(), all.begin() + long(n));
            FusionRenderer fr(ctx, fs.layers, po);
            FusionStats st;
            fr.render(fs, 300, &st);
            RenderImage img;
            const double med = medianFrameMs(
                o->repeats, [&](FrameStats* fst) { return fr.frame(fs, fst); }, img);
            if (n == counts.front()) oneMs = med;
            nlohmann::json r = {{"volumes", n},
                                {"variant", st.variant},
                                {"converged", st.converged},
                                {"frame_ms_median", med},
                                {"time_relative_to_first", med / std::max(oneMs, 1e-9)},
                                {"samples", img.samples()},
                                {"gpu_bytes", st.gpuBytes},
                                {"gpu_budget_bytes", st.gpuBudgetBytes}};
            if (o->reference) {
                FusionSettings rs = fs;
                rs.base.camera.lodBias = 0;
                std::vector<const DenseVolume*> v;
                for (size_t i = 0; i < n; ++i) v.push_back(vols[i].get());
                RenderImage ref = renderFusionReference(rs, v);
                FusionStats s0;
                RenderImage l0 = fr.render(rs, 300, &s0);
                const ImageError e = imageError(l0, ref);
                r["error_level0_vs_reference"] = {
                    {"max_abs", e.maxAbs}, {"rmse", e.rmse}, {"psnr_db", e.psnr}};
            }
            logInfo("{} volume(s) {:24s} {:8.1f} ms ({:.2f}x)", n, st.variant, med,
                    med / std::max(oneMs, 1e-9));
            out["results"].push_back(r);
        }
        std::printf("%s\n", out.dump(2).c_str());
        return 0;
    };
}

}  // namespace brickray::cli
