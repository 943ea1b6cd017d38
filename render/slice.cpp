#include "render/slice.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <list>
#include <memory>
#include <sstream>
#include <unordered_map>

#include "core/error.h"
#include "ingest/store_reader.h"
#include "render/render_settings.h"

namespace brickray {

/// One level of one store sampled at level voxel positions (voxel centres at integers), from
/// decoded bricks in a bounded LRU cache.
class BrickSampler {
  public:
    BrickSampler(const Store& store, int level, uint64_t cacheBytes)
        : mStore(store), mMeta(store.meta()), mLevel(level) {
        mB = mMeta.brickEdge;
        mE = mB + 2 * mMeta.apron;
        mDims = mMeta.levels[size_t(level)].dims;
        mBricks = mMeta.levels[size_t(level)].bricks;
        mCapacity = std::max<size_t>(8, size_t(cacheBytes / (size_t(mE) * mE * mE * 4)));
        mBuffer.resize(mMeta.brickBytes());
    }
    const Vec3i& dims() const { return mDims; }
    /// Whether level voxel position v lies inside the level's voxels (their corners).
    bool inside(const Vec3d& v) const {
        for (int a = 0; a < 3; ++a)
            if (!(v[size_t(a)] >= -0.5 && v[size_t(a)] <= double(mDims[size_t(a)]) - 0.5))
                return false;
        return true;
    }
    /// Trilinear (data units) at v, inside().
    double linear(const Vec3d& v) {
        int64_t i0[3];
        double f[3];
        for (int a = 0; a < 3; ++a) {
            const double c = std::clamp(v[size_t(a)], 0.0, double(mDims[size_t(a)] - 1));
            i0[a] = std::min<int64_t>(int64_t(std::floor(c)),
                                      std::max<int64_t>(0, mDims[size_t(a)] - 2));
            f[a] = mDims[size_t(a)] > 1 ? c - double(i0[a]) : 0;
        }
        const float* b = brickOf(i0);
        auto at = [&](int dx, int dy, int dz) {
            const int64_t x = i0[0] + dx, y = i0[1] + dy, z = i0[2] + dz;
            return double(b[size_t(((local(z, 2) * mE) + local(y, 1)) * mE + local(x, 0))]);
        };
        double s = 0;
        for (int dz = 0; dz < 2; ++dz)
            for (int dy = 0; dy < 2; ++dy)
                for (int dx = 0; dx < 2; ++dx) {
                    const double w =
                        (dx ? f[0] : 1 - f[0]) * (dy ? f[1] : 1 - f[1]) * (dz ? f[2] : 1 - f[2]);
                    if (w > 0) s += w * at(dx, dy, dz);
                }
        return s * mMeta.valueScale + mMeta.valueOffset;
    }
    /// The stored value of the voxel containing v (labels), inside().
    double nearest(const Vec3d& v) {
        int64_t i[3];
        for (int a = 0; a < 3; ++a)
            i[a] = std::clamp<int64_t>(int64_t(std::floor(v[size_t(a)] + 0.5)), 0,
                                       mDims[size_t(a)] - 1);
        const float* b = brickOf(i);
        return b[size_t(((local(i[2], 2) * mE) + local(i[1], 1)) * mE + local(i[0], 0))];
    }

  private:
    int64_t brickIndex(int64_t i, int a) const {
        return std::clamp<int64_t>(i / mB, 0, mBricks[size_t(a)] - 1);
    }
    /// Index inside the brick chosen for the lower corner (mCorner), apron included.
    int64_t local(int64_t i, int a) const { return i - mCorner[a] * mB + mMeta.apron; }
    const float* brickOf(const int64_t* i0) {
        Vec3i b{brickIndex(i0[0], 0), brickIndex(i0[1], 1), brickIndex(i0[2], 2)};
        mCorner[0] = b[0], mCorner[1] = b[1], mCorner[2] = b[2];
        const uint64_t key =
            (uint64_t(b[2]) * uint64_t(mBricks[1]) + uint64_t(b[1])) * uint64_t(mBricks[0]) +
            uint64_t(b[0]);
        auto it = mIndex.find(key);
        if (it != mIndex.end()) {
            mLru.splice(mLru.begin(), mLru, it->second);
            return it->second->second.data();
        }
        std::vector<float> vox(size_t(mE) * mE * mE);
        if (const BrickRecord* rec = mStore.find(mLevel, b)) {
            mStore.readBrick(mLevel, *rec, mBuffer.data());
            for (size_t k = 0; k < vox.size(); ++k)
                vox[k] = float(voxelAt(mMeta.dtype, mBuffer.data(), k));
        } else {
            std::fill(vox.begin(), vox.end(), float(mMeta.background));
        }
        if (mLru.size() >= mCapacity) {
            mIndex.erase(mLru.back().first);
            mLru.pop_back();
        }
        mLru.emplace_front(key, std::move(vox));
        mIndex[key] = mLru.begin();
        return mLru.front().second.data();
    }

