// brickray register FIXED.brk MOVING.brk -o reg.txt: mutual-information registration
// (render/registration.h) coarse to fine over the stores' pyramids; writes the world -> world
// matrix that `render --transform MOVING=reg.txt` and `view` read.
#include <chrono>
#include <cstdio>
#include <fstream>

#include "commands.h"
#include "core/bytes.h"
#include "core/log.h"
#include "render/registration.h"
#include "tools/scene.h"

namespace brickray::cli {

Run addRegister(CLI::App& app) {
    struct Opts {
        std::string fixed, moving, output, metric = "mi", init = "com", mask, maxVoxels = "8M";
        int dof = 6, levels = 3, bins = 32;
        uint64_t samples = 60000;
        bool json = false;
    };
    auto o = std::make_shared<Opts>();
    app.add_option("fixed", o->fixed, "the fixed store (.brk)")->required();
    app.add_option("moving", o->moving, "the moving store, registered onto the fixed one")
        ->required();
    app.add_option("-o,--output", o->output, "the 4x4 world -> world matrix (text)")->required();
    app.add_option("--dof", o->dof, "6 rigid, 9 rigid + scales, 12 affine")->capture_default_str();
    app.add_option("--metric", o->metric, "mi (Mattes mutual information), nmi (normalised), ncc")
        ->capture_default_str();
    app.add_option("--levels", o->levels, "pyramid stages, coarse to fine")->capture_default_str();
    app.add_option("--max-voxels", o->maxVoxels,
                   "the finest level used has at most this many voxels (e.g. 8M, 64M)")
        ->capture_default_str();
    app.add_option("--bins", o->bins, "histogram bins per volume (mi, nmi)")->capture_default_str();
    app.add_option("--samples", o->samples, "fixed voxels sampled per stage")
        ->capture_default_str();
    app.add_option("--mask", o->mask,
                   "a store over the fixed volume: only its non-zero voxels count");
    app.add_option("--init", o->init,
                   "com (centres of mass aligned), identity, or a matrix file to start from")
        ->capture_default_str();
    app.add_flag("--json", o->json,
                 "print the metric per stage and iteration and the matrix as JSON");
    return [o]() -> int {
        const auto t0 = std::chrono::steady_clock::now();
        RegistrationOptions ro;
        ro.dof = o->dof;
        ro.metric = parseRegMetric(o->metric);
        ro.levels = o->levels;
        ro.maxVoxels = parseByteSize(o->maxVoxels);
        ro.bins = o->bins;
        ro.maxSamples = o->samples;
        if (o->samples < 1000) throw UsageError("--samples: at least 1000");
        if (o->init == "identity")
            ro.init = Mat4{};
        else if (o->init != "com")
            ro.init = readTransform(o->init);
        auto fixed = Store::open(o->fixed);
        auto moving = Store::open(o->moving);
        std::unique_ptr<Store> mask;
        if (!o->mask.empty()) {
            mask = Store::open(o->mask);
            ro.mask = mask.get();
        }
        RegistrationResult r = registerStores(*fixed, *moving, ro);
        std::ofstream f(o->output);
        f << "# brickray register: '" << o->moving << "' onto '" << o->fixed << "' ("
          << regMetricName(ro.metric) << " " << r.metric << ", " << ro.dof << " dof)\n";
        f.precision(17);
        for (int i = 0; i < 4; ++i)
            f << r.matrix(i, 0) << " " << r.matrix(i, 1) << " " << r.matrix(i, 2) << " "
              << r.matrix(i, 3) << "\n";
        f.close();
        if (!f) throw IoError(fmt::format("'{}': cannot write the matrix", o->output));
        logInfo("register: {} -> '{}' ({} {:.4f}, rotation {:.2f} deg, {} iterations)", o->moving,
                o->output, regMetricName(ro.metric), r.metric, rotationDegrees(r.matrix),
                r.steps.size());
        if (o->json) {
            nlohmann::json j;
            j["matrix"] = r.matrix.m;
            j["metric"] = regMetricName(ro.metric);
            j["value"] = r.metric;
            j["dof"] = ro.dof;
            j["seconds"] =
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            j["peak_rss_bytes"] = peakRssBytes();
            nlohmann::json steps = nlohmann::json::array();
            for (const RegistrationStep& s : r.steps)
                steps.push_back({{"stage", s.stage},
                                 {"level", s.level},
                                 {"iteration", s.iteration},
                                 {"value", s.metric},
                                 {"params", s.params}});
            j["steps"] = steps;
            std::printf("%s\n", j.dump(1).c_str());
        }
        return 0;
    };
}

}  // namespace brickray::cli
