#include "render/viewer_script.h"

#include <algorithm>
#include <nlohmann/json.hpp>

#include "core/error.h"

namespace brickray {

namespace {

Vec3d jsonVec(const nlohmann::json& j, const char* key, const std::string& source, size_t step) {
    if (!j.is_array() || j.size() != 3 || !j[0].is_number() || !j[1].is_number() ||
        !j[2].is_number())
        throw UsageError(fmt::format("'{}' step {}: \"{}\" must be [x, y, z]", source, step, key));
    return {j[0].get<double>(), j[1].get<double>(), j[2].get<double>()};
}

}  // namespace

ViewerScript parseViewerScript(const std::string& text, const std::string& source) {
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(text);
    } catch (const std::exception& e) {
        throw UsageError(fmt::format("'{}': not JSON ({})", source, e.what()));
    }
    if (!j.is_object() || !j.contains("steps") || !j["steps"].is_array())
        throw UsageError(fmt::format("'{}': expected {{\"steps\": [...]}}", source));
    ViewerScript sc;
    size_t n = 0;
    for (const auto& s : j["steps"]) {
        ++n;
        if (!s.is_object()) throw UsageError(fmt::format("'{}' step {}: not an object", source, n));
        ViewerStep st;
        for (auto it = s.begin(); it != s.end(); ++it) {
            const std::string& k = it.key();
            const auto& v = it.value();
            auto number = [&](const char* what) {
                if (!v.is_number())
                    throw UsageError(
                        fmt::format("'{}' step {}: \"{}\" must be a number", source, n, what));
                return v.get<double>();
            };
            auto text = [&] {
                if (!v.is_string())
                    throw UsageError(
                        fmt::format("'{}' step {}: \"{}\" must be a string", source, n, k));
                return v.get<std::string>();
            };
            auto flag = [&] {
                if (!v.is_boolean())
                    throw UsageError(
                        fmt::format("'{}' step {}: \"{}\" must be true or false", source, n, k));
                return v.get<bool>();
            };
            auto names = [&] {
                std::vector<std::string> out;
                if (!v.is_array())
                    throw UsageError(
                        fmt::format("'{}' step {}: \"{}\" must be a list", source, n, k));
                for (const auto& x : v) {
                    if (!x.is_string())
                        throw UsageError(fmt::format(
                            "'{}' step {}: \"{}\" must be a list of volume names", source, n, k));
                    out.push_back(x.get<std::string>());
                }
                return out;
            };
            if (k == "eye")
                st.eye = jsonVec(v, "eye", source, n);
            else if (k == "look_at")
                st.lookAt = jsonVec(v, "look_at", source, n);
            else if (k == "up")
                st.up = jsonVec(v, "up", source, n);
            else if (k == "view")
                st.view = text();
            else if (k == "frames")
                st.frames = int(number("frames"));
            else if (k == "hold")
                st.hold = int(number("hold"));
            else if (k == "nudge") {
                if (!v.is_array() || v.size() != 6 ||
                    !std::all_of(v.begin(), v.end(), [](const auto& x) { return x.is_number(); }))
                    throw UsageError(fmt::format(
                        "'{}' step {}: \"nudge\" must be [tx, ty, tz, rx, ry, rz] (mm, degrees)",
                        source, n));
                std::array<double, 6> p{};
                for (size_t i = 0; i < 6; ++i) p[i] = v[i].get<double>();
                st.nudge = p;
            } else if (k == "register") {
                // true: wait for it; "background": as the G key, the frames go on meanwhile.
                if (v.is_string() && v.get<std::string>() == "background")
                    st.registerMoving = st.registerBackground = true;
                else if (v.is_boolean())
                    st.registerMoving = v.get<bool>();
                else
                    throw UsageError(fmt::format(
                        "'{}' step {}: \"register\" must be true, false or \"background\"", source,
                        n));
            } else if (k == "layout") {
                try {
                    st.layout = parseViewerLayout(text());
                } catch (const SettingError& e) {
                    throw UsageError(
                        fmt::format("'{}' step {}: \"layout\"{}", source, n, e.detail()));
                }
            } else if (k == "planes")
                st.planes = flag();
            else if (k == "crosshair")
                st.crosshair = jsonVec(v, "crosshair", source, n);
            else if (k == "click" || k == "window" || k == "scroll") {
                const size_t want = k == "scroll" ? 3 : 2;
                if (!v.is_array() || v.size() != want ||
                    !std::all_of(v.begin(), v.end(), [](const auto& x) { return x.is_number(); }))
                    throw UsageError(fmt::format("'{}' step {}: \"{}\" must be {}", source, n, k,
                                                 k == "click"    ? "[x, y] (window pixels)"
                                                 : k == "window" ? "[lo, hi] (data values)"
                                                                 : "[x, y, notches]"));
                if (k == "scroll")
                    st.scroll = std::array<double, 3>{v[0].get<double>(), v[1].get<double>(),
                                                      v[2].get<double>()};
                else if (k == "click")
                    st.click = std::array<double, 2>{v[0].get<double>(), v[1].get<double>()};
                else {
                    st.sliceWindow = std::array<double, 2>{v[0].get<double>(), v[1].get<double>()};
                    if (!((*st.sliceWindow)[1] > (*st.sliceWindow)[0]))
                        throw UsageError(fmt::format(
                            "'{}' step {}: \"window\" must be [lo, hi] with hi > lo", source, n));
                }
            } else if (k == "time") {
                const double t = number("time");
                if (t != std::floor(t) || t < 0)
                    throw UsageError(fmt::format(
                        "'{}' step {}: \"time\" must be a time point index >= 0", source, n));
                st.time = int(t);
            } else if (k == "screenshot")
                st.screenshot = text();
            else if (k == "screenshot_ui")
                st.screenshotUi = flag();
            else if (k == "mode")
                st.mode = [&] {
                    try {
                        return parseMode(text());
                    } catch (const SettingError& e) {
                        throw UsageError(
                            fmt::format("'{}' step {}: \"mode\"{}", source, n, e.detail()));
                    }
                }();
            else if (k == "tf")
                st.tf = text();
            else if (k == "lod_bias")
                st.lodBias = number("lod_bias");
            else if (k == "step")
                st.step = number("step");
            else if (k == "shade")
                st.shade = flag();
            else if (k == "shadows")
                st.shadows = flag();
            else if (k == "ao")
                st.ao = flag();
            else if (k == "hide")
                st.hide = names();
            else if (k == "show")
                st.show = names();
            else
                throw UsageError(fmt::format("'{}' step {}: unknown key \"{}\"", source, n, k));
        }
        if (st.frames < 0 || st.hold < 0)
            throw UsageError(fmt::format("'{}' step {}: frames and hold must be >= 0", source, n));
        if (st.step && !(*st.step > 0))
            throw UsageError(fmt::format("'{}' step {}: step must be positive", source, n));
        if (st.lodBias && !(*st.lodBias >= 0))
            throw UsageError(fmt::format("'{}' step {}: lod_bias must be >= 0", source, n));
        sc.steps.push_back(std::move(st));
    }
    if (sc.steps.empty()) throw UsageError(fmt::format("'{}': no steps", source));
    return sc;
}