    const Store& mStore;
    const StoreMeta& mMeta;
    int mLevel;
    int64_t mB = 32, mE = 34;
    Vec3i mDims{0, 0, 0}, mBricks{0, 0, 0};
    int64_t mCorner[3] = {0, 0, 0};
    size_t mCapacity = 8;
    std::vector<char> mBuffer;
    std::list<std::pair<uint64_t, std::vector<float>>> mLru;
    std::unordered_map<uint64_t, decltype(mLru)::iterator> mIndex;
};

namespace {

double finestSpacing(const StoreMeta& m) {
    double s = 1e300;
    for (int c = 0; c < 3; ++c)
        s = std::min(s, std::hypot(m.affine(0, c), m.affine(1, c), m.affine(2, c)));
    return s;
}

Vec3d normalised(const Vec3d& v) {
    const double n = norm(v);
    return {v[0] / n, v[1] / n, v[2] / n};
}

}  // namespace

SlicePlane slicePlane(const FusionSettings& fs, const std::string& plane, std::optional<double> at,
                      uint32_t width, uint32_t height) {
    if (fs.layers.empty() || !fs.layers[0].store) throw UsageError("slice: no volumes");
    const StoreMeta& m0 = fs.layers[0].store->meta();
    auto [lo0, hi0] = worldBounds(m0);
    const Vec3d centre0 = {(lo0[0] + hi0[0]) / 2, (lo0[1] + hi0[1]) / 2, (lo0[2] + hi0[2]) / 2};
    SlicePlane sp;
    Vec3d forward, up, point = centre0;
    if (plane == "axial" || plane == "coronal" || plane == "sagittal") {
        const int axis = plane == "axial" ? 2 : plane == "coronal" ? 1 : 0;
        if (at) point[size_t(axis)] = *at;
        // As --view inferior, anterior and left show them.
        forward = plane == "axial"     ? Vec3d{0, 0, 1}
                  : plane == "coronal" ? Vec3d{0, -1, 0}
                                       : Vec3d{1, 0, 0};
        up = plane == "axial" ? Vec3d{0, 1, 0} : Vec3d{0, 0, 1};
    } else {
        std::vector<double> v;
        std::string t = plane;
        for (char& c : t)
            if (c == ',') c = ' ';
        std::istringstream in(t);
        for (double x; in >> x;) v.push_back(x);
        std::string rest;
        in.clear();
        if (v.size() != 4 || (in >> rest) || !(norm({v[0], v[1], v[2]}) > 0))
            throw SettingError("plane", fmt::format(" '{}': axial, coronal, sagittal or A,B,C,D "
                                                    "(the plane A x + B y + C z = D, mm)",
                                                    plane));
        if (at) throw SettingError("at", ": an A,B,C,D plane is placed by its D", "plane");
        forward = normalised({v[0], v[1], v[2]});
        const double d = v[3] / norm({v[0], v[1], v[2]});
        // The first volume's centre moved onto the plane.
        const double off = dot(forward, centre0) - d;
        point = sub(centre0, scale(forward, off));
        up = std::fabs(forward[2]) > 0.9 ? Vec3d{0, 1, 0} : Vec3d{0, 0, 1};
    }
    up = normalised(sub(up, scale(forward, dot(up, forward))));
    const Vec3d right = cross(forward, up);
    // The visible volumes' world box on the plane.
    double r0 = 1e300, r1 = -1e300, u0 = 1e300, u1 = -1e300;
    for (const FusionLayer& l : fs.layers) {
        if (!l.visible) continue;
        auto [lo, hi] = worldBounds(l.store->meta());
        for (int c = 0; c < 8; ++c) {
            Vec3d p = {c & 1 ? hi[0] : lo[0], c & 2 ? hi[1] : lo[1], c & 4 ? hi[2] : lo[2]};
            p = l.registration.transformPoint(p);
            const Vec3d q = sub(p, point);
            r0 = std::min(r0, dot(q, right)), r1 = std::max(r1, dot(q, right));
            u0 = std::min(u0, dot(q, up)), u1 = std::max(u1, dot(q, up));
        }
    }
    const Vec3d centre = add(point, add(scale(right, (r0 + r1) / 2), scale(up, (u0 + u1) / 2)));
    double pix = finestSpacing(m0);
    const double wMm = r1 - r0, hMm = u1 - u0;
    if (width && height) {
        pix = std::max(wMm / width, hMm / height);
    } else {
        width = uint32_t(std::clamp(std::ceil(wMm / pix), 1.0, 4096.0));
        height = uint32_t(std::clamp(std::ceil(hMm / pix), 1.0, 4096.0));
        pix = std::max(wMm / width, hMm / height);
    }
    sp.pixelMm = pix;
    Camera& c = sp.camera;
    c.lookAt = centre;
    c.eye = sub(centre, scale(forward, std::max(wMm, hMm) + 1));
    c.up = up;
    c.width = width;
    c.height = height;
    c.orthoHalfHeight = pix * height / 2;
    c.lodBias = fs.base.camera.lodBias;
    return sp;
}

SliceRenderer::SliceRenderer(uint64_t cacheBytes) : mCacheBytes(cacheBytes) {}
SliceRenderer::~SliceRenderer() = default;

RenderImage renderSlice(const FusionSettings& fs, const SlicePlane& sp, uint64_t cacheBytes) {
    return SliceRenderer(cacheBytes).render(fs, sp);
}

int SliceRenderer::levelFor(const FusionSettings& fs, size_t layer, const SlicePlane& sp) {
    const FusionLayer& l = fs.layers.at(layer);
    const StoreMeta& m = l.store->meta();
    if (l.role != LayerRole::Intensity && m.downsample != "mode") return 0;
    const double ratio = sp.pixelMm * std::max(sp.camera.lodBias, 1e-6) / finestSpacing(m);
    return std::clamp(int(std::floor(std::log2(std::max(ratio, 1e-9)))), 0, m.levelCount() - 1);
}

RenderImage SliceRenderer::render(const FusionSettings& fs, const SlicePlane& sp) {
    const Camera& cam = sp.camera;
    const CameraBasis basis = cameraBasis(cam);
    const double toPlane = norm(sub(cam.lookAt, cam.eye));
    struct Layer {
        const FusionLayer* l;
        BrickSampler* sampler;
        Mat4 worldToVoxel;  ///< world -> level-0 voxel index
        double levelScale;  ///< 2^level
        TransferFunction tf;
        double wlo = 0, whi = 1;
        std::vector<std::array<float, 4>> lut;  ///< labelLut: the selection is in its alphas
    };
    std::vector<Layer> layers;
    bool firstIntensity = true;
    for (size_t li = 0; li < fs.layers.size(); ++li) {
        const FusionLayer& l = fs.layers[li];
        if (!l.visible) continue;
        const StoreMeta& m = l.store->meta();
        Layer L{&l, nullptr};
        const bool intensity = l.role == LayerRole::Intensity;
        const int level = levelFor(fs, li, sp);
        std::unique_ptr<BrickSampler>& sampler = mSamplers[{l.store, level}];
        if (!sampler) sampler = std::make_unique<BrickSampler>(*l.store, level, mCacheBytes);
        L.sampler = sampler.get();
        L.worldToVoxel = (l.registration * m.affine).inverseAffine();
        L.levelScale = std::exp2(level);
        if (intensity) {
            RenderSettings s = fs.base;
            s.mode = Mode::Mip;
            s.tf = l.tf;
            const ResolvedSettings r = resolveSettings(s, m);
            L.wlo = r.windowLo, L.whi = r.windowHi;
            L.tf = l.tf ? *l.tf : loadTransferFunction("hot", m);
            if (firstIntensity) L.tf.points.clear();  // drawn through its grey window
            firstIntensity = false;
        } else {
            L.lut = labelLut(l);
        }
        layers.push_back(std::move(L));
    }
    // Only the caches this slice uses stay (a series' other time points, other levels go), so
    // the renderer holds at most one cache per visible volume.
    for (auto it = mSamplers.begin(); it != mSamplers.end();) {
        const bool used = std::any_of(layers.begin(), layers.end(), [&](const Layer& L) {
            return L.sampler == it->second.get();
        });
        it = used ? std::next(it) : mSamplers.erase(it);
    }
    RenderImage img;
    img.width = cam.width, img.height = cam.height;
    img.rgba.assign(size_t(img.width) * img.height * 4, 0.f);
    img.aux.assign(img.rgba.size(), 0.f);
    const auto& bg = fs.base.background;
    for (uint32_t y = 0; y < cam.height; ++y)
        for (uint32_t x = 0; x < cam.width; ++x) {
            Vec3d o, d;
            pixelRay(cam, basis, x, y, o, d);
            const Vec3d p = add(o, scale(d, toPlane));
            double c[3] = {0, 0, 0}, a = 0;
            bool hidden = false;
            for (Layer& L : layers) {
                const Vec3d v0 = L.worldToVoxel.transformPoint(p);
                const Vec3d v = {(v0[0] + 0.5) / L.levelScale - 0.5,
                                 (v0[1] + 0.5) / L.levelScale - 0.5,
                                 (v0[2] + 0.5) / L.levelScale - 0.5};
                const bool in = L.sampler->inside(v);
                const FusionLayer& l = *L.l;
                if (l.role == LayerRole::Mask) {
                    const double id = in ? L.sampler->nearest(v) : -1;
                    const bool selected =
                        id >= 0 && size_t(id) < L.lut.size() && L.lut[size_t(id)][3] > 0;
                    hidden = hidden || !selected;
                    continue;
                }
                if (!in) continue;
                double rgb[3], alpha;
                if (l.role == LayerRole::Label) {
                    const double id = L.sampler->nearest(v);
                    if (id < 0 || size_t(id) >= L.lut.size()) continue;
                    if (l.outline) {
                        // A boundary voxel: a neighbour along the image axes holds another id.
                        bool edge = false;
                        for (const Vec3d& axis : {basis.right, basis.up})
                            for (double sgn : {-1.0, 1.0}) {
                                const Vec3d q = L.worldToVoxel.transformPoint(
                                    add(p, scale(axis, sgn * sp.pixelMm)));
                                const Vec3d w = {(q[0] + 0.5) / L.levelScale - 0.5,
                                                 (q[1] + 0.5) / L.levelScale - 0.5,
                                                 (q[2] + 0.5) / L.levelScale - 0.5};
                                edge = edge || !L.sampler->inside(w) || L.sampler->nearest(w) != id;
                            }
                        if (!edge) continue;
                    }
                    const auto& e = L.lut[size_t(id)];
                    rgb[0] = e[0], rgb[1] = e[1], rgb[2] = e[2], alpha = e[3];
                } else {
                    const double val = L.sampler->linear(v);
                    if (L.tf.points.empty()) {
                        const double g = std::clamp((val - L.wlo) / (L.whi - L.wlo), 0.0, 1.0);
                        rgb[0] = rgb[1] = rgb[2] = g;
                        alpha = 1;
                    } else {
                        const Rgba q = L.tf.eval(val);
                        rgb[0] = q[0], rgb[1] = q[1], rgb[2] = q[2];
                        alpha = std::clamp(q[3] * l.weight, 0.0, 1.0);
                    }
                }
                for (int k = 0; k < 3; ++k) c[k] = c[k] * (1 - alpha) + rgb[k] * alpha;
                a = a + alpha * (1 - a);
            }
            if (hidden) a = 0, c[0] = c[1] = c[2] = 0;
            float* out = &img.rgba[(size_t(y) * img.width + x) * 4];
            // Colours were blended over black: what is left shows the background.
            for (int k = 0; k < 3; ++k) out[k] = float(c[k] + (1 - a) * bg[size_t(k)]);
            out[3] = float(a);
        }
    return img;
}

}  // namespace brickray
