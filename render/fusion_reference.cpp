#include "render/fusion_reference.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include "core/error.h"
#include "render/mesh_trace.h"

namespace brickray {

namespace {

struct RefLayer {
    const FusionLayer* l;
    const DenseVolume* vol;
    LayerRole role;
    Mat4 inv;  // world -> level-0 voxel
    TransferFunction tf;
    std::vector<std::array<float, 4>> lut;
    double scale, offset;
    bool grey = false;  // MIP without a TF: the grey window
    double wlo = 0, winv = 1;
};

double labelId(const DenseVolume& v, const Vec3d& u, int dx, int dy, int dz) {
    auto idx = [](double c, int o, int n) {
        return std::clamp<int64_t>(int64_t(std::floor(c)) + o, 0, n - 1);
    };
    return std::round(
        v.at(idx(u[0], dx, v.dims[0]), idx(u[1], dy, v.dims[1]), idx(u[2], dz, v.dims[2])));
}

std::array<double, 4> lutAt(const RefLayer& r, double id) {
    if (id < 0 || id >= double(r.lut.size())) return {0, 0, 0, 0};
    const auto& e = r.lut[size_t(id)];
    return {e[0], e[1], e[2], e[3]};
}

void fusedPixel(const FusionSettings& fs, const std::vector<RefLayer>& L, const MeshTracer* tracer,
                const Vec3d& origin, const Vec3d& dir, float* rgba, float* aux) {
    const RenderSettings& b = fs.base;
    const size_t n = L.size();
    std::vector<Vec3d> o(n), d(n);
    std::vector<double> vn(n), vf(n);
    double tn = 1e300, tf = -1e300, ds = 1e300;
    for (size_t v = 0; v < n; ++v) {
        const VolumeRay r = volumeRay(L[v].inv, L[v].vol->dims, origin, dir);
        o[v] = r.o;
        d[v] = r.d;
        vn[v] = r.tn;
        vf[v] = r.tf;
        ds = std::min(ds, b.camera.stepVoxels / norm(d[v]));
        if (r.tf > r.tn && L[v].role != LayerRole::Mask)
            tn = std::min(tn, r.tn), tf = std::max(tf, r.tf);
    }
    (void)clipRay(b.clips, origin, dir, tn, tf);
    Vec3d C{0, 0, 0};
    double A = 0, hitT = -1, samples = 0;
    std::vector<double> best(n, -1e300);
    std::vector<bool> seen(n, false);
    const bool mip = b.mode == Mode::Mip;
    const bool shadeOn = b.shade && !mip;
    // Meshes (as the single-volume reference): before every sample at or past their hit, no
    // sample past the first opaque one, shaded by the headlight.
    const std::vector<MeshHit> hits =
        tracer ? tracer->hits(origin, dir, b.meshLayers) : std::vector<MeshHit>{};
    size_t nextHit = 0;
    const double tEnd = firstOpaqueT(hits, tf);
    auto meshesBefore = [&](double t) {
        for (; nextHit < hits.size() && hits[nextHit].t <= t; ++nextHit) {
            const MeshHit& h = hits[nextHit];
            const Vec3d nf = dot(h.normal, dir) > 0 ? scale(h.normal, -1) : h.normal;
            const Vec3d c = shadeHeadlight(b, {h.color[0], h.color[1], h.color[2]}, nf, dir);
            C = add(C, scale(c, (1 - A) * h.color[3]));
            A += (1 - A) * h.color[3];
            if (hitT < 0 && A >= 0.5) hitT = h.t;
        }
    };
    for (int64_t k = 0; tf > tn; ++k) {
        const double t = tn + (double(k) + 0.5) * ds;
        if (!(t < tEnd)) break;
        bool masked = false;
        double alpha = 0, aSum = 0;
        Vec3d cSum{0, 0, 0};
        struct Hit {
            size_t v;
            double value;
            Vec3d grad;
        };
        std::vector<Hit> live;
        for (size_t v = 0; v < n; ++v) {
            const RefLayer& r = L[v];
            if (masked && r.role != LayerRole::Mask) continue;
            if (t < vn[v] || t >= vf[v]) {
                if (r.role == LayerRole::Mask) masked = true;
                continue;
            }
            const Vec3d u = add(o[v], scale(d[v], t));
            if (r.role == LayerRole::Intensity) {
                const double s = r.vol->sample(u[0] - 0.5, u[1] - 0.5, u[2] - 0.5);
                Vec3d g{0, 0, 0};
                if (shadeOn)
                    g = centralGradient(
                        [&](const Vec3d& p) {
                            return r.vol->sample(p[0] - 0.5, p[1] - 0.5, p[2] - 0.5);
                        },
                        u, r.inv);
                live.push_back({v, s, g});
                continue;
            }
            double id = labelId(*r.vol, u, 0, 0, 0);
            if (r.role == LayerRole::Mask) {
                if (lutAt(r, id)[3] <= 0) masked = true;
                continue;
            }
            if (r.l->outline) {
                bool edge = false;
                for (int a = 0; a < 6; ++a) {
                    int off[3] = {0, 0, 0};
                    off[a >> 1] = (a & 1) ? 1 : -1;
                    edge = edge || labelId(*r.vol, u, off[0], off[1], off[2]) != id;
                }
                if (!edge) id = -1;
            }
            live.push_back({v, id, {0, 0, 0}});
        }
        if (masked) continue;
        for (const Hit& h : live) {
            const RefLayer& r = L[h.v];
            ++samples;
            seen[h.v] = true;
            if (mip) {
                if (r.role == LayerRole::Intensity && h.value > best[h.v]) {
                    best[h.v] = h.value;
                    if (h.v == 0) hitT = t;
                }
                continue;
            }
            Rgba q;
            double refMm = 1;
            if (r.role == LayerRole::Intensity) {
                q = r.tf.eval(h.value * r.scale + r.offset);
                refMm = r.tf.distanceMm;
            } else {
                q = lutAt(r, h.value);
            }
            const double a = correctOpacity(std::min(1.0, q[3] * r.l->weight), ds, refMm);
            if (a <= 0) continue;
            Vec3d col{q[0], q[1], q[2]};
            if (shadeOn && r.role == LayerRole::Intensity)
                col = shadeHeadlight(b, col, h.grad, dir);
            alpha += a * (1 - alpha);
            aSum += a;
            cSum = add(cSum, scale(col, a));
        }
        if (!mip && aSum > 0) {
            meshesBefore(t);
            C = add(C, scale(cSum, (1 - A) * alpha / aSum));
            A += (1 - A) * alpha;
            if (hitT < 0 && A >= 0.5) hitT = t;
            if (A >= b.terminateOpacity) break;
        }
    }
    if (!mip) meshesBefore(1e300);
    if (mip) {
        double alpha = 0, aSum = 0;
        Vec3d cSum{0, 0, 0};
        for (size_t v = 0; v < n; ++v) {
            if (!seen[v] || L[v].role != LayerRole::Intensity) continue;
            Rgba q;
            if (L[v].grey) {
                const double g = std::clamp((best[v] - L[v].wlo) * L[v].winv, 0.0, 1.0);
                q = {1, 1, 1, g};
            } else {
                q = L[v].tf.eval(best[v] * L[v].scale + L[v].offset);
            }
            const double a = std::clamp(q[3] * L[v].l->weight, 0.0, 1.0);
            alpha += a * (1 - alpha);
            aSum += a;
            cSum = add(cSum, scale({q[0], q[1], q[2]}, a));
        }
        A = alpha;
        C = aSum > 0 ? scale(cSum, A / aSum) : Vec3d{0, 0, 0};
    }
    for (int c = 0; c < 3; ++c) rgba[c] = float(C[size_t(c)]);
    rgba[3] = float(A);
    aux[0] = float(hitT), aux[1] = samples > 0 ? 0.f : -1.f, aux[2] = float(A);
    aux[3] = float(samples);
}

}  // namespace

RenderImage renderFusionReference(const FusionSettings& fs,
                                  const std::vector<const DenseVolume*>& volumes, int threads) {
    if (volumes.size() != fs.layers.size())
        throw UsageError("fusion reference: one dense volume per layer is needed");
    const FusionRenderer::Plan p = FusionRenderer::plan(fs);
    const Camera& cam = fs.base.camera;
    RenderImage img;
    img.width = cam.width;
    img.height = cam.height;
    img.rgba.assign(size_t(cam.width) * cam.height * 4, 0.f);
    img.aux.assign(size_t(cam.width) * cam.height * 4, 0.f);
    if (p.single) {
        const size_t i = p.fused[0];
        img = renderReference(*fs.layers[i].store, *volumes[i], p.settings[i], threads,
                              fs.layers[i].registration);
    } else if (!p.fused.empty()) {
        std::vector<RefLayer> L;
        for (size_t i : p.fused) {
            const FusionLayer& l = fs.layers[i];
            const StoreMeta& m = l.store->meta();
            RefLayer r{&l,
                       volumes[i],
                       l.role,
                       (l.registration * m.affine).inverseAffine(),
                       l.role == LayerRole::Intensity ? p.resolved[i].tf : TransferFunction{},
                       l.role == LayerRole::Intensity ? decltype(RefLayer::lut){} : labelLut(l),
                       m.valueScale,
                       m.valueOffset};
            if (l.role == LayerRole::Intensity && fs.base.mode == Mode::Mip &&
                p.resolved[i].classify == Classify::None) {
                r.grey = true;
                r.wlo = (p.resolved[i].windowLo - m.valueOffset) / m.valueScale;
                r.winv = 1 / ((p.resolved[i].windowHi - m.valueOffset) / m.valueScale - r.wlo);
            }
            L.push_back(std::move(r));
        }
        std::optional<MeshTracer> tracer;
        if (!fs.base.meshes.empty()) tracer.emplace(fs.base.meshes);
        forEachPixel(cam, threads,
                     [&](uint32_t x, uint32_t y, const Vec3d& origin, const Vec3d& dir) {
                         const size_t i = (size_t(y) * cam.width + x) * 4;
                         fusedPixel(fs, L, tracer ? &*tracer : nullptr, origin, dir, &img.rgba[i],
                                    &img.aux[i]);
                     });
    }
    for (size_t li : p.overlays)
        composeOver(img,
                    renderReference(*fs.layers[li].store, *volumes[li], p.settings[li], threads,
                                    fs.layers[li].registration),
                    fs.layers[li].weight);
    addBackground(img, fs.base.background);
    return img;
}

}  // namespace brickray
