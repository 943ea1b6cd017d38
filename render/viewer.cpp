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

/// FNV-1a (64-bit) of the bytes.
uint64_t fnv1a(const std::vector<uint8_t>& bytes) {
    uint64_t h = 0xcbf29ce484222325ull;
    for (uint8_t b : bytes) h = (h ^ b) * 0x100000001b3ull;
    return h;
}

}  // namespace

nlohmann::json ViewerFrame::toJson() const {
    nlohmann::json j = {{"frame", frame},
                        {"step", step},
                        {"moving", moving},
                        {"converged", converged},
                        {"presented", presented},
                        {"frame_ms", frameMs},
                        {"gpu_ms", gpuMs},
                        {"submit_ms", submitMs},
                        {"render_size", {renderWidth, renderHeight}},
                        {"resident_bricks", resident},
                        {"resident_per_level", residentPerLevel},
                        {"requests", requests},
                        {"uploads", uploads},
                        {"loads_pending", loadsPending},
                        {"bytes_read", bytesRead},
                        {"bytes_read_total", bytesReadTotal},
                        {"host_bytes", hostBytes},
                        {"gpu_bytes", gpuBytes},
                        {"image_hash", fmt::format("{:016x}", imageHash)}};
    if (crosshair) {
        j["crosshair"] = *crosshair;
        j["slices"] = slices;
    }
    if (registering) j["registering"] = true;
    return j;
}

// ---- Viewer ------------------------------------------------------------------------------

Viewer::Viewer(vk::Context& ctx, const FusionSettings& scene, const PagerOptions& pager,
               const ViewerOptions& opts)
    : mCtx(ctx), mScene(scene), mPagerOptions(pager), mOpts(opts), mUi(std::make_unique<Ui>()) {
    (void)FusionRenderer::plan(mScene);  // usage errors before the window shows
    mRenderer = std::make_unique<FusionRenderer>(ctx, mScene.layers, pager);
    mUi->baseClips = mScene.base.clips;
    const auto [lo, hi] = worldBounds(mScene.layers[0].store->meta());
    mCrosshair = opts.crosshair ? *opts.crosshair : scale(add(lo, hi), 0.5);
    // Each slice view's decoded-brick cache: a share of the host budget.
    for (auto& r : mSliceRenderers)
        r = std::make_unique<SliceRenderer>(
            std::max<uint64_t>(pager.hostBudgetBytes / 8, 16 << 20));
}

Viewer::~Viewer() {
    if (mPendingRegistration.valid()) mPendingRegistration.wait();
}

ViewerFrame Viewer::renderFrame(bool moving, vk::Window* window, bool drawUi,
                                std::vector<uint8_t>* capture) {
    submitFrame(moving, window);
    collectFrame();
    return presentFrame(window, drawUi, capture);
}

void Viewer::submitFrame(bool moving, vk::Window* window) {
    if (mInFlight) throw UsageError("viewer: a frame is in flight");
    Frame f;
    f.t0 = Clock::now();
    f.moving = moving;
    finishRegistration(false);
    f.fs = mScene;
    if (window) {
        f.fs.base.camera.width = window->width();
        f.fs.base.camera.height = window->height();
    }
    mWindowW = f.fs.base.camera.width, mWindowH = f.fs.base.camera.height;
    f.views = layoutViews(mOpts.layout, mWindowW, mWindowH);
    if (!f.views.view3d.empty()) {
        Camera& cam = f.fs.base.camera;
        cam.width = f.views.view3d.w;
        cam.height = f.views.view3d.h;
        f.fullW = cam.width, f.fullH = cam.height;
        f.reduced = moving && mOpts.movingDivisor > 1;
        if (moving) {
            cam.lodBias = std::max(cam.lodBias, 0.25) * mOpts.movingLodFactor;
            cam.stepVoxels *= mOpts.movingStepFactor;
        }
        if (f.reduced) {
            // Fewer, larger pixels over the same view (the footprint rule coarsens with them).
            const double d = mOpts.movingDivisor;
            cam.width = std::max(1u, uint32_t(std::lround(f.fullW / d)));
            cam.height = std::max(1u, uint32_t(std::lround(f.fullH / d)));
        }
        const auto s0 = Clock::now();
        mRenderer->beginFrame(f.fs);
        f.r.submitMs = std::chrono::duration<double, std::milli>(Clock::now() - s0).count();
    }
    mInFlight = std::move(f);
    // The slice views are drawn on the CPU while the device draws the 3D view.
    if (mOpts.layout != ViewerLayout::ThreeD) {
        Frame& g = *mInFlight;
        g.whole.width = mWindowW, g.whole.height = mWindowH;
        g.whole.rgba.assign(size_t(mWindowW) * mWindowH * 4, 0.f);
        for (size_t i = 3; i < g.whole.rgba.size(); i += 4) g.whole.rgba[i] = 1;
        updateSlices(g.views, g.r);
        for (int v = 0; v < kSliceViews; ++v)
            blitImage(g.whole, mSliceImages[size_t(v)], g.views.slices[size_t(v)]);
    }
}

