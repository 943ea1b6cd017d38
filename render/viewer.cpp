#include "render/viewer.h"

#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <imgui.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>

#include "core/error.h"
#include "core/log.h"
#include "render/image_io.h"
#include "vk/window.h"

namespace brickray {

namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

Vec3d lerp(const Vec3d& a, const Vec3d& b, double f) {
    return {a[0] + (b[0] - a[0]) * f, a[1] + (b[1] - a[1]) * f, a[2] + (b[2] - a[2]) * f};
}

Vec3d jsonVec(const nlohmann::json& j, const char* key, const std::string& source, size_t step) {
    if (!j.is_array() || j.size() != 3 || !j[0].is_number() || !j[1].is_number() ||
        !j[2].is_number())
        throw UsageError(fmt::format("'{}' step {}: \"{}\" must be [x, y, z]", source, step, key));
    return {j[0].get<double>(), j[1].get<double>(), j[2].get<double>()};
}

std::vector<uint8_t> toRgba8(const RenderImage& img) {
    std::vector<uint8_t> out(size_t(img.width) * img.height * 4);
    for (size_t i = 0; i < out.size(); ++i)
        out[i] = i % 4 == 3 ? 255 : uint8_t(std::lround(std::clamp(img.rgba[i], 0.f, 1.f) * 255.f));
    return out;
}

}  // namespace

// ---- Script ------------------------------------------------------------------------------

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
            auto names = [&] {
                std::vector<std::string> out;
                if (!v.is_array())
                    throw UsageError(
                        fmt::format("'{}' step {}: \"{}\" must be a list", source, n, k));
                for (const auto& x : v) out.push_back(x.get<std::string>());
                return out;
            };
            if (k == "eye")
                st.eye = jsonVec(v, "eye", source, n);
            else if (k == "look_at")
                st.lookAt = jsonVec(v, "look_at", source, n);
            else if (k == "up")
                st.up = jsonVec(v, "up", source, n);
            else if (k == "view")
                st.view = v.get<std::string>();
            else if (k == "frames")
                st.frames = int(number("frames"));
            else if (k == "hold")
                st.hold = int(number("hold"));
            else if (k == "screenshot")
                st.screenshot = v.get<std::string>();
            else if (k == "screenshot_ui")
                st.screenshotUi = v.get<bool>();
            else if (k == "mode")
                st.mode = parseMode(v.get<std::string>());
            else if (k == "tf")
                st.tf = v.get<std::string>();
            else if (k == "lod_bias")
                st.lodBias = number("lod_bias");
            else if (k == "step")
                st.step = number("step");
            else if (k == "shade")
                st.shade = v.get<bool>();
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
        sc.steps.push_back(std::move(st));
    }
    if (sc.steps.empty()) throw UsageError(fmt::format("'{}': no steps", source));
    return sc;
}

nlohmann::json ViewerFrame::toJson() const {
    return {{"frame", frame},
            {"step", step},
            {"moving", moving},
            {"converged", converged},
            {"presented", presented},
            {"frame_ms", frameMs},
            {"gpu_ms", gpuMs},
            {"render_size", {renderWidth, renderHeight}},
            {"resident_bricks", resident},
            {"resident_per_level", residentPerLevel},
            {"requests", requests},
            {"uploads", uploads},
            {"loads_pending", loadsPending},
            {"bytes_read", bytesRead},
            {"bytes_read_total", bytesReadTotal},
            {"host_bytes", hostBytes},
            {"gpu_bytes", gpuBytes}};
}

// ---- Viewer ------------------------------------------------------------------------------

struct Viewer::Ui {
    int selected = 0;  ///< the volume the TF controls edit
    bool clipOn = false, clipFlip = false;
    int clipAxis = 2;
    float clipOffset = 0;
    std::string error;  ///< the last refused change
    bool dragging = false;
    std::map<int, bool> keys;  ///< last state of the one-shot keys
    double lastX = 0, lastY = 0;
    Clock::time_point lastMove = Clock::now() - std::chrono::seconds(10);
    std::vector<ClipPlane> baseClips;  ///< from the command line
};

Viewer::Viewer(vk::Context& ctx, const FusionSettings& scene, const PagerOptions& pager,
               const ViewerOptions& opts)
    : mCtx(ctx), mScene(scene), mPagerOptions(pager), mOpts(opts), mUi(std::make_unique<Ui>()) {
    (void)FusionRenderer::plan(mScene);  // usage errors before the window shows
    mRenderer = std::make_unique<FusionRenderer>(ctx, mScene.layers, pager);
    mUi->baseClips = mScene.base.clips;
}

