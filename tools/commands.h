#pragma once
// Subcommands of the brickray CLI. Each registers its options on the app and returns the
// function that runs it (returning the process exit code).
#include <CLI/CLI.hpp>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>

#include "core/progress.h"
#include "ingest/volume_source.h"
#include "paging/gpu_pager.h"
#include "render/raycaster.h"
#include "tools/scene.h"

namespace brickray::cli {

using Run = std::function<int()>;
Run addIngest(CLI::App& app);
/// ingest's options (the CLI's flags; the Python module fills them the same way).
struct IngestOptions {
    std::string input, output, budget, downsample = "auto", compress = "auto", dims, dtype, spacing,
                                       endian = "little", vdbGrid;
    int brick = 32, threads = 0;
    std::string channel = "0", time = "0";  ///< an index, or "all"
    std::string series;
    bool allowUneven = false;
    uint64_t offset = 0;
    std::optional<double> background;
    bool force = false, json = false, quiet = false;
};
/// Registers ingest's input, output and flags on app.
void addIngestOptions(CLI::App& app, IngestOptions& o);
/// What a front end adds to an ingest: a progress callback, and a source of its own (e.g. an
/// array in memory) instead of opening the input path (which then only names it).
struct IngestHooks {
    ProgressCallback progress;
    VolumeSource* source = nullptr;
};
/// Runs the ingest `app` parsed into `o` (flags that do not apply to the input are refused);
/// returns the summary `ingest --json` prints, after logging the one-line summary.
nlohmann::json runIngest(const IngestOptions& o, const CLI::App& app, const IngestHooks& hooks);
Run addInfo(CLI::App& app);
Run addVerify(CLI::App& app);
Run addExtract(CLI::App& app);
Run addGenerate(CLI::App& app);
Run addBench(CLI::App& app);
Run addRender(CLI::App& app);
Run addView(CLI::App& app);
Run addMovie(CLI::App& app);
Run addTf(CLI::App& app);
Run addSlice(CLI::App& app);
Run addRegister(CLI::App& app);
Run addMesh(CLI::App& app);
/// slice's options: the scene's (fusion rules; 3D options refused) and the plane.
struct SliceOptions {
    SceneOptions scene;
    std::string plane = "axial";
    std::optional<double> at;
    double pixel = 0;
};
void addSliceOptions(CLI::App& app, SliceOptions& o);
/// The slice `app` parsed into `o` (annotations drawn).
RenderImage sliceImage(const SliceOptions& o, const CLI::App& app);
/// `bench render` (registered by addBench on its app).
Run addBenchRender(CLI::App& bench);
Run addBenchFusion(CLI::App& bench);
/// Writes JSON statistics to a file, or to stdout for "-"; IoError names the file.
void writeStatsJson(const std::string& path, const nlohmann::json& j);
/// The median of a sample (0 when empty): benchmarks report medians over repeats.
double median(std::vector<double> v);
/// Runs frame(&stats) `repeats` times on a converged view; returns the median GPU ms and
/// leaves the last image in `last`.
template <typename Frame, typename Image>
double medianFrameMs(int repeats, Frame&& frame, Image& last) {
    std::vector<double> ms;
    for (int i = 0; i < repeats; ++i) {
        FrameStats fs;
        last = frame(&fs);
        ms.push_back(fs.gpuMs);
    }
    return median(std::move(ms));
}
Run addBenchErrorTime(CLI::App& bench);

/// Pager counters as JSON (bench and render --stats).
nlohmann::json pagerStatsJson(const PagerStats& s);
/// Parses "a,b,...": exactly n numbers; throws UsageError naming the flag.
std::vector<double> parseNumbers(const std::string& text, size_t n, const char* flag);

/// Whether the user gave `flag` on app's command line.
inline bool given(const CLI::App& app, const std::string& flag) { return app.count(flag) > 0; }
/// Refuses a flag the user gave where it has no effect: UsageError "FLAG does not apply
/// WHY" (e.g. "--iso does not apply to --mode dvr (iso only)"); nothing when it applies.
void refuseUnless(const CLI::App& app, const std::string& flag, bool applies,
                  const std::string& why);

/// Parses "a,b,c" (or "axbxc") into three numbers; throws UsageError naming the flag.
std::array<double, 3> parseTriple(const std::string& text, const char* flag);

}  // namespace brickray::cli
