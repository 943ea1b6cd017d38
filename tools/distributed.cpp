#include "tools/distributed.h"

#include <IceT.h>
#include <IceTMPI.h>
#include <mpi.h>
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/error.h"
#include "core/log.h"
#include "ingest/pyramid_builder.h"
#include "render/decompose.h"
#include "render/fusion.h"
#include "render/transfer_function.h"
#include "tools/scene_render.h"

namespace brickray::cli::dist {

namespace {

bool gActive = false;

using Clock = std::chrono::steady_clock;
double msSince(Clock::time_point t) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

void mpiCheck(int rc, const char* what) {
    if (rc != MPI_SUCCESS) throw Error(fmt::format("MPI: {} failed (error {})", what, rc));
}

/// How the parts of a mode are composited.
enum class Rule { Over, Max, Min, Nearest, Sum };

Rule ruleOf(Mode m) {
    switch (m) {
        case Mode::Dvr:
            return Rule::Over;
        case Mode::Mip:
            return Rule::Max;
        case Mode::MinIp:
            return Rule::Min;
        case Mode::Iso:
            return Rule::Nearest;
        case Mode::Average:
        case Mode::Drr:
            return Rule::Sum;
        default:
            throw UsageError(fmt::format(
                "--mode {}: cannot be composited exactly from the ranks' parts (its result depends "
                "on what lies in front of each sample in other ranks: first local maxima, MIDA's "
                "running maximum, MIP-DVR's blend, depth thresholds); render it on one process",
                modeName(m)));
    }
}

const char* ruleName(Rule r) {
    switch (r) {
        case Rule::Over:
            return "icet-blend-ordered";
        case Rule::Max:
            return "icet-z-buffer-on-maximum";
        case Rule::Min:
            return "icet-z-buffer-on-minimum";
        case Rule::Nearest:
            return "icet-z-buffer-on-hit-distance";
        case Rule::Sum:
            return "mpi-sum";
    }
    return "";
}

/// IceT over the world communicator: one tile (the whole image) shown by rank 0.
class IceTSession {
  public:
    IceTSession(uint32_t w, uint32_t h) : mW(w), mH(h) {
        IceTCommunicator comm = icetCreateMPICommunicator(MPI_COMM_WORLD);
        mCtx = icetCreateContext(comm);
        icetDestroyMPICommunicator(comm);  // the context keeps its own duplicate
        icetDiagnostics(ICET_DIAG_ERRORS | ICET_DIAG_ALL_NODES);
        icetResetTiles();
        icetAddTile(0, 0, IceTSizeType(w), IceTSizeType(h), 0);
        icetStrategy(ICET_STRATEGY_SEQUENTIAL);
        icetSingleImageStrategy(ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC);
        icetSetColorFormat(ICET_IMAGE_COLOR_RGBA_FLOAT);
    }
    ~IceTSession() { icetDestroyContext(mCtx); }

