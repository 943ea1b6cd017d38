#pragma once
/// Viewer scripts: camera paths, holds, screenshots and setting changes for `brickray view
/// --script` (and the viewer's tests and benchmarks).
///
/// Script (JSON): {"steps": [{"eye": [x,y,z], "look_at": [x,y,z], "up": [x,y,z] | "view":
/// "anterior", "frames": N (move there over N frames; 0 jumps), "hold": M (still frames after,
/// ending early once converged), "screenshot": "file.png" (the image without the UI unless
/// "screenshot_ui": true; offscreen: the rendered image), "mode": "mip", "tf": "hot",
/// "lod_bias": 1, "step": 0.5, "shade": true, "shadows": true, "ao": true (single-volume
/// DVR and iso), "hide": ["vol"], "show": ["vol"], "time": 2 (the
/// time point of a series, `view --series`), "nudge": [tx, ty, tz, rx, ry, rz] (moves the
/// moving volume by mm and degrees), "register": true (registers it onto the first from its
/// pose; "background": while the frames go on, as the G key does), "layout": "3d" | "quad" |
/// "slices", "crosshair": [x, y, z] (world mm), "click": [x, y] (a left click at that window pixel:
/// in a slice view it moves the crosshair), "scroll": [x, y, notches] (the wheel there), "window":
/// [lo, hi] (the slices' grey window), "planes": false (no plane outlines in the 3D view)}, ...]}.
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "core/math.h"
#include "render/fusion.h"
#include "render/render_settings.h"
#include "render/slice_views.h"

namespace brickray {

struct ViewerStep {
    std::optional<Vec3d> eye, lookAt, up;
    std::string view;  ///< a --view side instead of eye/look_at
    int frames = 0, hold = 0;
    std::string screenshot;
    bool screenshotUi = false;  ///< the screenshot shows the HUD and panel too
    std::optional<Mode> mode;
    std::string tf;
    std::optional<double> lodBias, step;
    std::optional<bool> shade, shadows, ao;
    std::vector<std::string> hide, show;
    std::optional<int> time;                     ///< a time point of the viewer's series
    std::optional<std::array<double, 6>> nudge;  ///< tx, ty, tz (mm), rx, ry, rz (degrees)
    bool registerMoving = false;                 ///< "register": true
    bool registerBackground = false;             ///< "register": "background" (as the G key)
    std::optional<ViewerLayout> layout;
    std::optional<bool> planes;
    std::optional<Vec3d> crosshair;
    std::optional<std::array<double, 2>> click, sliceWindow;
    std::optional<std::array<double, 3>> scroll;
};

struct ViewerScript {
    std::vector<ViewerStep> steps;
};
/// Parses a script; errors name `source` and the problem.
ViewerScript parseViewerScript(const std::string& json, const std::string& source);

/// Applies a step's setting changes (mode, TF of the first volume, LOD bias, step, shading,
/// hide/show by volume name) to a scene and validates it (UsageError naming what is wrong).
void applyScriptStep(FusionSettings& scene, const ViewerStep& step);
/// The camera a step moves to from `from`: its view side (framing the first volume), then its
/// eye, look-at and up.
Camera scriptStepCamera(const FusionSettings& scene, const ViewerStep& step, const Camera& from);
/// The camera t in [0, 1] of the way from `from` to `to` (eye, look-at, up linearly).
Camera lerpCamera(const Camera& from, const Camera& to, double t);

}  // namespace brickray