Viewer::~Viewer() = default;

ViewerFrame Viewer::renderFrame(bool moving, vk::Window* window, bool drawUi,
                                std::vector<uint8_t>* capture) {
    const auto t0 = Clock::now();
    FusionSettings fs = mScene;
    if (window) {
        fs.base.camera.width = window->width();
        fs.base.camera.height = window->height();
    }
    const uint32_t fullW = fs.base.camera.width, fullH = fs.base.camera.height;
    const bool reduced = moving && mOpts.movingDivisor > 1;
    if (moving) {
        fs.base.camera.lodBias = std::max(fs.base.camera.lodBias, 0.25) * mOpts.movingLodFactor;
        fs.base.camera.stepVoxels *= mOpts.movingStepFactor;
    }
    if (reduced) {
        // Fewer, larger pixels over the same view (the footprint rule coarsens with them).
        const double d = mOpts.movingDivisor;
        fs.base.camera.width = std::max(1u, uint32_t(std::lround(fullW / d)));
        fs.base.camera.height = std::max(1u, uint32_t(std::lround(fullH / d)));
    }
    FrameStats f;
    mLast = mRenderer->frame(fs, &f);
    if (reduced) mLast = resizeImage(mLast, fullW, fullH);
    ViewerFrame r;
    r.frame = ++mFrame;
    r.moving = moving;
    r.renderWidth = fs.base.camera.width;
    r.renderHeight = fs.base.camera.height;
    r.converged = mRenderer->converged() && !moving;
    r.gpuMs = f.gpuMs;
    r.requests = f.requests;
    r.uploads = f.uploads;
    for (size_t i = 0; i < mRenderer->layerCount(); ++i) {
        const PagerStats p = mRenderer->pager(i).stats();
        r.resident += p.residentSlots;
        if (r.residentPerLevel.size() < p.levels.size()) r.residentPerLevel.resize(p.levels.size());
        for (size_t l = 0; l < p.levels.size(); ++l) r.residentPerLevel[l] += p.levels[l].resident;
        r.bytesReadTotal += p.bytesRead;
        r.hostBytes += p.host.residentBytes;
        r.gpuBytes += p.gpuBytes;
        r.loadsPending += p.loadsPending;
    }
    r.bytesRead = r.bytesReadTotal - mBytesReadBefore;
    mBytesReadBefore = r.bytesReadTotal;
    mLastRgba = toRgba8(mLast);
    if (window) {
        window->beginUi();
        if (drawUi) buildUi(r);
        window->present(mLastRgba, drawUi, capture);
        r.presented = true;
    }
    r.frameMs = msSince(t0);
    const double seconds = r.frameMs / 1000;
    mStreamRate = 0.8 * mStreamRate + 0.2 * (seconds > 0 ? double(r.bytesRead) / seconds : 0);
    mLastFrameTime = r.frameMs;
    return r;
}

void Viewer::writeScreenshot(const std::string& path, const std::vector<uint8_t>* captured) {
    RenderImage img = mLast;
    if (captured) {  // what the window presented
        for (size_t i = 0; i < img.rgba.size(); ++i)
            img.rgba[i] = i % 4 == 3 ? 1.f : float((*captured)[i]) / 255.f;
    }
    writeImage(path, img, 8);
    logInfo("screenshot {}", path);
}

void Viewer::applyStep(const ViewerStep& s) {
    RenderSettings& b = mScene.base;
    if (s.mode) b.mode = *s.mode;
    if (s.lodBias) b.camera.lodBias = *s.lodBias;
    if (s.step) b.camera.stepVoxels = *s.step;
    if (s.shade) b.shade = *s.shade;
    auto find = [&](const std::string& name) -> FusionLayer& {
        for (auto& l : mScene.layers)
            if (l.name == name) return l;
        throw UsageError(fmt::format("script: no volume '{}'", name));
    };
    for (const auto& n : s.hide) find(n).visible = false;
    for (const auto& n : s.show) find(n).visible = true;
    if (!s.tf.empty()) {
        FusionLayer& l = mScene.layers[0];
        l.tf = loadTransferFunction(s.tf, l.store->meta());
        if (mScene.layers.size() == 1) b.tf = l.tf;
    }
    (void)FusionRenderer::plan(mScene);
}

