#include "synthetic_source.h"

#include <tbb/parallel_for.h>

#include <map>
#include <random>
#include <sstream>
#include <vector>

#include "readers.h"

namespace brickray {

namespace {

using Params = std::map<std::string, std::string>;

Vec3i parseTriple(const std::string& s, const std::string& spec) {
    Vec3i v{0, 0, 0};
    char sep1 = 0, sep2 = 0;
    std::istringstream is(s);
    if (!(is >> v[0] >> sep1 >> v[1] >> sep2 >> v[2]) || (sep1 != 'x' && sep1 != ',') ||
        (sep2 != 'x' && sep2 != ','))
        throw UsageError(fmt::format("'{}': bad dims '{}' (expected e.g. 256x256x128)", spec, s));
    return v;
}

Vec3d parseTripleD(const std::string& s, const std::string& spec) {
    Vec3d v{0, 0, 0};
    char sep1 = 0, sep2 = 0;
    std::istringstream is(s);
    if (!(is >> v[0] >> sep1 >> v[1] >> sep2 >> v[2]))
        throw UsageError(fmt::format("'{}': bad triple '{}' (expected e.g. 1x1x2.5)", spec, s));
    return v;
}

double fullValue(DType t) {
    switch (t) {
        case DType::UInt8:
            return 255;
        case DType::UInt16:
        case DType::Int16:
            return 4095;
        case DType::Float32:
            return 1.0;
    }
    return 1;
}

uint32_t hash3(int64_t x, int64_t y, int64_t z, uint32_t seed) {
    uint64_t h = uint64_t(x) * 0x9E3779B97F4A7C15ULL ^ uint64_t(y) * 0xC2B2AE3D27D4EB4FULL ^
                 uint64_t(z) * 0x165667B19E3779F9ULL ^ (uint64_t(seed) << 32);
    h ^= h >> 33;
    h *= 0xff51afd7ed558ccdULL;
    h ^= h >> 33;
    h *= 0xc4ceb9fe1a85ec53ULL;
    h ^= h >> 33;
    return uint32_t(h);
}

double valueNoise(double x, double y, double z, uint32_t seed) {
    int64_t x0 = int64_t(std::floor(x)), y0 = int64_t(std::floor(y)), z0 = int64_t(std::floor(z));
    double fx = x - x0, fy = y - y0, fz = z - z0;
    auto s = [](double t) { return t * t * (3 - 2 * t); };
    fx = s(fx);
    fy = s(fy);
    fz = s(fz);
    double v = 0;
    for (int c = 0; c < 8; ++c) {
        int a = c & 1, b = (c >> 1) & 1, d = (c >> 2) & 1;
        double w = (a ? fx : 1 - fx) * (b ? fy : 1 - fy) * (d ? fz : 1 - fz);
        v += w * (hash3(x0 + a, y0 + b, z0 + d, seed) / 4294967295.0);
    }
    return v;
}

struct Blob {
    Vec3d c;
    double r, peak;
};

class SyntheticSource : public VolumeSource {
  public:
    SyntheticSource(const std::string& spec, const std::string& name, const Params& p)
        : mName(name) {
        mInfo.dims = {256, 256, 256};
        mInfo.dtype = DType::UInt8;
        Vec3d spacing{1, 1, 1}, origin{0, 0, 0};
        uint32_t seed = 1;
        for (const auto& [k, v] : p) {
            if (k == "dims")
                mInfo.dims = parseTriple(v, spec);
            else if (k == "dtype")
                mInfo.dtype = parseDType(v);
            else if (k == "spacing")
                spacing = parseTripleD(v, spec);
            else if (k == "origin")
                origin = parseTripleD(v, spec);
            else if (k == "seed")
                seed = uint32_t(std::stoul(v));
            else if (k == "value" || k == "radius" || k == "count" || k == "octaves" ||
                     k == "period")
                mNum[k] = std::stod(v);
            else
                throw UsageError(fmt::format("'{}': unknown key '{}'", spec, k));
        }
        validateDims(mInfo.dims, spec);
        mSeed = seed;
        mFull = fullValue(mInfo.dtype);
        mInfo.affine = Mat4::translate(origin[0], origin[1], origin[2]) *
                       Mat4::scale(spacing[0], spacing[1], spacing[2]);
        mInfo.sourcePath = spec;
        mInfo.sourceFormat = "synthetic";
        const double minDim = double(std::min({mInfo.dims[0], mInfo.dims[1], mInfo.dims[2]}));
        for (int a = 0; a < 3; ++a) mCentre[a] = (mInfo.dims[a] - 1) / 2.0;
        if (name == "sphere") {
            mRadius = num("radius", 0.4 * minDim);
            mValue = num("value", mFull);
        } else if (name == "blobs") {
            double voxels = double(mInfo.dims[0]) * mInfo.dims[1] * mInfo.dims[2];
            int count = int(num("count", std::max(1.0, std::round(voxels / (128.0 * 128 * 128)))));
            double rmax = std::max(3.0, num("radius", 12));
            std::mt19937_64 rng(seed);
            std::uniform_real_distribution<double> u(0, 1);
            for (int i = 0; i < count; ++i) {
                Blob b;
                for (int a = 0; a < 3; ++a) b.c[a] = u(rng) * (mInfo.dims[a] - 1);
                b.r = 3 + u(rng) * (rmax - 3);
                b.peak = mFull * (0.5 + 0.5 * u(rng));
                mBlobs.push_back(b);
            }
        } else if (name == "pet") {
            // Hot spots inside the central ellipsoid (semi-axes 0.42 dims), which holds a low
            // smooth uptake; exactly 0 outside it.
            for (int a = 0; a < 3; ++a) mSemi[a] = 0.42 * mInfo.dims[a];
            int count = int(num("count", 6));
            std::mt19937_64 rng(seed);
            std::uniform_real_distribution<double> u(0, 1);
            const double minSpacing = std::min({spacing[0], spacing[1], spacing[2]});
            for (int i = 0; i < count; ++i) {
                Blob b;
                double r2;
                do {
                    for (int a = 0; a < 3; ++a) b.c[a] = 2 * u(rng) - 1;
                    r2 = b.c[0] * b.c[0] + b.c[1] * b.c[1] + b.c[2] * b.c[2];
                } while (r2 > 0.36);  // inside 0.6 of the ellipsoid
                for (int a = 0; a < 3; ++a) b.c[a] = mCentre[a] + b.c[a] * mSemi[a];
                b.r = (3 + 5 * u(rng)) / minSpacing;  // sigma 3..8 mm, in voxels
                b.peak = mFull * (0.5 + 0.5 * u(rng));
                mBlobs.push_back(b);
            }
        } else if (name != "marschner-lobb" && name != "noise") {
            throw UsageError(fmt::format(
                "'{}': unknown synthetic volume '{}' (sphere, marschner-lobb, noise, blobs, pet)",
                spec, name));
        }
    }

