// The scene options shared by `render` and `view` (see scene.h).
#include "tools/scene.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "commands.h"
#include "core/bytes.h"
#include "ingest/file_io.h"
#include "render/mesh.h"

namespace brickray::cli {

namespace {

Vec3d vec3(const std::string& s, const char* flag) {
    auto v = parseTriple(s, flag);
    return {v[0], v[1], v[2]};
}

ClipPlane plane(const std::string& s, const char* flag) {
    auto v = parseNumbers(s, 4, flag);
    if (v[0] == 0 && v[1] == 0 && v[2] == 0)
        throw UsageError(fmt::format("{} '{}': the normal is zero", flag, s));
    return {{v[0], v[1], v[2]}, v[3]};
}

/// --mesh FILE[=R,G,B[,A]]: the mesh read (IoError names the file) with its colour.
SceneMesh sceneMesh(const std::string& spec) {
    SceneMesh m;
    std::string path = spec;
    const size_t eq = spec.rfind('=');
    if (eq != std::string::npos &&
        spec.find_first_not_of("0123456789.,eE+- ", eq + 1) == std::string::npos) {
        path = spec.substr(0, eq);
        const std::string c = spec.substr(eq + 1);
        const size_t n = std::count(c.begin(), c.end(), ',') + 1;
        if (n != 3 && n != 4)
            throw UsageError(fmt::format("--mesh '{}': the colour is R,G,B or R,G,B,A", spec));
        const std::vector<double> v = parseNumbers(c, n, "--mesh");
        for (size_t i = 0; i < n; ++i) {
            if (!(v[i] >= 0 && v[i] <= 1))
                throw UsageError(
                    fmt::format("--mesh '{}': colour and opacity must be in [0, 1]", spec));
            m.color[i] = v[i];
        }
        if (n == 4 && !(v[3] > 0))
            throw UsageError(fmt::format("--mesh '{}': an opacity of 0 draws nothing", spec));
    }
    m.mesh = std::make_shared<const Mesh>(readMeshFile(path));
    return m;
}

/// Per-volume option values "NAME=VALUE" (NAME: a store's file stem or its 1-based index).
struct Layers {
    std::vector<std::string> names;

