#include "vk/raster.h"

#include "vk/vk_error.h"

namespace brickray::vk {

namespace {
constexpr VkFormat kColourFormat = VK_FORMAT_R32G32B32A32_UINT;
constexpr VkFormat kDepthFormat = VK_FORMAT_D32_SFLOAT;
}  // namespace

void PeelRaster::makeImage(VkFormat format, VkImageUsageFlags usage, VkImageAspectFlags aspect,
                           VkImage& image, VkDeviceMemory& memory, VkImageView& view) {
    VkImageCreateInfo ii{VK_STRUCTURE_TYPE_IMAGE_CREATE_INFO};
    ii.imageType = VK_IMAGE_TYPE_2D;
    ii.format = format;
    ii.extent = {mDesc.width, mDesc.height, 1};
    ii.mipLevels = 1;
    ii.arrayLayers = 1;
    ii.samples = VK_SAMPLE_COUNT_1_BIT;
    ii.tiling = VK_IMAGE_TILING_OPTIMAL;
    ii.usage = usage;
    ii.initialLayout = VK_IMAGE_LAYOUT_UNDEFINED;
    const std::string what = "'" + mDesc.name + "'";
    check(vkCreateImage(mDevice, &ii, nullptr, &image), ("vkCreateImage " + what).c_str());
    VkMemoryRequirements req;
    vkGetImageMemoryRequirements(mDevice, image, &req);
    VkMemoryAllocateInfo ai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
    ai.allocationSize = req.size;
    ai.memoryTypeIndex =
        mCtx.findMemoryType(req.memoryTypeBits, 0, VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT);
    check(vkAllocateMemory(mDevice, &ai, nullptr, &memory),
          ("vkAllocateMemory for " + what).c_str());
    check(vkBindImageMemory(mDevice, image, memory, 0), "vkBindImageMemory");
    VkImageViewCreateInfo vi{VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO};
    vi.image = image;
    vi.viewType = VK_IMAGE_VIEW_TYPE_2D;
    vi.format = format;
    vi.subresourceRange = {aspect, 0, 1, 0, 1};
    check(vkCreateImageView(mDevice, &vi, nullptr, &view), "vkCreateImageView");
}

PeelRaster::PeelRaster(const Context& ctx, const PeelRasterDesc& desc)
    : mDevice(ctx.device()), mCtx(ctx), mDesc(desc) {
    if (!ctx.graphics())
        throw VulkanError("'" + desc.name + "': the device's queue has no graphics",
                          VK_ERROR_FEATURE_NOT_PRESENT);
    try {
        VkFormatProperties fp;
        vkGetPhysicalDeviceFormatProperties(ctx.physicalDevice(), kDepthFormat, &fp);
        const VkFormatFeatureFlags depthNeeds =
            VK_FORMAT_FEATURE_DEPTH_STENCIL_ATTACHMENT_BIT | VK_FORMAT_FEATURE_SAMPLED_IMAGE_BIT;
        if ((fp.optimalTilingFeatures & depthNeeds) != depthNeeds)
            throw VulkanError("sampled D32 depth for '" + desc.name + "'",
                              VK_ERROR_FORMAT_NOT_SUPPORTED);
        const uint32_t n = desc.colourAttachments;
        mImages.assign(n + 2, VK_NULL_HANDLE);
        mMemory.assign(n + 2, VK_NULL_HANDLE);
        mViews.assign(n + 2, VK_NULL_HANDLE);
        for (uint32_t i = 0; i < n + 2; ++i) {
            const bool depth = i >= n;
            makeImage(depth ? kDepthFormat : kColourFormat,
                      depth
                          ? VK_IMAGE_USAGE_DEPTH_STENCIL_ATTACHMENT_BIT | VK_IMAGE_USAGE_SAMPLED_BIT
                          : VK_IMAGE_USAGE_COLOR_ATTACHMENT_BIT | VK_IMAGE_USAGE_TRANSFER_SRC_BIT,
                      depth ? VK_IMAGE_ASPECT_DEPTH_BIT : VK_IMAGE_ASPECT_COLOR_BIT, mImages[i],
                      mMemory[i], mViews[i]);
        }

        // The render pass: colour cleared, left for the copy; depth cleared, left for sampling.
        std::vector<VkAttachmentDescription> att(n + 1);
        std::vector<VkAttachmentReference> colourRefs(n);
        for (uint32_t i = 0; i <= n; ++i) {
            VkAttachmentDescription& a = att[i];
            a.format = i < n ? kColourFormat : kDepthFormat;
            a.samples = VK_SAMPLE_COUNT_1_BIT;
            a.loadOp = VK_ATTACHMENT_LOAD_OP_CLEAR;
            a.storeOp = VK_ATTACHMENT_STORE_OP_STORE;
            a.stencilLoadOp = VK_ATTACHMENT_LOAD_OP_DONT_CARE;
            a.stencilStoreOp = VK_ATTACHMENT_STORE_OP_DONT_CARE;
            a.initialLayout = VK_IMAGE_LAYOUT_UNDEFINED;
            a.finalLayout = i < n ? VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL
                                  : VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL;
            if (i < n) colourRefs[i] = {i, VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL};
        }
        VkAttachmentReference depthRef{n, VK_IMAGE_LAYOUT_DEPTH_STENCIL_ATTACHMENT_OPTIMAL};
        VkSubpassDescription sub{};
        sub.pipelineBindPoint = VK_PIPELINE_BIND_POINT_GRAPHICS;
        sub.colorAttachmentCount = n;
        sub.pColorAttachments = colourRefs.data();
        sub.pDepthStencilAttachment = &depthRef;
        // Everything before and after: the layer's reads of the last depths and the copies.
        VkSubpassDependency deps[2]{};
        for (int i = 0; i < 2; ++i) {
            deps[i].srcSubpass = i == 0 ? VK_SUBPASS_EXTERNAL : 0;
            deps[i].dstSubpass = i == 0 ? 0 : VK_SUBPASS_EXTERNAL;
            deps[i].srcStageMask = deps[i].dstStageMask = VK_PIPELINE_STAGE_ALL_COMMANDS_BIT;
            deps[i].srcAccessMask = deps[i].dstAccessMask =
                VK_ACCESS_MEMORY_READ_BIT | VK_ACCESS_MEMORY_WRITE_BIT;
        }
        VkRenderPassCreateInfo rp{VK_STRUCTURE_TYPE_RENDER_PASS_CREATE_INFO};
        rp.attachmentCount = uint32_t(att.size());
        rp.pAttachments = att.data();
        rp.subpassCount = 1;
        rp.pSubpasses = &sub;
        rp.dependencyCount = 2;
        rp.pDependencies = deps;
        check(vkCreateRenderPass(mDevice, &rp, nullptr, &mPass), "vkCreateRenderPass");
        for (uint32_t d = 0; d < 2; ++d) {
            std::vector<VkImageView> views(mViews.begin(), mViews.begin() + n);
            views.push_back(mViews[n + d]);
            VkFramebufferCreateInfo fi{VK_STRUCTURE_TYPE_FRAMEBUFFER_CREATE_INFO};
            fi.renderPass = mPass;
            fi.attachmentCount = uint32_t(views.size());
            fi.pAttachments = views.data();
            fi.width = desc.width;
            fi.height = desc.height;
            fi.layers = 1;
            check(vkCreateFramebuffer(mDevice, &fi, nullptr, &mFramebuffers[d]),
                  "vkCreateFramebuffer");
        }
        VkSamplerCreateInfo si{VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO};
        si.magFilter = si.minFilter = VK_FILTER_NEAREST;
        si.mipmapMode = VK_SAMPLER_MIPMAP_MODE_NEAREST;
        si.addressModeU = si.addressModeV = si.addressModeW = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE;
        check(vkCreateSampler(mDevice, &si, nullptr, &mSampler), "vkCreateSampler");

        // Shaders, the set (the previous layer's depths) and the pipeline.
        auto module = [&](const uint32_t* code, size_t bytes, VkShaderModule& m) {
            VkShaderModuleCreateInfo mi{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
            mi.codeSize = bytes;
            mi.pCode = code;
            check(vkCreateShaderModule(mDevice, &mi, nullptr, &m),
                  ("vkCreateShaderModule '" + desc.name + "'").c_str());
        };
        module(desc.vertexSpirv, desc.vertexSpirvBytes, mVertex);
        module(desc.fragmentSpirv, desc.fragmentSpirvBytes, mFragment);
        VkDescriptorSetLayoutBinding b{0, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, 1,
                                       VK_SHADER_STAGE_FRAGMENT_BIT, nullptr};
        VkDescriptorSetLayoutCreateInfo li{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
        li.bindingCount = 1;
        li.pBindings = &b;
        check(vkCreateDescriptorSetLayout(mDevice, &li, nullptr, &mSetLayout),
              "vkCreateDescriptorSetLayout");
        VkPushConstantRange pr{VK_SHADER_STAGE_VERTEX_BIT | VK_SHADER_STAGE_FRAGMENT_BIT, 0,
                               desc.pushConstantBytes};
        VkPipelineLayoutCreateInfo pli{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
        pli.setLayoutCount = 1;
        pli.pSetLayouts = &mSetLayout;
        pli.pushConstantRangeCount = desc.pushConstantBytes ? 1 : 0;
        pli.pPushConstantRanges = &pr;
        check(vkCreatePipelineLayout(mDevice, &pli, nullptr, &mLayout), "vkCreatePipelineLayout");

        VkPipelineShaderStageCreateInfo stages[2]{};
        for (int i = 0; i < 2; ++i) {
            stages[i].sType = VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO;
            stages[i].stage = i == 0 ? VK_SHADER_STAGE_VERTEX_BIT : VK_SHADER_STAGE_FRAGMENT_BIT;
            stages[i].module = i == 0 ? mVertex : mFragment;
            stages[i].pName = "main";
        }
        VkVertexInputBindingDescription vb{0, desc.vertexStrideBytes, VK_VERTEX_INPUT_RATE_VERTEX};
        std::vector<VkVertexInputAttributeDescription> va;
        for (uint32_t i = 0; i < desc.attributes.size(); ++i)
            va.push_back({i, 0, desc.attributes[i].format, desc.attributes[i].offsetBytes});
        VkPipelineVertexInputStateCreateInfo vi{
            VK_STRUCTURE_TYPE_PIPELINE_VERTEX_INPUT_STATE_CREATE_INFO};
        vi.vertexBindingDescriptionCount = 1;
        vi.pVertexBindingDescriptions = &vb;
        vi.vertexAttributeDescriptionCount = uint32_t(va.size());
        vi.pVertexAttributeDescriptions = va.data();
        VkPipelineInputAssemblyStateCreateInfo ia{
            VK_STRUCTURE_TYPE_PIPELINE_INPUT_ASSEMBLY_STATE_CREATE_INFO};
        ia.topology = VK_PRIMITIVE_TOPOLOGY_TRIANGLE_LIST;
        VkViewport vp{0, 0, float(desc.width), float(desc.height), 0, 1};
        VkRect2D sc{{0, 0}, {desc.width, desc.height}};
        VkPipelineViewportStateCreateInfo vps{
            VK_STRUCTURE_TYPE_PIPELINE_VIEWPORT_STATE_CREATE_INFO};
        vps.viewportCount = 1;
        vps.pViewports = &vp;
        vps.scissorCount = 1;
        vps.pScissors = &sc;
        VkPipelineRasterizationStateCreateInfo rs{
            VK_STRUCTURE_TYPE_PIPELINE_RASTERIZATION_STATE_CREATE_INFO};
        rs.polygonMode = VK_POLYGON_MODE_FILL;
        rs.cullMode = VK_CULL_MODE_NONE;  // both faces: peeling sees the back ones too
        rs.frontFace = VK_FRONT_FACE_COUNTER_CLOCKWISE;
        rs.lineWidth = 1;
        VkPipelineMultisampleStateCreateInfo ms{
            VK_STRUCTURE_TYPE_PIPELINE_MULTISAMPLE_STATE_CREATE_INFO};
        ms.rasterizationSamples = VK_SAMPLE_COUNT_1_BIT;
        VkPipelineDepthStencilStateCreateInfo ds{
            VK_STRUCTURE_TYPE_PIPELINE_DEPTH_STENCIL_STATE_CREATE_INFO};
        ds.depthTestEnable = VK_TRUE;
        ds.depthWriteEnable = VK_TRUE;
        ds.depthCompareOp = VK_COMPARE_OP_LESS;
        std::vector<VkPipelineColorBlendAttachmentState> blend(n);
        for (auto& a : blend)
            a.colorWriteMask = VK_COLOR_COMPONENT_R_BIT | VK_COLOR_COMPONENT_G_BIT |
                               VK_COLOR_COMPONENT_B_BIT | VK_COLOR_COMPONENT_A_BIT;
        VkPipelineColorBlendStateCreateInfo cb{
            VK_STRUCTURE_TYPE_PIPELINE_COLOR_BLEND_STATE_CREATE_INFO};
        cb.attachmentCount = n;
        cb.pAttachments = blend.data();
        VkGraphicsPipelineCreateInfo gi{VK_STRUCTURE_TYPE_GRAPHICS_PIPELINE_CREATE_INFO};
        gi.stageCount = 2;
        gi.pStages = stages;
        gi.pVertexInputState = &vi;
        gi.pInputAssemblyState = &ia;
        gi.pViewportState = &vps;
        gi.pRasterizationState = &rs;
        gi.pMultisampleState = &ms;
        gi.pDepthStencilState = &ds;
        gi.pColorBlendState = &cb;
        gi.layout = mLayout;
        gi.renderPass = mPass;
        check(vkCreateGraphicsPipelines(mDevice, ctx.pipelineCache(), 1, &gi, nullptr, &mPipeline),
              ("vkCreateGraphicsPipelines '" + desc.name + "'").c_str());

        VkDescriptorPoolSize ps{VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, 2};
        VkDescriptorPoolCreateInfo dpi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
        dpi.maxSets = 2;
        dpi.poolSizeCount = 1;
        dpi.pPoolSizes = &ps;
        check(vkCreateDescriptorPool(mDevice, &dpi, nullptr, &mPool), "vkCreateDescriptorPool");
        VkDescriptorSetLayout layouts[2] = {mSetLayout, mSetLayout};
        VkDescriptorSetAllocateInfo dai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
        dai.descriptorPool = mPool;
        dai.descriptorSetCount = 2;
        dai.pSetLayouts = layouts;
        check(vkAllocateDescriptorSets(mDevice, &dai, mSets), "vkAllocateDescriptorSets");
        for (uint32_t d = 0; d < 2; ++d) {
            VkDescriptorImageInfo ii{mSampler, mViews[n + d],
                                     VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL};
            VkWriteDescriptorSet w{VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
            w.dstSet = mSets[d];
            w.dstBinding = 0;
            w.descriptorCount = 1;
            w.descriptorType = VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER;
            w.pImageInfo = &ii;
            vkUpdateDescriptorSets(mDevice, 1, &w, 0, nullptr);
        }
    } catch (...) {
        release();  // (not ~PeelRaster: the members' destructors run as the exception leaves)
        throw;
    }
}

PeelRaster::~PeelRaster() { release(); }

void PeelRaster::release() {
    if (mPool) vkDestroyDescriptorPool(mDevice, mPool, nullptr);
    if (mPipeline) vkDestroyPipeline(mDevice, mPipeline, nullptr);
    if (mLayout) vkDestroyPipelineLayout(mDevice, mLayout, nullptr);
    if (mSetLayout) vkDestroyDescriptorSetLayout(mDevice, mSetLayout, nullptr);
    if (mVertex) vkDestroyShaderModule(mDevice, mVertex, nullptr);
    if (mFragment) vkDestroyShaderModule(mDevice, mFragment, nullptr);
    if (mSampler) vkDestroySampler(mDevice, mSampler, nullptr);
    for (VkFramebuffer& f : mFramebuffers) {
        if (f) vkDestroyFramebuffer(mDevice, f, nullptr);
        f = VK_NULL_HANDLE;
    }
    if (mPass) vkDestroyRenderPass(mDevice, mPass, nullptr);
    for (VkImageView v : mViews)
        if (v) vkDestroyImageView(mDevice, v, nullptr);
    for (VkImage i : mImages)
        if (i) vkDestroyImage(mDevice, i, nullptr);
    for (VkDeviceMemory m : mMemory)
        if (m) vkFreeMemory(mDevice, m, nullptr);
    mViews.clear();
    mImages.clear();
    mMemory.clear();
    mPool = VK_NULL_HANDLE;
    mPipeline = VK_NULL_HANDLE;
    mLayout = VK_NULL_HANDLE;
    mSetLayout = VK_NULL_HANDLE;
    mVertex = mFragment = VK_NULL_HANDLE;
    mSampler = VK_NULL_HANDLE;
    mPass = VK_NULL_HANDLE;
}

void PeelRaster::recordLayer(Commands& cmd, uint32_t layer, const std::vector<RasterDraw>& draws,
                             const Buffer& dst, uint64_t dstOffset) {
    VkCommandBuffer cb = cmd.handle();
    const uint32_t n = mDesc.colourAttachments;
    if (mFresh) {
        // Both depth images readable before the first layer (layer 0 reads none of it, but its
        // set names the other image).
        VkImageMemoryBarrier b[2]{};
        for (uint32_t d = 0; d < 2; ++d) {
            b[d].sType = VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER;
            b[d].dstAccessMask = VK_ACCESS_SHADER_READ_BIT;
            b[d].oldLayout = VK_IMAGE_LAYOUT_UNDEFINED;
            b[d].newLayout = VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL;
            b[d].srcQueueFamilyIndex = b[d].dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
            b[d].image = mImages[n + d];
            b[d].subresourceRange = {VK_IMAGE_ASPECT_DEPTH_BIT, 0, 1, 0, 1};
        }
        vkCmdPipelineBarrier(cb, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT,
                             VK_PIPELINE_STAGE_ALL_COMMANDS_BIT, 0, 0, nullptr, 0, nullptr, 2, b);
        mFresh = false;
    }
    const uint32_t write = layer % 2, read = 1 - write;
    std::vector<VkClearValue> clear(n + 1);
    for (uint32_t i = 0; i < n; ++i) clear[i].color.uint32[0] = 0;
    clear[n].depthStencil = {1.0f, 0};
    VkRenderPassBeginInfo bi{VK_STRUCTURE_TYPE_RENDER_PASS_BEGIN_INFO};
    bi.renderPass = mPass;
    bi.framebuffer = mFramebuffers[write];
    bi.renderArea = {{0, 0}, {mDesc.width, mDesc.height}};
    bi.clearValueCount = uint32_t(clear.size());
    bi.pClearValues = clear.data();
    vkCmdBeginRenderPass(cb, &bi, VK_SUBPASS_CONTENTS_INLINE);
    vkCmdBindPipeline(cb, VK_PIPELINE_BIND_POINT_GRAPHICS, mPipeline);
    vkCmdBindDescriptorSets(cb, VK_PIPELINE_BIND_POINT_GRAPHICS, mLayout, 0, 1, &mSets[read], 0,
                            nullptr);
    for (const RasterDraw& d : draws) {
        if (!d.vertices || !d.indices || d.indexCount == 0) continue;
        if (!d.push.empty())
            vkCmdPushConstants(cb, mLayout,
                               VK_SHADER_STAGE_VERTEX_BIT | VK_SHADER_STAGE_FRAGMENT_BIT, 0,
                               uint32_t(d.push.size()), d.push.data());
        VkBuffer vb = d.vertices->handle();
        VkDeviceSize off = 0;
        vkCmdBindVertexBuffers(cb, 0, 1, &vb, &off);
        vkCmdBindIndexBuffer(cb, d.indices->handle(), 0, VK_INDEX_TYPE_UINT32);
        vkCmdDrawIndexed(cb, d.indexCount, 1, 0, 0, 0);
    }
    vkCmdEndRenderPass(cb);
    const uint64_t pixels = uint64_t(mDesc.width) * mDesc.height;
    for (uint32_t a = 0; a < n; ++a) {
        VkBufferImageCopy c{};
        c.bufferOffset = dstOffset + (uint64_t(layer) * n + a) * pixels * 16;
        c.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
        c.imageExtent = {mDesc.width, mDesc.height, 1};
        vkCmdCopyImageToBuffer(cb, mImages[a], VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, dst.handle(),
                               1, &c);
    }
    cmd.barrier();
    cmd.mark(mDesc.name + " layer");
}

}  // namespace brickray::vk