void Viewer::collectFrame() {
    if (!mInFlight) throw UsageError("viewer: no frame in flight");
    Frame f = std::move(*mInFlight);
    mInFlight.reset();
    if (!f.views.view3d.empty()) f.image = mRenderer->endFrame(&f.stats);
    ViewerFrame& r = f.r;
    r.registering = registering();
    r.frame = ++mFrame;
    r.moving = f.moving;
    r.renderWidth = f.views.view3d.empty() ? 0 : f.fs.base.camera.width;
    r.renderHeight = f.views.view3d.empty() ? 0 : f.fs.base.camera.height;
    r.converged = (f.views.view3d.empty() || mRenderer->converged()) && !f.moving && !registering();
    r.gpuMs = f.stats.gpuMs;
    r.requests = f.stats.requests;
    r.uploads = f.stats.uploads;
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
    mCollected = std::move(f);
}

ViewerFrame Viewer::presentFrame(vk::Window* window, bool drawUi, std::vector<uint8_t>* capture) {
    if (!mCollected) throw UsageError("viewer: no frame collected");
    Frame f = std::move(*mCollected);
    mCollected.reset();
    ViewerFrame r = std::move(f.r);
    if (!f.views.view3d.empty()) {
        if (f.reduced) f.image = resizeImage(f.image, f.fullW, f.fullH);
        Camera cam3d = f.fs.base.camera;
        cam3d.width = f.fullW, cam3d.height = f.fullH;
        if (mOpts.annotations.any()) {
            const TransferFunction* tf = &mOpts.annotationTf;
            for (const FusionLayer& l : f.fs.layers)
                if (l.role == LayerRole::Intensity) {
                    if (l.tf)
                        tf = &*l.tf;
                    else if (f.fs.base.tf)
                        tf = &*f.fs.base.tf;
                    break;
                }
            drawAnnotations(f.image, cam3d, mOpts.annotations, *tf);
        }
        if (f.whole.width > 0) {
            if (mOpts.showPlanes) {
                const auto [lo, hi] = worldBounds(f.fs.layers[0].store->meta());
                drawPlaneOutlines(f.image, cam3d, lo, hi, mCrosshair);
            }
            blitImage(f.whole, f.image, f.views.view3d);
        }
    }
    mLast = f.whole.width > 0 ? std::move(f.whole) : std::move(f.image);
    mLastRgba = toRgba8(mLast);
    if (window) {
        // A window resized since the frame was submitted gets the next frame instead.
        if (mLastRgba.size() == size_t(window->width()) * window->height() * 4) {
            window->beginUi();
            if (drawUi) buildUi(r);
            window->present(mLastRgba, drawUi, capture);
            r.presented = true;
        }
    }
    // The frame's time: from its submission, or from the last presentation where the device
    // drew it while the CPU presented the one before (pipelined frames).
    const auto now = Clock::now();
    const auto from = std::max(f.t0, mLastPresent);
    mLastPresent = now;
    r.frameMs = std::chrono::duration<double, std::milli>(now - from).count();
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
    // The store changes under the renderer: a frame in flight (the panel's slider moves
    // during a pipelined presentation) is finished first.
    if (mInFlight) collectFrame();
    // Another store in the first layer. Where its pyramid has the same bricks recorded, the
    // renderer stays and keeps every resident brick whose bytes are the same at both time
    // points (on the GPU and in the host cache); else a renderer of its own (its pager, GPU
    // pool and convergence start over; the byte counters continue).
    const Store& next = *mOpts.series[size_t(t)];
    nlohmann::json rec = {{"from", mTime}, {"to", t}};
    if (const auto st = mRenderer->switchStore(0, next)) {
        rec["shared"] = true;
        rec["kept_gpu_bricks"] = st->keptSlots;
        rec["dropped_gpu_bricks"] = st->droppedSlots;
        rec["kept_host_bricks"] = st->keptHost;
        rec["dropped_host_bricks"] = st->droppedHost;
    } else {
        uint64_t readBefore = 0;
        for (size_t i = 0; i < mRenderer->layerCount(); ++i)
            readBefore += mRenderer->pager(i).stats().bytesRead;
        FusionSettings s = mScene;
        s.layers[0].store = &next;
        mRenderer.reset();
        mRenderer = std::make_unique<FusionRenderer>(mCtx, s.layers, mPagerOptions);
        mBytesReadEarlier += readBefore;
        rec["shared"] = false;
    }
    mScene.layers[0].store = &next;
    mTimeSteps.push_back(rec);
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

void Viewer::registerMoving(bool wait) {
    if (registering()) throw UsageError("register: a registration is already running");
    const int m = movingIndex();
    mPending.layer = m;
    mPending.options = RegistrationOptions{};
    mPending.options.init = mScene.layers[size_t(m)].registration;
    mPending.start = Clock::now();
    // The stores outlive the viewer's layers (the command owns them); the options are copied.
    const Store* fixed = mScene.layers[0].store;
    const Store* moving = mScene.layers[size_t(m)].store;
    mPendingRegistration = std::async(std::launch::async, [fixed, moving, o = mPending.options] {
        return registerStores(*fixed, *moving, o);
    });
    if (wait) finishRegistration(true);
}

void Viewer::finishRegistration(bool block) {
    if (!mPendingRegistration.valid()) return;
    if (!block &&
        mPendingRegistration.wait_for(std::chrono::seconds(0)) != std::future_status::ready)
        return;
    RegistrationResult r;
    try {
        r = mPendingRegistration.get();  // rethrows its error
    } catch (const Error& e) {
        if (block) throw;
        mUi->error = e.what();
        return;
    }
    FusionLayer& l = mScene.layers[size_t(mPending.layer)];
    l.registration = r.matrix;
    std::vector<double> rows;
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) rows.push_back(r.matrix(i, j));
    const double seconds = msSince(mPending.start) / 1000;
    mRegistrations.push_back({{"moving", l.name},
                              {"metric", r.metric},
                              {"metric_name", regMetricName(mPending.options.metric)},
                              {"matrix", rows},
                              {"seconds", seconds}});
    logInfo("registered {} onto {}: {} {:.4f} in {:.1f} s", l.name, mScene.layers[0].name,
            regMetricName(mPending.options.metric), r.metric, seconds);
}

