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

/// The 8x8 work tiles of a pass (indices row-major over the image): all n of them, and those
/// whose stamp equals `frame` (a pass stamps a tile whose rays met a missing brick).
std::vector<uint32_t> allTiles(uint32_t n);
std::vector<uint32_t> tilesStamped(const uint32_t* stamps, uint32_t n, uint32_t frame);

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
