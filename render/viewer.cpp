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
#include "render/registration.h"
#include "render/viewer_ui.h"
#include "vk/window.h"

namespace brickray {

namespace {

using Clock = ViewerClock;

double msSince(Clock::time_point t) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

std::vector<uint8_t> toRgba8(const RenderImage& img) {
    std::vector<uint8_t> out(size_t(img.width) * img.height * 4);
    for (size_t i = 0; i < out.size(); ++i)
        out[i] = i % 4 == 3 ? 255 : uint8_t(std::lround(std::clamp(img.rgba[i], 0.f, 1.f) * 255.f));
    return out;
}

}  // namespace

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
    if (mOpts.annotations.any()) {
        Camera whole = mScene.base.camera;
        whole.width = fullW, whole.height = fullH;
        const TransferFunction* tf = &mOpts.annotationTf;
        for (const FusionLayer& l : mScene.layers)
            if (l.role == LayerRole::Intensity) {
                if (l.tf)
                    tf = &*l.tf;
                else if (mScene.base.tf)
                    tf = &*mScene.base.tf;
                break;
            }
        drawAnnotations(mLast, whole, mOpts.annotations, *tf);
    }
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
    r.bytesReadTotal += mBytesReadEarlier;  // and the series' earlier renderers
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

void Viewer::setTime(int t) {
    const int n = int(mOpts.series.size());
    if (n == 0) throw UsageError(fmt::format("time {}: the viewer shows no series (--series)", t));
    if (t < 0 || t >= n)
        throw UsageError(
            fmt::format("time {}: the series has {} time points (0..{})", t, n, n - 1));
    if (t == mTime) return;
    // Another store in the first layer: a renderer of its own (its pager, GPU pool and
    // convergence start over; the byte counters continue).
    uint64_t readBefore = 0;
    for (size_t i = 0; i < mRenderer->layerCount(); ++i)
        readBefore += mRenderer->pager(i).stats().bytesRead;
    mScene.layers[0].store = mOpts.series[size_t(t)];
    mRenderer.reset();
    mRenderer = std::make_unique<FusionRenderer>(mCtx, mScene.layers, mPagerOptions);
    mBytesReadEarlier += readBefore;
    mTime = t;
}

int Viewer::movingIndex() const {
    const int n = int(mScene.layers.size());
    if (mOpts.movingLayer >= 0) {
        if (mOpts.movingLayer == 0 || mOpts.movingLayer >= n)
            throw UsageError(
                fmt::format("moving volume {}: the scene's volumes are 0..{} and 0 "
                            "is the fixed one",
                            mOpts.movingLayer, n - 1));
        return mOpts.movingLayer;
    }
    for (int i = 1; i < n; ++i)
        if (mScene.layers[size_t(i)].role == LayerRole::Intensity) return i;
    throw UsageError(
        "nudge/register: the scene needs a second intensity volume to move onto the first");
}

void Viewer::nudge(const std::array<double, 6>& p) {
    FusionLayer& l = mScene.layers[size_t(movingIndex())];
    const auto [lo, hi] = worldBounds(l.store->meta());
    const Vec3d centre = l.registration.transformPoint(scale(add(lo, hi), 0.5));
    l.registration = rigidAbout({p[3], p[4], p[5]}, {p[0], p[1], p[2]}, centre) * l.registration;
}

void Viewer::registerMoving() {
    const int m = movingIndex();
    FusionLayer& l = mScene.layers[size_t(m)];
    RegistrationOptions o;
    o.init = l.registration;
    const auto t0 = Clock::now();
    const RegistrationResult r = registerStores(*mScene.layers[0].store, *l.store, o);
    l.registration = r.matrix;
    std::vector<double> rows;
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) rows.push_back(r.matrix(i, j));
    mRegistrations.push_back({{"moving", l.name},
                              {"metric", r.metric},
                              {"metric_name", regMetricName(o.metric)},
                              {"matrix", rows},
                              {"seconds", msSince(t0) / 1000}});
    logInfo("registered {} onto {}: {} {:.4f} in {:.1f} s", l.name, mScene.layers[0].name,
            regMetricName(o.metric), r.metric, msSince(t0) / 1000);
}

void Viewer::applyStep(const ViewerStep& s) {
    applyScriptStep(mScene, s);
    if (s.time) setTime(*s.time);
    if (s.nudge) nudge(*s.nudge);
    if (s.registerMoving) registerMoving();
}

std::vector<ViewerFrame> Viewer::runScript(const ViewerScript& script, vk::Window* window) {
    std::vector<ViewerFrame> frames;
    for (size_t si = 0; si < script.steps.size(); ++si) {
        const ViewerStep& s = script.steps[si];
        applyStep(s);
        const Camera from = mScene.base.camera, to = scriptStepCamera(mScene, s, from);
        for (int f = 1; f <= s.frames; ++f) {
            if (window) window->pollEvents();
            mScene.base.camera = lerpCamera(from, to, double(f) / s.frames);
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
        j["t"] = mTime;
        for (const auto& l : mScene.layers)
            for (int r = 0; r < 3; ++r)
                for (int c = 0; c < 4; ++c) j["r"].push_back(l.registration(r, c));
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
            // Nudges of the moving volume: J/L, K/I, U/O along x, y, z by 1 mm (with Shift:
            // rotations by 1 degree about those axes); G registers it from there.
            {
                const bool shift = key(GLFW_KEY_LEFT_SHIFT) || key(GLFW_KEY_RIGHT_SHIFT);
                const int keys[6] = {GLFW_KEY_J, GLFW_KEY_L, GLFW_KEY_K,
                                     GLFW_KEY_I, GLFW_KEY_U, GLFW_KEY_O};
                for (int i = 0; i < 6; ++i)
                    if (pressed(keys[i])) {
                        std::array<double, 6> p{};
                        p[size_t((shift ? 3 : 0) + i / 2)] = i % 2 ? 1 : -1;
                        try {
                            nudge(p);
                        } catch (const UsageError& e) {
                            ui.error = e.what();
                        }
                    }
                if (pressed(GLFW_KEY_G)) {
                    try {
                        registerMoving();
                    } catch (const Error& e) {
                        ui.error = e.what();
                    }
                }
            }
            // . and , step through a series' time points (wrapping round).
            if (!mOpts.series.empty()) {
                const int n = int(mOpts.series.size());
                if (pressed(GLFW_KEY_PERIOD)) setTime((mTime + 1) % n);
                if (pressed(GLFW_KEY_COMMA)) setTime((mTime + n - 1) % n);
            }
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