FusionSettings Viewer::sliceScene() const {
    FusionSettings fs = mScene;
    if (mSliceWindow) fs.base.window = *mSliceWindow;
    return fs;
}

std::array<double, 2> Viewer::sliceGreyWindow() const {
    if (mSliceWindow) return *mSliceWindow;
    // The first volume's grey window as the slices resolve it (render/slice.cpp).
    RenderSettings s = mScene.base;
    s.mode = Mode::Mip;
    s.tf = mScene.layers[0].tf;
    const ResolvedSettings r = resolveSettings(s, mScene.layers[0].store->meta());
    return {r.windowLo, r.windowHi};
}

void Viewer::updateSlices(const ViewLayout& views, ViewerFrame& r) {
    const FusionSettings fs = sliceScene();
    // What the slices show: the crosshair, the views' sizes, the scene's volumes and their
    // poses, TFs, visibility, window and LOD bias.
    nlohmann::json k;
    k["p"] = mCrosshair;
    for (const ViewRect& v : views.slices) k["v"].push_back({v.w, v.h});
    for (const FusionLayer& l : fs.layers) {
        nlohmann::json lj = {uintptr_t(l.store), l.visible, l.weight,
                             l.tf ? transferFunctionToJson(*l.tf) : ""};
        for (int i = 0; i < 3; ++i)
            for (int j = 0; j < 4; ++j) lj.push_back(l.registration(i, j));
        k["l"].push_back(lj);
    }
    if (fs.base.window) k["w"] = *fs.base.window;
    k["b"] = fs.base.camera.lodBias;
    k["bg"] = fs.base.background;
    const std::string key = k.dump();
    std::array<int, kSliceViews> levels{};
    for (int v = 0; v < kSliceViews; ++v) {
        const ViewRect& rect = views.slices[size_t(v)];
        if (rect.empty()) continue;
        mSlicePlanes[size_t(v)] = crosshairPlane(fs, v, mCrosshair, rect.w, rect.h);
        levels[size_t(v)] = SliceRenderer::levelFor(fs, 0, mSlicePlanes[size_t(v)]);
    }
    if (key != mSliceKey) {
        // The three views in parallel, each with its own brick cache.
        std::array<std::future<RenderImage>, kSliceViews> work;
        TransferFunction grey;
        const std::array<double, 2> w = sliceGreyWindow();
        grey.points = {{w[0], 0, 0, 0, 1}, {w[1], 1, 1, 1, 1}};
        Annotations a = mOpts.annotations;
        a.orientation = true;
        for (int v = 0; v < kSliceViews; ++v) {
            if (views.slices[size_t(v)].empty()) continue;
            work[size_t(v)] = std::async(std::launch::async, [this, v, &fs, &a, &grey] {
                const SlicePlane& sp = mSlicePlanes[size_t(v)];
                RenderImage img = mSliceRenderers[size_t(v)]->render(fs, sp);
                drawCrosshair(img, sp, v, mCrosshair);
                drawAnnotations(img, sp.camera, a, grey);
                return img;
            });
        }
        for (int v = 0; v < kSliceViews; ++v)
            if (work[size_t(v)].valid()) mSliceImages[size_t(v)] = work[size_t(v)].get();
        mSliceKey = key;
    }
    r.crosshair = mCrosshair;
    r.slices = nlohmann::json::array();
    for (int v = 0; v < kSliceViews; ++v) {
        const ViewRect& rect = views.slices[size_t(v)];
        if (rect.empty()) continue;
        const SlicePlane& sp = mSlicePlanes[size_t(v)];
        const auto px = projectToImage(sp.camera, mCrosshair);
        r.slices.push_back({{"plane", sliceViewName(v)},
                            {"at", mCrosshair[size_t(sliceViewAxis(v))]},
                            {"rect", {rect.x, rect.y, rect.w, rect.h}},
                            {"pixel_mm", sp.pixelMm},
                            {"level", levels[size_t(v)]},
                            {"crosshair_px", px ? nlohmann::json(*px) : nlohmann::json()}});
    }
}

