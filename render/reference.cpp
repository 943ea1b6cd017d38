#include "render/reference.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <optional>
#include <thread>

#include "core/bytes.h"
#include "core/error.h"
#include "core/log.h"
#include "render/mesh_trace.h"

namespace brickray {

Vec3d shadeHeadlight(const RenderSettings& s, const Vec3d& color, const Vec3d& grad,
                     const Vec3d& dir) {
    const double gl = norm(grad);
    const double nl = gl <= 1e-20 ? 1 : std::abs(dot(grad, dir)) / gl;  // no normal: unlit
    const double spec = gl <= 1e-20 ? 0 : s.specular * std::pow(nl, s.shininess);
    Vec3d c = add(scale(color, s.ambient + s.diffuse * nl), {spec, spec, spec});
    for (double& v : c) v = std::min(v, 1.0);
    return c;
}

VolumeRay volumeRay(const Mat4& worldToVoxel, const Vec3i& dims, const Vec3d& origin,
                    const Vec3d& dir) {
    VolumeRay r;
    r.o = add(worldToVoxel.transformPoint(origin), {0.5, 0.5, 0.5});
    r.d = sub(add(worldToVoxel.transformPoint(add(origin, dir)), {0.5, 0.5, 0.5}), r.o);
    double tn = 0, tf = 1e300;
    for (size_t a = 0; a < 3; ++a) {
        const double hi = double(dims[a]), o = r.o[a], d = r.d[a];
        if (d == 0) {
            if (o < 0 || o > hi) tf = -1;
            continue;
        }
        double t0 = -o / d, t1 = (hi - o) / d;
        if (t0 > t1) std::swap(t0, t1);
        tn = std::max(tn, t0);
        tf = std::min(tf, t1);
    }
    r.tn = tn;
    r.tf = tf;
    return r;
}

int clipRay(const std::vector<ClipPlane>& clips, const Vec3d& origin, const Vec3d& dir, double& tn,
            double& tf) {
    int entered = -1;
    for (size_t i = 0; i < clips.size(); ++i) {
        const Vec3d& n = clips[i].normal;
        const double l = norm(n);
        const double f0 = dot(n, origin) / l + clips[i].offset / l, fd = dot(n, dir) / l;
        if (fd > 0) {
            const double te = -f0 / fd;
            if (te > tn) tn = te, entered = int(i);
        } else if (fd < 0) {
            tf = std::min(tf, -f0 / fd);
        } else if (f0 < 0) {
            tf = -1;
        }
    }
    return entered;
}

double correctOpacity(double a, double ds, double refMm) {
    if (a <= 0) return 0;
    if (a >= 1) return 1;
    return 1 - std::pow(1 - a, ds / refMm);
}

namespace {

using V3 = Vec3d;

struct Ctx {
    const DenseVolume& vol;
    const StoreMeta& meta;
    const ResolvedSettings& r;
    Mat4 inv;              // world -> level-0 voxel
    double scale, offset;  // data = stored * scale + offset
    double wlo, winv, iso, thr, drrK, tfDist;