    size_t index(const std::string& key, const char* flag) const {
        for (size_t i = 0; i < names.size(); ++i)
            if (names[i] == key || std::to_string(i + 1) == key) return i;
        std::string known;
        for (size_t i = 0; i < names.size(); ++i)
            known += fmt::format("{}{} ({})", i ? ", " : "", names[i], i + 1);
        throw UsageError(fmt::format("{} '{}': no such volume (volumes: {})", flag, key, known));
    }
    /// Splits "NAME=VALUE"; without a known NAME= prefix the value belongs to volume 1 when
    /// defaultFirst, else the whole text names a volume and the value is "".
    std::pair<size_t, std::string> split(const std::string& s, const char* flag,
                                         bool defaultFirst) const {
        const size_t eq = s.find('=');
        if (eq != std::string::npos) {
            const std::string key = s.substr(0, eq);
            for (size_t i = 0; i < names.size(); ++i)
                if (names[i] == key || std::to_string(i + 1) == key) return {i, s.substr(eq + 1)};
            if (!defaultFirst) return {index(key, flag), ""};
        }
        if (defaultFirst) return {0, s};
        return {index(s, flag), ""};
    }
};

double number(const std::string& s, const char* flag) {
    char* end = nullptr;
    const double x = std::strtod(s.c_str(), &end);
    if (s.empty() || *end != 0 || !std::isfinite(x))
        throw UsageError(fmt::format("{}: '{}' is not a number", flag, s));
    return x;
}

/// Refuses options the user gave that would change nothing in this scene (a wrong picture the
/// user trusts is worse than an error): options of another mode, a TF where none is used, the
/// field of view of an orthographic camera, label options on an intensity volume.
void refuseInapplicable(const SceneOptions& o, Mode mode, const std::vector<FusionLayer>& layers,
                        bool fused) {
    if (!o.app) return;
    const CLI::App& app = *o.app;
    const std::string inMode = fmt::format("to --mode {} ", modeName(mode));
    if (o.modeFixed) {
        bool isoOverlay = false;
        for (const auto& l : layers) isoOverlay |= l.overlay && *l.overlay == Mode::Iso;
        const bool colour =
            mode == Mode::Dvr || mode == Mode::Mida || mode == Mode::MipDvr || mode == Mode::Depth;
        refuseUnless(app, "--iso", mode == Mode::Iso, inMode + "(iso only)");
        refuseUnless(app, "--threshold", mode == Mode::Cvp, inMode + "(cvp only)");
        refuseUnless(app, "--gamma", mode == Mode::Mida, inMode + "(mida only)");
        refuseUnless(app, "--blend", mode == Mode::MipDvr, inMode + "(mip-dvr only)");
        refuseUnless(app, "--drr-scale", mode == Mode::Drr, inMode + "(drr only)");
        refuseUnless(app, "--iso-color", mode == Mode::Iso || isoOverlay,
                     inMode + "(iso and iso overlays only)");
        refuseUnless(app, "--depth-opacity", colour,
                     inMode + "(dvr, mida, mip-dvr and depth only)");
        refuseUnless(app, "--ert", mode == Mode::Dvr || mode == Mode::Depth || fused,
                     inMode + "(rays end early in dvr and depth only)");
        refuseUnless(app, "--shade", shadingApplies(mode),
                     inMode + "(dvr, mida, mip-dvr and iso only)");
        refuseUnless(app, "--depth-cue", shadingApplies(mode),
                     inMode + "(dvr, mida, mip-dvr and iso only)");
        refuseUnless(app, "--mesh", meshesApply(mode), inMode + "(dvr and iso only)");
        refuseUnless(app, "--mesh-layers", meshesApply(mode), inMode + "(dvr and iso only)");
        for (const char* f : {"--shadows", "--ao"})
            refuseUnless(app, f, lightingApplies(mode) && !fused,
                         fused ? std::string("to a fused scene (single-volume dvr and iso only)")
                               : inMode + "(dvr and iso only)");
        refuseUnless(app, "--window",
                     !(mode == Mode::Dvr || mode == Mode::Iso || mode == Mode::Depth) ||
                         !o.cutPlane.empty() || fused,
                     inMode + "(no grey window there; it maps MIP-like modes and the cut plane)");
        refuseUnless(app, "--tf", !(mode == Mode::Iso || mode == Mode::Drr) || fused,
                     inMode + "(it uses no transfer function; see --iso-color, --window)");
        // Cells are skipped in the raycaster's tight variants and the unshaded, unmasked
        // fused DVR only.
        const bool postDvr = mode == Mode::Dvr && (o.classify.empty() || o.classify == "post");
        const bool singleCells = !fused && o.interp == "linear" && o.cutPlane.empty() &&
                                 (mode == Mode::Drr || mode == Mode::Iso || postDvr);
        const bool fusedCells = fused && mode == Mode::Dvr && !o.shade && o.masks.empty();
        refuseUnless(app, "--no-skip-cells", singleCells || fusedCells,
                     inMode +
                         "here (cells are skipped only by single-volume DRR, iso and "
                         "post-classified DVR with trilinear samples, and by unshaded, unmasked "
                         "fused DVR)");
    }
}

}  // namespace

Mat4 readTransform(const std::string& path) {
    std::ifstream in(path);
    if (!in) throw UsageError(fmt::format("--transform: cannot open '{}'", path));
    std::vector<double> v;
    std::string line;
    while (std::getline(in, line)) {
        line = line.substr(0, line.find('#'));
        for (char& c : line)
            if (c == ',' || c == ';' || c == '[' || c == ']') c = ' ';
        std::istringstream ls(line);
        std::string tok;
        while (ls >> tok) {
            char* end = nullptr;
            const double x = std::strtod(tok.c_str(), &end);
            if (*end != 0 || !std::isfinite(x))
                throw UsageError(fmt::format("--transform '{}': '{}' is not a number", path, tok));
            v.push_back(x);
        }
    }
    if (v.size() != 12 && v.size() != 16)
        throw UsageError(fmt::format(
            "--transform '{}': expected a 4x4 (16 numbers) or 3x4 (12) matrix, found {}", path,
            v.size()));
    if (v.size() == 16 && (v[12] != 0 || v[13] != 0 || v[14] != 0 || v[15] != 1))
        throw UsageError(
            fmt::format("--transform '{}': the last row must be 0 0 0 1 (an affine matrix)", path));
    Mat4 m;
    for (int i = 0; i < 12; ++i) m.m[size_t(i)] = v[size_t(i)];
    double det = m(0, 0) * (m(1, 1) * m(2, 2) - m(1, 2) * m(2, 1)) -
                 m(0, 1) * (m(1, 0) * m(2, 2) - m(1, 2) * m(2, 0)) +
                 m(0, 2) * (m(1, 0) * m(2, 1) - m(1, 1) * m(2, 0));
    if (!(std::abs(det) > 1e-12))
        throw UsageError(fmt::format("--transform '{}': the matrix is singular", path));
    return m;
}

void addBudgetFlags(CLI::App& app, BudgetFlags& b, const std::string& scope) {
    b.host = fmt::format("{}M", kDefaultHostBudgetBytes >> 20);
    b.gpu = fmt::format("{}M", kDefaultGpuBudgetBytes >> 20);
    app.add_option("--host-budget", b.host, "host brick cache budget" + scope)
        ->capture_default_str();
    app.add_option("--gpu-budget", b.gpu, "GPU brick pool budget" + scope)->capture_default_str();
}

PagerOptions pagerOptions(const BudgetFlags& b) {
    auto bytes = [](const std::string& text, const char* flag) {
        try {
            return parseByteSize(text);
        } catch (const UsageError& e) {
            throw UsageError(fmt::format("{}: {}", flag, e.what()));
        }
    };
    PagerOptions po;
    po.hostBudgetBytes = bytes(b.host, "--host-budget");
    po.gpuBudgetBytes = bytes(b.gpu, "--gpu-budget");
    return po;
}

void addLodBiasFlag(CLI::App& app, double& lodBias) {
    app.add_option("--lod-bias", lodBias, "footprint multiplier: > 1 coarser, 0 finest level")
        ->capture_default_str();
}

void addCameraFlags(CLI::App& app, CameraFlags& c, const std::string& size) {
    c.size = size;
    app.add_option("--size", c.size, "image WxH")->capture_default_str();
    app.add_option("--view", c.view,
                   "default camera side: anterior, posterior, left, right, superior, inferior")
        ->capture_default_str();
    app.add_option("--eye", c.eye, "camera position X,Y,Z (world mm)");
    app.add_option("--look-at", c.lookAt, "point looked at X,Y,Z (world mm)");
    app.add_option("--up", c.up, "up direction X,Y,Z");
    app.add_option("--fov", c.fov, "vertical field of view (degrees)")->capture_default_str();
    app.add_option("--ortho", c.ortho, "orthographic: half the image height in world mm");
}

Camera cameraFrom(const CLI::App* app, const CameraFlags& c, const StoreMeta& meta) {
    if (app) {
        refuseUnless(*app, "--fov", !(c.ortho > 0), "with --ortho (an orthographic camera)");
        refuseUnless(*app, "--view",
                     !(given(*app, "--eye") && given(*app, "--look-at") && given(*app, "--up")),
                     "with --eye, --look-at and --up all given");
    }
    auto sz = parseTriple(c.size + "x1", "--size");
    if (!(sz[0] >= 1 && sz[1] >= 1 && sz[0] <= 16384 && sz[1] <= 16384))
        throw UsageError(fmt::format("--size '{}': 1..16384 per side", c.size));
    if (!(c.fov > 0 && c.fov < 180)) throw UsageError("--fov: degrees in (0, 180)");
    if (c.ortho < 0) throw UsageError("--ortho: a positive half height in mm");
    Camera cam = defaultCamera(meta, c.view, uint32_t(sz[0]), uint32_t(sz[1]), c.fov);
    if (!c.eye.empty()) cam.eye = vec3(c.eye, "--eye");
    if (!c.lookAt.empty()) cam.lookAt = vec3(c.lookAt, "--look-at");
    if (!c.up.empty()) cam.up = vec3(c.up, "--up");
    cam.fovYDeg = c.fov;
    cam.orthoHalfHeight = c.ortho;
    return cam;
}

void addSceneOptions(CLI::App& app, SceneOptions& o) {
    o.app = &app;
    app.add_option("stores", o.stores, "brick stores (several: fused in one world)")->required();
    app.add_option("--mode", o.mode,
                   "compositing: " + modeList() + " (default dvr; iso for a level set)");
    std::string presets;
    for (const auto& p : transferFunctionPresets()) presets += (presets.empty() ? "" : ", ") + p;
    app.add_option("--tf", o.tfs,
                   "[VOL=]transfer function: JSON file or preset (" + presets +
                       "); default mri (fused volumes after the first: hot)")
        ->take_all();
    app.add_option("--weight", o.weights, "VOL=W: opacity factor of a fused volume or overlay")
        ->take_all();
    app.add_option("--hide", o.hide, "VOL: leave a volume out")->take_all();
    app.add_option("--transform", o.transforms,
                   "VOL=FILE: registration, a 4x4 world matrix applied after the volume's affine")
        ->take_all();
    app.add_option("--labels", o.labels,
                   "VOL[=LIST.txt]: a label volume (nearest ids, colours from the list and its "
                   ".lut; default: the .txt beside the source)")
        ->take_all();
    app.add_option("--mask", o.masks,
                   "VOL[=LIST.txt]: a label volume used as a mask: other volumes show only "
                   "inside its selected labels")
        ->take_all();
    app.add_option("--select", o.selects, "VOL=A,B,...: labels shown (or masking) by name or id")
        ->take_all();
    app.add_option("--outline", o.outlines, "VOL: draw a label volume's boundaries only")
        ->take_all();
    app.add_option("--label-opacity", o.labelOpacity,
                   "VOL=A: opacity of a 1 mm slab of a label (default 0.5)")
        ->take_all();
    app.add_option("--overlay", o.overlays,
                   "VOL=MODE: draw a volume in its own mode (mip, iso, ...) over the others")
        ->take_all();
    app.add_option("--overlay-iso", o.overlayIso, "VOL=V: iso value of an iso overlay")->take_all();
    app.add_option("--classify", o.classify,
                   "post (default), preint, 2d (value x gradient), pre (comparison), none");
    addCameraFlags(app, o.camera, "512x512");
    addLodBiasFlag(app, o.lodBias);
    app.add_option("--step", o.step, "sample step in voxels of the sampled level")
        ->capture_default_str();
    app.add_option("--window", o.window, "grey window LO,HI (data units); default data range");
    app.add_option("--iso", o.iso, "iso value (data units) for iso mode");
    app.add_option("--threshold", o.threshold, "cvp threshold (data units)");
    app.add_option("--gamma", o.gamma, "mida: -1 DVR .. 0 MIDA .. 1 MIP")->capture_default_str();
    app.add_option("--blend", o.blend, "mip-dvr: weight of the MIP")->capture_default_str();
    app.add_option("--drr-scale", o.drrScale,
                   "drr: attenuation per mm at the window's top (default 4 / diagonal)");
    app.add_option("--interp", o.interp, "sampling: linear (trilinear) or nearest (comparison)")
        ->capture_default_str();
    app.add_flag("--shade", o.shade, "Blinn-Phong shading from central-difference gradients");
    app.add_flag("--shadows", o.shadows,
                 "dvr and iso: shadows from a directional light (dvr: a light grid of the "
                 "resident bricks at a coarse level; iso: exact rays from the hit)");
    app.add_option("--light", o.light,
                   "X,Y,Z: world direction towards the light (default above and behind the eye)");
    app.add_flag("--ao", o.ao,
                 "dvr and iso: ambient occlusion (dvr: by the TF's opacity) within a radius");
    app.add_option("--ao-radius", o.aoRadius, "AO radius in mm (default 3 light-grid cells)");
    app.add_option("--ao-strength", o.aoStrength, "AO: 0 none .. 1 full darkening of ambient")
        ->capture_default_str();
    app.add_option("--ao-directions", o.aoDirections, "AO directions: 6, 14 or 26")
        ->capture_default_str();
    app.add_option("--light-resolution", o.lightResolution,
                   "longest axis of the light grid (nodes, 8-256): picks its level")
        ->capture_default_str();
    app.add_option("--mesh", o.meshes,
                   "FILE[=R,G,B[,A]]: a triangle mesh (OBJ, PLY, STL...; world mm) drawn in depth "
                   "order with the volume, colour and opacity in [0, 1] (default 0.9 grey, "
                   "opaque); repeatable; dvr and iso");
    app.add_option("--mesh-layers", o.meshLayers,
                   "semi-transparent meshes: surfaces composited per ray (depth peeling, 1-8)")
        ->capture_default_str();
    app.add_option("--annotate", o.annotate,
                   "draw into the image: scale (a scale bar in mm), orientation (R/L, A/P, S/I "
                   "at the edges), colorbar (the first volume's TF), all; comma-separated");
    app.add_flag("--no-skip-cells", o.noSkipCells,
                 "sample inside bricks where their min/max cells show nothing visible "
                 "(comparison; default skips them)");
    app.add_option("--depth-cue", o.depthCue, "depth cueing rate p of exp(-p d), 1/mm");
    app.add_option("--ert", o.ert, "early ray termination opacity")->capture_default_str();
    app.add_option("--depth-opacity", o.depthOpacity,
                   "accumulated opacity that defines a pixel's depth")
        ->capture_default_str();
    app.add_option("--background", o.background, "background colour R,G,B in [0, 1]");
    app.add_option("--iso-color", o.isoColor, "iso surface colour R,G,B");
    app.add_option("--clip", o.clips, "clip plane A,B,C,D keeping A x + B y + C z + D >= 0")
        ->take_all();
    app.add_option("--clip-box", o.clipBox, "keep the world box X0,Y0,Z0,X1,Y1,Z1");
    app.add_option("--slab", o.slab, "keep the slab NX,NY,NZ,CENTRE,THICKNESS (world mm)");
    app.add_option("--cut-plane", o.cutPlane,
                   "clip at plane A,B,C,D and show the original intensities on the cut");
    addBudgetFlags(app, o.budgets);
}

Scene buildScene(const SceneOptions& o) {
    Scene sc;
    sc.paths = o.stores;
    std::vector<std::unique_ptr<Store>> stores;
    Layers names;
    for (const auto& path : o.stores) {
        stores.push_back(Store::open(path));
        names.names.push_back(std::filesystem::path(path).stem().string());
    }
    const Store* store = stores[0].get();
    const StoreMeta& m = store->meta();
    RenderSettings s;
    // Default mode: the surface of a level set, else DVR.
    s.mode = parseMode(!o.mode.empty() ? o.mode : m.gridClass == "level_set" ? "iso" : "dvr");
    if (!o.classify.empty()) s.classify = parseClassify(o.classify);

    // Per-volume settings (fusion).
    std::vector<FusionLayer> layers(stores.size());
    for (size_t i = 0; i < stores.size(); ++i) {
        layers[i].store = stores[i].get();
        layers[i].name = names.names[i];
    }
    for (const auto& t : o.tfs) {
        auto [i, v] = names.split(t, "--tf", true);
        layers[i].tf = loadTransferFunction(v, stores[i]->meta());
    }
    for (const auto& t : o.weights) {
        auto [i, v] = names.split(t, "--weight", false);
        layers[i].weight = number(v, "--weight");
        if (layers[i].weight < 0) throw UsageError("--weight: must not be negative");
    }
    for (const auto& t : o.hide) layers[names.index(t, "--hide")].visible = false;
    for (const auto& t : o.transforms) {
        auto [i, v] = names.split(t, "--transform", false);
        if (v.empty()) throw UsageError("--transform: VOL=FILE");
        layers[i].registration = readTransform(v);
    }
    auto labelsFor = [&](const std::string& t, const char* flag, LayerRole role) {
        auto [i, v] = names.split(t, flag, false);
        FusionLayer& l = layers[i];
        l.role = role;
        std::string list = v.empty() ? LabelTable::findBeside(l.store->meta().sourcePath) : v;
        l.labels = list.empty() ? LabelTable::generated(
                                      uint32_t(std::clamp(l.store->meta().valueMax, 0.0, 65535.0)))
                                : LabelTable::load(list);
    };
    for (const auto& t : o.labels) labelsFor(t, "--labels", LayerRole::Label);
    for (const auto& t : o.masks) labelsFor(t, "--mask", LayerRole::Mask);
    for (const auto& t : o.tfs) {
        const size_t i = names.split(t, "--tf", true).first;
        if (layers[i].role != LayerRole::Intensity)
            throw UsageError(fmt::format(
                "--tf {}: a label volume is coloured by its label list, not a transfer function",
                names.names[i]));
    }
    auto requireLabels = [&](size_t i, const char* flag) {
        if (layers[i].role == LayerRole::Intensity)
            throw UsageError(fmt::format("{} {}: not a label volume (use --labels or --mask first)",
                                         flag, names.names[i]));
    };
    for (const auto& t : o.selects) {
        auto [i, v] = names.split(t, "--select", false);
        requireLabels(i, "--select");
        std::stringstream ss(v);
        for (std::string item; std::getline(ss, item, ',');) layers[i].select.push_back(item);
        layers[i].labels.resolve(layers[i].select);  // unknown names: usage error now
    }
    for (const auto& t : o.outlines) {
        const size_t i = names.index(t, "--outline");
        requireLabels(i, "--outline");
        layers[i].outline = true;
    }
    for (const auto& t : o.labelOpacity) {
        auto [i, v] = names.split(t, "--label-opacity", false);
        requireLabels(i, "--label-opacity");
        layers[i].labelOpacity = number(v, "--label-opacity");
    }
    for (const auto& t : o.overlays) {
        auto [i, v] = names.split(t, "--overlay", false);
        layers[i].overlay = parseMode(v.empty() ? "mip" : v);
    }
    for (const auto& t : o.overlayIso) {
        auto [i, v] = names.split(t, "--overlay-iso", false);
        if (!(layers[i].overlay && *layers[i].overlay == Mode::Iso))
            throw UsageError(fmt::format(
                "--overlay-iso {}: the volume is not drawn as an iso overlay (--overlay {}=iso)",
                names.names[i], names.names[i]));
        layers[i].overlayIso = number(v, "--overlay-iso");
    }
    // The channels of one input (stores that are channel c of several): by default each has
    // its own colour.
    for (FusionLayer& l : layers) {
        const StoreMeta& lm = l.store->meta();
        if (l.role == LayerRole::Intensity && !l.tf && lm.channelCount > 1)
            l.tf = loadTransferFunction(channelPreset(lm.channel, lm.channelName), lm);
    }
    const bool fused = stores.size() > 1 || !o.labels.empty() || !o.masks.empty() ||
                       !o.overlays.empty() || !o.transforms.empty() || !o.hide.empty() ||
                       !o.weights.empty();
    if (!fused && layers[0].tf) s.tf = layers[0].tf;
    s.camera = cameraFrom(o.app, o.camera, m);
    s.camera.lodBias = o.lodBias;
    s.camera.stepVoxels = o.step;
    if (!o.window.empty()) {
        auto w = parseNumbers(o.window, 2, "--window");
        s.window = std::array<double, 2>{w[0], w[1]};
    }
    s.iso = o.iso;
    s.threshold = o.threshold;
    s.midaGamma = o.gamma;
    s.mipWeight = o.blend;
    s.drrScale = o.drrScale;
    s.shade = o.shade;
    s.shadows = o.shadows;
    s.ao = o.ao;
    if (!o.light.empty()) s.light = vec3(o.light, "--light");
    s.aoRadiusMm = o.aoRadius;
    s.aoStrength = o.aoStrength;
    s.aoDirections = o.aoDirections;
    s.lightResolution = o.lightResolution;
    s.skipCells = !o.noSkipCells;
    for (const std::string& spec : o.meshes) s.meshes.push_back(sceneMesh(spec));
    s.meshLayers = o.meshLayers;
    if (o.app) refuseUnless(*o.app, "--mesh-layers", !o.meshes.empty(), "without --mesh");
    if (o.interp != "linear" && o.interp != "nearest")
        throw UsageError(fmt::format("--interp: '{}' (linear or nearest)", o.interp));
    s.nearest = o.interp == "nearest";
    s.depthCue = o.depthCue;
    if (!(o.ert > 0 && o.ert <= 1)) throw UsageError("--ert: in (0, 1]");
    s.terminateOpacity = o.ert;
    s.depthOpacity = o.depthOpacity;
    if (!o.background.empty()) {
        auto b = parseTriple(o.background, "--background");
        s.background = b;
    }
    if (!o.isoColor.empty()) s.isoColor = parseTriple(o.isoColor, "--iso-color");
    for (const auto& c : o.clips) s.clips.push_back(plane(c, "--clip"));
    if (!o.clipBox.empty()) {
        auto b = parseNumbers(o.clipBox, 6, "--clip-box");
        for (auto& p : boxPlanes({b[0], b[1], b[2]}, {b[3], b[4], b[5]})) s.clips.push_back(p);
    }
    if (!o.slab.empty()) {
        auto b = parseNumbers(o.slab, 5, "--slab");
        for (auto& p : slabPlanes({b[0], b[1], b[2]}, b[3], b[4])) s.clips.push_back(p);
    }
    if (!o.cutPlane.empty()) {
        s.clips.push_back(plane(o.cutPlane, "--cut-plane"));
        s.capPlane = int(s.clips.size()) - 1;
    }
    refuseInapplicable(o, s.mode, layers, fused);
    if (o.app) {
        const bool lit = o.shadows || o.ao;
        refuseUnless(*o.app, "--light", o.shadows, "without --shadows");
        for (const char* f : {"--ao-radius", "--ao-strength", "--ao-directions"})
            refuseUnless(*o.app, f, o.ao, "without --ao");
        refuseUnless(*o.app, "--light-resolution", lit && s.mode != Mode::Iso,
                     "without --shadows or --ao, and in iso mode (exact rays from the hit)");
    }
    if ((o.shadows || o.ao) && fused)
        throw UsageError(
            "--shadows and --ao: single-volume dvr and iso only (not in a fused scene)");
    ResolvedSettings resolved = resolveSettings(s, m);  // usage errors before any GPU work
    sc.fusion = FusionSettings{s, layers};
    sc.fused = fused;
    if (fused) (void)FusionRenderer::plan(sc.fusion);
    sc.pager = pagerOptions(o.budgets);
    sc.resolved = std::move(resolved);
    sc.annotations = parseAnnotations(o.annotate);
    // The colour bar: how the first intensity volume's values become colours (its TF, or the
    // grey window of MIP, MinIP and average without one).
    const ResolvedSettings& r = sc.resolved;
    const Mode mode = sc.fusion.base.mode;
    if (r.classify != Classify::None) {
        sc.annotationTf = r.tf;
        for (const FusionLayer& l : layers)
            if (l.role == LayerRole::Intensity) {
                if (l.tf) sc.annotationTf = *l.tf;
                break;
            }
    } else if (mode == Mode::Mip || mode == Mode::MinIp || mode == Mode::Average) {
        sc.annotationTf.points = {{r.windowLo, 0, 0, 0, 1}, {r.windowHi, 1, 1, 1, 1}};
    } else if (sc.annotations.colorBar) {
        throw UsageError(fmt::format(
            "--annotate colorbar does not apply to --mode {} (no map of values to colours)",
            modeName(mode)));
    }
    sc.stores = std::move(stores);
    return sc;
}

}  // namespace brickray::cli