int Viewer::clickAt(double px, double py) {
    const ViewLayout views = layoutViews(mOpts.layout, mWindowW, mWindowH);
    const int v = views.viewAt(px, py);
    if (v < 0 || v >= kSliceViews) return v;
    const ViewRect& rect = views.slices[size_t(v)];
    const SlicePlane sp = crosshairPlane(sliceScene(), v, mCrosshair, rect.w, rect.h);
    Vec3d p = sliceWorldAt(sp, px - rect.x, py - rect.y);
    const int axis = sliceViewAxis(v);
    p[size_t(axis)] = mCrosshair[size_t(axis)];  // stays on this view's plane
    mCrosshair = p;
    return v;
}

int Viewer::scrollAt(double px, double py, double notches) {
    const ViewLayout views = layoutViews(mOpts.layout, mWindowW, mWindowH);
    const int v = views.viewAt(px, py);
    if (v < 0 || v >= kSliceViews) return v;
    const StoreMeta& m = mScene.layers[0].store->meta();
    const double voxel = mRenderer->pager(0).finestVoxelMm();
    const auto [lo, hi] = worldBounds(m);
    const size_t a = size_t(sliceViewAxis(v));
    mCrosshair[a] = std::clamp(mCrosshair[a] + notches * voxel, lo[a], hi[a]);
    return v;
}

void Viewer::setSliceWindow(double lo, double hi) {
    if (!(hi > lo))
        throw UsageError(fmt::format("window [{}, {}]: the top must exceed the bottom", lo, hi));
    mSliceWindow = std::array<double, 2>{lo, hi};
}

