// brickray bench paging STORE: paging throughput, cold and warm time to the first complete
// frame, bytes read against the minimal set the LOD rule needs, and a flythrough under the
// given budgets. Prints JSON (stdout).
#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>

#include "commands.h"
#include "core/bytes.h"
#include "core/log.h"
#include "core/morton.h"
#include "ingest/file_io.h"
#include "paging/gpu_pager.h"
#include "tools/scene.h"

namespace brickray::cli {

namespace {

/// Drops the store's pages from the OS page cache so the next reads come from the disk.
void dropPageCache(const std::string& path) {
    int fd = ::open(path.c_str(), O_RDONLY);
    if (fd < 0) return;
    ::fdatasync(fd);
    ::posix_fadvise(fd, 0, 0, POSIX_FADV_DONTNEED);
    ::close(fd);
}

}  // namespace

void writeStatsJson(const std::string& path, const nlohmann::json& j) {
    if (path == "-") {
        std::printf("%s\n", j.dump(1).c_str());
        return;
    }
    std::ofstream f(path);
    f << j.dump(1) << "\n";
    if (!f) throw IoError(fmt::format("'{}': cannot write the statistics", path));
}

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.empty()      ? 0
           : v.size() % 2 ? v[v.size() / 2]
                          : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

nlohmann::json pagerStatsJson(const PagerStats& s) {
    nlohmann::json levels = nlohmann::json::array();
    for (size_t l = 0; l < s.levels.size(); ++l)
        levels.push_back({{"level", l},
                          {"resident", s.levels[l].resident},
                          {"requested", s.levels[l].requested},
                          {"uploaded", s.levels[l].uploaded},
                          {"evicted", s.levels[l].evicted}});
    return {{"frames", s.frames},
            {"requests", s.requests},
            {"uploads", s.uploads},
            {"evictions", s.evictions},
            {"dropped_uploads", s.droppedUploads},
            {"bytes_uploaded", s.bytesUploaded},
            {"bytes_read", s.bytesRead},
            {"read_errors", s.readErrors},
            {"loads_over_host_budget", s.loadsOverHostBudget},
            {"unreadable_bricks", s.unreadable.size()},
            {"gpu_slots", s.slots},
            {"gpu_resident_slots", s.residentSlots},
            {"gpu_pinned_slots", s.pinnedSlots},
            {"gpu_bytes", s.gpuBytes},
            {"gpu_budget_bytes", s.gpuBudgetBytes},
            {"host",
             {{"hits", s.host.hits},
              {"misses", s.host.misses},
              {"loads", s.host.loads},
              {"failures", s.host.failures},
              {"evictions", s.host.evictions},
              {"over_budget", s.host.overBudget},
              {"resident_bytes", s.host.residentBytes},
              {"peak_resident_bytes", s.host.peakResidentBytes},
              {"budget_bytes", s.host.budgetBytes}}},
            {"loader",
             {{"submitted", s.loader.submitted},
              {"completed", s.loader.completed},
              {"failed", s.loader.failed},
              {"dropped_stale", s.loader.dropped}}},
            {"per_level", levels}};
}

Run addBench(CLI::App& app) {
    struct Opts {
        std::string store, size = "128x128", path = "orbit";
        BudgetFlags budgets;
        int stillFrames = 300, flyFrames = 40, uploads = 64, delayUs = 0;
        double lodBias = 1, step = 0.5, fov = 40;
    };
    auto o = std::make_shared<Opts>();
    CLI::App* paging = app.add_subcommand("paging", "paging benchmark (JSON on stdout)");
    app.require_subcommand(1);
    paging->add_option("store", o->store, "brick store")->required();
    addBudgetFlags(*paging, o->budgets);
    paging->add_option("--size", o->size, "image WxH")->capture_default_str();
    paging->add_option("--frames", o->stillFrames, "frame limit for each convergence")
        ->capture_default_str();
    paging->add_option("--fly-frames", o->flyFrames, "frames of the orbit")->capture_default_str();
    paging->add_option("--upload-per-frame", o->uploads, "bricks uploaded per frame")
        ->capture_default_str();
    addLodBiasFlag(*paging, o->lodBias);
    paging->add_option("--loader-delay-us", o->delayUs, "artificial delay per brick read");
    paging
        ->add_option("--path", o->path,
                     "camera path: orbit (around the volume) or fly (from "
                     "outside to the centre, ending inside)")
        ->capture_default_str();
    Run pagingRun = [o]() -> int {
        if (o->path != "orbit" && o->path != "fly")
            throw UsageError(fmt::format("--path '{}': expected orbit or fly", o->path));
        auto store = Store::open(o->store);
        const StoreMeta& m = store->meta();
        auto size = parseTriple(o->size + "x1", "--size");
        PagerOptions po = pagerOptions(o->budgets);
        po.uploadBricksPerFrame = uint32_t(std::max(1, o->uploads));
        po.loaderDelayUs = uint32_t(std::max(0, o->delayUs));
        vk::Context ctx;
        // A view of the whole volume from outside, along -y, slightly above.
        Vec3d centre = m.affine.transformPoint(
            {(m.dims[0] - 1) / 2.0, (m.dims[1] - 1) / 2.0, (m.dims[2] - 1) / 2.0});
        Vec3d corner =
            m.affine.transformPoint({double(m.dims[0]), double(m.dims[1]), double(m.dims[2])});
        Vec3d c0 = m.affine.transformPoint({0, 0, 0});
        double radius =
            0.5 * std::sqrt(std::pow(corner[0] - c0[0], 2) + std::pow(corner[1] - c0[1], 2) +
                            std::pow(corner[2] - c0[2], 2));
        double dist = radius / std::tan(o->fov * M_PI / 360) * 1.1;
        Camera view;
        view.width = uint32_t(size[0]);
        view.height = uint32_t(size[1]);
        view.fovYDeg = o->fov;
        view.lookAt = centre;
        view.up = {0, 0, 1};
        view.eye = {centre[0], centre[1] - dist, centre[2] + 0.3 * dist};
        view.lodBias = o->lodBias;
        view.stepVoxels = o->step;
        nlohmann::json out;
        out["store"] = o->store;
        out["device"] = ctx.deviceName();
        out["image"] = {view.width, view.height};
        out["host_budget_bytes"] = po.hostBudgetBytes;
        out["gpu_budget_bytes"] = po.gpuBudgetBytes;

        // Cold (store pages dropped from the OS cache) and warm first complete frame, for the
        // view at the end of the path (inside the volume for --path fly).
        const Camera startView = view;
        if (o->path == "fly") view.eye = {centre[0], centre[1] - 0.05 * radius, centre[2]};
        for (const char* phase : {"cold", "warm"}) {
            if (std::string(phase) == "cold") dropPageCache(o->store);
            auto t0 = std::chrono::steady_clock::now();
            GpuPager pager(ctx, *store, po);
            int frames = pager.runUntilConverged(frameRays(view), o->stillFrames);
            double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
            PagerStats st = pager.stats();
            // The minimal set: the stored bytes of the bricks the LOD rule asked for.
            uint64_t minimal = 0;
            for (const BrickKey& k : pager.everRequested()) {
                const BrickRecord* r = store->find(int(k.level), mortonDecode(k.morton));
                if (r) minimal += r->size;
            }
            out[phase] = {{"seconds_to_complete_frame", s},
                          {"frames", frames},
                          {"converged", pager.converged()},
                          {"saturated", pager.saturated()},
                          {"bricks_uploaded", st.uploads},
                          {"bricks_per_second", double(st.uploads) / std::max(s, 1e-9)},
                          {"bytes_read", st.bytesRead},
                          {"bytes_minimal_lod_set", minimal},
                          {"stats", pagerStatsJson(st)}};
            logInfo("{}: complete frame after {:.2f} s, {} frames, {} bricks", phase, s, frames,
                    st.uploads);
        }

        // Flythrough: the path, then the camera stops; count frames until misses are gone.
        view = startView;
        GpuPager pager(ctx, *store, po);
        nlohmann::json frames = nlohmann::json::array();
        double maxFrameMs = 0;
        for (int f = 0; f < o->flyFrames + o->stillFrames; ++f) {
            bool moving = f < o->flyFrames;
            if (moving && o->path == "fly") {
                double k = 1.0 - double(f + 1) / std::max(1, o->flyFrames);  // 1 -> 0
                view.eye = {centre[0], centre[1] - dist * k - 0.05 * radius,
                            centre[2] + 0.3 * dist * k};
            } else if (moving) {
                double a = 2 * M_PI * f / std::max(1, o->flyFrames);
                view.eye = {centre[0] + dist * std::sin(a), centre[1] - dist * std::cos(a),
                            centre[2] + 0.3 * dist};
            }
            FrameStats fs = pager.frame(frameRays(view));
            maxFrameMs = std::max(maxFrameMs, fs.frameMs);
            frames.push_back({{"frame", fs.frame},
                              {"moving", moving},
                              {"requests", fs.requests},
                              {"uploads", fs.uploads},
                              {"evictions", fs.evictions},
                              {"saturated", fs.saturated},
                              {"frame_ms", fs.frameMs},
                              {"gpu_ms", fs.gpuMs}});
            if (!moving && (pager.converged() || (fs.saturated && fs.uploads == 0))) break;
        }
        int settle = 0;
        for (const auto& f : frames)
            if (!f["moving"].get<bool>()) ++settle;
        out["flythrough"] = {{"frames", frames},
                             {"settle_frames_after_stop", settle},
                             {"converged", pager.converged()},
                             {"saturated", pager.saturated()},
                             {"max_frame_ms", maxFrameMs},
                             {"stats", pagerStatsJson(pager.stats())}};
        out["peak_rss_bytes"] = peakRssBytes();
        std::printf("%s\n", out.dump(2).c_str());
        return 0;
    };
    Run renderRun = addBenchRender(app);
    Run fusionRun = addBenchFusion(app);
    Run errorRun = addBenchErrorTime(app);
    return [&app, paging, pagingRun, renderRun, fusionRun, errorRun]() {
        if (paging->parsed()) return pagingRun();
        if (app.got_subcommand("error-time")) return errorRun();
        return app.got_subcommand("fusion") ? fusionRun() : renderRun();
    };
}

}  // namespace brickray::cli
