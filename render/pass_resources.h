#pragma once
/// What a render pass (the raycaster, the fused pass) keeps between frames: its compiled
/// pipeline variants by name, the classification tables uploaded under a key (rebuilt only
/// when what they depend on changes), and the output buffer of RenderPixels sized to the image.
#include <array>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "vk/buffer.h"
#include "vk/context.h"
#include "vk/pipeline.h"

namespace brickray {

/// The 8x8 work tiles a pass draws (one workgroup each; indices row-major over the image) and,
/// per tile, the stamp of the last frame whose rays met a missing brick in it: after one full
/// frame an offline render draws again only the tiles the frame before stamped. The raycaster
/// and the fused pass share it: the list follows the pass's parameters in their buffer
/// (`drawTiles[]`), the stamps are a storage texel buffer (r32ui, `tileMissed`) the shader
/// writes (the fused pass has no storage-buffer binding left).
class PassTiles {
  public:
    explicit PassTiles(vk::Context& ctx) : mCtx(ctx) {}
    /// The tiles of an image of width x height.
    static uint32_t countFor(uint32_t width, uint32_t height);
    /// For an image of width x height: every tile is drawn. The stamps only grow (a smaller
    /// probe image leaves the rest alone) and are never cleared: a stamp is a frame number,
    /// and older frames' stamps never equal the frame asked about.
    void reset(uint32_t width, uint32_t height);
    /// The tiles the next dispatch draws.
    void draw(std::vector<uint32_t> list) { mList = std::move(list); }
    /// The tiles whose rays met a missing brick in the frame stamped `stamp` (read back).
    std::vector<uint32_t> missed(uint32_t stamp) const;
    const std::vector<uint32_t>& list() const { return mList; }
    uint32_t count() const { return mCount; }
    /// Bytes of a parameter buffer that holds `header` bytes of parameters, then the list of
    /// every tile.
    uint64_t paramBytes(uint64_t header) const { return header + uint64_t(mCount) * 4; }
    /// Writes the list after the `header` bytes of parameters at `params` (mapped).
    void writeList(void* params, uint64_t header) const;
    const vk::Buffer& stamps() const { return mStamps; }

  private:
    vk::Context& mCtx;
    vk::Buffer mStamps;
    std::vector<uint32_t> mList;
    uint32_t mCount = 0;
};

class PassResources {
  public:
    explicit PassResources(vk::Context& ctx) : mCtx(ctx) {}

    /// The pipeline variant `name`, created by make() on first use (and then bound by
    /// onCreate, e.g. to a pager's traversal buffers) and kept.
    vk::ComputePipeline& pipeline(const std::string& name,
                                  const std::function<vk::ComputePipelineDesc()>& make,
                                  const std::function<void(vk::ComputePipeline&)>& onCreate = {});

    /// Whether the tables last uploaded were uploaded under `key`.
    bool tablesCurrent(const std::string& key) const { return key == mTablesKey; }
    /// Uploads RGBA table entries (growing the buffer when needed) under `key`.
    void uploadTables(const std::string& key, const std::vector<std::array<float, 4>>& entries);
    const vk::Buffer& tables() const { return mTables; }

    /// The output buffer for `pixels` RenderPixels (reallocated when the size changes: bind it
    /// again after this).
    const vk::Buffer& output(uint64_t pixels);
    const vk::Buffer& output() const { return mOutput; }

    /// Region renders behind other regions (distributed DVR): the opacity in front of each
    /// pixel of the image, kept until set again (empty: none).
    void setFrontOpacity(std::vector<float> alpha) { mFrontOpacity = std::move(alpha); }
    /// Whether that opacity is for an image of `pixels` pixels.
    bool hasFront(uint64_t pixels) const {
        return !mFrontOpacity.empty() && mFrontOpacity.size() == pixels;
    }
    /// The buffer to bind for it (never empty); uploads the opacity when `use` and it is for
    /// an image of `pixels` pixels, and returns whether it did.
    bool uploadFront(uint64_t pixels, bool use);
    const vk::Buffer& front() const { return mFront; }

  private:
    vk::Context& mCtx;
    std::map<std::string, std::unique_ptr<vk::ComputePipeline>> mPipelines;
    vk::Buffer mTables, mOutput, mFront;
    std::vector<float> mFrontOpacity;
    std::string mTablesKey;
    uint64_t mOutputPixels = 0;
};

}  // namespace brickray
