#pragma once
/// Offscreen rasterisation of indexed triangle lists with depth peeling (hybrid rendering):
/// a render pass of `colourAttachments` RGBA32_UINT targets and a D32 depth buffer, two depth
/// images used in turn, and a graphics pipeline over a vertex and a fragment shader. Layer k
/// is drawn with depth test LESS into a cleared depth image while the fragment shader reads
/// the other one (layer k-1's depths, binding 0 of set 0, a sampler2D) to discard what earlier
/// layers took, so layers come out front to back. Each layer's attachments are then copied into
/// a buffer, attachment a of layer k at dstOffset + (k * colourAttachments + a) * width * height
/// * 16 bytes, rows top first. Move-only; the size is fixed at creation.
#include <vulkan/vulkan.h>

#include <cstdint>
#include <string>
#include <vector>

#include "vk/buffer.h"
#include "vk/command.h"
#include "vk/context.h"

namespace brickray::vk {

struct VertexAttribute {
    VkFormat format = VK_FORMAT_R32G32B32_SFLOAT;
    uint32_t offsetBytes = 0;
};

struct PeelRasterDesc {
    std::string name;
    const uint32_t* vertexSpirv = nullptr;
    size_t vertexSpirvBytes = 0;
    const uint32_t* fragmentSpirv = nullptr;
    size_t fragmentSpirvBytes = 0;
    uint32_t vertexStrideBytes = 0;
    std::vector<VertexAttribute> attributes;  ///< location i
    uint32_t colourAttachments = 1;           ///< RGBA32_UINT each, cleared to 0
    uint32_t pushConstantBytes = 0;           ///< vertex and fragment stages
    uint32_t width = 1, height = 1;
};

/// One draw of a layer: a triangle list indexed by 32-bit indices, with its push constants.
struct RasterDraw {
    const Buffer* vertices = nullptr;
    const Buffer* indices = nullptr;
    uint32_t indexCount = 0;
    std::vector<uint8_t> push;
};

class PeelRaster {
  public:
    /// Throws VulkanError naming the step (e.g. a device without a graphics queue).
    PeelRaster(const Context& ctx, const PeelRasterDesc& desc);
    ~PeelRaster();
    PeelRaster(const PeelRaster&) = delete;
    PeelRaster& operator=(const PeelRaster&) = delete;

    uint32_t width() const { return mDesc.width; }
    uint32_t height() const { return mDesc.height; }
    /// Bytes one layer takes in the destination buffer.
    uint64_t layerBytes() const {
        return uint64_t(mDesc.width) * mDesc.height * 16 * mDesc.colourAttachments;
    }
    /// Records layer `layer` (0 first, then 1, 2... in one command buffer) and its copy into
    /// dst (usage TRANSFER_DST) at dstOffset + layer * layerBytes().
    void recordLayer(Commands& cmd, uint32_t layer, const std::vector<RasterDraw>& draws,
                     const Buffer& dst, uint64_t dstOffset = 0);

  private:
    void release();
    void makeImage(VkFormat format, VkImageUsageFlags usage, VkImageAspectFlags aspect,
                   VkImage& image, VkDeviceMemory& memory, VkImageView& view);
    VkDevice mDevice;
    const Context& mCtx;
    PeelRasterDesc mDesc;
    std::vector<VkImage> mImages;
    std::vector<VkDeviceMemory> mMemory;
    std::vector<VkImageView> mViews;  ///< colour attachments, then the two depth images
    VkRenderPass mPass = VK_NULL_HANDLE;
    VkFramebuffer mFramebuffers[2] = {VK_NULL_HANDLE, VK_NULL_HANDLE};
    VkSampler mSampler = VK_NULL_HANDLE;
    VkShaderModule mVertex = VK_NULL_HANDLE, mFragment = VK_NULL_HANDLE;
    VkDescriptorSetLayout mSetLayout = VK_NULL_HANDLE;
    VkPipelineLayout mLayout = VK_NULL_HANDLE;
    VkPipeline mPipeline = VK_NULL_HANDLE;
    VkDescriptorPool mPool = VK_NULL_HANDLE;
    VkDescriptorSet mSets[2] = {VK_NULL_HANDLE, VK_NULL_HANDLE};  ///< [i] reads depth image i
    bool mFresh = true;  ///< the depth images are still in the undefined layout
};

}  // namespace brickray::vk