void applyScriptStep(FusionSettings& scene, const ViewerStep& step) {
    RenderSettings& b = scene.base;
    if (step.mode) b.mode = *step.mode;
    if (step.lodBias) b.camera.lodBias = *step.lodBias;
    if (step.step) b.camera.stepVoxels = *step.step;
    if (step.shade) b.shade = *step.shade;
    if (step.shadows) b.shadows = *step.shadows;
    if (step.ao) b.ao = *step.ao;
    if ((step.shadows || step.ao) && (b.shadows || b.ao) && !FusionRenderer::lightable(scene))
        throw UsageError("script: \"shadows\" and \"ao\" light single-volume scenes only");
    auto find = [&](const std::string& name) -> FusionLayer& {
        for (auto& l : scene.layers)
            if (l.name == name) return l;
        throw UsageError(fmt::format("script: no volume '{}'", name));
    };
    for (const auto& n : step.hide) find(n).visible = false;
    for (const auto& n : step.show) find(n).visible = true;
    if (!step.tf.empty()) {
        FusionLayer& l = scene.layers[0];
        l.tf = loadTransferFunction(step.tf, l.store->meta());
        if (scene.layers.size() == 1) b.tf = l.tf;
    }
    (void)FusionRenderer::plan(scene);
}

Camera scriptStepCamera(const FusionSettings& scene, const ViewerStep& step, const Camera& from) {
    Camera to = from;
    if (!step.view.empty()) {
        const Camera d = defaultCamera(scene.layers[0].store->meta(), step.view, to.width,
                                       to.height, to.fovYDeg);
        to.eye = d.eye;
        to.lookAt = d.lookAt;
        to.up = d.up;
    }
    if (step.eye) to.eye = *step.eye;
    if (step.lookAt) to.lookAt = *step.lookAt;
    if (step.up) to.up = *step.up;
    return to;
}

Camera lerpCamera(const Camera& from, const Camera& to, double t) {
    auto lerp = [t](const Vec3d& a, const Vec3d& b) {
        return Vec3d{a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t};
    };
    Camera c = from;
    c.eye = lerp(from.eye, to.eye);
    c.lookAt = lerp(from.lookAt, to.lookAt);
    c.up = lerp(from.up, to.up);
    return c;
}

}  // namespace brickray