    const VolumeInfo& info() const override { return mInfo; }
    bool backgroundKnown() const override { return true; }  // 0 by definition
    bool threadSafe() const override { return true; }

    bool isBackground(const Box3& box) const override {
        if (mName == "sphere") return boxDistance(box, mCentre) > mRadius;
        if (mName == "pet") {
            // Outside the ellipsoid: the box's nearest point has an ellipsoid radius > 1.
            double d2 = 0;
            for (int a = 0; a < 3; ++a) {
                double lo = double(box.lo[a]), hi = double(box.hi[a] - 1);
                double c = mCentre[a];
                double d = c < lo ? lo - c : c > hi ? c - hi : 0;
                d2 += (d / mSemi[a]) * (d / mSemi[a]);
            }
            return d2 > 1;
        }
        if (mName == "blobs") {
            for (const Blob& b : mBlobs)
                if (boxDistance(box, b.c) < b.r) return false;
            return true;
        }
        return false;
    }

    void read(const Box3& box, void* dst) override {
        dispatchDType(mInfo.dtype, [&](auto tag) {
            using T = decltype(tag);
            T* out = static_cast<T*>(dst);
            const int64_t nx = box.extent(0), ny = box.extent(1);
            if (mName == "blobs") {
                std::fill(out, out + box.count(), T(0));
                for (const Blob& b : mBlobs) splat(b, box, out);
                return;
            }
            tbb::parallel_for(box.lo[2], box.hi[2], [&](int64_t z) {
                T* plane = out + size_t(z - box.lo[2]) * nx * ny;
                for (int64_t y = box.lo[1]; y < box.hi[1]; ++y)
                    for (int64_t x = box.lo[0]; x < box.hi[0]; ++x)
                        plane[size_t(y - box.lo[1]) * nx + (x - box.lo[0])] =
                            quantise<T>(eval(x, y, z));
            });
        });
    }

