#pragma once
/// Rendering a built scene the way `render` does (GPU in tiles that fit the device, or the CPU
/// reference), with the statistics `render --stats` prints. A SceneRenderer keeps its device
/// and renderer between calls on the same stores and budgets, so later renders start from warm
/// caches (the Python module's Renderer; `render` makes one for its one image).
#include <memory>
#include <nlohmann/json.hpp>

#include "core/progress.h"
#include "render/image_io.h"
#include "tools/scene.h"

namespace brickray {
class FusionRenderer;
class Raycaster;
namespace vk {
class Context;
}
}  // namespace brickray

namespace brickray::cli {

class SceneRenderer {
  public:
    SceneRenderer();
    ~SceneRenderer();
    /// Renders the scene (maxFrames progressive frames at most per tile; the CPU reference at
    /// level 0 when `reference`) and sets the statistics in `st`. The scene's stores pass to the
    /// renderer, which keeps them while the next scene has the same stores (by path), fusion
    /// and budgets, reusing its paged bricks; otherwise it starts afresh.
    RenderImage render(Scene&& scene, int maxFrames, bool reference, ProgressReporter& progress,
                       nlohmann::json& st);
    /// After render() of a single-store region render (distributed DVR): redraws the pixels
    /// with an opacity in front of them (`front`, row-major over the image; < 0: not redrawn),
    /// their rays starting at that opacity. Returns the image; the other pixels are undefined.
    /// Fused scenes too (fs: the scene's fusion settings, the same stores by path).
    RenderImage renderBehind(const FusionSettings& fs, const std::vector<float>& front,
                             int maxFrames, ProgressReporter& progress);
    /// The GPU's name ("" before the first GPU render).
    std::string deviceName() const;
    /// A rank of a distributed render: its device is the (rank mod count)-th GPU of the best
    /// kind (before the first render).
    void setDeviceRank(int rank) { mDeviceRank = rank; }

  private:
    struct Cached;
    std::unique_ptr<vk::Context> mCtx;
    std::unique_ptr<Cached> mCached;
    int mDeviceRank = -1;
};

}  // namespace brickray::cli
