// brickray ingest IN -o OUT.brk [options]
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "commands.h"
#include "core/bytes.h"
#include "core/log.h"
#include "ingest/file_io.h"
#include "ingest/pyramid_builder.h"
#include "ingest/volume_source.h"
#include "tools/distributed.h"

namespace brickray::cli {

std::array<double, 3> parseTriple(const std::string& text, const char* flag) {
    std::array<double, 3> v{};
    std::string t = text;
    for (auto& c : t)
        if (c == ',' || c == 'x') c = ' ';
    std::istringstream is(t);
    std::string rest;
    if (!(is >> v[0] >> v[1] >> v[2]) || (is >> rest))
        throw UsageError(
            fmt::format("{} '{}': expected three numbers, e.g. 256,256,128", flag, text));
    return v;
}

std::vector<double> parseNumbers(const std::string& text, size_t n, const char* flag) {
    std::string t = text;
    for (auto& c : t)
        if (c == ',') c = ' ';
    std::istringstream is(t);
    std::vector<double> v;
    double x;
    while (is >> x) v.push_back(x);
    std::string rest;
    is.clear();
    if (v.size() != n || (is >> rest) ||
        !std::all_of(v.begin(), v.end(), [](double a) { return std::isfinite(a); }))
        throw UsageError(
            fmt::format("{} '{}': expected {} comma-separated numbers", flag, text, n));
    return v;
}

void refuseUnless(const CLI::App& app, const std::string& flag, bool applies,
                  const std::string& why) {
    if (!applies && given(app, flag))
        throw UsageError(fmt::format("{} does not apply {}", flag, why));
}

namespace {

/// Whether this process reports (one process, or rank 0 of an `mpirun` ingest).
bool leadRank() {
#ifdef BRICKRAY_HAVE_MPI
    return !dist::active() || dist::rank() == 0;
#else
    return true;
#endif
}

uint64_t defaultBudget() {
    return std::min<uint64_t>(uint64_t(2) << 30, physicalMemoryBytes() / 4);
}

}  // namespace

void addIngestOptions(CLI::App& app, IngestOptions& opts) {
    IngestOptions* o = &opts;
    app.add_option("input", o->input,
                   "volume: .nii[.gz], .nrrd/.nhdr, .raw (with --dims/--dtype), .tif[f] or a "
                   "folder of them, .vdb, or synthetic:NAME[?dims=XxYxZ&dtype=T]")
        ->required();
    app.add_option("-o,--output", o->output, "store to write (.brk)")->required();
    app.add_option("--brick", o->brick, "brick edge B in voxels, without apron (8..256)")
        ->capture_default_str();
    app.add_option("--memory-budget", o->budget,
                   "bound on working memory, e.g. 256M, 2G (default: min(2G, RAM/4))");
    app.add_option("--downsample", o->downsample,
                   "pyramid filter: mean, max, min, mode (label ids), auto (mode for a volume "
                   "with a label list beside it; max for a sparse volume, where under 10% of "
                   "the bricks hold data; else mean)")
        ->capture_default_str();
    app.add_option("--compress", o->compress,
                   "per-brick codec: none, lz4, zstd, blosc (byte shuffle + LZ4: smaller and "
                   "faster than lz4 for 16-bit and float voxels), auto (blosc for voxels of "
                   "2 or more bytes, else lz4); kept only when it makes a brick smaller")
        ->capture_default_str();
    app.add_option("--threads", o->threads, "worker threads (0 = all cores)")
        ->capture_default_str();
    app.add_option("--dims", o->dims, "raw input: X,Y,Z voxels");
    app.add_option("--dtype", o->dtype,
                   "raw input: uint8, int8, uint16, int16, uint32, int32, "
                   "float32, float64");
    app.add_option("--spacing", o->spacing, "raw/TIFF input: voxel spacing in mm, SX,SY,SZ");
    app.add_option("--endian", o->endian, "raw input: little or big")->capture_default_str();
    app.add_option("--offset", o->offset, "raw input: bytes to skip before the voxels");
    app.add_option("--vdb-grid", o->vdbGrid,
                   "OpenVDB input: grid name (default: first float grid)");
    app.add_option("--channel", o->channel,
                   "OME-Zarr, NIfTI (dim 5, RGB24, RGBA32) or RGB(A) TIFF input: channel "
                   "index, or all (one store per channel: OUT_c0.brk, ...)")
        ->capture_default_str();
    app.add_option("--time", o->time,
                   "OME-Zarr or NIfTI (dim 4) input: time index, or all (one store per time "
                   "point: OUT_t0.brk, ...)")
        ->capture_default_str();
    app.add_option("--series", o->series,
                   "DICOM input: SeriesInstanceUID (brickray info DIR lists them)");
    app.add_flag("--allow-uneven", o->allowUneven, "DICOM input: accept uneven slice spacing");
    app.add_option("--background-value", o->background,
                   "value of empty voxels (absent bricks); default: what most of the volume's "
                   "edge voxels hold (e.g. -1024 in CT), else the format's own");
    app.add_flag("-f,--force", o->force, "replace an existing output file");
    app.add_flag("--json", o->json, "print the summary as JSON on stdout");
}

namespace {

/// --channel / --time: an index, or all.
struct Pick {
    bool all = false;
    int64_t index = 0;
};

Pick parsePick(const std::string& text, const char* flag) {
    if (text == "all") return {true, 0};
    char* end = nullptr;
    const long long v = std::strtoll(text.c_str(), &end, 10);
    if (text.empty() || *end != 0 || v < 0)
        throw UsageError(fmt::format("{} '{}': expected an index >= 0 or all", flag, text));
    return {false, int64_t(v)};
}

/// OUT.brk with a suffix before the extension: OUT_c1_t0.brk.
std::string seriesName(const std::string& out, const std::string& suffix) {
    const size_t slash = out.find_last_of('/');
    const size_t dot = out.rfind('.');
    if (dot == std::string::npos || (slash != std::string::npos && dot < slash))
        return out + suffix;
    return out.substr(0, dot) + suffix + out.substr(dot);
}

nlohmann::json runOneIngest(const IngestOptions& opts, const CLI::App& app,
                            const IngestHooks& hooks, int64_t channel, int64_t time) {
    const IngestOptions* o = &opts;
    {
        // Under mpirun every rank takes a share of the work and rank 0 reports.
        const bool quiet = logLevel() >= LogLevel::Warn || !leadRank();
        std::unique_ptr<BuildGroup> group;
#ifdef BRICKRAY_HAVE_MPI
        if (dist::active() && dist::size() > 1) {
            if (hooks.source) throw UsageError("an array is ingested by one process");
            group = dist::buildGroup();
        }
#endif
        SourceOptions so;
        so.memoryBudgetBytes = o->budget.empty() ? defaultBudget() : parseByteSize(o->budget);
        if (so.memoryBudgetBytes < (16u << 20))
            throw UsageError(fmt::format("--memory-budget {} is below the 16M minimum", o->budget));
        so.tempDir = parentDirectory(o->output);
        if (!o->dims.empty()) {
            auto d = parseTriple(o->dims, "--dims");
            for (int a = 0; a < 3; ++a) {
                if (d[a] != std::floor(d[a]) || d[a] < 0 || d[a] > 1e12)
                    throw UsageError(fmt::format("--dims '{}': expected whole numbers", o->dims));
                so.rawDims[a] = int64_t(d[a]);
            }
            if (so.rawDims[0] == 0) so.rawDims[0] = -1;  // reaches validateDims as an error
        }
        so.rawDType = o->dtype;
        if (!o->dtype.empty() && o->dims.empty())
            throw UsageError("--dtype is for raw input and needs --dims");
        if (!o->spacing.empty()) {
            auto s = parseTriple(o->spacing, "--spacing");
            for (int a = 0; a < 3; ++a) {
                if (!(s[a] > 0) || !std::isfinite(s[a]))
                    throw UsageError(fmt::format("--spacing '{}': must be positive", o->spacing));
                so.spacing[a] = s[a];
            }
        }
        if (o->endian != "little" && o->endian != "big")
            throw UsageError(fmt::format("--endian '{}': expected little or big", o->endian));
        so.bigEndian = o->endian == "big";
        so.rawOffset = o->offset;
        so.vdbGrid = o->vdbGrid;
        so.channelIndex = channel;
        so.timeIndex = time;
        so.dicomSeries = o->series;
        so.allowUneven = o->allowUneven;
        BuildOptions bo;
        bo.brickEdge = o->brick;
        bo.memoryBudgetBytes = so.memoryBudgetBytes;
        if (o->downsample == "auto") {
            const std::string list = labelListBeside(o->input);
            bo.downsample = list.empty() ? Downsample::Mean : Downsample::Mode;
            // Intensities: the mean, or the max where the volume is sparse.
            if (list.empty()) bo.maxBelowOccupancy = kSparseOccupancy;
            if (!list.empty() && !quiet)
                logInfo(
                    "'{}': label ids (the list '{}' is beside it): the pyramid keeps the "
                    "most frequent id (--downsample mode)",
                    o->input, list);
        } else {
            bo.downsample = parseDownsample(o->downsample);
        }
        if (o->compress != "auto") bo.compression = parseCodec(o->compress);
        bo.threads = o->threads;
        bo.background = o->background;
        bo.progress = !quiet;
        bo.onProgress = hooks.progress;
        bo.group = group.get();
        if (fileExists(o->output) && !o->force)
            throw UsageError(
                fmt::format("output '{}' exists (use --force to replace it)", o->output));

        auto t0 = std::chrono::steady_clock::now();
        std::unique_ptr<VolumeSource> opened;
        if (!hooks.source) opened = openSource(o->input, so);
        VolumeSource* src = hooks.source ? hooks.source : opened.get();
        const VolumeInfo& vi = src->info();
        // Blosc's shuffle gains nothing on 1-byte voxels, where plain LZ4 is the stronger.
        if (o->compress == "auto")
            bo.compression = dtypeBytes(vi.dtype) >= 2 ? Codec::Blosc : Codec::Lz4;
        // Reader options of another format would change nothing: refused, not ignored.
        const std::string fmtName = vi.sourceFormat, as = "to " + fmtName + " input";
        for (const char* f : {"--endian", "--offset"}) refuseUnless(app, f, fmtName == "raw", as);
        refuseUnless(app, "--spacing", fmtName == "raw" || fmtName == "tiff" || fmtName == "zarr",
                     as + " (it carries its own spacing)");
        refuseUnless(app, "--vdb-grid", fmtName == "vdb", as);
        refuseUnless(app, "--channel", fmtName == "zarr" || fmtName == "nifti" || fmtName == "tiff",
                     as);
        refuseUnless(app, "--time", fmtName == "zarr" || fmtName == "nifti", as);
        for (const char* f : {"--series", "--allow-uneven"})
            refuseUnless(app, f, fmtName == "dicom", as);
        if (!quiet)
            logInfo("ingest '{}': {}x{}x{} {} ({}) -> '{}'{}", o->input, vi.dims[0], vi.dims[1],
                    vi.dims[2], dtypeName(vi.dtype), vi.sourceFormat, o->output,
                    group ? fmt::format(" on {} ranks", group->size()) : std::string());
        BuildSummary s = buildStore(*src, o->output, bo);
        s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        nlohmann::json j;
        if (!leadRank()) return j;  // rank 0 has the totals
        // Conversions the reader applied are information; replaced voxels are a warning.
        for (const auto& n : s.notes) logInfo("{}: {}", o->input, n);
        if (s.nanCount || s.infCount)
            logWarn(
                "{}: {} NaN voxels set to the background value, {} infinite voxels clamped "
                "to the float range",
                o->input, s.nanCount, s.infCount);

        uint64_t stored = 0, constant = 0, empty = 0;
        for (const auto& l : s.levels) {
            stored += l.stored;
            constant += l.constant;
            empty += l.empty;
        }
        {
            j["input"] = o->input;
            j["output"] = o->output;
            j["dims"] = vi.dims;
            j["dtype"] = dtypeName(vi.dtype);
            j["levels"] = s.levels.size();
            j["bricks_stored"] = stored;
            j["bricks_constant"] = constant;
            j["bricks_empty"] = empty;
            j["stored_bytes"] = s.storedBytes;
            j["file_bytes"] = s.fileBytes;
            j["dense_bytes"] = s.denseBytes;
            j["seconds"] = s.seconds;
            j["peak_rss_bytes"] = s.peakRssBytes;
            j["memory_budget_bytes"] = bo.memoryBudgetBytes;
            j["working_set_bytes"] = s.workingSetBytes;
            j["nan_count"] = s.nanCount;
            j["inf_count"] = s.infCount;
            nlohmann::json lv = nlohmann::json::array();
            for (const auto& l : s.levels)
                lv.push_back({{"stored", l.stored},
                              {"constant", l.constant},
                              {"empty", l.empty},
                              {"stored_bytes", l.storedBytes},
                              {"seconds", l.seconds}});
            j["per_level"] = lv;
            j["write_seconds"] = s.writeSeconds;
            const StageSeconds& st = s.stages;
            j["stage_seconds"] = {{"read_source", st.readSource}, {"read_scratch", st.readScratch},
                                  {"sanitize", st.sanitize},      {"downsample", st.downsample},
                                  {"classify", st.classify},      {"compress", st.compress},
                                  {"checksum", st.checksum},      {"write", st.write},
                                  {"hash_source", st.hashSource}};
            j["mb_per_s"] = double(s.denseBytes) / (1 << 20) / std::max(s.seconds, 1e-9);
            j["source_bytes_read"] = s.sourceBytesRead;
            if (!s.ranks.empty()) {
                nlohmann::json rk = nlohmann::json::array();
                for (const RankSummary& r : s.ranks)
                    rk.push_back({{"seconds", r.seconds},
                                  {"source_bytes_read", r.sourceBytesRead},
                                  {"level0_stored", r.level0Stored},
                                  {"level0_bytes", r.level0Bytes}});
                j["mpi"] = {
                    {"ranks", s.ranks.size()}, {"unit_level", s.unitLevel}, {"per_rank", rk}};
            }
        }
        if (!quiet) {
            std::fprintf(stderr,
                         "ingested '%s' in %.2f s (%.1f MB/s): %llu bricks stored, %llu constant, "
                         "%llu empty over %zu levels; %s in the store (%s dense level 0, ratio "
                         "%.3f); peak RSS %s (budget %s)\n",
                         o->input.c_str(), s.seconds,
                         double(s.denseBytes) / (1 << 20) / std::max(s.seconds, 1e-9),
                         (unsigned long long)stored, (unsigned long long)constant,
                         (unsigned long long)empty, s.levels.size(),
                         formatBytes(double(s.fileBytes)).c_str(),
                         formatBytes(double(s.denseBytes)).c_str(),
                         double(s.fileBytes) / double(std::max<uint64_t>(s.denseBytes, 1)),
                         formatBytes(double(s.peakRssBytes)).c_str(),
                         formatBytes(double(bo.memoryBudgetBytes)).c_str());
        }
        return j;
    }
}

}  // namespace

nlohmann::json runIngest(const IngestOptions& opts, const CLI::App& app, const IngestHooks& hooks) {
    const Pick c = parsePick(opts.channel, "--channel"), t = parsePick(opts.time, "--time");
    if (!c.all && !t.all) return runOneIngest(opts, app, hooks, c.index, t.index);
    if (hooks.source) throw UsageError("--channel all, --time all: an array is one volume");
    // How many there are: the input opened at its first channel and time point.
    SourceOptions probe;
    probe.tempDir = parentDirectory(opts.output);
    probe.channelIndex = c.index;
    probe.timeIndex = t.index;
    const VolumeInfo info = openSource(opts.input, probe)->info();
    const int64_t nc = c.all ? info.channels : 1, nt = t.all ? info.timePoints : 1;
    struct Job {
        int64_t c, t;
        std::string out;
    };
    std::vector<Job> jobs;
    for (int64_t ci = 0; ci < nc; ++ci)
        for (int64_t ti = 0; ti < nt; ++ti) {
            const std::string suffix = (c.all ? fmt::format("_c{}", ci) : std::string()) +
                                       (t.all ? fmt::format("_t{}", ti) : std::string());
            jobs.push_back(
                {c.all ? ci : c.index, t.all ? ti : t.index, seriesName(opts.output, suffix)});
        }
    // Every output is checked before the first is written.
    for (const Job& j : jobs)
        if (fileExists(j.out) && !opts.force)
            throw UsageError(fmt::format("output '{}' exists (use --force to replace it)", j.out));
    if (leadRank())
        logInfo("'{}': {} channel{}, {} time point{}: {} stores", opts.input, info.channels,
                info.channels == 1 ? "" : "s", info.timePoints, info.timePoints == 1 ? "" : "s",
                jobs.size());
    nlohmann::json all = nlohmann::json::array();
    for (const Job& j : jobs) {
        IngestOptions one = opts;
        one.output = j.out;
        all.push_back(runOneIngest(one, app, hooks, j.c, j.t));
    }
    return {{"input", opts.input},
            {"channels", info.channels},
            {"time_points", info.timePoints},
            {"stores", all}};
}

Run addIngest(CLI::App& app) {
    auto o = std::make_shared<IngestOptions>();
    addIngestOptions(app, *o);
    return [o, &app]() -> int {
        const nlohmann::json j = runIngest(*o, app, {});
        if (o->json && leadRank()) std::printf("%s\n", j.dump(2).c_str());
        return 0;
    };
}

}  // namespace brickray::cli