    double toData(double s) const { return s * scale + offset; }
    /// Value at corner coordinates u (= voxel + 0.5).
    double value(const V3& u) const {
        if (r.s.nearest) {
            auto i = [](double c, int n) {
                return std::clamp<int64_t>(int64_t(std::floor(c)), 0, n - 1);
            };
            return vol.at(i(u[0], vol.dims[0]), i(u[1], vol.dims[1]), i(u[2], vol.dims[2]));
        }
        return vol.sample(u[0] - 0.5, u[1] - 0.5, u[2] - 0.5);
    }
    V3 gradient(const V3& u) const {
        return centralGradient([this](const V3& p) { return value(p); }, u, inv);
    }
    double grey(double v) const { return std::clamp((v - wlo) * winv, 0.0, 1.0); }
    Rgba tf(double v) const { return r.tf.eval(toData(v)); }
    double correct(double a, double ds) const { return correctOpacity(a, ds, tfDist); }
    /// Blinn-Phong headlight, clamped to [0, 1] (premultiplied colour stays <= alpha).
    V3 shade(const V3& color, const V3& grad, const V3& dir) const {
        return shadeHeadlight(r.s, color, grad, dir);
    }
    // ---- Lighting (shadows, AO): exact rays from every sample, at level 0 ----
    Mat4 fwd;                      // level-0 voxel -> world
    V3 lightVox{0, 0, 0};          // the light direction's corner-coordinate change per mm
    std::vector<V3> aoVox;         // the AO directions', likewise
    double shadowDs = 0;           // shadow ray step (mm)
    double aoDs = 0, aoInner = 0;  // AO step and inner radius (mm)
    int aoSteps = 0;
    V3 voxelDir(const V3& w) const {
        return {inv(0, 0) * w[0] + inv(0, 1) * w[1] + inv(0, 2) * w[2],
                inv(1, 0) * w[0] + inv(1, 1) * w[1] + inv(1, 2) * w[2],
                inv(2, 0) * w[0] + inv(2, 1) * w[1] + inv(2, 2) * w[2]};
    }
    bool clipped(const V3& u) const {
        const V3 w = fwd.transformPoint(sub(u, {0.5, 0.5, 0.5}));
        for (const ClipPlane& c : r.s.clips)
            if (dot(c.normal, w) + c.offset < 0) return true;
        return false;
    }
    /// Transmittance of the TF's opacity from u along dv over at most n steps of ds mm
    /// (samples at s0 + (j + 1/2) ds) to the volume's edge.
    double transmittance(const V3& u, const V3& dv, double s0, double ds, int64_t n) const {
        double T = 1;
        for (int64_t j = 0; j < n; ++j) {
            const V3 q = add(u, brickray::scale(dv, s0 + (double(j) + 0.5) * ds));
            bool inside = true;
            for (size_t a = 0; a < 3; ++a) inside &= q[a] >= 0 && q[a] <= double(vol.dims[a]);
            if (!inside) break;
            if (clipped(q)) continue;
            T *= 1 - correct(tf(value(q))[3], ds);
            if (T < 1e-9) return 0;
        }
        return T;
    }
    /// The lit colour of a DVR sample (raycast.comp lightSample, with exact rays).
    V3 light(const V3& color, const V3& grad, const V3& u, const V3& dir) const {
        const RenderSettings& s = r.s;
        const double T = s.shadows ? transmittance(u, lightVox, 0, shadowDs, INT64_MAX) : 1;
        double occ = 1;
        if (s.ao) {
            double sum = 0;
            for (const V3& dv : aoVox) sum += transmittance(u, dv, aoInner, aoDs, aoSteps);
            occ = std::min(1.0, 2 * sum / double(aoVox.size()));  // relative to a half space
        }
        const double gl = norm(grad);
        return litColor(color, occ, T, s.shade && gl > 1e-20, brickray::scale(grad, 1 / gl), dir);
    }
    /// Colour lit with occlusion occ and transmittance T (raycast.comp litColor): ambient x (1 -
    /// strength (1 - occ)) + T x (diffuse, and with a normal n two-sided Blinn-Phong's |n.l|
    /// diffuse and specular), clamped to [0, 1].
    V3 litColor(const V3& color, double occ, double T, bool hasNormal, const V3& n,
                const V3& dir) const {
        const RenderSettings& s = r.s;
        const double ambient = s.ambient * (1 - (s.ao ? s.aoStrength : 0) * (1 - occ));
        V3 c;
        if (!hasNormal) {
            c = brickray::scale(color, ambient + s.diffuse * T);
        } else {
            const V3 l = s.shadows ? r.lightDir : brickray::scale(dir, -1);
            const V3 h0 = sub(l, dir);
            const V3 h = brickray::scale(h0, 1 / norm(h0));
            const double nl = std::abs(dot(n, l)), nh = std::abs(dot(n, h));
            const double spec = s.specular * T * std::pow(nh, s.shininess);
            c = add(brickray::scale(color, ambient + s.diffuse * T * nl), {spec, spec, spec});
        }
        for (double& v : c) v = std::min(v, 1.0);
        return c;
    }
    /// Iso: whether the ray from u along world direction w meets the side of the iso value the
    /// viewer is not on (viewerAbove: the viewer's side is at or above it) between from and to
    /// mm (quarter-voxel steps).
    bool isoBlocked(const V3& u, const V3& w, bool viewerAbove, double from, double to) const {
        const V3 dv = voxelDir(w);
        const double step = 0.25 * finestVoxelMm(fwd);
        for (double t = from; t <= to; t += step) {
            const V3 q = add(u, brickray::scale(dv, t));
            for (size_t a = 0; a < 3; ++a)
                if (q[a] < 0 || q[a] > double(vol.dims[a])) return false;
            if ((value(q) >= iso) != viewerAbove) return true;
        }
        return false;
    }
    /// The lit iso colour (raycast.comp isoLit, exact rays at level 0).
    V3 isoLight(const V3& color, const V3& grad, const V3& u, const V3& dir,
                bool viewerAbove) const {
        const RenderSettings& s = r.s;
        const double gl = norm(grad), voxel = finestVoxelMm(fwd);
        const V3 n = gl > 1e-20 ? brickray::scale(grad, (viewerAbove ? 1 : -1) / gl)
                                : brickray::scale(dir, -1);
        const V3 l = s.shadows ? r.lightDir : brickray::scale(dir, -1);
        const double T = s.shadows && isoBlocked(u, l, viewerAbove, voxel, 1e300) ? 0 : 1;
        double occ = 1;
        if (s.ao) {
            double open = 0, count = 0;
            const auto& dirs = aoDirectionTable();
            for (uint32_t i = 0; i < s.aoDirections; ++i) {
                if (dot(dirs[i], n) <= 1e-6) continue;
                ++count;
                open += isoBlocked(u, dirs[i], viewerAbove, voxel, r.aoRadiusMm) ? 0 : 1;
            }
            if (count > 0) occ = open / count;
        }
        return litColor(color, occ, T, gl > 1e-20, n, dir);
    }
    // ---- Meshes (hybrid rendering): exact hits, shaded as raycast.comp meshSample ----
    const MeshTracer* meshes = nullptr;
    /// The premultiplied colour of a mesh hit at corner coordinates u on the ray along dir.
    Rgba meshColor(const MeshHit& h, const V3& u, const V3& dir) const {
        const V3 rgb{h.color[0], h.color[1], h.color[2]};
        const bool hasNormal = norm(h.normal) > 0;
        const V3 nf = dot(h.normal, dir) > 0 ? brickray::scale(h.normal, -1) : h.normal;
        V3 c;
        if (r.lit()) {
            bool inside = true;
            for (size_t a = 0; a < 3; ++a) inside &= u[a] >= 0 && u[a] <= double(vol.dims[a]);
            if (!inside) {
                c = litColor(rgb, 1, 1, hasNormal, nf, dir);
            } else if (r.s.mode == Mode::Iso) {
                const bool above = value(u) >= iso;
                c = isoLight(rgb, above ? nf : brickray::scale(nf, -1), u, dir, above);
            } else {
                const double T =
                    r.s.shadows ? transmittance(u, lightVox, 0, shadowDs, INT64_MAX) : 1;
                double occ = 1;
                if (r.s.ao) {
                    double sum = 0;
                    for (const V3& dv : aoVox) sum += transmittance(u, dv, aoInner, aoDs, aoSteps);
                    occ = std::min(1.0, 2 * sum / double(aoVox.size()));
                }
                c = litColor(rgb, occ, T, hasNormal, nf, dir);
            }
        } else {
            c = shade(rgb, nf, dir);
        }
        const double a = h.color[3];
        return {c[0] * a, c[1] * a, c[2] * a, a};
    }
    /// Classified then interpolated (premultiplied rgb, alpha).
    Rgba preClassified(const V3& u) const {
        const double x = u[0] - 0.5, y = u[1] - 0.5, z = u[2] - 0.5;
        const double fx = std::floor(x), fy = std::floor(y), fz = std::floor(z);
        Rgba acc{0, 0, 0, 0};
        for (int c = 0; c < 8; ++c) {
            const int ox = c & 1, oy = (c >> 1) & 1, oz = c >> 2;
            auto cl = [](double i, int n) { return int64_t(std::clamp(i, 0.0, double(n - 1))); };
            const double v = vol.at(cl(fx + ox, vol.dims[0]), cl(fy + oy, vol.dims[1]),
                                    cl(fz + oz, vol.dims[2]));
            const Rgba k = tf(v);
            const double w = (ox ? x - fx : 1 - (x - fx)) * (oy ? y - fy : 1 - (y - fy)) *
                             (oz ? z - fz : 1 - (z - fz));
            for (int i = 0; i < 3; ++i) acc[size_t(i)] += w * k[size_t(i)] * k[3];
            acc[3] += w * k[3];
        }
        return acc;
    }
};

struct Interval {
    V3 o, d;  // corner coordinates of the ray and their change per world mm
    double tn = 0, tf = -1;
    int capHit = -1;
};

Interval rayInterval(const Mat4& worldToVoxel, const Vec3i& dims, const RenderSettings& s,
                     const V3& origin, const V3& dir) {
    const VolumeRay v = volumeRay(worldToVoxel, dims, origin, dir);
    Interval r;
    r.o = v.o;
    r.d = v.d;
    r.tn = v.tn;
    r.tf = v.tf;
    r.capHit = clipRay(s.clips, origin, dir, r.tn, r.tf);
    return r;
}

void renderPixel(const Ctx& cx, const V3& origin, const V3& dir, float* rgba, float* aux) {
    const RenderSettings& s = cx.r.s;
    const Mode mode = s.mode;
    const Classify cls = cx.r.classify;
    const Interval iv = rayInterval(cx.inv, cx.vol.dims, s, origin, dir);
    const V3 o = iv.o, d = iv.d;
    const double tn = iv.tn, tf = iv.tf;
    const int capHit = iv.capHit;
    const std::array<double, 3>& bg = s.background;
    for (int c = 0; c < 3; ++c) rgba[c] = float(bg[size_t(c)]);
    rgba[3] = 0;
    aux[0] = -1, aux[1] = -1, aux[2] = 0, aux[3] = 0;
    V3 C{0, 0, 0};
    double A = 0, hitT = -1, samples = 0;
    // Meshes: composited before every sample at or past their hit; no sample past the first
    // opaque one.
    const std::vector<MeshHit> hits =
        cx.meshes ? cx.meshes->hits(origin, dir, s.meshLayers) : std::vector<MeshHit>{};
    size_t nextHit = 0;
    const double tEnd = firstOpaqueT(hits, tf);
    const bool cue = s.depthCue > 0 && shadingApplies(mode);
    auto cueFactor = [&](double t) {
        return std::exp(-s.depthCue * std::max(t - cx.r.cueOrigin, 0.0));
    };
    auto meshesBefore = [&](double t) {
        for (; nextHit < hits.size() && hits[nextHit].t <= t; ++nextHit) {
            const MeshHit& h = hits[nextHit];
            Rgba k = cx.meshColor(h, add(o, scale(d, h.t)), dir);
            if (cue) {
                const double f = cueFactor(h.t);
                k[0] *= f, k[1] *= f, k[2] *= f;
            }
            for (int c = 0; c < 3; ++c) C[size_t(c)] += (1 - A) * k[size_t(c)];
            A += (1 - A) * k[3];
            if (hitT < 0 && A >= s.depthOpacity) hitT = h.t;
        }
    };
    if (tf <= tn || tEnd <= tn) {
        meshesBefore(1e300);
        for (int c = 0; c < 3; ++c) rgba[c] = float(C[size_t(c)] + (1 - A) * bg[size_t(c)]);
        rgba[3] = float(A);
        aux[0] = float(hitT);
        return;
    }

    double best = mode == Mode::MinIp ? 1e300 : -1e300, bestT = -1;
    double sum = 0, length = 0, prevV = 0, cvpMax = -1e300, midaMax = 0;
    bool havePrev = false, rising = false, done = false;
    const double ds = s.camera.stepVoxels / norm(d);
    // An opaque surface (iso hit, cut face) at t: the meshes in front, then it.
    auto opaque = [&](double t, const V3& col) {
        meshesBefore(t);
        for (int c = 0; c < 3; ++c) C[size_t(c)] += (1 - A) * col[size_t(c)];
        A = 1;
        if (hitT < 0) hitT = t;
    };
    if (s.capPlane >= 0 && capHit == s.capPlane) {
        const double g = cx.grey(cx.value(add(o, scale(d, tn))));
        opaque(tn, {g, g, g});
        done = true;
    }
    for (int64_t k = 0; !done; ++k) {
        const double t = tn + (double(k) + 0.5) * ds;
        if (!(t < tEnd)) break;
        const V3 u = add(o, scale(d, t));
        const double v = cx.value(u);
        ++samples;
        if (mode == Mode::Mip) {
            if (v > best) best = v, bestT = t;
        } else if (mode == Mode::MinIp) {
            if (v < best) best = v, bestT = t;
        } else if (mode == Mode::Average) {
            sum += v * ds;
            length += ds;
        } else if (mode == Mode::Drr) {
            sum += std::max(v - cx.wlo, 0.0) * cx.drrK * ds;
        } else if (mode == Mode::Iso) {
            // The first change of side of the iso value along the ray, in either direction.
            const bool above = v >= cx.iso;
            if (havePrev && above != (prevV >= cx.iso)) {
                double a = t - ds, b = t;
                for (int it = 0; it < 60; ++it) {
                    const double m = 0.5 * (a + b);
                    ((cx.value(add(o, scale(d, m))) >= cx.iso) == above ? b : a) = m;
                }
                const V3 uh = add(o, scale(d, b));
                const V3 iso{s.isoColor[0], s.isoColor[1], s.isoColor[2]};
                V3 col = cx.r.lit() ? cx.isoLight(iso, cx.gradient(uh), uh, dir, !above)
                                    : cx.shade(iso, cx.gradient(uh), dir);
                if (cue) col = scale(col, cueFactor(b));
                opaque(b, col);
                done = true;
            }
        } else if (mode == Mode::Cvp) {
            if (v >= cx.thr) {
                if (v < cvpMax) {
                    done = true;
                } else {
                    cvpMax = v, bestT = t, rising = true;
                }
            } else if (rising) {
                done = true;
            }
        } else {
            meshesBefore(t);
            Rgba k;
            V3 grad{0, 0, 0};
            const bool shade = s.shade && shadingApplies(mode);
            const bool needGrad = shade || cls == Classify::TwoD;
            if (needGrad) grad = cx.gradient(u);
            if (cls == Classify::PreIntegrated) {
                const Rgba q =
                    preintegrate(cx.r.tf, cx.toData(havePrev ? prevV : v), cx.toData(v), ds, 64);
                k = q;
            } else if (cls == Classify::Pre) {
                const Rgba q = cx.preClassified(u);
                const double a = cx.correct(q[3], ds);
                const double f = q[3] > 0 ? a / q[3] : 0;
                k = {q[0] * f, q[1] * f, q[2] * f, a};
            } else {
                Rgba q = cx.tf(v);
                if (cls == Classify::TwoD) q[3] *= cx.r.tf.gradientFactor(norm(grad) * cx.scale);
                const double a = cx.correct(q[3], ds);
                k = {q[0] * a, q[1] * a, q[2] * a, a};
            }
            // (A lit sample behind opacity 1 - 1e-6 adds less than 1e-6: its exact light rays,
            // hundreds of samples each, are not marched.)
            if (cx.r.lit() && k[3] > 0 && A > 1 - 1e-6) {
                k = {0, 0, 0, k[3]};
            } else if (cx.r.lit() && k[3] > 0) {
                V3 col = cx.light({k[0] / k[3], k[1] / k[3], k[2] / k[3]}, grad, u, dir);
                k = {col[0] * k[3], col[1] * k[3], col[2] * k[3], k[3]};
            } else if (shade && k[3] > 0) {
                V3 col = cx.shade({k[0] / k[3], k[1] / k[3], k[2] / k[3]}, grad, dir);
                k = {col[0] * k[3], col[1] * k[3], col[2] * k[3], k[3]};
            }
            if (cue) {
                const double f = cueFactor(t);
                k[0] *= f, k[1] *= f, k[2] *= f;
            }
            if (mode == Mode::Mida) {
                const double f = cx.grey(v);
                double delta = f > midaMax ? f - midaMax : 0;
                midaMax = std::max(midaMax, f);
                if (s.midaGamma < 0) delta *= 1 + s.midaGamma;
                const double beta = 1 - delta;
                for (int c = 0; c < 3; ++c)
                    C[size_t(c)] = beta * C[size_t(c)] + (1 - beta * A) * k[size_t(c)];
                A = beta * A + (1 - beta * A) * k[3];
                best = std::max(best, v);
            } else {
                for (int c = 0; c < 3; ++c) C[size_t(c)] += (1 - A) * k[size_t(c)];
                A += (1 - A) * k[3];
                if (mode == Mode::MipDvr) best = std::max(best, v);
                if (hitT < 0 && A >= s.depthOpacity) hitT = t;
                if (mode == Mode::Depth && hitT >= 0) done = true;
                if ((mode == Mode::Dvr || mode == Mode::Depth) && A >= s.terminateOpacity)
                    done = true;
            }
        }
        prevV = v;
        havePrev = true;
    }
    if (mode == Mode::Dvr || !done) meshesBefore(1e300);  // behind the samples (iso: unless hit)
    double scalar = 0;
    if (mode == Mode::Mip || mode == Mode::MinIp || mode == Mode::Cvp || mode == Mode::Average) {
        bool any = samples > 0;
        scalar = mode == Mode::Average ? (length > 0 ? sum / length : 0)
                 : mode == Mode::Cvp   ? (rising ? cvpMax : cx.meta.background)
                                       : best;
        if (mode == Mode::Cvp && !rising) any = false;
        if (any) {
            if (cls != Classify::None) {
                const Rgba k = cx.tf(scalar);
                C = {k[0] * k[3], k[1] * k[3], k[2] * k[3]};
                A = k[3];
            } else {
                A = cx.grey(scalar);
                C = {A, A, A};
            }
            hitT = bestT;
        }
    } else if (mode == Mode::Drr) {
        scalar = sum;
        A = 1 - std::exp(-sum);
        C = {A, A, A};
    } else if (mode == Mode::Mida || mode == Mode::MipDvr) {
        const double w = mode == Mode::Mida ? std::max(s.midaGamma, 0.0) : s.mipWeight;
        scalar = best;
        if (w > 0 && samples > 0) {
            Rgba m;
            if (mode == Mode::Mida) {
                const Rgba k = cx.tf(best);
                m = {k[0] * k[3], k[1] * k[3], k[2] * k[3], k[3]};
            } else {
                const double g = cx.grey(best);
                m = {g, g, g, g};
            }
            for (int c = 0; c < 3; ++c) C[size_t(c)] += (m[size_t(c)] - C[size_t(c)]) * w;
            A += (m[3] - A) * w;
        }
    } else {
        scalar = A;
    }
    for (int c = 0; c < 3; ++c) rgba[c] = float(C[size_t(c)] + (1 - A) * bg[size_t(c)]);
    rgba[3] = float(A);
    aux[0] = float(hitT), aux[1] = samples > 0 ? 0.f : -1.f, aux[2] = float(scalar);
    aux[3] = float(samples);
}

}  // namespace

RayLattice referenceRayLattice(const StoreMeta& meta, const RenderSettings& s, uint32_t x,
                               uint32_t y) {
    V3 origin, dir;
    pixelRay(s.camera, x, y, origin, dir);
    const Interval iv = rayInterval(meta.affine.inverseAffine(), meta.dims, s, origin, dir);
    return {iv.tn, iv.tf, s.camera.stepVoxels / norm(iv.d)};
}

DenseVolume DenseVolume::load(const Store& store, uint64_t maxBytes) {
    const StoreMeta& m = store.meta();
    DenseVolume v;
    v.dims = m.dims;
    const uint64_t n = uint64_t(m.dims[0]) * m.dims[1] * m.dims[2];
    if (n * 4 > maxBytes)
        throw UsageError(
            fmt::format("'{}': the reference renderer holds level 0 in memory ({}), more than {}",
                        store.path(), formatBytes(double(n * 4)), formatBytes(double(maxBytes))));
    std::vector<char> raw(n * dtypeBytes(m.dtype));
    store.readRegion(0, Box3{{0, 0, 0}, m.dims}, raw.data());
    v.data.resize(n);
    dispatchDType(m.dtype, [&](auto tag) {
        using T = decltype(tag);
        const T* src = reinterpret_cast<const T*>(raw.data());
        for (uint64_t i = 0; i < n; ++i) v.data[i] = float(src[i]);
    });
    return v;
}

double DenseVolume::sample(double x, double y, double z) const {
    auto axis = [](double p, int n, int64_t& i0, int64_t& i1, double& f) {
        p = std::clamp(p, 0.0, double(n - 1));
        const double fl = std::floor(p);
        i0 = int64_t(fl);
        i1 = std::min<int64_t>(i0 + 1, n - 1);
        f = p - fl;
    };
    int64_t x0, x1, y0, y1, z0, z1;
    double fx, fy, fz;
    axis(x, dims[0], x0, x1, fx);
    axis(y, dims[1], y0, y1, fy);
    axis(z, dims[2], z0, z1, fz);
    auto lerp = [](double a, double b, double f) { return a + (b - a) * f; };
    const double c00 = lerp(at(x0, y0, z0), at(x1, y0, z0), fx);
    const double c10 = lerp(at(x0, y1, z0), at(x1, y1, z0), fx);
    const double c01 = lerp(at(x0, y0, z1), at(x1, y0, z1), fx);
    const double c11 = lerp(at(x0, y1, z1), at(x1, y1, z1), fx);
    return lerp(lerp(c00, c10, fy), lerp(c01, c11, fy), fz);
}

void forEachPixel(
    const Camera& cam, int threads,
    const std::function<void(uint32_t, uint32_t, const Vec3d&, const Vec3d&)>& pixel) {
    // The basis once, here: a bad camera throws on this thread, not inside a worker.
    const CameraBasis basis = cameraBasis(cam);
    std::atomic<uint32_t> nextRow{0};
    auto work = [&] {
        for (uint32_t y; (y = nextRow++) < cam.height;)
            for (uint32_t x = 0; x < cam.width; ++x) {
                V3 origin, dir;
                pixelRay(cam, basis, x, y, origin, dir);
                pixel(x, y, origin, dir);
            }
    };
    const int n = threads > 0 ? threads : int(std::max(1u, std::thread::hardware_concurrency()));
    std::vector<std::thread> pool;
    for (int i = 1; i < n; ++i) pool.emplace_back(work);
    work();
    for (auto& t : pool) t.join();
}

RenderImage renderReference(const Store& store, const DenseVolume& volume,
                            const RenderSettings& settings, int threads, const Mat4& registration) {
    const StoreMeta& meta = store.meta();
    const ResolvedSettings r = resolveSettings(settings, meta);
    const Camera& cam = settings.camera;
    Ctx cx{volume,          meta, r, (registration * meta.affine).inverseAffine(), meta.valueScale,
           meta.valueOffset};
    auto toStored = [&](double v) { return (v - meta.valueOffset) / meta.valueScale; };
    cx.wlo = toStored(r.windowLo);
    cx.winv = 1 / (toStored(r.windowHi) - cx.wlo);
    cx.iso = toStored(r.iso);
    cx.thr = toStored(r.threshold);
    cx.drrK = r.drrScale * meta.valueScale / (r.windowHi - r.windowLo);
    cx.tfDist = r.tf.distanceMm;
    if (r.lit()) {
        cx.fwd = registration * meta.affine;
        const double voxelMm = finestVoxelMm(cx.fwd);
        cx.lightVox = cx.voxelDir(r.lightDir);
        cx.shadowDs = settings.camera.stepVoxels * voxelMm;
        const auto& dirs = aoDirectionTable();
        for (uint32_t i = 0; i < settings.aoDirections; ++i)
            cx.aoVox.push_back(cx.voxelDir(dirs[i]));
        cx.aoInner = voxelMm;
        cx.aoSteps = std::max(1, int(std::ceil((r.aoRadiusMm - voxelMm) / (0.5 * voxelMm))));
        cx.aoDs = (r.aoRadiusMm - voxelMm) / cx.aoSteps;
    }

    std::optional<MeshTracer> tracer;
    if (!settings.meshes.empty()) {
        tracer.emplace(settings.meshes);
        cx.meshes = &*tracer;
    }
    if (r.lit() || cx.meshes) cx.fwd = registration * meta.affine;

    RenderImage img;
    img.width = cam.width;
    img.height = cam.height;
    img.rgba.assign(size_t(cam.width) * cam.height * 4, 0);
    img.aux.assign(size_t(cam.width) * cam.height * 4, 0);
    forEachPixel(cam, threads, [&](uint32_t x, uint32_t y, const V3& origin, const V3& dir) {
        const size_t i = (size_t(y) * cam.width + x) * 4;
        renderPixel(cx, origin, dir, &img.rgba[i], &img.aux[i]);
    });
    return img;
}

}  // namespace brickray