    /// Composites RGBA float colour (premultiplied) with depth (z-buffer: the nearest wins) or
    /// without (ordered blend, front to back in `order`). Rank 0 gets the colour (and depth).
    void composite(const std::vector<float>& colour, const std::vector<float>* depth,
                   const std::vector<int>& order, std::vector<float>& colourOut,
                   std::vector<float>* depthOut) {
        if (depth) {
            icetSetDepthFormat(ICET_IMAGE_DEPTH_FLOAT);
            icetCompositeMode(ICET_COMPOSITE_MODE_Z_BUFFER);
            icetDisable(ICET_ORDERED_COMPOSITE);
            icetDisable(ICET_COMPOSITE_ONE_BUFFER);  // the depth comes back too (aux values)
        } else {
            icetSetDepthFormat(ICET_IMAGE_DEPTH_NONE);
            icetCompositeMode(ICET_COMPOSITE_MODE_BLEND);
            icetEnable(ICET_ORDERED_COMPOSITE);
            std::vector<IceTInt> o(order.begin(), order.end());
            icetCompositeOrder(o.data());
        }
        const IceTDouble identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
        const IceTFloat background[4] = {0, 0, 0, 0};
        const IceTInt viewport[4] = {0, 0, IceTInt(mW), IceTInt(mH)};
        IceTImage img = icetCompositeImage(colour.data(), depth ? depth->data() : nullptr, viewport,
                                           identity, identity, background);
        if (rank() != 0) return;
        if (icetImageIsNull(img) || size_t(icetImageGetNumPixels(img)) != size_t(mW) * mH)
            throw Error("IceT: no composited image on rank 0");
        const IceTFloat* c = icetImageGetColorcf(img);
        colourOut.assign(c, c + size_t(mW) * mH * 4);
        if (depth && depthOut) {
            const IceTFloat* z = icetImageGetDepthcf(img);
            if (!z) throw Error("IceT: no composited depth on rank 0");
            depthOut->assign(z, z + size_t(mW) * mH);
        }
    }
    double compositeMs() const {
        IceTDouble t = 0;
        icetGetDoublev(ICET_COMPOSITE_TIME, &t);
        return t * 1000.0;
    }

  private:
    uint32_t mW, mH;
    IceTContext mCtx;
};

/// Every rank's JSON text, at rank 0 (in rank order).
std::vector<nlohmann::json> gatherJson(const nlohmann::json& mine) {
    const std::string text = mine.dump();
    const int n = size();
    int len = int(text.size());
    std::vector<int> lens(static_cast<size_t>(n), 0), offsets(static_cast<size_t>(n), 0);
    mpiCheck(MPI_Gather(&len, 1, MPI_INT, lens.data(), 1, MPI_INT, 0, MPI_COMM_WORLD), "gather");
    std::string all;
    if (rank() == 0) {
        for (int i = 1; i < n; ++i)
            offsets[size_t(i)] = offsets[size_t(i - 1)] + lens[size_t(i - 1)];
        all.resize(size_t(offsets.back() + lens.back()));
    }
    mpiCheck(MPI_Gatherv(text.data(), len, MPI_CHAR, all.data(), lens.data(), offsets.data(),
                         MPI_CHAR, 0, MPI_COMM_WORLD),
             "gatherv");
    std::vector<nlohmann::json> out;
    if (rank() == 0)
        for (int i = 0; i < n; ++i)
            out.push_back(nlohmann::json::parse(
                all.substr(size_t(offsets[size_t(i)]), size_t(lens[size_t(i)]))));
    return out;
}

/// BuildGroup over MPI_COMM_WORLD: byte strings of any length (sent in pieces of at most
/// 1 GiB, MPI's counts being int).
class MpiBuildGroup final : public BuildGroup {
  public:
    int rank() const override { return dist::rank(); }
    int size() const override { return dist::size(); }
    std::vector<std::string> gather(const std::string& mine) override {
        std::vector<std::string> all;
        if (rank() != 0) {
            send(mine, 0);
            return all;
        }
        all.resize(size_t(size()));
        all[0] = mine;
        for (int r = 1; r < size(); ++r) all[size_t(r)] = receive(r);
        return all;
    }
    std::vector<std::string> allGather(const std::string& mine) override {
        std::vector<std::string> all = gather(mine);
        all.resize(size_t(size()));
        for (std::string& part : all) broadcast(part);
        return all;
    }