void Viewer::sliceWindowDrag(double dx, double dy) {
    // Right drag: horizontal widens or narrows the window, vertical moves its centre.
    const std::array<double, 2> w = sliceGreyWindow();
    const StoreMeta& m = mScene.layers[0].store->meta();
    const double range = std::max(m.valueMax - m.valueMin, 1e-9);
    const double width = std::max((w[1] - w[0]) * std::exp(dx * 0.01), range * 1e-4);
    const double centre = (w[0] + w[1]) / 2 - dy * range / 400;
    mSliceWindow = std::array<double, 2>{centre - width / 2, centre + width / 2};
}

void Viewer::applyStep(const ViewerStep& s) {
    applyScriptStep(mScene, s);
    if (s.time) setTime(*s.time);
    if (s.nudge) nudge(*s.nudge);
    if (s.registerMoving) registerMoving(!s.registerBackground);
    if (s.layout) mOpts.layout = *s.layout;
    if (s.planes) mOpts.showPlanes = *s.planes;
    if (s.crosshair) mCrosshair = *s.crosshair;
    if (s.sliceWindow) setSliceWindow((*s.sliceWindow)[0], (*s.sliceWindow)[1]);
    // Clicks and wheel notches at window pixels, as the mouse gives them (the layout of the
    // scene's size offscreen, of the window otherwise).
    if ((s.click || s.scroll) && mWindowW == 0) {
        mWindowW = mScene.base.camera.width, mWindowH = mScene.base.camera.height;
    }
    if (s.click && clickAt((*s.click)[0], (*s.click)[1]) < 0)
        throw UsageError(fmt::format("script: click at ({}, {}) is in no view of the {} layout",
                                     (*s.click)[0], (*s.click)[1], viewerLayoutName(mOpts.layout)));
    if (s.scroll && scrollAt((*s.scroll)[0], (*s.scroll)[1], (*s.scroll)[2]) < 0)
        throw UsageError(fmt::format("script: scroll at ({}, {}) is in no view of the {} layout",
                                     (*s.scroll)[0], (*s.scroll)[1],
                                     viewerLayoutName(mOpts.layout)));
}

