#include "render/registration.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"
#include "core/log.h"

namespace brickray {

namespace {

constexpr double kDeg = M_PI / 180;

/// One level of a store as data-unit floats, with its voxel <-> world maps.
struct Level {
    int level = 0;
    Vec3i dims{0, 0, 0};
    std::vector<float> v;
    Mat4 voxelToWorld, worldToVoxel;  ///< level voxel index (centres at integers) <-> world

    static Level load(const Store& s, int level) {
        const StoreMeta& m = s.meta();
        Level L;
        L.level = level;
        L.dims = m.levels[size_t(level)].dims;
        const size_t n = size_t(L.dims[0]) * size_t(L.dims[1]) * size_t(L.dims[2]);
        std::vector<char> raw(n * dtypeBytes(m.dtype));
        s.readRegion(level, Box3{{0, 0, 0}, L.dims}, raw.data());
        L.v.resize(n);
        for (size_t i = 0; i < n; ++i)
            L.v[i] = float(voxelAt(m.dtype, raw.data(), i) * m.valueScale + m.valueOffset);
        // Level voxel i is centred on level-0 index (i + 0.5) 2^l - 0.5.
        const double f = std::exp2(level);
        Mat4 toLevel0 =
            Mat4::translate(0.5 * f - 0.5, 0.5 * f - 0.5, 0.5 * f - 0.5) * Mat4::scale(f, f, f);
        L.voxelToWorld = m.affine * toLevel0;
        L.worldToVoxel = L.voxelToWorld.inverseAffine();
        return L;
    }
    float at(int64_t x, int64_t y, int64_t z) const {
        return v[size_t((z * dims[1] + y) * dims[0] + x)];
    }
    /// Trilinear at level voxel position p; false outside the voxel centres' box.
    bool sample(const Vec3d& p, double& out) const {
        int64_t i[3];
        double f[3];
        for (int a = 0; a < 3; ++a) {
            if (!(p[size_t(a)] >= 0 && p[size_t(a)] <= double(dims[size_t(a)] - 1))) return false;
            i[a] =
                std::min<int64_t>(int64_t(p[size_t(a)]), std::max<int64_t>(0, dims[size_t(a)] - 2));
            f[a] = dims[size_t(a)] > 1 ? p[size_t(a)] - double(i[a]) : 0;
        }
        const int64_t dx = dims[0] > 1, dy = dims[1] > 1, dz = dims[2] > 1;
        auto lerp = [](double a, double b, double t) { return a + (b - a) * t; };
        const double c00 = lerp(at(i[0], i[1], i[2]), at(i[0] + dx, i[1], i[2]), f[0]);
        const double c10 = lerp(at(i[0], i[1] + dy, i[2]), at(i[0] + dx, i[1] + dy, i[2]), f[0]);
        const double c01 = lerp(at(i[0], i[1], i[2] + dz), at(i[0] + dx, i[1], i[2] + dz), f[0]);
        const double c11 =
            lerp(at(i[0], i[1] + dy, i[2] + dz), at(i[0] + dx, i[1] + dy, i[2] + dz), f[0]);
        out = lerp(lerp(c00, c10, f[1]), lerp(c01, c11, f[1]), f[2]);
        return true;
    }
};

double spacing(const StoreMeta& m, int level) {
    double s = 0;
    for (int c = 0; c < 3; ++c) s += std::hypot(m.affine(0, c), m.affine(1, c), m.affine(2, c));
    return s / 3 * std::exp2(level);
}

/// The finest level of a store with at most maxVoxels voxels.
int finestWithin(const StoreMeta& m, uint64_t maxVoxels) {
    for (int l = 0; l < m.levelCount(); ++l) {
        const Vec3i& d = m.levels[size_t(l)].dims;
        if (uint64_t(d[0]) * uint64_t(d[1]) * uint64_t(d[2]) <= maxVoxels) return l;
    }
    return m.levelCount() - 1;
}

/// The intensity-weighted centre (world) of a level's voxels above its minimum.
Vec3d centreOfMass(const Level& L) {
    double lo = std::numeric_limits<double>::infinity();
    for (float x : L.v) lo = std::min(lo, double(x));
    double w = 0;
    Vec3d c{0, 0, 0};
    for (int64_t z = 0; z < L.dims[2]; ++z)
        for (int64_t y = 0; y < L.dims[1]; ++y)
            for (int64_t x = 0; x < L.dims[0]; ++x) {
                const double v = L.at(x, y, z) - lo;
                if (v <= 0) continue;
                w += v;
                c = add(c,
                        scale(L.voxelToWorld.transformPoint({double(x), double(y), double(z)}), v));
            }
    if (!(w > 0))
        return L.voxelToWorld.transformPoint(
            {(L.dims[0] - 1) / 2.0, (L.dims[1] - 1) / 2.0, (L.dims[2] - 1) / 2.0});
    return scale(c, 1 / w);
}

Mat4 rotation(double rx, double ry, double rz) {
    const double cx = std::cos(rx), sx = std::sin(rx), cy = std::cos(ry), sy = std::sin(ry),
                 cz = std::cos(rz), sz = std::sin(rz);
    Mat4 X, Y, Z;
    X(1, 1) = cx, X(1, 2) = -sx, X(2, 1) = sx, X(2, 2) = cx;
    Y(0, 0) = cy, Y(0, 2) = sy, Y(2, 0) = -sy, Y(2, 2) = cy;
    Z(0, 0) = cz, Z(0, 1) = -sz, Z(1, 0) = sz, Z(1, 1) = cz;
    return Z * Y * X;
}

/// The parameters' matrix about centre c: translate, rotate, scale, shear.
Mat4 paramMatrix(const std::vector<double>& p, const Vec3d& c) {
    Mat4 m = Mat4::translate(c[0] + p[3], c[1] + p[4], c[2] + p[5]) *
             rotation(p[0] * kDeg, p[1] * kDeg, p[2] * kDeg);
    if (p.size() >= 9) m = m * Mat4::scale(p[6], p[7], p[8]);
    if (p.size() >= 12) {
        Mat4 h;
        h(0, 1) = p[9], h(0, 2) = p[10], h(1, 2) = p[11];
        m = m * h;
    }
    return m * Mat4::translate(-c[0], -c[1], -c[2]);
}

struct Sample {
    Vec3d world;
    double value;
};

class Metric {
  public:
    Metric(RegMetric kind, int bins, std::vector<Sample> samples, const Level& moving)
        : mKind(kind), mBins(bins), mSamples(std::move(samples)), mMoving(moving) {
        mFixedLo = mMovingLo = std::numeric_limits<double>::infinity();
        mFixedHi = mMovingHi = -mFixedLo;
        for (const Sample& s : mSamples)
            mFixedLo = std::min(mFixedLo, s.value), mFixedHi = std::max(mFixedHi, s.value);
        for (float x : moving.v)
            mMovingLo = std::min(mMovingLo, double(x)), mMovingHi = std::max(mMovingHi, double(x));
        if (!(mFixedHi > mFixedLo)) mFixedHi = mFixedLo + 1;
        if (!(mMovingHi > mMovingLo)) mMovingHi = mMovingLo + 1;
        mJoint.resize(size_t(bins) * size_t(bins));
    }
    size_t samples() const { return mSamples.size(); }
    /// The metric for matrix R (moving world -> fixed world); -inf-like when too little of the
    /// fixed samples falls inside the moving volume.
    double operator()(const Mat4& R) {
        const Mat4 toMoving = mMoving.worldToVoxel * R.inverseAffine();
        std::fill(mJoint.begin(), mJoint.end(), 0.0);
        double n = 0, sf = 0, sm = 0, sff = 0, smm = 0, sfm = 0;
        const double fScale = (mBins - 1) / (mFixedHi - mFixedLo);
        const double mScale = (mBins - 1) / (mMovingHi - mMovingLo);
        for (const Sample& s : mSamples) {
            double v;
            if (!mMoving.sample(toMoving.transformPoint(s.world), v)) continue;
            n += 1;
            if (mKind == RegMetric::NormalisedCC) {
                sf += s.value, sm += v, sff += s.value * s.value, smm += v * v, sfm += s.value * v;
                continue;
            }
            const int bf =
                std::clamp(int(std::lround((s.value - mFixedLo) * fScale)), 0, mBins - 1);
            const double bm = std::clamp((v - mMovingLo) * mScale, 0.0, double(mBins - 1));
            const int m0 = std::min(int(bm), mBins - 2 >= 0 ? mBins - 2 : 0);
            const double w = bm - m0;
            mJoint[size_t(bf) * mBins + size_t(m0)] += 1 - w;
            if (w > 0) mJoint[size_t(bf) * mBins + size_t(m0 + 1)] += w;
        }
        if (n < 0.1 * double(mSamples.size()) || n < 64) return -1e9;
        if (mKind == RegMetric::NormalisedCC) {
            const double cov = sfm - sf * sm / n, vf = sff - sf * sf / n, vm = smm - sm * sm / n;
            return vf > 0 && vm > 0 ? cov / std::sqrt(vf * vm) : 0;
        }
        std::vector<double> pf(size_t(mBins), 0), pm(size_t(mBins), 0);
        for (int i = 0; i < mBins; ++i)
            for (int j = 0; j < mBins; ++j) {
                const double p = mJoint[size_t(i) * mBins + size_t(j)] / n;
                pf[size_t(i)] += p, pm[size_t(j)] += p;
            }
        double hf = 0, hm = 0, hj = 0;
        for (int i = 0; i < mBins; ++i) {
            if (pf[size_t(i)] > 0) hf -= pf[size_t(i)] * std::log(pf[size_t(i)]);
            if (pm[size_t(i)] > 0) hm -= pm[size_t(i)] * std::log(pm[size_t(i)]);
            for (int j = 0; j < mBins; ++j) {
                const double p = mJoint[size_t(i) * mBins + size_t(j)] / n;
                if (p > 0) hj -= p * std::log(p);
            }
        }
        if (mKind == RegMetric::NormalisedMI) return hj > 0 ? (hf + hm) / hj : 0;
        return hf + hm - hj;
    }

