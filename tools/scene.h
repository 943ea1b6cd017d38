#pragma once
/// The scene options `render` and `view` share: stores (several are fused), camera, mode,
/// transfer functions, shading, clipping, per-volume fusion settings and budgets; and the
/// scene they describe, validated before any GPU work.
#include <CLI/CLI.hpp>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "render/annotations.h"
#include "render/fusion.h"

namespace brickray::cli {

/// --host-budget and --gpu-budget, as every command that pages declares them: the defaults are
/// paging's (kDefaultHostBudgetBytes, kDefaultGpuBudgetBytes).
struct BudgetFlags {
    std::string host, gpu;
};
/// Registers both flags on app; `scope` ends their help texts (" shared by all stores").
void addBudgetFlags(CLI::App& app, BudgetFlags& b, const std::string& scope = "");
/// PagerOptions with the parsed budgets (UsageError naming the flag for a bad size).
PagerOptions pagerOptions(const BudgetFlags& b);
/// --lod-bias, as every command that renders declares it.
void addLodBiasFlag(CLI::App& app, double& lodBias);

/// The camera flags of every command that renders: --size, --view, --eye/--look-at/--up, --fov,
/// --ortho.
struct CameraFlags {
    std::string size, view = "anterior", eye, lookAt, up;
    double fov = 30, ortho = 0;
};
/// Registers them on app with `size` as the default image size.
void addCameraFlags(CLI::App& app, CameraFlags& c, const std::string& size);
/// The camera they describe for a store (the default framing of --view, then --eye, --look-at,
/// --up, --fov, --ortho); refuses bad values and flags that change nothing (--fov with --ortho,
/// --view with all of --eye, --look-at and --up; when app is given) naming the flag.
Camera cameraFrom(const CLI::App* app, const CameraFlags& c, const StoreMeta& meta);

struct SceneOptions {
    std::vector<std::string> stores, tfs, weights, hide, transforms, labels, masks, selects,
        outlines, labelOpacity, overlays, overlayIso;
    std::string mode, classify;  ///< mode "": the default
    CameraFlags camera;
    std::string window, background, isoColor, clipBox, slab, cutPlane, annotate;
    std::string interp = "linear";
    BudgetFlags budgets;
    std::vector<std::string> clips;
    double lodBias = 1, step = 0.5, gamma = 0, blend = 0.5;
    double depthCue = 0, ert = 0.99, depthOpacity = 0.5;
    std::optional<double> iso, threshold, drrScale;
    bool shade = false, noSkipCells = false;
    /// Lighting (render_settings.h): --shadows, --light, --ao, --ao-radius, --ao-strength,
    /// --ao-directions, --light-resolution.
    bool shadows = false, ao = false;
    std::string light;
    std::optional<double> aoRadius;
    double aoStrength = 1;
    uint32_t aoDirections = 14, lightResolution = 96;
    /// Hybrid rendering: --mesh FILE[=R,G,B[,A]] (repeatable) and --mesh-layers.
    std::vector<std::string> meshes;
    uint32_t meshLayers = 4;
    /// The command line the options came from (set by addSceneOptions): which were given.
    const CLI::App* app = nullptr;
    /// render: the mode is fixed, so options of other modes are refused; view: the mode can
    /// change in the window, so they are kept for when it does.
    bool modeFixed = true;
};

/// Registers the stores (positional) and every scene option on app.
void addSceneOptions(CLI::App& app, SceneOptions& o);

struct Scene {
    std::vector<std::unique_ptr<Store>> stores;
    std::vector<std::string> paths;
    FusionSettings fusion;  ///< base settings and one layer per store
    /// Several stores or any fusion option: render through FusionRenderer (else the
    /// single-volume Raycaster with fusion.base).
    bool fused = false;
    PagerOptions pager;
    /// The base settings resolved against the first store (resolved once, when validated).
    ResolvedSettings resolved;
    /// What is drawn into the image (--annotate), and the TF its colour bar shows.
    Annotations annotations;
    TransferFunction annotationTf;
};

/// A 4x4 (or 3x4) world -> world matrix from a text file: 16 (or 12) numbers, row by row,
/// separated by spaces, commas or new lines; '#' starts a comment (--transform, register).
Mat4 readTransform(const std::string& path);

/// Opens the stores and builds the validated scene (usage errors name the option).
Scene buildScene(const SceneOptions& o);

}  // namespace brickray::cli