std::vector<ViewerFrame> Viewer::runScript(const ViewerScript& script, vk::Window* window) {
    std::vector<ViewerFrame> frames;
    for (size_t si = 0; si < script.steps.size(); ++si) {
        const ViewerStep& s = script.steps[si];
        // A presented frame's record, with its step and its image's hash.
        auto record = [&](ViewerFrame r) {
            r.step = int(si);
            r.imageHash = fnv1a(mLastRgba);
            frames.push_back(r);
            return r;
        };
        applyStep(s);
        const Camera from = mScene.base.camera, to = scriptStepCamera(mScene, s, from);
        for (int f = 1; f <= s.frames; ++f) {
            if (window) window->pollEvents();
            mScene.base.camera = lerpCamera(from, to, double(f) / s.frames);
            if (!mOpts.pipelined) {
                record(renderFrame(true, window, mOpts.hud, nullptr));
                continue;
            }
            // Frame f is submitted, then frame f - 1 presented while the device draws it.
            if (mInFlight) collectFrame();
            submitFrame(true, window);
            if (mCollected) record(presentFrame(window, mOpts.hud, nullptr));
        }
        // The step's last moving frame, still in flight (before anything changes the renderer).
        if (mInFlight) collectFrame();
        if (mCollected) record(presentFrame(window, mOpts.hud, nullptr));
        mScene.base.camera.eye = to.eye;
        mScene.base.camera.lookAt = to.lookAt;
        mScene.base.camera.up = to.up;
        for (int h = 0; h < s.hold; ++h) {
            if (window) window->pollEvents();
            if (record(renderFrame(false, window, mOpts.hud, nullptr)).converged) break;
        }
        if (!s.screenshot.empty()) {
            std::vector<uint8_t> captured;
            if (window) {
                window->pollEvents();
                record(renderFrame(false, window, s.screenshotUi && mOpts.hud, &captured));
            }
            writeScreenshot(s.screenshot, window ? &captured : nullptr);
        }
        if (window && window->shouldClose()) break;
    }
    finishRegistration(true);  // one still running in the background is recorded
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
        j["s"] = {b.shade, b.shadows, b.ao};
        j["t"] = mTime;
        j["x"] = {mCrosshair,       viewerLayoutName(mOpts.layout),
                  mOpts.showPlanes, mSliceWindow ? nlohmann::json(*mSliceWindow) : nlohmann::json(),
                  registering(),    mRegistrations.size()};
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
    auto collect = [&] {
        collectFrame();
        complete = mCollected->r.converged;
    };
    while (!window.shouldClose()) {
        // The frame in flight is waited for before the input is read: what the input changes
        // (a time step, a registration's pose) must not change the renderer under it.
        if (mInFlight) collect();
        window.pollEvents();
        finishRegistration(false);  // a background registration that finished moves the volume
        ImGuiIO& io = ImGui::GetIO();
        Camera& cam = mScene.base.camera;
        const Camera before = cam;
        double x, y;
        glfwGetCursorPos(w, &x, &y);
        const bool left = glfwGetMouseButton(w, GLFW_MOUSE_BUTTON_LEFT) == GLFW_PRESS;
        const bool right = glfwGetMouseButton(w, GLFW_MOUSE_BUTTON_RIGHT) == GLFW_PRESS ||
                           glfwGetMouseButton(w, GLFW_MOUSE_BUTTON_MIDDLE) == GLFW_PRESS;
        const double dist = norm(sub(cam.eye, cam.lookAt));
        mWindowW = window.width(), mWindowH = window.height();
        const ViewLayout views = layoutViews(mOpts.layout, mWindowW, mWindowH);
        const double viewH = std::max(1u, views.view3d.empty() ? mWindowH : views.view3d.h);
        if ((left || right) && !io.WantCaptureMouse) {
            // A drag belongs to the view it started in: the 3D view orbits and pans, a slice
            // view moves the crosshair (left) or sets the grey window (right).
            if (!ui.dragging) ui.dragView = views.viewAt(x, y);
            const double dx = x - ui.lastX, dy = y - ui.lastY;
            if (ui.dragView == 3) {
                if (ui.dragging && left) orbitCamera(cam, -dx * 0.008, -dy * 0.008);
                if (ui.dragging && right) {
                    const double mmPerPixel =
                        cam.orthoHalfHeight > 0
                            ? 2 * cam.orthoHalfHeight / viewH
                            : 2 * dist * std::tan(cam.fovYDeg * M_PI / 360) / viewH;
                    panCamera(cam, -dx * mmPerPixel, dy * mmPerPixel);
                }
            } else if (ui.dragView >= 0) {
                if (left && views.viewAt(x, y) == ui.dragView) clickAt(x, y);
                if (right && ui.dragging && (dx != 0 || dy != 0)) sliceWindowDrag(dx, dy);
            }
            ui.dragging = true;
        } else {
            ui.dragging = false;
        }
        ui.lastX = x;
        ui.lastY = y;
        if (!io.WantCaptureMouse && io.MouseWheel != 0) {
            const int under = views.viewAt(x, y);
            if (under >= 0 && under < kSliceViews)
                scrollAt(x, y, double(io.MouseWheel));
            else if (under == 3)
                dollyCamera(cam, std::pow(0.9, double(io.MouseWheel)));
        }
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
            // V cycles the layouts (3D, quad, slices), P the plane outlines in the 3D view.
            if (pressed(GLFW_KEY_V))
                mOpts.layout = mOpts.layout == ViewerLayout::ThreeD ? ViewerLayout::Quad
                               : mOpts.layout == ViewerLayout::Quad ? ViewerLayout::Slices
                                                                    : ViewerLayout::ThreeD;
            if (pressed(GLFW_KEY_P)) mOpts.showPlanes = !mOpts.showPlanes;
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
                        registerMoving(false);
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
        const bool render = !(complete && !moving);
        if (!render && !mCollected) {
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
        // Pipelined: the next frame is submitted, then the last one presented while the
        // device draws it. Otherwise the next is drawn and presented.
        if (render) {
            submitFrame(moving, &window);
            if (!mOpts.pipelined) collect();
        }
        if (mCollected) last = presentFrame(&window, mOpts.hud, nullptr);
    }
    if (mInFlight) collectFrame();
    mCollected.reset();
}

}  // namespace brickray