  private:
    RegMetric mKind;
    int mBins;
    std::vector<Sample> mSamples;
    const Level& mMoving;
    double mFixedLo, mFixedHi, mMovingLo, mMovingHi;
    std::vector<double> mJoint;
};

}  // namespace

RegMetric parseRegMetric(const std::string& name) {
    if (name == "mi") return RegMetric::MutualInformation;
    if (name == "nmi") return RegMetric::NormalisedMI;
    if (name == "ncc") return RegMetric::NormalisedCC;
    throw SettingError("metric", fmt::format(" '{}': mi, nmi or ncc", name));
}

const char* regMetricName(RegMetric m) {
    switch (m) {
        case RegMetric::MutualInformation:
            return "mi";
        case RegMetric::NormalisedMI:
            return "nmi";
        default:
            return "ncc";
    }
}

double rotationDegrees(const Mat4& m) {
    const double tr = m(0, 0) + m(1, 1) + m(2, 2);
    return std::acos(std::clamp((tr - 1) / 2, -1.0, 1.0)) / kDeg;
}

Mat4 rigidAbout(const Vec3d& rotationDeg, const Vec3d& t, const Vec3d& c) {
    return paramMatrix({rotationDeg[0], rotationDeg[1], rotationDeg[2], t[0], t[1], t[2]}, c);
}

double displacementMm(const Mat4& m, const Vec3d& c) { return norm(sub(m.transformPoint(c), c)); }

RegistrationResult registerStores(const Store& fixed, const Store& moving,
                                  const RegistrationOptions& o,
                                  const std::function<void(const RegistrationStep&)>& onStep) {
    if (o.dof != 6 && o.dof != 9 && o.dof != 12)
        throw SettingError("dof",
                           fmt::format(" {}: 6 (rigid), 9 (with scales) or 12 (affine)", o.dof));
    if (o.levels < 1) throw SettingError("levels", " must be at least 1");
    if (o.bins < 4 || o.bins > 256) throw SettingError("bins", " 4..256");
    if (o.maxVoxels < 4096) throw SettingError("maxVoxels", " is too small (at least 4096 voxels)");
    const StoreMeta& fm = fixed.meta();
    const StoreMeta& mm = moving.meta();
    const int fFinest = finestWithin(fm, o.maxVoxels);
    const int stages = std::min(o.levels, fm.levelCount() - fFinest);

    // Parameters: rotations (degrees), translations (mm), scales, shears; their first steps and
    // the steps at which a stage ends.
    std::vector<double> p = {0, 0, 0, 0, 0, 0};
    std::vector<double> step0 = {4, 4, 4, 8, 8, 8}, tol = {0.02, 0.02, 0.02, 0.05, 0.05, 0.05};
    if (o.dof >= 9) {
        for (int i = 0; i < 3; ++i) p.push_back(1), step0.push_back(0.04), tol.push_back(2e-4);
    }
    if (o.dof >= 12) {
        for (int i = 0; i < 3; ++i) p.push_back(0), step0.push_back(0.04), tol.push_back(2e-4);
    }

    RegistrationResult result;
    Mat4 init;
    Vec3d centre{0, 0, 0};
    int iteration = 0;
    // The mask, read once: the same level serves every stage.
    std::unique_ptr<Level> mask;
    if (o.mask)
        mask = std::make_unique<Level>(
            Level::load(*o.mask, finestWithin(o.mask->meta(), o.maxVoxels)));
    for (int stage = 0; stage < stages; ++stage) {
        const int fl = fFinest + stages - 1 - stage;
        // The moving level closest in voxel size, within the budget.
        int ml = finestWithin(mm, o.maxVoxels);
        double best = 1e300;
        for (int l = ml; l < mm.levelCount(); ++l) {
            const double d = std::fabs(std::log(spacing(mm, l) / spacing(fm, fl)));
            if (d < best) best = d, ml = l;
        }
        const Level F = Level::load(fixed, fl), M = Level::load(moving, ml);
        if (stage == 0) {
            centre = centreOfMass(F);
            if (o.init) {
                init = *o.init;
            } else {
                const Vec3d cm = centreOfMass(M), d = sub(centre, cm);
                init = Mat4::translate(d[0], d[1], d[2]);
            }
        }
        // Fixed samples: a regular subset of the level's voxels (inside the mask).
        const uint64_t total = uint64_t(F.dims[0]) * uint64_t(F.dims[1]) * uint64_t(F.dims[2]);
        const int64_t stride = std::max<int64_t>(
            1, int64_t(std::ceil(std::cbrt(double(total) / double(o.maxSamples)))));
        std::vector<Sample> samples;
        for (int64_t z = stride / 2; z < F.dims[2]; z += stride)
            for (int64_t y = stride / 2; y < F.dims[1]; y += stride)
                for (int64_t x = stride / 2; x < F.dims[0]; x += stride) {
                    const Vec3d w =
                        F.voxelToWorld.transformPoint({double(x), double(y), double(z)});
                    if (mask) {
                        double mv;
                        const Vec3d q = mask->worldToVoxel.transformPoint(w);
                        const Vec3d r = {std::round(q[0]), std::round(q[1]), std::round(q[2])};
                        if (!mask->sample(r, mv) || !(mv > 0)) continue;
                    }
                    samples.push_back({w, double(F.at(x, y, z))});
                }
        if (samples.size() < 64)
            throw Error(fmt::format("register: only {} fixed voxels to sample at level {}{}",
                                    samples.size(), fl, o.mask ? " inside the mask" : ""));
        Metric metric(o.metric, o.bins, std::move(samples), M);
        auto eval = [&](const std::vector<double>& q) {
            return metric(paramMatrix(q, centre) * init);
        };
        double value = eval(p);
        if (value <= -1e8)
            throw Error(fmt::format("register: '{}' and '{}' do not overlap (give --init)",
                                    fixed.path(), moving.path()));
        // Compass search: try each parameter up and down; halve the steps when none improves.
        std::vector<double> step(step0.size());
        for (size_t i = 0; i < step.size(); ++i)
            step[i] = std::max(tol[i] * 8, step0[i] / std::exp2(2.0 * stage));
        int evals = 0;
        while (evals < 4000) {
            bool improved = false;
            for (size_t i = 0; i < p.size() && !improved; ++i)
                for (double sgn : {1.0, -1.0}) {
                    std::vector<double> q = p;
                    q[i] += sgn * step[i];
                    const double v = eval(q);
                    ++evals;
                    if (v > value + 1e-9) {
                        p = q, value = v, improved = true;
                        RegistrationStep s{stage, fl, ++iteration, value, p};
                        if (onStep) onStep(s);
                        result.steps.push_back(std::move(s));
                        break;
                    }
                }
            if (improved) continue;
            bool done = true;
            for (size_t i = 0; i < step.size(); ++i) {
                step[i] /= 2;
                done = done && step[i] < tol[i];
            }
            if (done) break;
        }
        logInfo(
            "register: stage {} (fixed level {}, moving level {}, {} samples): {} {:.5f} after {} "
            "evaluations",
            stage, fl, ml, metric.samples(), regMetricName(o.metric), value, evals);
        result.metric = value;
    }
    result.matrix = paramMatrix(p, centre) * init;
    return result;
}

}  // namespace brickray
