// brickray info | verify | extract: inspecting and reading back a store.
#include <tbb/parallel_for.h>

#include <atomic>
#include <mutex>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "core/bytes.h"
#include "core/log.h"
#include "core/morton.h"
#include "ingest/brick_codec.h"
#include "ingest/brick_layout.h"
#include "ingest/dicom_reader.h"
#include "ingest/store_reader.h"
#include "ingest/vdb_writer.h"
#include "ingest/volume_source.h"
#include "ingest/volume_writer.h"

namespace brickray::cli {

Run addInfo(CLI::App& app) {
    struct Opts {
        std::string store;
        bool json = false;
    };
    auto o = std::make_shared<Opts>();
    app.add_option("store", o->store, "brick store (.brk)")->required();
    app.add_flag("--json", o->json, "print the full metadata as JSON");
    return [o]() -> int {
        if (looksLikeDicomFolder(o->store)) {
            // A DICOM folder: list its series (to choose one with ingest --series).
            auto series = listDicomSeries(o->store);
            nlohmann::json j = nlohmann::json::array();
            for (const auto& sr : series) {
                j.push_back({{"series_uid", sr.uid},
                             {"description", sr.description},
                             {"modality", sr.modality},
                             {"files", sr.files.size()},
                             {"frames", sr.frames},
                             {"rows", sr.rows},
                             {"columns", sr.columns}});
                if (!o->json)
                    std::printf("series %s  %s %s  %zu files, %u frames of %ux%u\n", sr.uid.c_str(),
                                sr.modality.c_str(), sr.description.c_str(), sr.files.size(),
                                sr.frames, sr.columns, sr.rows);
            }
            if (o->json) std::printf("%s\n", j.dump(2).c_str());
            return 0;
        }
        auto s = Store::open(o->store);
        const StoreMeta& m = s->meta();
        if (o->json) {
            nlohmann::json j = nlohmann::json::parse(metaToJson(m));
            j["file_bytes"] = s->fileSize();
            std::printf("%s\n", j.dump(2).c_str());
            return 0;
        }
        auto sp = [&](int c) { return std::hypot(m.affine(0, c), m.affine(1, c), m.affine(2, c)); };
        std::printf("store      %s (format %u.%u, %s)\n", o->store.c_str(), m.versionMajor,
                    m.versionMinor, formatBytes(double(s->fileSize())).c_str());
        std::printf("source     %s (%s)%s%s\n", m.sourcePath.c_str(), m.sourceFormat.c_str(),
                    m.sourceChecksum.empty() ? "" : " ", m.sourceChecksum.c_str());
        std::printf("dims       %lld x %lld x %lld, %s, spacing %.4g x %.4g x %.4g mm\n",
                    (long long)m.dims[0], (long long)m.dims[1], (long long)m.dims[2],
                    dtypeName(m.dtype), sp(0), sp(1), sp(2));
        std::printf("affine     [%.4g %.4g %.4g %.4g; %.4g %.4g %.4g %.4g; %.4g %.4g %.4g %.4g]\n",
                    m.affine.m[0], m.affine.m[1], m.affine.m[2], m.affine.m[3], m.affine.m[4],
                    m.affine.m[5], m.affine.m[6], m.affine.m[7], m.affine.m[8], m.affine.m[9],
                    m.affine.m[10], m.affine.m[11]);
        std::printf("values     [%g, %g], background %g", m.valueMin, m.valueMax, m.background);
        if (!(m.valueScale == 1 && m.valueOffset == 0))
            std::printf(", data = stored * %g + %g", m.valueScale, m.valueOffset);
        std::printf("\n");
        if (m.nanCount || m.infCount)
            std::printf("non-finite %llu NaN -> background, %llu Inf clamped\n",
                        (unsigned long long)m.nanCount, (unsigned long long)m.infCount);
        std::printf("bricks     %d^3 + apron %d, %s downsampling, %s compression\n", m.brickEdge,
                    m.apron, m.downsample.c_str(), m.compression.c_str());
        std::printf(
            "level  dims                  bricks           stored  constant     empty  bytes\n");
        for (int l = 0; l < m.levelCount(); ++l) {
            const LevelMeta& lm = m.levels[size_t(l)];
            uint64_t total = uint64_t(lm.bricks[0]) * lm.bricks[1] * lm.bricks[2];
            std::string d = fmt::format("{}x{}x{}", lm.dims[0], lm.dims[1], lm.dims[2]);
            std::string b = fmt::format("{}x{}x{}", lm.bricks[0], lm.bricks[1], lm.bricks[2]);
            std::printf("%5d  %-20s  %-12s %9llu %9llu %9llu  %s\n", l, d.c_str(), b.c_str(),
                        (unsigned long long)lm.storedBricks, (unsigned long long)lm.constantBricks,
                        (unsigned long long)(total - lm.recordCount),
                        formatBytes(double(lm.dataBytes)).c_str());
        }
        // Histogram as a coarse sparkline (16 groups of the 256 bins, log scale).
        const char* ramp = " .:-=+*#%@";
        std::string spark;
        std::vector<double> g(16, 0);
        for (size_t i = 0; i < m.histogram.counts.size(); ++i)
            g[i * 16 / m.histogram.counts.size()] += double(m.histogram.counts[i]);
        double gmax = 0;
        for (double v : g) gmax = std::max(gmax, std::log1p(v));
        for (double v : g) spark += ramp[gmax > 0 ? int(std::log1p(v) / gmax * 9) : 0];
        std::printf("histogram  [%s] over [%g, %g]%s\n", spark.c_str(), m.histogram.lo,
                    m.histogram.hi,
                    m.infCount ? " (the finite values; clamped Inf in the end bins)" : "");
        if (m.channelCount > 1)
            std::printf("channel    %lld of %lld%s\n", (long long)m.channel,
                        (long long)m.channelCount,
                        m.channelName.empty() ? "" : (" (" + m.channelName + ")").c_str());
        if (m.timeCount > 1)
            std::printf("time       %lld of %lld\n", (long long)m.timePoint,
                        (long long)m.timeCount);
        if (!m.notes.empty())
            for (const auto& n : m.notes) std::printf("note       %s\n", n.c_str());
        return 0;
    };
}

Run addVerify(CLI::App& app) {
    auto path = std::make_shared<std::string>();
    app.add_option("store", *path, "brick store (.brk)")->required();
    return [path]() -> int {
        auto s = Store::open(*path);  // structure, header checksum, index consistency
        const StoreMeta& m = s->meta();
        std::mutex mu;
        std::vector<std::string> problems;
        std::atomic<uint64_t> checked{0};
        auto report = [&](std::string p) {
            std::lock_guard<std::mutex> lock(mu);
            problems.push_back(std::move(p));
        };
        for (int l = 0; l < m.levelCount(); ++l) {
            const auto& recs = s->records(l);
            tbb::parallel_for(size_t(0), recs.size(), [&](size_t n) {
                const BrickRecord& r = recs[n];
                ++checked;
                Vec3i b = mortonDecode(r.morton);
                // Every brick below the root has its parent recorded, within its subtree range.
                if (l + 1 < m.levelCount()) {
                    const BrickRecord* p = s->find(l + 1, {b[0] / 2, b[1] / 2, b[2] / 2});
                    if (!p)
                        report(fmt::format("{}: parent brick missing", s->describeBrick(l, r)));
                    else if (p->subtreeMin > r.subtreeMin || p->subtreeMax < r.subtreeMax)
                        report(fmt::format("{}: subtree range outside its parent's",
                                           s->describeBrick(l, r)));
                }
                if (r.flags != kBrickStored) return;
                std::vector<char> stored;
                s->readStored(r, stored);
                if (checksum64(stored.data(), stored.size()) != r.checksum) {
                    report(fmt::format("{}: checksum mismatch", s->describeBrick(l, r)));
                    return;
                }
                std::vector<char> raw(m.brickBytes());
                try {
                    decodeBrick(stored.data(), stored.size(), Codec(r.codec), raw.data(),
                                raw.size(), s->describeBrick(l, r));
                } catch (const FormatError& e) {
                    report(e.what());
                    return;
                }
                double mn, mx;
                brickMinMax(m.dtype, raw.data(), m.brickVoxels(), mn, mx);
                if (mn != r.minValue || mx != r.maxValue)
                    report(fmt::format("{}: min/max {}..{} disagree with the index {}..{}",
                                       s->describeBrick(l, r), mn, mx, r.minValue, r.maxValue));
            });
        }
        if (!problems.empty()) {
            std::sort(problems.begin(), problems.end());
            for (size_t i = 0; i < problems.size() && i < 20; ++i)
                std::fprintf(stderr, "brickray: verify: %s\n", problems[i].c_str());
            if (problems.size() > 20)
                std::fprintf(stderr, "brickray: verify: ... and %zu more\n", problems.size() - 20);
            std::fprintf(stderr, "brickray: verify '%s' FAILED: %zu problems in %llu bricks\n",
                         path->c_str(), problems.size(), (unsigned long long)checked.load());
            return 1;
        }
        logInfo("verify '{}': OK ({} bricks in {} levels)", *path, checked.load(), m.levelCount());
        return 0;
    };
}

Run addExtract(CLI::App& app) {
    struct Opts {
        std::string store, output, box;
        int level = 0;
    };
    auto o = std::make_shared<Opts>();
    app.add_option("store", o->store, "brick store (.brk)")->required();
    app.add_option("--level", o->level, "pyramid level (0 = finest)")->capture_default_str();
    app.add_option("--box", o->box, "voxel box x0,y0,z0,x1,y1,z1 of the level (half-open)");
    app.add_option("-o,--output", o->output,
                   "output: .raw (little-endian, x fastest), .nii or "
                   ".nii.gz")
        ->required();
    return [o]() -> int {
        auto s = Store::open(o->store);
        const StoreMeta& m = s->meta();
        if (o->level < 0 || o->level >= m.levelCount())
            throw UsageError(fmt::format("--level {}: '{}' has levels 0..{}", o->level, o->store,
                                         m.levelCount() - 1));
        const Vec3i ld = m.levels[size_t(o->level)].dims;
        Box3 box{{0, 0, 0}, ld};
        if (!o->box.empty()) {
            std::vector<int64_t> v;
            std::string t = o->box;
            for (auto& c : t)
                if (c == ',') c = ' ';
            std::istringstream is(t);
            int64_t x;
            while (is >> x) v.push_back(x);
            if (v.size() != 6 || !is.eof())
                throw UsageError(fmt::format("--box '{}': expected x0,y0,z0,x1,y1,z1", o->box));
            box = {{v[0], v[1], v[2]}, {v[3], v[4], v[5]}};
            if (box.empty() || !Box3{{0, 0, 0}, ld}.contains(box))
                throw UsageError(fmt::format("--box '{}' is empty or outside level {} ({}x{}x{})",
                                             o->box, o->level, ld[0], ld[1], ld[2]));
        }
        Mat4 a = levelAffine(m.affine, o->level) *
                 Mat4::translate(double(box.lo[0]), double(box.lo[1]), double(box.lo[2]));
        Vec3i dims{box.extent(0), box.extent(1), box.extent(2)};
        writeVolume(o->output, dims, m.dtype, a, m.valueScale, m.valueOffset,
                    [&](int64_t z0, int64_t nz, void* dst) {
                        Box3 slab{{box.lo[0], box.lo[1], box.lo[2] + z0},
                                  {box.hi[0], box.hi[1], box.lo[2] + z0 + nz}};
                        s->readRegion(o->level, slab, dst);
                    });
        logInfo("extract '{}' level {} box [{},{},{})-[{},{},{}) -> '{}' ({}x{}x{} {})", o->store,
                o->level, box.lo[0], box.lo[1], box.lo[2], box.hi[0], box.hi[1], box.hi[2],
                o->output, dims[0], dims[1], dims[2], dtypeName(m.dtype));
        return 0;
    };
}

Run addGenerate(CLI::App& app) {
    struct Opts {
        std::string spec, output;
    };
    auto o = std::make_shared<Opts>();
    app.add_option("spec", o->spec, "synthetic:NAME[?dims=XxYxZ&dtype=T&...] (see README)")
        ->required();
    app.add_option("-o,--output", o->output,
                   "output: .raw, .nii, .nii.gz or .zarr; .vdb for the sparse level set "
                   "synthetic:spheres?dims=XxYxZ&count=N&radius=R&seed=S (OpenVDB)")
        ->required();
    return [o]() -> int {
        if (o->spec.rfind("synthetic:", 0) != 0)
            throw UsageError(fmt::format("'{}': expected synthetic:NAME", o->spec));
        if (o->output.size() > 4 && o->output.compare(o->output.size() - 4, 4, ".vdb") == 0) {
            writeLevelSetSpheres(o->spec, o->output);
            logInfo("generate '{}' -> '{}' (OpenVDB level set)", o->spec, o->output);
            return 0;
        }
        auto src = openSource(o->spec, SourceOptions{});
        const VolumeInfo& vi = src->info();
        writeVolume(o->output, vi.dims, vi.dtype, vi.affine, 1, 0,
                    [&](int64_t z0, int64_t nz, void* dst) {
                        src->read({{0, 0, z0}, {vi.dims[0], vi.dims[1], z0 + nz}}, dst);
                    });
        logInfo("generate '{}' -> '{}' ({}x{}x{} {})", o->spec, o->output, vi.dims[0], vi.dims[1],
                vi.dims[2], dtypeName(vi.dtype));
        return 0;
    };
}

}  // namespace brickray::cli
