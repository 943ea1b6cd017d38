#pragma once
/// A compute pipeline with its descriptor set layout, one descriptor set and push constants.
#include <vulkan/vulkan.h>

#include <cstdint>
#include <string>
#include <vector>

#include "vk/buffer.h"
#include "vk/image.h"

namespace brickray::vk {

enum class BindingType { StorageBuffer, SampledImage, TexelBuffer, StorageTexelBuffer };

struct SpecConstant {
    uint32_t id;
    uint32_t value;  ///< bit pattern (use std::bit_cast for floats)
};

struct ComputePipelineDesc {
    std::string name;
    const uint32_t* spirv = nullptr;
    size_t spirvBytes = 0;
    std::vector<BindingType> bindings;  ///< binding i of set 0
    uint32_t pushConstantBytes = 0;
    std::vector<SpecConstant> specialization;
    /// Descriptor count per binding (arrays); missing entries are 1.
    std::vector<uint32_t> counts;
};

class ComputePipeline {
  public:
    ComputePipeline(const Context& ctx, const ComputePipelineDesc& desc);
    ~ComputePipeline();
    ComputePipeline(const ComputePipeline&) = delete;
    ComputePipeline& operator=(const ComputePipeline&) = delete;

    /// Binds element `element` of binding (0 unless the binding is an array).
    void bindBuffer(uint32_t binding, const Buffer& buffer, uint32_t element = 0);
    void bindImage(uint32_t binding, const Image3D& image, uint32_t element = 0);
    /// A uniform texel buffer: the buffer's texelView().
    void bindTexels(uint32_t binding, const Buffer& buffer, uint32_t element = 0);
    /// A storage texel buffer: the texelView() of a buffer made with storageTexels.
    void bindStorageTexels(uint32_t binding, const Buffer& buffer, uint32_t element = 0);
    VkPipeline handle() const { return mPipeline; }
    VkPipelineLayout layout() const { return mLayout; }
    VkDescriptorSet set() const { return mSet; }
    const std::string& name() const { return mName; }

  private:
    void release();  ///< destroys the Vulkan handles made so far
    /// A descriptor write of one element of `binding` in this pipeline's set.
    VkWriteDescriptorSet write(uint32_t binding, uint32_t element, VkDescriptorType type) const;
    /// Binds buffer's texel view as a descriptor of `type`.
    void bindTexelView(uint32_t binding, const Buffer& buffer, uint32_t element,
                       VkDescriptorType type);
    VkDevice mDevice;
    std::string mName;
    VkShaderModule mModule = VK_NULL_HANDLE;
    VkDescriptorSetLayout mSetLayout = VK_NULL_HANDLE;
    VkPipelineLayout mLayout = VK_NULL_HANDLE;
    VkPipeline mPipeline = VK_NULL_HANDLE;
    VkDescriptorPool mPool = VK_NULL_HANDLE;
    VkDescriptorSet mSet = VK_NULL_HANDLE;
    std::vector<BindingType> mBindings;
};

}  // namespace brickray::vk
