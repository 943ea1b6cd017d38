#include "render/render_settings.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"
#include "paging/gpu_pager.h"
#include "shaders/include/render_layout.h"

namespace brickray {

namespace {

struct ModeName {
    Mode mode;
    const char* name;
};
constexpr ModeName kModes[] = {{Mode::Dvr, "dvr"},        {Mode::Mip, "mip"},
                               {Mode::MinIp, "minip"},    {Mode::Average, "average"},
                               {Mode::Drr, "drr"},        {Mode::Iso, "iso"},
                               {Mode::Cvp, "cvp"},        {Mode::Mida, "mida"},
                               {Mode::MipDvr, "mip-dvr"}, {Mode::Depth, "depth"}};

}  // namespace

std::string modeList() {
    std::string s;
    for (const auto& m : kModes) s += (s.empty() ? "" : ", ") + std::string(m.name);
    return s;
}

const std::vector<Mode>& allModes() {
    static const std::vector<Mode> modes = [] {
        std::vector<Mode> v;
        for (const auto& m : kModes) v.push_back(m.mode);
        return v;
    }();
    return modes;
}

Mode parseMode(const std::string& s) {
    for (const auto& m : kModes)
        if (s == m.name) return m.mode;
    if (s == "xray" || s == "x-ray") return Mode::Average;
    throw SettingError("mode", fmt::format(": unknown mode '{}' (one of {})", s, modeList()));
}

const char* modeName(Mode m) {
    for (const auto& k : kModes)
        if (k.mode == m) return k.name;
    return "?";
}

Classify parseClassify(const std::string& s) {
    if (s == "post") return Classify::Post;
    if (s == "preint" || s == "pre-integrated") return Classify::PreIntegrated;
    if (s == "2d") return Classify::TwoD;
    if (s == "pre") return Classify::Pre;
    if (s == "none") return Classify::None;
    throw SettingError("classify",
                       fmt::format(": unknown scheme '{}' (post, preint, 2d, pre, none)", s));
}

const char* classifyName(Classify c) {
    switch (c) {
        case Classify::None:
            return "none";
        case Classify::Post:
            return "post";
        case Classify::PreIntegrated:
            return "preint";
        case Classify::TwoD:
            return "2d";
        case Classify::Pre:
            return "pre";
    }
    return "?";
}

std::array<Vec3d, 2> worldBounds(const StoreMeta& m) {
    Vec3d lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
    for (int c = 0; c < 8; ++c) {
        Vec3d v{(c & 1) ? m.dims[0] - 0.5 : -0.5, (c & 2) ? m.dims[1] - 0.5 : -0.5,
                (c & 4) ? m.dims[2] - 0.5 : -0.5};
        Vec3d w = m.affine.transformPoint(v);
        for (int a = 0; a < 3; ++a) {
            lo[size_t(a)] = std::min(lo[size_t(a)], w[size_t(a)]);
            hi[size_t(a)] = std::max(hi[size_t(a)], w[size_t(a)]);
        }
    }
    return {lo, hi};
}

Camera defaultCamera(const StoreMeta& meta, const std::string& side, uint32_t width,
                     uint32_t height, double fovYDeg) {
    auto [lo, hi] = worldBounds(meta);
    Vec3d c{(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2};
    const double r = norm({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]}) / 2;
    Vec3d dir, up{0, 0, 1};
    if (side == "anterior")
        dir = {0, 1, 0};
    else if (side == "posterior")
        dir = {0, -1, 0};
    else if (side == "left")
        dir = {-1, 0, 0};
    else if (side == "right")
        dir = {1, 0, 0};
    else if (side == "superior")
        dir = {0, 0, 1}, up = {0, 1, 0};
    else if (side == "inferior")
        dir = {0, 0, -1}, up = {0, 1, 0};
    else
        throw SettingError(
            "view",
            fmt::format(
                ": unknown side '{}' (anterior, posterior, left, right, superior, inferior)",
                side));
    Camera v;
    const double aspect = double(width) / height;
    const double half = fovYDeg * M_PI / 360;
    const double fit = std::min(std::tan(half), std::tan(half) * aspect);
    const double dist = r / std::sin(std::atan(fit)) * 1.02;
    v.eye = {c[0] + dir[0] * dist, c[1] + dir[1] * dist, c[2] + dir[2] * dist};
    v.lookAt = c;
    v.up = up;
    v.fovYDeg = fovYDeg;
    v.width = width;
    v.height = height;
    return v;
}

void checkClipPlanes(const std::vector<ClipPlane>& clips) {
    if (clips.size() > 6) throw SettingError("clips", ": at most 6 clip planes (a box counts 6)");
    for (const auto& c : clips)
        if (!(norm(c.normal) > 0)) throw SettingError("clips", ": a plane has a zero normal");
}

std::vector<ClipPlane> boxPlanes(const Vec3d& lo, const Vec3d& hi) {
    std::vector<ClipPlane> p;
    for (int a = 0; a < 3; ++a) {
        Vec3d n{0, 0, 0};
        n[size_t(a)] = 1;
        p.push_back({n, -lo[size_t(a)]});
        n[size_t(a)] = -1;
        p.push_back({n, hi[size_t(a)]});
    }
    return p;
}

std::vector<ClipPlane> slabPlanes(const Vec3d& normal, double centre, double thickness) {
    const double l = norm(normal);
    if (!(l > 0)) throw SettingError("slab", ": the normal is zero");
    if (!(thickness > 0)) throw SettingError("slab", ": the thickness must be positive");
    Vec3d n{normal[0] / l, normal[1] / l, normal[2] / l};
    return {{n, -(centre - thickness / 2)}, {{-n[0], -n[1], -n[2]}, centre + thickness / 2}};
}

bool shadingApplies(Mode m) {
    return m == Mode::Dvr || m == Mode::Mida || m == Mode::MipDvr || m == Mode::Iso;
}

namespace {

void resolveLighting(ResolvedSettings& r, const StoreMeta& meta) {
    const RenderSettings& s = r.s;
    if (!(s.aoStrength >= 0 && s.aoStrength <= 1))
        throw SettingError("aoStrength", " must be in [0, 1]");
    if (s.aoDirections != 6 && s.aoDirections != 14 && s.aoDirections != 26)
        throw SettingError("aoDirections", fmt::format(" {}: 6, 14 or 26", s.aoDirections));
    if (s.lightResolution < 8 || s.lightResolution > 256)
        throw SettingError("lightResolution", fmt::format(" {}: 8 ... 256", s.lightResolution));
    if (s.aoRadiusMm && !(*s.aoRadiusMm > 0 && std::isfinite(*s.aoRadiusMm)))
        throw SettingError("aoRadiusMm", " must be positive");
    // Other modes draw no lit samples (as --shade in MIP): the switches are off there.
    if (!lightingApplies(s.mode)) r.s.shadows = r.s.ao = false;
    if (!r.lit()) return;
    r.lightLevel = lightGridLevel(meta, s.lightResolution);
    const double cellMm = finestVoxelMm(meta.affine) * std::ldexp(1.0, r.lightLevel);
    r.aoRadiusMm = s.aoRadiusMm ? *s.aoRadiusMm : 3 * cellMm;
    const double voxelMm = finestVoxelMm(meta.affine);
    if (s.ao && !(r.aoRadiusMm > 1.5 * voxelMm))
        throw SettingError("aoRadiusMm",
                           fmt::format(" {:g}: more than 1.5 voxels ({:g} mm); occlusion is "
                                       "taken from one voxel out to the radius",
                                       r.aoRadiusMm, 1.5 * voxelMm));
    if (s.light) {
        const double l = norm(*s.light);
        if (!(l > 0 && std::isfinite(l))) throw SettingError("light", ": the direction is zero");
        r.lightDir = scale(*s.light, 1 / l);
    } else {
        const CameraBasis b = cameraBasis(s.camera);
        const Vec3d d = sub(b.up, b.forward);  // above and behind the eye
        r.lightDir = scale(d, 1 / norm(d));
    }
}

}  // namespace

bool lightingApplies(Mode m) { return m == Mode::Dvr || m == Mode::Iso; }

bool meshesApply(Mode m) { return m == Mode::Dvr || m == Mode::Iso; }

int lightGridLevel(const StoreMeta& meta, uint32_t resolution) {
    const int n = meta.levelCount();
    for (int l = 0; l < n; ++l) {
        const Vec3i d = levelDims(meta.dims, l);
        if (std::max({d[0], d[1], d[2]}) <= int64_t(resolution)) return l;
    }
    return std::max(0, n - 1);
}

double finestVoxelMm(const Mat4& a) {
    double v = std::numeric_limits<double>::infinity();
    for (int c = 0; c < 3; ++c) v = std::min(v, std::hypot(a(0, c), a(1, c), a(2, c)));
    return v;
}

const std::array<Vec3d, 26>& aoDirectionTable() {
    static const std::array<Vec3d, 26> dirs = [] {
        std::array<Vec3d, 26> d{};
        size_t n = 0;
        // Axes, cube corners, edge midpoints: the 26 neighbours of a voxel, by distance.
        for (int want = 1; want <= 3; ++want)
            for (int z = -1; z <= 1; ++z)
                for (int y = -1; y <= 1; ++y)
                    for (int x = -1; x <= 1; ++x) {
                        const int nz = std::abs(x) + std::abs(y) + std::abs(z);
                        // corners (3 non-zero) come before edges (2 non-zero)
                        const int rank = nz == 1 ? 1 : nz == 3 ? 2 : nz == 2 ? 3 : 0;
                        if (rank != want) continue;
                        const Vec3d v{double(x), double(y), double(z)};
                        d[n++] = scale(v, 1 / norm(v));
                    }
        return d;
    }();
    return dirs;
}

ResolvedSettings resolveSettings(const RenderSettings& s, const StoreMeta& meta) {
    ResolvedSettings r;
    r.s = s;
    const bool colourModes = s.mode == Mode::Dvr || s.mode == Mode::Mida ||
                             s.mode == Mode::MipDvr || s.mode == Mode::Depth;
    if (s.classify)
        r.classify = *s.classify;
    else
        r.classify = colourModes ? Classify::Post : s.tf ? Classify::Post : Classify::None;
    if (s.mode == Mode::Iso || s.mode == Mode::Drr) r.classify = Classify::None;
    if (r.classify == Classify::None && colourModes)
        throw SettingError(
            "classify", fmt::format(" none: mode {} needs a transfer function", modeName(s.mode)));
    if ((r.classify == Classify::PreIntegrated || r.classify == Classify::Pre ||
         r.classify == Classify::TwoD) &&
        !colourModes)
        throw SettingError("classify", fmt::format(" {}: only for dvr, mida, mip-dvr and depth",
                                                   classifyName(r.classify)));
    r.tf = s.tf ? *s.tf : loadTransferFunction("mri", meta);
    if (r.classify == Classify::TwoD && r.tf.gradient.empty())
        throw SettingError("classify", " 2d: the transfer function has no \"gradient\" ramp");
    // The histogram's span: the finite data (a clamped +-Inf voxel would swamp value_range).
    const double dataMin = meta.histogram.lo * meta.valueScale + meta.valueOffset;
    const double dataMax = meta.histogram.hi * meta.valueScale + meta.valueOffset;
    if (s.window) {
        r.windowLo = (*s.window)[0];
        r.windowHi = (*s.window)[1];
        if (!(r.windowHi > r.windowLo))
            throw SettingError("window", ": high must be greater than low");
    } else {
        r.windowLo = std::min(dataMin, dataMax);
        r.windowHi = std::max(histogramPercentile(meta, 0.999, true), r.windowLo);
        if (!(r.windowHi > r.windowLo)) r.windowHi = r.windowLo + 1;
    }
    // A level set's surface is its zero crossing; other volumes: the middle of the window.
    r.iso = s.iso ? *s.iso : meta.gridClass == "level_set" ? 0.0 : (r.windowLo + r.windowHi) / 2;
    r.threshold = s.threshold ? *s.threshold : (r.windowLo + r.windowHi) / 2;
    auto [lo, hi] = worldBounds(meta);
    const double diag = norm({hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]});
    r.drrScale = s.drrScale ? *s.drrScale : 4 / std::max(diag, 1e-9);
    if (!(r.drrScale >= 0)) throw SettingError("drrScale", " must be >= 0");
    if (!(s.midaGamma >= -1 && s.midaGamma <= 1))
        throw SettingError("midaGamma", " must be in [-1, 1]");
    if (!(s.mipWeight >= 0 && s.mipWeight <= 1))
        throw SettingError("mipWeight", " must be in [0, 1]");
    if (!(s.depthCue >= 0)) throw SettingError("depthCue", " must be >= 0");
    checkClipPlanes(s.clips);
    if (s.capPlane >= int(s.clips.size())) throw UsageError("cut plane index out of range");
    if (s.camera.width == 0 || s.camera.height == 0)
        throw UsageError("image size must be positive");
    if (!(s.camera.stepVoxels > 0)) throw SettingError("stepVoxels", " must be positive");
    if (s.camera.stepVoxels < minStepVoxels(meta.dims))
        throw SettingError(
            "stepVoxels",
            fmt::format(
                " {:g}: a ray could not cross the volume within its {:g} steps; at least {:.3g} "
                "voxels here",
                s.camera.stepVoxels, kMaxRaySteps, minStepVoxels(meta.dims)));
    if (!(s.depthOpacity > 0 && s.depthOpacity <= 1))
        throw SettingError("depthOpacity", " must be in (0, 1]");
    for (const auto& [name, c] : {std::pair<const char*, const Vec3d*>{"background", &s.background},
                                  {"isoColor", &s.isoColor}})
        for (double v : *c)
            if (!(v >= 0 && v <= 1))
                throw SettingError(name, ": colour components must be in [0, 1]");
    if (!(s.camera.lodBias >= 0)) throw SettingError("lodBias", " must be >= 0");
    Vec3d c{(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2};
    const Vec3d& e = s.camera.eye;
    r.cueOrigin = std::max(0.0, norm({e[0] - c[0], e[1] - c[1], e[2] - c[2]}) - diag / 2);
    resolveLighting(r, meta);
    if (!s.meshes.empty()) {
        if (!meshesApply(s.mode))
            throw SettingError("meshes", fmt::format(": meshes are drawn in dvr and iso, not {}",
                                                     modeName(s.mode)));
        if (s.meshLayers < 1 || s.meshLayers > BRICKRAY_MAX_MESH_LAYERS)
            throw SettingError(
                "meshLayers", fmt::format(" {}: 1 ... {}", s.meshLayers, BRICKRAY_MAX_MESH_LAYERS));
        if (s.region) throw SettingError("meshes", ": not in region (distributed) renders");
        for (const SceneMesh& m : s.meshes) {
            if (!m.mesh) throw SettingError("meshes", ": a mesh is empty");
            for (double v : m.color)
                if (!(v >= 0 && v <= 1))
                    throw SettingError("meshes", ": colour and opacity must be in [0, 1]");
        }
    }
    return r;
}

}  // namespace brickray
