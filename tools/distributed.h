#pragma once
/// Distributed rendering over MPI ranks (`mpirun -np N brickray render ...`): the volume is
/// split by a k-d tree over its brick grid (render/decompose.h), each rank pages and renders
/// its region only (a region render, RenderSettings::region) and IceT composites the parts
/// sort-last: ordered "over" in the k-d visibility order for DVR, depth compositing for MIP and
/// MinIP (on the extremum) and iso (on the hit distance); average and DRR sum their partial
/// integrals (an MPI reduction: IceT has no additive mode). Fused scenes (DVR) split every
/// volume by the first store's k-d tree. Rank 0 writes the image and the stats of every rank.
/// One process under mpirun is the N = 1 case of the same code.
#include <cstdlib>
#include <memory>
#include <nlohmann/json.hpp>

#include "core/progress.h"
#include "render/raycaster.h"
#include "tools/scene.h"

namespace brickray {
class BuildGroup;
}
namespace brickray::cli {
class SceneRenderer;
}

namespace brickray::cli::dist {

/// Whether an MPI launcher (mpirun, mpiexec, srun) started this process.
inline bool launchedByMpi() {
    return std::getenv("OMPI_COMM_WORLD_SIZE") || std::getenv("PMI_SIZE") ||
           std::getenv("PMIX_RANK");
}

#ifdef BRICKRAY_HAVE_MPI
/// MPI for the process's lifetime when an MPI launcher started it (else nothing).
class Session {
  public:
    Session(int& argc, char**& argv);
    ~Session();
    Session(const Session&) = delete;
    Session& operator=(const Session&) = delete;
};
/// Whether MPI is initialised (launched by mpirun), this rank and the number of ranks.
bool active();
int rank();
int size();
/// Ends every rank (MPI_Abort) after this one failed: no rank is left waiting on it.
[[noreturn]] void abortAll(int code);

/// Renders the scene across the ranks; rank 0 returns the composited image (the others an
/// empty one) and fills st with every rank's statistics. Refuses what cannot be composited
/// exactly from per-rank parts (UsageError naming it).
RenderImage render(Scene&& sc, SceneRenderer& renderer, int maxFrames, ProgressReporter& progress,
                   nlohmann::json& st);

/// The ranks as the processes of one ingest (`mpirun -np N brickray ingest`).
std::unique_ptr<BuildGroup> buildGroup();
#endif

}  // namespace brickray::cli::dist
