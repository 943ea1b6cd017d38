// brickray: out-of-core volume renderer CLI. Exit codes: 0 success, 1 runtime failure, 2 usage.
#include <algorithm>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <map>

#include "commands.h"
#include "core/error.h"
#include "core/log.h"
#include "tools/distributed.h"
#include "tools/flags.h"

namespace {

/// How many processes an MPI launcher started together (1 when none did).
[[maybe_unused]] int launchedRanks() {
    for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE"})
        if (const char* s = std::getenv(v)) return std::max(1, std::atoi(s));
    return 1;
}

}  // namespace

int main(int argc, char** argv) {
    // A file-size limit (ulimit -f) must surface as a write error, not kill the process.
    std::signal(SIGXFSZ, SIG_IGN);
#ifdef BRICKRAY_HAVE_MPI
    brickray::cli::dist::Session mpi(argc, argv);
    const int ranks = brickray::cli::dist::size();
    const int rank = brickray::cli::dist::rank();
    // A failed rank ends them all: the others would wait for it in the composite.
    auto fail = [&](int code) {
        if (ranks > 1) brickray::cli::dist::abortAll(code);
        return code;
    };
    const std::string who = ranks > 1 ? fmt::format(" (rank {} of {})", rank, ranks) : "";
#else
    const int ranks = 1, rank = 0;
    auto fail = [](int code) { return code; };
    const std::string who;
    if (launchedRanks() > 1) {
        std::fprintf(stderr,
                     "brickray: started as %d MPI processes, but this build has no MPI "
                     "(install libopenmpi-dev openmpi-bin paraview-dev and rebuild)\n",
                     launchedRanks());
        return 2;
    }
#endif
    CLI::App app{"brickray: out-of-core volume rendering (ingest, inspect, render)"};
    app.require_subcommand(1);
    app.set_version_flag("--version", "brickray 0.1.0");
    bool quiet = false, verbose = false;
    app.add_flag("-q,--quiet", quiet, "no progress or informational messages");
    app.add_flag("-v,--verbose", verbose, "debug messages");
    std::map<CLI::App*, brickray::cli::Run> runs;
    auto add = [&](const char* name, const char* help, auto fn) {
        CLI::App* sub = app.add_subcommand(name, help);
        sub->add_flag("-q,--quiet", quiet, "no progress or informational messages");
        runs[sub] = fn(*sub);
    };
    add("ingest", "build a brick store from a volume", brickray::cli::addIngest);
    add("info", "describe a brick store", brickray::cli::addInfo);
    add("verify", "check a store's checksums, index and every brick", brickray::cli::addVerify);
    add("extract", "reassemble voxels of one level from the bricks", brickray::cli::addExtract);
    add("generate", "write a procedural volume to .raw/.nii", brickray::cli::addGenerate);
    add("render", "render a store to an image (GPU raycaster or CPU reference)",
        brickray::cli::addRender);
    add("view", "the streaming viewer (window), or a scripted session", brickray::cli::addView);
    add("movie", "a turntable or scripted camera path as a video (ffmpeg) or PNG frames",
        brickray::cli::addMovie);
    add("slice", "a slice through one store or a fused scene (axial, coronal, sagittal, oblique)",
        brickray::cli::addSlice);
    add("register", "register a moving store onto a fixed one (mutual information)",
        brickray::cli::addRegister);
    add("mesh", "isosurfaces of a store (or label surfaces) as OBJ or PLY", brickray::cli::addMesh);
    add("tf", "write a transfer function (preset, ParaView preset, Slicer .vp) as JSON",
        brickray::cli::addTf);
    add("bench", "benchmarks (JSON on stdout)", brickray::cli::addBench);
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        int code = app.exit(e);
        return code == 0 ? 0 : 2;
    }
    brickray::setLogLevel(quiet     ? brickray::LogLevel::Warn
                          : verbose ? brickray::LogLevel::Debug
                                    : brickray::LogLevel::Info);
    std::string command;
    try {
        for (auto& [sub, run] : runs)
            if (sub->parsed()) {
                command = sub->get_name();
                if (ranks > 1 && command != "render" && command != "ingest")
                    throw brickray::UsageError(fmt::format(
                        "'{}' runs on one process; under mpirun only 'render' and 'ingest' are "
                        "distributed",
                        command));
                // A distributed ingest reports from rank 0; the others only say what fails.
                if (ranks > 1 && rank != 0 && command == "ingest")
                    brickray::setLogLevel(brickray::LogLevel::Warn);
                return run();
            }
    } catch (const brickray::UsageError& e) {
        // The library names its settings by field; the user typed flags.
        std::fprintf(stderr, "brickray%s: %s\n", who.c_str(),
                     brickray::cli::messageOf(command, e).c_str());
        return fail(2);
    } catch (const brickray::Error& e) {
        std::fprintf(stderr, "brickray%s: %s\n", who.c_str(),
                     brickray::cli::messageOf(command, e).c_str());
        return fail(1);
    } catch (const std::bad_alloc&) {
        std::fprintf(stderr, "brickray%s: out of memory (lower --memory-budget?)\n", who.c_str());
        return fail(1);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "brickray%s: internal error: %s\n", who.c_str(), e.what());
        return fail(1);
    }
    return 2;
}
