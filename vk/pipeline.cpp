#include "vk/pipeline.h"

#include <fmt/format.h>

#include "vk/vk_error.h"

namespace brickray::vk {

ComputePipeline::ComputePipeline(const Context& ctx, const ComputePipelineDesc& desc)
    : mDevice(ctx.device()), mName(desc.name), mBindings(desc.bindings) {
    // A failed step releases the handles made so far (the members' own destructors still run
    // as the exception leaves the constructor: calling ~ComputePipeline here freed them twice).
    auto cleanup = [&] { release(); };
    try {
        VkShaderModuleCreateInfo mi{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
        mi.codeSize = desc.spirvBytes;
        mi.pCode = desc.spirv;
        check(vkCreateShaderModule(mDevice, &mi, nullptr, &mModule),
              ("vkCreateShaderModule '" + mName + "'").c_str());
        std::vector<VkDescriptorSetLayoutBinding> lb;
        uint32_t nBuf = 0, nImg = 0, nTexel = 0, nStorageTexel = 0;
        for (uint32_t i = 0; i < desc.bindings.size(); ++i) {
            VkDescriptorSetLayoutBinding b{};
            b.binding = i;
            b.descriptorCount = i < desc.counts.size() ? desc.counts[i] : 1;
            b.stageFlags = VK_SHADER_STAGE_COMPUTE_BIT;
            if (desc.bindings[i] == BindingType::StorageBuffer) {
                b.descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
                nBuf += b.descriptorCount;
            } else if (desc.bindings[i] == BindingType::TexelBuffer) {
                b.descriptorType = VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER;
                nTexel += b.descriptorCount;
            } else if (desc.bindings[i] == BindingType::StorageTexelBuffer) {
                b.descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_TEXEL_BUFFER;
                nStorageTexel += b.descriptorCount;
            } else {
                b.descriptorType = VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER;
                nImg += b.descriptorCount;
            }
            lb.push_back(b);
        }
        // The device's per-stage limits, named (the fused pass takes the most: its texel
        // buffers count as sampled images, of which the spec guarantees only 16).
        const VkPhysicalDeviceLimits& lim = ctx.properties().limits;
        auto within = [&](uint32_t n, uint32_t max, const char* what) {
            if (n > max)
                throw Error(
                    fmt::format("pipeline '{}' needs {} {} per shader stage; this device "
                                "('{}') allows {}",
                                mName, n, what, ctx.properties().deviceName, max));
        };
        within(nBuf, lim.maxPerStageDescriptorStorageBuffers, "storage buffers");
        within(nImg + nTexel, lim.maxPerStageDescriptorSampledImages,
               "sampled images and texel buffers");
        within(nStorageTexel, lim.maxPerStageDescriptorStorageImages, "storage texel buffers");
        within(nBuf + nImg + nTexel + nStorageTexel, lim.maxPerStageResources, "resources");
        VkDescriptorSetLayoutCreateInfo li{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
        li.bindingCount = uint32_t(lb.size());
        li.pBindings = lb.data();
        check(vkCreateDescriptorSetLayout(mDevice, &li, nullptr, &mSetLayout),
              "vkCreateDescriptorSetLayout");
        VkPushConstantRange pr{VK_SHADER_STAGE_COMPUTE_BIT, 0, desc.pushConstantBytes};
        VkPipelineLayoutCreateInfo pli{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
        pli.setLayoutCount = 1;
        pli.pSetLayouts = &mSetLayout;
        pli.pushConstantRangeCount = desc.pushConstantBytes ? 1 : 0;
        pli.pPushConstantRanges = &pr;
        check(vkCreatePipelineLayout(mDevice, &pli, nullptr, &mLayout), "vkCreatePipelineLayout");
        std::vector<VkSpecializationMapEntry> entries;
        std::vector<uint32_t> values;
        for (size_t i = 0; i < desc.specialization.size(); ++i) {
            entries.push_back({desc.specialization[i].id, uint32_t(i * 4), 4});
            values.push_back(desc.specialization[i].value);
        }
        VkSpecializationInfo spec{uint32_t(entries.size()), entries.data(), values.size() * 4,
                                  values.data()};
        VkComputePipelineCreateInfo ci{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
        ci.stage = {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
        ci.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
        ci.stage.module = mModule;
        ci.stage.pName = "main";
        ci.stage.pSpecializationInfo = entries.empty() ? nullptr : &spec;
        ci.layout = mLayout;
        check(vkCreateComputePipelines(mDevice, ctx.pipelineCache(), 1, &ci, nullptr, &mPipeline),
              ("vkCreateComputePipelines '" + mName + "'").c_str());
        std::vector<VkDescriptorPoolSize> sizes;
        if (nBuf) sizes.push_back({VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, nBuf});
        if (nImg) sizes.push_back({VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, nImg});
        if (nTexel) sizes.push_back({VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER, nTexel});
        if (nStorageTexel)
            sizes.push_back({VK_DESCRIPTOR_TYPE_STORAGE_TEXEL_BUFFER, nStorageTexel});
        VkDescriptorPoolCreateInfo dpi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
        dpi.maxSets = 1;
        dpi.poolSizeCount = uint32_t(sizes.size());
        dpi.pPoolSizes = sizes.data();
        check(vkCreateDescriptorPool(mDevice, &dpi, nullptr, &mPool), "vkCreateDescriptorPool");
        VkDescriptorSetAllocateInfo dai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
        dai.descriptorPool = mPool;
        dai.descriptorSetCount = 1;
        dai.pSetLayouts = &mSetLayout;
        check(vkAllocateDescriptorSets(mDevice, &dai, &mSet), "vkAllocateDescriptorSets");
    } catch (...) {
        cleanup();
        throw;
    }
}

ComputePipeline::~ComputePipeline() { release(); }

void ComputePipeline::release() {
    if (mPool) vkDestroyDescriptorPool(mDevice, mPool, nullptr);
    if (mPipeline) vkDestroyPipeline(mDevice, mPipeline, nullptr);
    if (mLayout) vkDestroyPipelineLayout(mDevice, mLayout, nullptr);
    if (mSetLayout) vkDestroyDescriptorSetLayout(mDevice, mSetLayout, nullptr);
    if (mModule) vkDestroyShaderModule(mDevice, mModule, nullptr);
    mPool = VK_NULL_HANDLE;
    mPipeline = VK_NULL_HANDLE;
    mLayout = VK_NULL_HANDLE;
    mSetLayout = VK_NULL_HANDLE;
    mModule = VK_NULL_HANDLE;
}

VkWriteDescriptorSet ComputePipeline::write(uint32_t binding, uint32_t element,
                                            VkDescriptorType type) const {
    // (A write past the layout is undefined: lavapipe corrupted its heap.)
    if (binding >= mBindings.size())
        throw Error("'" + mName + "': binding " + std::to_string(binding) +
                    " is not in its layout (" + std::to_string(mBindings.size()) + " bindings)");
    VkWriteDescriptorSet w{VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
    w.dstSet = mSet;
    w.dstBinding = binding;
    w.dstArrayElement = element;
    w.descriptorCount = 1;
    w.descriptorType = type;
    return w;
}

void ComputePipeline::bindBuffer(uint32_t binding, const Buffer& buffer, uint32_t element) {
    VkDescriptorBufferInfo bi{buffer.handle(), 0, VK_WHOLE_SIZE};
    VkWriteDescriptorSet w = write(binding, element, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER);
    w.pBufferInfo = &bi;
    vkUpdateDescriptorSets(mDevice, 1, &w, 0, nullptr);
}

void ComputePipeline::bindImage(uint32_t binding, const Image3D& image, uint32_t element) {
    VkDescriptorImageInfo ii{image.sampler(), image.view(),
                             VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
    VkWriteDescriptorSet w = write(binding, element, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER);
    w.pImageInfo = &ii;
    vkUpdateDescriptorSets(mDevice, 1, &w, 0, nullptr);
}

void ComputePipeline::bindTexels(uint32_t binding, const Buffer& buffer, uint32_t element) {
    bindTexelView(binding, buffer, element, VK_DESCRIPTOR_TYPE_UNIFORM_TEXEL_BUFFER);
}

void ComputePipeline::bindStorageTexels(uint32_t binding, const Buffer& buffer, uint32_t element) {
    bindTexelView(binding, buffer, element, VK_DESCRIPTOR_TYPE_STORAGE_TEXEL_BUFFER);
}

void ComputePipeline::bindTexelView(uint32_t binding, const Buffer& buffer, uint32_t element,
                                    VkDescriptorType type) {
    const VkBufferView view = buffer.texelView();
    if (!view)
        throw Error("'" + mName + "': binding " + std::to_string(binding) +
                    " needs a texel buffer");
    VkWriteDescriptorSet w = write(binding, element, type);
    w.pTexelBufferView = &view;
    vkUpdateDescriptorSets(mDevice, 1, &w, 0, nullptr);
}

}  // namespace brickray::vk