  private:
    double num(const std::string& k, double def) const {
        auto it = mNum.find(k);
        return it == mNum.end() ? def : it->second;
    }
    static double boxDistance(const Box3& box, const Vec3d& c) {
        double d2 = 0;
        for (int a = 0; a < 3; ++a) {
            double lo = double(box.lo[a]), hi = double(box.hi[a] - 1);
            double d = c[a] < lo ? lo - c[a] : c[a] > hi ? c[a] - hi : 0;
            d2 += d * d;
        }
        return std::sqrt(d2);
    }
    template <typename T>
    T quantise(double v) const {
        if constexpr (std::is_floating_point_v<T>)
            return T(v);
        else
            return T(std::lround(v));
    }
    double eval(int64_t x, int64_t y, int64_t z) const {
        if (mName == "sphere") {
            double dx = x - mCentre[0], dy = y - mCentre[1], dz = z - mCentre[2];
            return dx * dx + dy * dy + dz * dz <= mRadius * mRadius ? mValue : 0.0;
        }
        if (mName == "pet") {
            double e = 0;
            for (int a = 0; a < 3; ++a) {
                double q = (double(a == 0 ? x : a == 1 ? y : z) - mCentre[a]) / mSemi[a];
                e += q * q;
            }
            if (e > 1) return 0.0;
            // Uptake falls smoothly to 0 at the ellipsoid; spots are Gaussians (sigma r).
            const double edge = std::min(1.0, (1 - e) * 4);
            double v = 0.1 * mFull * edge * edge * (3 - 2 * edge);
            for (const Blob& b : mBlobs) {
                const double dx = x - b.c[0], dy = y - b.c[1], dz = z - b.c[2];
                v += b.peak * std::exp(-(dx * dx + dy * dy + dz * dz) / (2 * b.r * b.r)) * edge;
            }
            return std::min(v, mFull);
        }
        if (mName == "marschner-lobb") {
            auto m = [](int64_t i, int64_t d) { return d > 1 ? 2.0 * i / double(d - 1) - 1 : 0.0; };
            return mFull *
                   marschnerLobb(m(x, mInfo.dims[0]), m(y, mInfo.dims[1]), m(z, mInfo.dims[2]));
        }
        // noise
        const int octaves = int(num("octaves", 5));
        double f = 1.0 / num("period", 64), amp = 0.5, sum = 0, norm = 0;
        for (int o = 0; o < octaves; ++o) {
            sum += amp * valueNoise(x * f, y * f, z * f, mSeed + uint32_t(o));
            norm += amp;
            amp *= 0.5;
            f *= 2;
        }
        return mFull * sum / norm;
    }
    template <typename T>
    void splat(const Blob& b, const Box3& box, T* out) const {
        Box3 bb;
        for (int a = 0; a < 3; ++a) {
            bb.lo[a] = int64_t(std::ceil(b.c[a] - b.r));
            bb.hi[a] = int64_t(std::floor(b.c[a] + b.r)) + 1;
        }
        Box3 r = bb.intersect(box);
        if (r.empty()) return;
        const int64_t nx = box.extent(0), ny = box.extent(1);
        for (int64_t z = r.lo[2]; z < r.hi[2]; ++z)
            for (int64_t y = r.lo[1]; y < r.hi[1]; ++y)
                for (int64_t x = r.lo[0]; x < r.hi[0]; ++x) {
                    double dx = x - b.c[0], dy = y - b.c[1], dz = z - b.c[2];
                    double q = (dx * dx + dy * dy + dz * dz) / (b.r * b.r);
                    if (q >= 1) continue;
                    T v = quantise<T>(b.peak * (1 - q) * (1 - q));
                    T& o = out[size_t(z - box.lo[2]) * nx * ny + size_t(y - box.lo[1]) * nx +
                               size_t(x - box.lo[0])];
                    o = std::max(o, v);
                }
    }

    std::string mName;
    VolumeInfo mInfo;
    std::map<std::string, double> mNum;
    uint32_t mSeed = 1;
    double mFull = 1, mRadius = 0, mValue = 0;
    Vec3d mCentre{0, 0, 0};
    Vec3d mSemi{1, 1, 1};  ///< pet: the ellipsoid semi-axes (voxels)
    std::vector<Blob> mBlobs;
};

}  // namespace

double marschnerLobb(double x, double y, double z) {
    const double fM = 6, alpha = 0.25, pi = 3.14159265358979323846;
    double r = std::sqrt(x * x + y * y);
    double rho = std::cos(2 * pi * fM * std::cos(pi * r / 2));
    return (1 - std::sin(pi * z / 2) + alpha * (1 + rho)) / (2 * (1 + alpha));
}

std::unique_ptr<VolumeSource> makeSynthetic(const std::string& spec) {
    std::string body = spec.substr(std::string("synthetic:").size());
    std::string name = body, query;
    if (auto q = body.find('?'); q != std::string::npos) {
        name = body.substr(0, q);
        query = body.substr(q + 1);
    }
    Params p;
    std::istringstream is(query);
    std::string kv;
    while (std::getline(is, kv, '&')) {
        if (kv.empty()) continue;
        auto eq = kv.find('=');
        if (eq == std::string::npos)
            throw UsageError(
                fmt::format("'{}': bad parameter '{}' (expected key=value)", spec, kv));
        p[kv.substr(0, eq)] = kv.substr(eq + 1);
    }
    try {
        return std::make_unique<SyntheticSource>(spec, name, p);
    } catch (const std::invalid_argument&) {
        throw UsageError(fmt::format("'{}': a numeric parameter is not a number", spec));
    }
}

std::unique_ptr<VolumeSource> openSynthetic(const std::string& spec, const SourceOptions&) {
    return makeSynthetic(spec);
}

}  // namespace brickray