  private:
    static constexpr uint64_t kPiece = uint64_t(1) << 30;
    static void send(const std::string& bytes, int to) {
        uint64_t n = bytes.size();
        mpiCheck(MPI_Send(&n, 1, MPI_UINT64_T, to, 0, MPI_COMM_WORLD), "send");
        for (uint64_t at = 0; at < n; at += kPiece)
            mpiCheck(MPI_Send(bytes.data() + at, int(std::min(kPiece, n - at)), MPI_BYTE, to, 1,
                              MPI_COMM_WORLD),
                     "send");
    }
    static std::string receive(int from) {
        uint64_t n = 0;
        mpiCheck(MPI_Recv(&n, 1, MPI_UINT64_T, from, 0, MPI_COMM_WORLD, MPI_STATUS_IGNORE),
                 "receive");
        std::string bytes(size_t(n), '\0');
        for (uint64_t at = 0; at < n; at += kPiece)
            mpiCheck(MPI_Recv(bytes.data() + at, int(std::min(kPiece, n - at)), MPI_BYTE, from, 1,
                              MPI_COMM_WORLD, MPI_STATUS_IGNORE),
                     "receive");
        return bytes;
    }
    static void broadcast(std::string& bytes) {
        uint64_t n = bytes.size();
        mpiCheck(MPI_Bcast(&n, 1, MPI_UINT64_T, 0, MPI_COMM_WORLD), "broadcast");
        bytes.resize(size_t(n));
        for (uint64_t at = 0; at < n; at += kPiece)
            mpiCheck(MPI_Bcast(bytes.data() + at, int(std::min(kPiece, n - at)), MPI_BYTE, 0,
                               MPI_COMM_WORLD),
                     "broadcast");
    }
};

uint64_t peakRssBytes() {
    struct rusage ru {};
    getrusage(RUSAGE_SELF, &ru);
    return uint64_t(ru.ru_maxrss) * 1024;
}

}  // namespace

Session::Session(int& argc, char**& argv) {
    if (!launchedByMpi()) return;
    if (MPI_Init(&argc, &argv) != MPI_SUCCESS) {
        std::fprintf(stderr, "brickray: MPI_Init failed\n");
        std::exit(1);
    }
    gActive = true;
}

Session::~Session() {
    if (gActive) MPI_Finalize();
    gActive = false;
}

bool active() { return gActive; }

int rank() {
    int r = 0;
    if (gActive) MPI_Comm_rank(MPI_COMM_WORLD, &r);
    return r;
}

int size() {
    int n = 1;
    if (gActive) MPI_Comm_size(MPI_COMM_WORLD, &n);
    return n;
}

void abortAll(int code) {
    if (gActive) MPI_Abort(MPI_COMM_WORLD, code);
    std::exit(code);
}

RenderImage render(Scene&& sc, SceneRenderer& renderer, int maxFrames, ProgressReporter& progress,
                   nlohmann::json& st) {
    const auto t0 = Clock::now();
    const int me = rank(), n = size();
    const RenderSettings base = sc.fusion.base;
    const Rule rule = ruleOf(base.mode);
    // A rank's light grid would see only the bricks its region holds: shadows and occlusion
    // from the other ranks' parts are not exchanged.
    if (sc.resolved.lit())
        throw UsageError(
            "--shadows and --ao: not under MPI (a rank's light rays would see only its own "
            "region); render on one process");
    if (!base.meshes.empty())
        throw UsageError(
            "--mesh: not under MPI (meshes are composited per ray, not per region); render on "
            "one process");
    if (sc.fused) {
        // Intermixed volumes split in the first store's voxel space, composited in DVR.
        if (base.mode != Mode::Dvr)
            throw UsageError(fmt::format(
                "--mode {}: fused scenes render in dvr under MPI (a fused MIP mixes each "
                "volume's maximum, not one extremum); render it on one process",
                modeName(base.mode)));
        for (const FusionLayer& l : sc.fusion.layers)
            if (l.overlay)
                throw UsageError(fmt::format(
                    "--overlay {}: overlays are drawn over the fused image on one process; "
                    "not under MPI",
                    l.name));
        if (FusionRenderer::variantName(sc.fusion).rfind("fuse", 0) != 0)
            throw UsageError("this fused scene draws one volume: render that store alone");
        sc.fusion.base.background = {0, 0, 0};  // composed after compositing
    }
    const ResolvedSettings resolved = sc.resolved;
    const StoreMeta meta = sc.stores[0]->meta();
    const uint32_t W = base.camera.width, H = base.camera.height;
    const size_t pixels = size_t(W) * H;

    // This rank's region, the same split on every rank (it depends on the stores alone): over
    // the first store's grid, balanced by the bytes of every volume of the scene.
    std::vector<const Store*> stores;
    std::vector<Mat4> worldFromVoxel;
    if (sc.fused) {
        for (const FusionLayer& l : sc.fusion.layers) {
            stores.push_back(l.store);
            worldFromVoxel.push_back(l.registration * l.store->meta().affine);
        }
    } else {
        stores.push_back(sc.stores[0].get());
        worldFromVoxel.push_back(sc.stores[0]->meta().affine);
    }
    const KdDecomposition kd = decomposeScene(stores, worldFromVoxel, n);
    const std::vector<int> order = kd.visibilityOrder(base.camera, meta.affine);
    sc.fusion.base.region = kd.renderRegion(me);
    const Annotations annotations = sc.annotations;
    const TransferFunction annotationTf = sc.annotationTf;
    sc.annotations = {};
    renderer.setDeviceRank(me);

    const FusionSettings regionSettings = sc.fusion;
    nlohmann::json mine;
    RenderImage part = renderer.render(std::move(sc), maxFrames, false, progress, mine);
    uint64_t redrawn = 0;
    if (rule == Rule::Over && n > 1) {
        // Early ray termination as the whole ray has it: the transmittance in front of each
        // pixel (a product over the ranks before this one in visibility order) says where a
        // ray stops. Behind an opaque front nothing is added; the rank where a ray reaches the
        // threshold redraws it from the opacity in front, stopping where the whole ray would.
        int position = 0;
        for (int i = 0; i < n; ++i)
            if (order[size_t(i)] == me) position = i;
        MPI_Comm ordered;
        mpiCheck(MPI_Comm_split(MPI_COMM_WORLD, 0, position, &ordered), "comm split");
        std::vector<float> trans(pixels), front(pixels, 1.f);
        for (size_t i = 0; i < pixels; ++i) trans[i] = 1.f - part.rgba[i * 4 + 3];
        const int rc =
            MPI_Exscan(trans.data(), front.data(), int(pixels), MPI_FLOAT, MPI_PROD, ordered);
        MPI_Comm_free(&ordered);
        mpiCheck(rc, "exscan");
        if (position == 0) std::fill(front.begin(), front.end(), 1.f);
        const float ert = float(base.terminateOpacity);
        std::vector<float> redo(pixels, -1.f);
        for (size_t i = 0; i < pixels; ++i) {
            const float tf = front[i], a = part.rgba[i * 4 + 3];
            if (tf <= 1.f - ert) {
                std::fill_n(&part.rgba[i * 4], 4, 0.f);
            } else if (tf < 1.f && 1.f - tf * (1.f - a) >= ert) {
                redo[i] = 1.f - tf;
                ++redrawn;
            }
        }
        if (redrawn > 0) {
            RenderImage again = renderer.renderBehind(regionSettings, redo, maxFrames, progress);
            for (size_t i = 0; i < pixels; ++i)
                if (redo[i] >= 0) std::copy_n(&again.rgba[i * 4], 4, &part.rgba[i * 4]);
        }
    }
    const double renderMs = msSince(t0);
    const auto tWait = Clock::now();
    mpiCheck(MPI_Barrier(MPI_COMM_WORLD), "barrier");
    const double waitMs = msSince(tWait);

    // ---- Composite --------------------------------------------------------------------------
    const auto tc = Clock::now();
    RenderImage img;
    img.width = W;
    img.height = H;
    if (me == 0) {
        img.rgba.assign(pixels * 4, 0.f);
        img.aux.assign(pixels * 4, 0.f);
        for (size_t i = 0; i < pixels; ++i) img.aux[i * 4] = img.aux[i * 4 + 1] = -1.f;
    }
    double icetMs = 0;
    std::vector<float> colour;  // composited premultiplied colour over nothing (rank 0)
    const auto& bg = base.background;
    if (rule == Rule::Sum) {
        // Partial integrals (x: of the value or mu, y: length) summed over the ranks.
        std::vector<float> mineSums(pixels * 2), sums(me == 0 ? pixels * 2 : 0);
        for (size_t i = 0; i < pixels; ++i) {
            mineSums[i * 2] = part.rgba[i * 4];
            mineSums[i * 2 + 1] = part.rgba[i * 4 + 1];
        }
        mpiCheck(MPI_Reduce(mineSums.data(), sums.data(), int(pixels * 2), MPI_FLOAT, MPI_SUM, 0,
                            MPI_COMM_WORLD),
                 "reduce");
        if (me == 0) {
            // The shader's resolve (raycast.comp, end of main) on the sums.
            const TfTables t = buildTfTables(resolved.tf, meta, false, false, 4096);
            auto toStored = [&](double v) { return (v - meta.valueOffset) / meta.valueScale; };
            const float wlo = float(toStored(resolved.windowLo));
            const float wscale =
                float(1 / (toStored(resolved.windowHi) - toStored(resolved.windowLo)));
            const float tlo = float(t.storedLo);
            const float tper = float((t.entries - 1) / (t.storedHi - t.storedLo));
            const bool needsTf = resolved.classify != Classify::None;
            colour.assign(pixels * 4, 0.f);
            for (size_t i = 0; i < pixels; ++i) {
                const float sum = sums[i * 2], len = sums[i * 2 + 1];
                float C[3] = {0, 0, 0}, A = 0;
                if (base.mode == Mode::Drr) {
                    A = 1.f - std::exp(-sum);
                    C[0] = C[1] = C[2] = A;
                    img.aux[i * 4 + 2] = sum;
                } else if (len > 0) {
                    const float v = sum / len;
                    img.aux[i * 4 + 2] = v;
                    if (needsTf) {
                        const float nE = float(t.entries);
                        const float x = std::clamp((v - tlo) * tper, 0.f, nE - 1.f);
                        const int k = std::min(int(x), int(t.entries) - 2);
                        const float f = x - float(k);
                        float q[4];
                        for (int c = 0; c < 4; ++c)
                            q[c] = t.data[size_t(k)][size_t(c)] * (1 - f) +
                                   t.data[size_t(k + 1)][size_t(c)] * f;
                        for (int c = 0; c < 3; ++c) C[c] = q[c] * q[3];
                        A = q[3];
                    } else {
                        A = std::clamp((v - wlo) * wscale, 0.f, 1.f);
                        C[0] = C[1] = C[2] = A;
                    }
                }
                for (int c = 0; c < 3; ++c) colour[i * 4 + size_t(c)] = C[c];
                colour[i * 4 + 3] = A;
            }
        }
    } else if (rule == Rule::Over) {
        IceTSession ice(W, H);
        ice.composite(part.rgba, nullptr, order, colour, nullptr);
        icetMs = ice.compositeMs();
    } else {
        // Depth compositing on a key in [0, 0.5] (1: nothing there): the extremum (MIP: the
        // largest value nearest) or the hit distance, scaled by its range over all ranks.
        // The pixel's value to composite on, where this rank has one.
        auto keyed = [&](size_t i, float& v) {
            if (rule == Rule::Nearest) {
                v = part.aux[i * 4];
                return v >= 0 && part.rgba[i * 4 + 3] > 0;
            }
            v = part.aux[i * 4 + 2];
            return part.aux[i * 4 + 3] > 0;
        };
        float lo = 3e38f, hi = -3e38f, v = 0;
        for (size_t i = 0; i < pixels; ++i)
            if (keyed(i, v)) lo = std::min(lo, v), hi = std::max(hi, v);
        float range[2] = {-lo, hi}, global[2];
        mpiCheck(MPI_Allreduce(range, global, 2, MPI_FLOAT, MPI_MAX, MPI_COMM_WORLD), "allreduce");
        const float glo = -global[0], ghi = global[1];
        const float span = ghi > glo ? ghi - glo : 1.f;
        std::vector<float> depth(pixels, 1.f);
        for (size_t i = 0; i < pixels; ++i) {
            if (!keyed(i, v)) continue;
            const float key = rule == Rule::Max ? (ghi - v) / span : (v - glo) / span;
            depth[i] = 0.5f * std::clamp(key, 0.f, 1.f);
        }
        std::vector<float> depthOut;
        IceTSession ice(W, H);
        ice.composite(part.rgba, &depth, order, colour, &depthOut);
        icetMs = ice.compositeMs();
        if (me == 0)
            for (size_t i = 0; i < pixels; ++i) {
                if (depthOut[i] >= 1.f) continue;
                const float key = depthOut[i] * 2.f;
                if (rule == Rule::Nearest)
                    img.aux[i * 4] = glo + key * span;
                else
                    img.aux[i * 4 + 2] = rule == Rule::Max ? ghi - key * span : glo + key * span;
            }
    }
    // Samples per pixel, summed (the empty-image diagnosis and the stats).
    {
        std::vector<float> s(pixels), total(me == 0 ? pixels : 0);
        for (size_t i = 0; i < pixels; ++i) s[i] = part.aux[i * 4 + 3];
        mpiCheck(
            MPI_Reduce(s.data(), total.data(), int(pixels), MPI_FLOAT, MPI_SUM, 0, MPI_COMM_WORLD),
            "reduce");
        if (me == 0)
            for (size_t i = 0; i < pixels; ++i) img.aux[i * 4 + 3] = total[i];
    }
    if (me == 0) {
        // The background under what the composite left uncovered.
        for (size_t i = 0; i < pixels; ++i) {
            const float A = colour[i * 4 + 3];
            for (int c = 0; c < 3; ++c)
                img.rgba[i * 4 + size_t(c)] =
                    colour[i * 4 + size_t(c)] + (1.f - A) * float(bg[size_t(c)]);
            img.rgba[i * 4 + 3] = A;
        }
        drawAnnotations(img, base.camera, annotations, annotationTf);
    }
    const double compositeMs = msSince(tc);

    // ---- Statistics ----------------------------------------------------------------------
    const KdDecomposition::Region& reg = kd.regions[size_t(me)];
    nlohmann::json r = {{"rank", me},
                        {"region_bricks", {{"lo", reg.lo}, {"hi", reg.hi}}},
                        {"region_weight", reg.weight},
                        {"render_ms", renderMs},
                        {"wait_ms", waitMs},
                        {"composite_ms", compositeMs},
                        {"peak_rss_bytes", peakRssBytes()},
                        {"redrawn_pixels", redrawn},
                        {"samples", part.samples()}};
    for (const char* k :
         {"device", "frames", "converged", "saturated", "gpu_ms_total", "last_frame_ms",
          "bricks_used_last_frame_per_level", "bricks_requested_per_level", "paging"})
        if (mine.contains(k)) r[k] = mine[k];
    std::vector<nlohmann::json> all = gatherJson(r);
    if (me == 0) {
        for (const char* k : {"mode", "image", "renderer", "variant"})
            if (mine.contains(k)) st[k] = mine[k];
        uint64_t bytesRead = 0;
        double renderMax = 0;
        for (const nlohmann::json& j : all) {
            if (j.contains("paging")) bytesRead += j["paging"].value("bytes_read", uint64_t(0));
            renderMax = std::max(renderMax, j.value("render_ms", 0.0));
        }
        st["mpi"] = {{"ranks", n},
                     {"composite", ruleName(rule)},
                     {"split_align_level", kd.alignLevel},
                     {"visibility_order", order},
                     {"render_ms_max", renderMax},
                     {"composite_ms", compositeMs},
                     {"icet_composite_ms", icetMs},
                     {"bytes_read_total", bytesRead}};
        st["render_ms"] = renderMax;
        st["ranks"] = all;
    }
    return img;
}

std::unique_ptr<BuildGroup> buildGroup() { return std::make_unique<MpiBuildGroup>(); }

}  // namespace brickray::cli::dist