std::vector<ViewerFrame> Viewer::runScript(const ViewerScript& script, vk::Window* window) {
    std::vector<ViewerFrame> frames;
    for (size_t si = 0; si < script.steps.size(); ++si) {
        const ViewerStep& s = script.steps[si];
        applyStep(s);
        Camera from = mScene.base.camera, to = from;
        if (!s.view.empty()) {
            Camera d = defaultCamera(mScene.layers[0].store->meta(), s.view, to.width, to.height,
                                     to.fovYDeg);
            to.eye = d.eye;
            to.lookAt = d.lookAt;
            to.up = d.up;
        }
        if (s.eye) to.eye = *s.eye;
        if (s.lookAt) to.lookAt = *s.lookAt;
        if (s.up) to.up = *s.up;
        for (int f = 1; f <= s.frames; ++f) {
            if (window) window->pollEvents();
            const double t = double(f) / s.frames;
            mScene.base.camera.eye = lerp(from.eye, to.eye, t);
            mScene.base.camera.lookAt = lerp(from.lookAt, to.lookAt, t);
            mScene.base.camera.up = lerp(from.up, to.up, t);
            ViewerFrame r = renderFrame(true, window, mOpts.hud, nullptr);
            r.step = int(si);
            frames.push_back(r);
        }
        mScene.base.camera.eye = to.eye;
        mScene.base.camera.lookAt = to.lookAt;
        mScene.base.camera.up = to.up;
        for (int h = 0; h < s.hold; ++h) {
            if (window) window->pollEvents();
            ViewerFrame r = renderFrame(false, window, mOpts.hud, nullptr);
            r.step = int(si);
            frames.push_back(r);
            if (r.converged) break;
        }
        if (!s.screenshot.empty()) {
            std::vector<uint8_t> captured;
            if (window) {
                window->pollEvents();
                ViewerFrame r = renderFrame(false, window, s.screenshotUi && mOpts.hud, &captured);
                r.step = int(si);
                frames.push_back(r);
            }
            writeScreenshot(s.screenshot, window ? &captured : nullptr);
        }
        if (window && window->shouldClose()) break;
    }
    return frames;
}

