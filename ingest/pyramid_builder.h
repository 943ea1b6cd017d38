#pragma once
/// Builds a brick store from a VolumeSource: level 0 bricks with aprons, then each coarser
/// level from the one below it (mean of the 2x2x2 children, clamped at odd edges), up to a
/// single-brick root. Work is done in tiles sized to the memory budget, on all cores, and the
/// store is written crash-safe (see FORMAT.md).
#include <optional>
#include <string>
#include <vector>

#include "core/bytes.h"
#include "core/progress.h"
#include "store_format.h"
#include "volume_source.h"

namespace brickray {

/// The pyramid filter (FORMAT.md section 4): Mode, the most frequent child, is for label
/// volumes, whose ids must not be averaged.
enum class Downsample { Mean, Max, Min, Mode };
Downsample parseDownsample(const std::string& name);
const char* downsampleName(Downsample d);

/// The processes of one multi-process ingest (`mpirun -np N brickray ingest`): the caller's
/// transport (tools/distributed.cpp, over MPI). Every rank calls buildStore with the same
/// source, path and options; each builds the bricks of a Morton range of subtrees, and rank 0
/// writes the coarse levels, the index and the header of the one store (FORMAT.md section 6).
class BuildGroup {
  public:
    virtual ~BuildGroup() = default;
    virtual int rank() const = 0;
    virtual int size() const = 0;
    /// Every rank's bytes, indexed by rank, on every rank. A collective: every rank calls the
    /// group's collectives in the same order.
    virtual std::vector<std::string> allGather(const std::string& mine) = 0;
    /// Every rank's bytes on rank 0 (the others get an empty vector). A collective.
    virtual std::vector<std::string> gather(const std::string& mine) = 0;
};

/// `--downsample auto`'s bound on the fraction of level-0 bricks with data below which a volume
/// counts as sparse (BuildOptions::maxBelowOccupancy).
inline constexpr double kSparseOccupancy = 0.1;

struct BuildOptions {
    int brickEdge = kDefaultBrickEdge;               ///< B, voxels per brick edge without apron
    uint64_t memoryBudgetBytes = uint64_t(2) << 30;  ///< bound on the builder's working memory
    Downsample downsample = Downsample::Mean;
    /// A sparse volume's coarse levels take the max: when fewer than this fraction of level-0
    /// bricks hold anything but background (and the values are not a level set), `downsample`
    /// becomes Max, so small bright features are not averaged away at coarse levels. Decided
    /// after pass 1 (level 1 is then rebuilt; a sparse source that knows its empty regions
    /// makes that cheap). 0: never (the CLI's `--downsample auto` uses kSparseOccupancy).
    double maxBelowOccupancy = 0;
    Codec compression = Codec::Lz4;
    int threads = 0;              ///< 0 = all cores
    bool progress = true;         ///< progress bar on stderr (only when it is a terminal)
    ProgressCallback onProgress;  ///< also told the progress, when set (core/progress.h)
    /// The background value (absent bricks; NaN becomes it): this value when set; else the
    /// source's own where its format defines one (VolumeSource::backgroundKnown); else the
    /// value that dominates the volume's edges (edgeBackground), else the source's (0).
    std::optional<double> background;
    BuildGroup* group = nullptr;  ///< several processes share the work (nullptr: one)
    /// Scratch written around the page cache (O_DIRECT): true, false, or unset = when the
    /// scratch (about the store's size) would take more than a quarter of the available memory.
    std::optional<bool> directScratch;
};

struct LevelSummary {
    uint64_t stored = 0, constant = 0, empty = 0, storedBytes = 0;
    double seconds = 0;  ///< time to build the level (level 0: its pass-2 write)
};

/// Where an ingest's time went, per stage: seconds summed over the threads that did it (stages
/// run on several threads and beside each other, so they may add up to more than the wall time).
struct StageSeconds {
    double readSource = 0;   ///< the input's reads (a .gz input is inflated when opened, before)
    double readScratch = 0;  ///< bricks read back from the scratch file (and decoded)
    double sanitize = 0;     ///< float NaN/Inf clean-up
    double downsample = 0;   ///< 2x2x2 filtering into the next coarser level
    double classify = 0;     ///< brick extraction, min/max, empty/constant tests, histogram
    double compress = 0;     ///< brick encoding (LZ4/zstd; a copy for none)
    double checksum = 0;     ///< brick checksums (XXH3)
    double write = 0;        ///< scratch and store writes
    double hashSource = 0;   ///< the source file's checksum (a background thread)
};

/// One rank's share of a multi-process ingest.
struct RankSummary {
    double seconds = 0;            ///< from the start to its level-0 bricks placed in the store
    uint64_t sourceBytesRead = 0;  ///< bytes of voxels it read from the source
    uint64_t level0Stored = 0;     ///< level-0 bricks it wrote
    uint64_t level0Bytes = 0;
};

struct BuildSummary {
    StageSeconds stages;           ///< in a multi-process ingest, summed over the ranks (on rank 0)
    uint64_t sourceBytesRead = 0;  ///< voxel bytes read from the source (all ranks)
    std::vector<RankSummary> ranks;  ///< multi-process ingest: each rank's share (on rank 0)
    int unitLevel = 0;  ///< multi-process ingest: the level whose bricks' subtrees ranks own
    std::vector<LevelSummary> levels;
    uint64_t storedBytes = 0;  ///< brick bytes on disk (all levels)
    uint64_t fileBytes = 0;    ///< store file size
    uint64_t denseBytes = 0;   ///< level-0 voxels x bytes per voxel
    uint64_t nanCount = 0, infCount = 0;
    double seconds = 0;
    double writeSeconds = 0;  ///< pass 2: copying the levels from scratch into the store
    uint64_t peakRssBytes = 0;
    uint64_t workingSetBytes = 0;  ///< planned tile buffers (what the budget bounds)
    std::vector<std::string> notes;
};

/// Ingests src into a new store at outPath (replacing any file there only on success).
/// Throws FormatError/IoError/UsageError; on any failure nothing is left at outPath. With
/// opts.group, every rank calls it and the store is the one a single process writes, byte for
/// byte but for the creation time; the summary's totals are complete on rank 0.
/// NaN voxels become the background value and +-Inf the largest finite float of that sign;
/// both are counted in the summary and the metadata.
BuildSummary buildStore(VolumeSource& src, const std::string& outPath, const BuildOptions& opts);

/// Mean of n integer values rounded to nearest, ties toward +infinity: floor((2*sum + n) / 2n).
inline int64_t roundedMean(int64_t sum, int64_t n) {
    int64_t num = 2 * sum + n, den = 2 * n;
    int64_t q = num / den;
    if ((num % den != 0) && ((num < 0) != (den < 0))) --q;
    return q;
}

}  // namespace brickray
