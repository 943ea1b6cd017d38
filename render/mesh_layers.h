#pragma once
/// Hybrid rendering's rasterised meshes: the first `layers` surfaces along every ray of a
/// dispatch, depth peeled front to back (vk::PeelRaster over shaders/mesh.vert and mesh.frag)
/// into the mesh layer buffer the raycaster and the fused pass composite with their samples
/// (shaders/include/render_layout.h). The projection is built from the dispatch's rays
/// (paging/frame_rays.h), so pixel centres are the rays' pixels; depth runs between the meshes'
/// nearest and farthest points along the view (clamped to the eye's side: rays start at t = 0).
/// Meshes are uploaded once per Mesh object; the layers are drawn again only when the rays,
/// the size, the meshes, their colours or the layer count change.
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "paging/frame_rays.h"
#include "render/render_settings.h"
#include "vk/buffer.h"
#include "vk/command.h"
#include "vk/context.h"
#include "vk/raster.h"

namespace brickray {

class MeshLayers {
  public:
    /// texelView: the buffer is also a uniform texel buffer of RGBA32_UINT (the fused pass
    /// reads it so; its size is then bounded by maxTexelBufferElements).
    explicit MeshLayers(vk::Context& ctx, bool texelView = false);
    ~MeshLayers();

    /// What the next record() draws for a dispatch with these rays: returns the layers the
    /// buffer will hold (1 when every mesh is opaque: the first surface ends the ray; 0 when
    /// there are no meshes). Rebinds nothing: bind buffer() after this.
    uint32_t prepare(const std::vector<SceneMesh>& meshes, uint32_t layers, const FrameRays& rays);
    /// Records the peeling passes unless the layers drawn last are still current.
    void record(vk::Commands& cmd);
    /// The mesh layer buffer (never empty: a placeholder before the first prepare).
    const vk::Buffer& buffer() const { return mLayers; }
    uint32_t layers() const { return mLayerCount; }
    /// Peeling passes recorded so far (tests: the layers are kept while the view stays).
    uint64_t draws() const { return mDraws; }

  private:
    struct Uploaded {
        vk::Buffer vertices, indices;
        uint32_t indexCount = 0;
        std::array<float, 3> lo{}, hi{};  ///< world bounds
    };
    const Uploaded& upload(const Mesh& mesh);
    vk::Context& mCtx;
    VkFormat mTexelFormat;
    std::map<const Mesh*, std::shared_ptr<const Mesh>> mKeep;  ///< keeps uploaded meshes alive
    std::map<const Mesh*, Uploaded> mUploaded;
    /// Rasterisers by dispatch size (a render's probe frames are smaller), the last few kept.
    std::map<std::pair<uint32_t, uint32_t>, std::unique_ptr<vk::PeelRaster>> mRasters;
    vk::PeelRaster* mRaster = nullptr;
    vk::Buffer mLayers;
    uint32_t mLayerCount = 0;
    std::vector<vk::RasterDraw> mDrawList;
    std::string mKey, mKeyDrawn;
    uint64_t mDraws = 0;
};

}  // namespace brickray