void Viewer::buildUi(const ViewerFrame& last) {
    Ui& ui = *mUi;
    RenderSettings& b = mScene.base;
    // HUD.
    ImGui::SetNextWindowPos(ImVec2(8, 8), ImGuiCond_Once);
    ImGui::SetNextWindowBgAlpha(0.55f);
    ImGui::Begin("HUD", nullptr,
                 ImGuiWindowFlags_AlwaysAutoResize | ImGuiWindowFlags_NoFocusOnAppearing);
    ImGui::Text("frame %llu  %.1f ms (GPU %.1f ms)%s", (unsigned long long)last.frame,
                mLastFrameTime, last.gpuMs,
                last.moving      ? "  moving: coarse"
                : last.converged ? "  complete"
                                 : "  refining");
    std::string lv;
    for (size_t l = 0; l < last.residentPerLevel.size(); ++l)
        lv += fmt::format("{}L{}:{}", l ? " " : "", l, last.residentPerLevel[l]);
    ImGui::Text("resident %llu bricks  %s", (unsigned long long)last.resident, lv.c_str());
    ImGui::Text("requests %u  uploads %u  loads pending %llu", last.requests, last.uploads,
                (unsigned long long)last.loadsPending);
    ImGui::Text("host %.1f / %.0f MB   GPU %.1f / %.0f MB", last.hostBytes / 1048576.0,
                mPagerOptions.hostBudgetBytes / 1048576.0, last.gpuBytes / 1048576.0,
                mPagerOptions.gpuBudgetBytes / 1048576.0);
    ImGui::Text("streamed %.2f MB/s", mStreamRate / 1048576.0);
    ImGui::End();

    // Panel.
    ImGui::SetNextWindowPos(ImVec2(8, 130), ImGuiCond_Once);
    ImGui::SetNextWindowBgAlpha(0.7f);
    ImGui::Begin("Scene", nullptr, ImGuiWindowFlags_AlwaysAutoResize);
    FusionSettings before = mScene;
    if (ImGui::BeginCombo("mode", modeName(b.mode))) {
        for (Mode m : allModes())
            if (ImGui::Selectable(modeName(m), m == b.mode)) b.mode = m;
        ImGui::EndCombo();
    }
    float bias = float(b.camera.lodBias), step = float(b.camera.stepVoxels);
    if (ImGui::SliderFloat("LOD bias", &bias, 0.f, 8.f)) b.camera.lodBias = bias;
    if (ImGui::SliderFloat("step (voxels)", &step, 0.1f, 4.f)) b.camera.stepVoxels = step;
    ImGui::Checkbox("shade", &b.shade);
    // Clip plane.
    ImGui::Checkbox("clip", &ui.clipOn);
    ImGui::SameLine();
    ImGui::Combo("axis", &ui.clipAxis, "x\0y\0z\0");
    ImGui::SameLine();
    ImGui::Checkbox("flip", &ui.clipFlip);
    auto [lo, hi] = worldBounds(mScene.layers[0].store->meta());
    ImGui::SliderFloat("offset (mm)", &ui.clipOffset, float(lo[size_t(ui.clipAxis)]),
                       float(hi[size_t(ui.clipAxis)]));
    applyClip();
    // Volumes.
    for (size_t i = 0; i < mScene.layers.size(); ++i) {
        FusionLayer& l = mScene.layers[i];
        ImGui::Checkbox(fmt::format("{} ({})", l.name, layerRoleName(l.role)).c_str(), &l.visible);
        if (l.role == LayerRole::Intensity) {
            ImGui::SameLine();
            if (ImGui::RadioButton(fmt::format("edit##{}", i).c_str(), ui.selected == int(i)))
                ui.selected = int(i);
        }
    }
    // Transfer function of the selected volume: preset, and points over the histogram.
    FusionLayer& sel =
        mScene.layers[size_t(std::clamp(ui.selected, 0, int(mScene.layers.size()) - 1))];
    if (sel.role == LayerRole::Intensity) {
        const StoreMeta& m = sel.store->meta();
        if (!sel.tf) {
            const FusionRenderer::Plan p = FusionRenderer::plan(mScene);
            const size_t i = size_t(&sel - mScene.layers.data());
            if (p.resolved.size() > i && !p.resolved[i].tf.points.empty())
                sel.tf = p.resolved[i].tf;
            else
                sel.tf = loadTransferFunction("mri", m);
        }
        if (ImGui::BeginCombo("TF preset", sel.tf->name.c_str())) {
            for (const auto& name : transferFunctionPresets())
                if (ImGui::Selectable(name.c_str())) sel.tf = loadTransferFunction(name, m);
            ImGui::EndCombo();
        }
        const auto& counts = m.histogram.counts;
        if (!counts.empty()) {
            std::vector<float> h(counts.size()), a(counts.size());
            float top = 0;
            for (size_t i = 1; i < counts.size(); ++i)
                top = std::max(top, std::log1p(float(counts[i])));
            for (size_t i = 0; i < counts.size(); ++i) {
                h[i] = std::log1p(float(counts[i])) / std::max(top, 1.f);
                const double v = m.histogram.lo + (m.histogram.hi - m.histogram.lo) * (i + 0.5) /
                                                      double(counts.size());
                a[i] = float(sel.tf->eval(v)[3]);
            }
            ImGui::PlotHistogram("histogram", h.data(), int(h.size()), 0, nullptr, 0.f, 1.f,
                                 ImVec2(260, 60));
            ImGui::PlotLines("TF alpha", a.data(), int(a.size()), 0, nullptr, 0.f, 1.f,
                             ImVec2(260, 40));
        }
        auto& pts = sel.tf->points;
        for (size_t i = 0; i < pts.size(); ++i) {
            ImGui::PushID(int(i));
            float v = float(pts[i].value);
            float c[4] = {float(pts[i].r), float(pts[i].g), float(pts[i].b), float(pts[i].a)};
            ImGui::SetNextItemWidth(90);
            if (ImGui::DragFloat("##v", &v, float((m.valueMax - m.valueMin) / 500 + 1e-6)))
                pts[i].value = v;
            ImGui::SameLine();
            if (ImGui::ColorEdit4("##c", c, ImGuiColorEditFlags_NoInputs))
                pts[i] = {pts[i].value, c[0], c[1], c[2], c[3]};
            ImGui::SameLine();
            if (pts.size() > 1 && ImGui::SmallButton("x")) {
                pts.erase(pts.begin() + long(i));
                ImGui::PopID();
                break;
            }
            ImGui::PopID();
        }
        if (ImGui::SmallButton("add point")) {
            TfPoint p = pts.back();
            p.value += (m.valueMax - m.valueMin) * 0.05;
            pts.push_back(p);
        }
        std::sort(pts.begin(), pts.end(),
                  [](const TfPoint& x, const TfPoint& y) { return x.value < y.value; });
        if (mScene.layers.size() == 1) b.tf = sel.tf;
    }
    if (!ui.error.empty()) ImGui::TextColored(ImVec4(1, 0.4f, 0.3f, 1), "%s", ui.error.c_str());
    ImGui::Text("drag: orbit  right drag: pan  wheel: zoom  WASD/QE: fly  R: reset  Esc: quit");
    ImGui::Text("M: mode  T: TF preset  +/-: LOD bias  [/]: step  C: clip  1-9: volumes  H: UI");
    ImGui::End();
    // A change the renderer refuses (e.g. a mode fused volumes cannot intermix) is undone.
    try {
        (void)FusionRenderer::plan(mScene);
        ui.error.clear();
    } catch (const UsageError& e) {
        ui.error = e.what();
        mScene = before;
    }
}

