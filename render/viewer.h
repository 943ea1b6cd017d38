#pragma once
/// The streaming viewer: renders a scene (one store or several fused) frame after frame from
/// whatever bricks are resident, never waiting for the disk, and refines progressively: while
/// the camera moves it renders coarser (LOD bias and step times the moving factors), when it
/// stops it renders at the user's settings until the view has every brick it wants (or the
/// budget is full), then idles. In a window (vk::Window) it draws a HUD (frame time, resident
/// bricks per level, pending requests, host/GPU memory against the budgets, bytes/s streamed)
/// and a panel (mode, TF preset and editor over the histogram, LOD bias, step, a clip plane,
/// volume visibility); without one it runs scripts offscreen.
///
/// Layouts (render/slice_views.h): the 3D view alone, or with three orthogonal slice views of
/// the fused scene (quad), or the slice views alone; the slices pass through one crosshair
/// point (a click or drag in a slice moves it, the wheel pages along the view's normal, a
/// right drag sets the slices' grey window), the 3D view outlines the three planes. Slices are
/// sampled on the CPU from the stores' bricks at the level their pixel size needs (one cache of
/// decoded bricks per slice view, kept between frames), never from a dense copy.

/// Scripts: render/viewer_script.h.
#include <array>
#include <chrono>
#include <future>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "render/annotations.h"
#include "render/fusion.h"
#include "render/registration.h"
#include "render/slice_views.h"
#include "render/viewer_script.h"

namespace brickray {

namespace vk {
class Window;
}

struct ViewerOptions {
    /// While the camera moves: render at 1/movingDivisor of the resolution per axis (upscaled
    /// bilinearly to the window), and multiply LOD bias (on top of the larger pixels'
    /// footprint) and step.
    int movingDivisor = 2;
    double movingLodFactor = 2;
    double movingStepFactor = 2;
    /// Frames are pipelined: the next frame is submitted before the last one is presented,
    /// so its upscaling, annotations, UI and presentation run while the device draws the
    /// next (false: each frame is presented before the next is submitted).
    bool pipelined = true;
    bool hud = true;
    /// A time series (`view --series`): the stores of its time points, in order; the first
    /// layer of the scene shows one of them (a key steps, the panel's slider scrubs, a script
    /// step's "time" picks). Empty: no series.
    std::vector<const Store*> series;
    /// The volume that nudges move and registration aligns onto the first one (a layer
    /// index; -1: the second volume when there are two or more intensity volumes).
    int movingLayer = -1;
    /// Drawn into every frame (scale bar, orientation letters, colour bar); the colour bar
    /// shows the first intensity volume's TF as the viewer edits it, else this one.
    Annotations annotations;
    TransferFunction annotationTf;
    ViewerLayout layout = ViewerLayout::ThreeD;
    /// The 3D view outlines the slice planes (layouts with slice views; P toggles).
    bool showPlanes = true;
    /// The crosshair's first position (world mm); default: the first volume's centre.
    std::optional<Vec3d> crosshair;
};

/// One frame's record (the script's per-frame stats).
struct ViewerFrame {
    uint64_t frame = 0;
    int step = -1;  ///< script step (-1: interactive)
    bool moving = false, converged = false, presented = false;
    double frameMs = 0, gpuMs = 0;
    /// Host time of the 3D view's set-up and submission (finished loads uploaded, node tables,
    /// parameters, recording): the device waits for it, as nothing else is in flight then.
    double submitMs = 0;
    uint32_t renderWidth = 0, renderHeight = 0;  ///< what was rendered (then upscaled)
    uint64_t resident = 0;                       ///< bricks resident on the GPU, all volumes
    std::vector<uint64_t> residentPerLevel;
    uint32_t requests = 0, uploads = 0;  ///< bricks wanted but missing / uploaded this frame
    uint64_t loadsPending = 0;           ///< submitted to the loaders and not finished
    uint64_t bytesRead = 0, bytesReadTotal = 0, hostBytes = 0, gpuBytes = 0;
    /// Layouts with slice views: the crosshair (world mm) and per slice view its plane, rect
    /// in the window, pixel size, level per volume and the crosshair's pixel in it.
    std::optional<Vec3d> crosshair;
    nlohmann::json slices;
    bool registering = false;  ///< a registration runs in the background
    /// FNV-1a (64-bit) of the frame's 8-bit RGBA image (scripted frames): tells frames apart
    /// in the stats.
    uint64_t imageHash = 0;
    nlohmann::json toJson() const;
};

class Viewer {
  public:
    Viewer(vk::Context& ctx, const FusionSettings& scene, const PagerOptions& pager,
           const ViewerOptions& opts);
    ~Viewer();

    /// The interactive loop until the window closes.
    void run(vk::Window& window);
    /// Runs a script in the window or offscreen (window == nullptr); returns every frame.
    std::vector<ViewerFrame> runScript(const ViewerScript& script, vk::Window* window);