void Viewer::applyClip() {
    const Ui& ui = *mUi;
    RenderSettings& b = mScene.base;
    b.clips = ui.baseClips;
    if (ui.clipOn && b.clips.size() < BRICKRAY_MAX_CLIP_PLANES) {
        ClipPlane p;
        p.normal = {0, 0, 0};
        p.normal[size_t(ui.clipAxis)] = ui.clipFlip ? -1 : 1;
        p.offset = ui.clipFlip ? ui.clipOffset : -ui.clipOffset;
        b.clips.push_back(p);
    }
}

void Viewer::run(vk::Window& window) {
    Ui& ui = *mUi;
    GLFWwindow* w = window.handle();
    const Camera home = mScene.base.camera;
    std::string lastKey;
    auto settingsKey = [&] {
        nlohmann::json j;
        const RenderSettings& b = mScene.base;
        j["m"] = modeName(b.mode);
        j["c"] = {b.camera.eye,        b.camera.lookAt, b.camera.up,    b.camera.lodBias,
                  b.camera.stepVoxels, window.width(),  window.height()};
        j["s"] = b.shade;
        for (const auto& c : b.clips) j["clip"].push_back({c.normal, c.offset});
        for (const auto& l : mScene.layers)
            j["l"].push_back({l.visible, l.tf ? transferFunctionToJson(*l.tf) : ""});
        if (b.tf) j["tf"] = transferFunctionToJson(*b.tf);
        return j.dump();
    };
    ViewerFrame last;
    bool complete = false;
    while (!window.shouldClose()) {
        window.pollEvents();
        ImGuiIO& io = ImGui::GetIO();
        Camera& cam = mScene.base.camera;
        const Camera before = cam;
        double x, y;
        glfwGetCursorPos(w, &x, &y);
        const bool left = glfwGetMouseButton(w, GLFW_MOUSE_BUTTON_LEFT) == GLFW_PRESS;
        const bool right = glfwGetMouseButton(w, GLFW_MOUSE_BUTTON_RIGHT) == GLFW_PRESS ||
                           glfwGetMouseButton(w, GLFW_MOUSE_BUTTON_MIDDLE) == GLFW_PRESS;
        const double dist = norm(sub(cam.eye, cam.lookAt));
        if ((left || right) && !io.WantCaptureMouse) {
            if (ui.dragging) {
                const double dx = x - ui.lastX, dy = y - ui.lastY;
                if (left) orbitCamera(cam, -dx * 0.008, -dy * 0.008);
                if (right) {
                    const double mmPerPixel =
                        cam.orthoHalfHeight > 0
                            ? 2 * cam.orthoHalfHeight / window.height()
                            : 2 * dist * std::tan(cam.fovYDeg * M_PI / 360) / window.height();
                    panCamera(cam, -dx * mmPerPixel, dy * mmPerPixel);
                }
            }
            ui.dragging = true;
        } else {
            ui.dragging = false;
        }
        ui.lastX = x;
        ui.lastY = y;
        if (!io.WantCaptureMouse && io.MouseWheel != 0)
            dollyCamera(cam, std::pow(0.9, double(io.MouseWheel)));
        if (!io.WantCaptureKeyboard) {
            const double speed = std::max(dist, 10.0) * 0.02;
            auto key = [&](int k) { return glfwGetKey(w, k) == GLFW_PRESS; };
            flyCamera(cam, (key(GLFW_KEY_W) - key(GLFW_KEY_S)) * speed,
                      (key(GLFW_KEY_D) - key(GLFW_KEY_A)) * speed,
                      (key(GLFW_KEY_E) - key(GLFW_KEY_Q)) * speed);
            if (key(GLFW_KEY_R)) cam = home;
            if (key(GLFW_KEY_ESCAPE)) window.requestClose();
            // One-shot keys (on press): H HUD, M mode, T TF preset of the edited volume, +/-
            // LOD bias, [/] step, C clip plane, 1-9 volume visibility.
            auto pressed = [&](int k) {
                const bool down = key(k), was = ui.keys[k];
                ui.keys[k] = down;
                return down && !was;
            };
            if (pressed(GLFW_KEY_H)) mOpts.hud = !mOpts.hud;
            RenderSettings& b = mScene.base;
            if (pressed(GLFW_KEY_M)) {
                const std::vector<Mode>& cycle = allModes();
                const size_t count = cycle.size();
                size_t i = 0;
                while (i < count && cycle[i] != b.mode) ++i;
                const FusionSettings keep = mScene;
                for (size_t n = 1; n <= count; ++n) {  // the next mode the scene allows
                    b.mode = cycle[(i + n) % count];
                    try {
                        (void)FusionRenderer::plan(mScene);
                        break;
                    } catch (const UsageError&) {
                        mScene = keep;
                    }
                }
            }
            if (pressed(GLFW_KEY_T)) {
                FusionLayer& l =
                    mScene
                        .layers[size_t(std::clamp(ui.selected, 0, int(mScene.layers.size()) - 1))];
                if (l.role == LayerRole::Intensity) {
                    const auto presets = transferFunctionPresets();
                    size_t i = 0;
                    while (l.tf && i < presets.size() && presets[i] != l.tf->name) ++i;
                    l.tf = loadTransferFunction(presets[l.tf ? (i + 1) % presets.size() : 0],
                                                l.store->meta());
                    if (mScene.layers.size() == 1) b.tf = l.tf;
                }
            }
            if (pressed(GLFW_KEY_EQUAL) || pressed(GLFW_KEY_KP_ADD))
                b.camera.lodBias = std::min(8.0, std::max(b.camera.lodBias, 0.125) * 2);
            if (pressed(GLFW_KEY_MINUS) || pressed(GLFW_KEY_KP_SUBTRACT))
                b.camera.lodBias = b.camera.lodBias <= 0.125 ? 0 : b.camera.lodBias / 2;
            if (pressed(GLFW_KEY_RIGHT_BRACKET))
                b.camera.stepVoxels = std::min(4.0, b.camera.stepVoxels * 2);
            if (pressed(GLFW_KEY_LEFT_BRACKET))
                b.camera.stepVoxels = std::max(0.0625, b.camera.stepVoxels / 2);
            if (pressed(GLFW_KEY_C)) ui.clipOn = !ui.clipOn;
            applyClip();
            for (int d = 1; d <= 9; ++d)
                if (pressed(GLFW_KEY_0 + d) && size_t(d) <= mScene.layers.size()) {
                    mScene.layers[size_t(d - 1)].visible = !mScene.layers[size_t(d - 1)].visible;
                    try {
                        (void)FusionRenderer::plan(mScene);
                    } catch (const UsageError&) {  // e.g. nothing left visible
                        mScene.layers[size_t(d - 1)].visible = true;
                    }
                }
        }
        const bool moved = before.eye != cam.eye || before.lookAt != cam.lookAt ||
                           before.up != cam.up || before.orthoHalfHeight != cam.orthoHalfHeight;
        if (moved) ui.lastMove = Clock::now();
        const bool moving = msSince(ui.lastMove) < 150;
        const std::string key = settingsKey();
        if (key != lastKey) complete = false;
        lastKey = key;
        if (complete && !moving) {
            // Nothing changed and every wanted brick is in: keep presenting the last image
            // (the UI stays live) without rendering.
            window.beginUi();
            if (mOpts.hud) buildUi(last);
            window.present(mLastRgba.size() == size_t(window.width()) * window.height() * 4
                               ? mLastRgba
                               : std::vector<uint8_t>(size_t(window.width()) * window.height() * 4),
                           mOpts.hud);
            glfwWaitEventsTimeout(0.05);
            continue;
        }
        last = renderFrame(moving, &window, mOpts.hud, nullptr);
        complete = last.converged;
    }
}

}  // namespace brickray