    const FusionSettings& scene() const { return mScene; }
    /// Shows time point t of the series (UsageError outside it).
    void setTime(int t);
    int time() const { return mTime; }
    /// Moves the moving volume (movingLayer) by a rigid motion about its current centre:
    /// translations (mm) and rotations (degrees) in world axes.
    void nudge(const std::array<double, 6>& p);
    /// Registers the moving volume onto the first from its current pose (mutual information,
    /// render/registration.h); the result is kept in registrations(). wait == false: runs in
    /// the background (the window stays live; the pose changes when it finishes, a nudge
    /// meanwhile is overridden); a second request while one runs is refused.
    void registerMoving(bool wait = true);
    bool registering() const { return mPendingRegistration.valid(); }

    void setLayout(ViewerLayout l) { mOpts.layout = l; }
    ViewerLayout layout() const { return mOpts.layout; }
    const Vec3d& crosshair() const { return mCrosshair; }
    void setCrosshair(const Vec3d& p) { mCrosshair = p; }
    /// A click at window pixel (px, py) of the last frame's layout: in a slice view it moves the
    /// crosshair to the world point under it; elsewhere nothing. Returns the view (-1: none).
    int clickAt(double px, double py);
    /// The wheel at (px, py): in a slice view the crosshair moves `notches` of the first
    /// volume's finest voxel along the view's normal (within the volume). Returns the view.
    int scrollAt(double px, double py, double notches);
    /// The slices' grey window of the first volume (data units).
    void setSliceWindow(double lo, double hi);
    /// Every registration run: metric, matrix, seconds.
    const nlohmann::json& registrations() const { return mRegistrations; }
    /// Every change of time point: from, to, and whether the bricks were shared (how many
    /// resident bricks were kept and dropped on the GPU and the host).
    const nlohmann::json& timeSteps() const { return mTimeSteps; }

  private:
    struct Ui;
    /// One frame, start to presentation (script holds and screenshots).
    ViewerFrame renderFrame(bool moving, vk::Window* window, bool drawUi,
                            std::vector<uint8_t>* capture);
    /// renderFrame in three phases, so a frame's presentation can follow the next frame's
    /// submission: submitFrame sets the frame up and submits its 3D view (then draws the
    /// slices while the device works); collectFrame waits for it; presentFrame finishes and
    /// presents the collected frame. Between collect and submit nothing is in flight.
    void submitFrame(bool moving, vk::Window* window);
    void collectFrame();
    ViewerFrame presentFrame(vk::Window* window, bool drawUi, std::vector<uint8_t>* capture);

    void buildUi(const ViewerFrame& last);
    void applyStep(const ViewerStep& s);
    void applyClip();  ///< the command line's clip planes plus the panel's
    void writeScreenshot(const std::string& path, const std::vector<uint8_t>* captured);
    /// The scene the slice views draw (the slices' grey window applied).
    FusionSettings sliceScene() const;
    /// The slices' grey window of the first volume: set by a drag or script, else resolved.
    std::array<double, 2> sliceGreyWindow() const;
    /// Redraws the slice views when what they show changed; records them into r.
    void updateSlices(const ViewLayout& views, ViewerFrame& r);
    /// Applies a finished background registration (block: waits for a running one).
    void finishRegistration(bool block);
    void sliceWindowDrag(double dx, double dy);

    vk::Context& mCtx;
    FusionSettings mScene;
    PagerOptions mPagerOptions;
    ViewerOptions mOpts;
    std::unique_ptr<FusionRenderer> mRenderer;
    RenderImage mLast;
    std::vector<uint8_t> mLastRgba;
    uint64_t mFrame = 0, mBytesReadBefore = 0, mBytesReadEarlier = 0;
    int mTime = 0;
    int movingIndex() const;  ///< the moving layer (UsageError when there is none)
    nlohmann::json mRegistrations = nlohmann::json::array();
    nlohmann::json mTimeSteps = nlohmann::json::array();
    double mLastFrameTime = 0, mStreamRate = 0;
    std::unique_ptr<Ui> mUi;
    // Slice views.
    Vec3d mCrosshair{0, 0, 0};
    std::optional<std::array<double, 2>> mSliceWindow;
    std::array<std::unique_ptr<SliceRenderer>, kSliceViews> mSliceRenderers;
    std::array<RenderImage, kSliceViews> mSliceImages;
    std::array<SlicePlane, kSliceViews> mSlicePlanes;
    std::string mSliceKey;
    uint32_t mWindowW = 0, mWindowH = 0;  ///< the last frame's whole size
    /// A frame between submitFrame and presentFrame.
    struct Frame {
        std::chrono::steady_clock::time_point t0;
        bool moving = false, reduced = false;
        FusionSettings fs;  ///< as the 3D view draws it (its size, moving LOD and step)
        ViewLayout views;
        uint32_t fullW = 0, fullH = 0;  ///< the 3D view's size in the window
        RenderImage whole, image;       ///< the layout with slices; the 3D view's image
        FrameStats stats;
        ViewerFrame r;
    };
    std::optional<Frame> mInFlight, mCollected;
    std::chrono::steady_clock::time_point mLastPresent{};
    // A background registration.
    struct PendingRegistration {
        int layer = 0;
        RegistrationOptions options;
        std::chrono::steady_clock::time_point start;
    };
    std::future<RegistrationResult> mPendingRegistration;
    PendingRegistration mPending;
};

}  // namespace brickray
