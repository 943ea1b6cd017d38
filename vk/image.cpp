#include "vk/image.h"

#include <utility>

#include "vk/vk_error.h"

namespace brickray::vk {

Image3D::Image3D(const Context& ctx, const Image3DDesc& desc) : mDevice(ctx.device()), mDesc(desc) {
    VkFormatProperties fp;
    vkGetPhysicalDeviceFormatProperties(ctx.physicalDevice(), desc.format, &fp);
    if (!(fp.optimalTilingFeatures & VK_FORMAT_FEATURE_SAMPLED_IMAGE_BIT))
        throw VulkanError("3D image format check for '" + desc.name + "'",
                          VK_ERROR_FORMAT_NOT_SUPPORTED);
    if (desc.filter == VK_FILTER_LINEAR &&
        !(fp.optimalTilingFeatures & VK_FORMAT_FEATURE_SAMPLED_IMAGE_FILTER_LINEAR_BIT))
        throw VulkanError("linear filtering of '" + desc.name + "'", VK_ERROR_FORMAT_NOT_SUPPORTED);
    VkImageCreateInfo ii{VK_STRUCTURE_TYPE_IMAGE_CREATE_INFO};
    ii.imageType = VK_IMAGE_TYPE_3D;
    ii.format = desc.format;
    ii.extent = {desc.width, desc.height, desc.depth};
    ii.mipLevels = 1;
    ii.arrayLayers = 1;
    ii.samples = VK_SAMPLE_COUNT_1_BIT;
    ii.tiling = VK_IMAGE_TILING_OPTIMAL;
    ii.usage = desc.usage;
    ii.initialLayout = VK_IMAGE_LAYOUT_UNDEFINED;
    std::string step = "vkCreateImage '" + desc.name + "'";
    check(vkCreateImage(mDevice, &ii, nullptr, &mImage), step.c_str());
    try {
        VkMemoryRequirements req;
        vkGetImageMemoryRequirements(mDevice, mImage, &req);
        VkMemoryAllocateInfo ai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
        ai.allocationSize = req.size;
        ai.memoryTypeIndex =
            ctx.findMemoryType(req.memoryTypeBits, 0, VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT);
        step = "vkAllocateMemory for '" + desc.name + "'";
        check(vkAllocateMemory(mDevice, &ai, nullptr, &mMemory), step.c_str());
        check(vkBindImageMemory(mDevice, mImage, mMemory, 0), "vkBindImageMemory");
        VkImageViewCreateInfo vi{VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO};
        vi.image = mImage;
        vi.viewType = VK_IMAGE_VIEW_TYPE_3D;
        vi.format = desc.format;
        vi.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
        check(vkCreateImageView(mDevice, &vi, nullptr, &mView), "vkCreateImageView");
        VkSamplerCreateInfo si{VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO};
        si.magFilter = si.minFilter = desc.filter;
        si.mipmapMode = VK_SAMPLER_MIPMAP_MODE_NEAREST;
        si.addressModeU = si.addressModeV = si.addressModeW = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE;
        si.unnormalizedCoordinates = VK_FALSE;
        check(vkCreateSampler(mDevice, &si, nullptr, &mSampler), "vkCreateSampler");
    } catch (...) {
        destroy();
        throw;
    }
}

Image3D& Image3D::operator=(Image3D&& o) noexcept {
    if (this != &o) {
        destroy();
        mDevice = o.mDevice;
        mImage = std::exchange(o.mImage, VK_NULL_HANDLE);
        mMemory = std::exchange(o.mMemory, VK_NULL_HANDLE);
        mView = std::exchange(o.mView, VK_NULL_HANDLE);
        mSampler = std::exchange(o.mSampler, VK_NULL_HANDLE);
        mDesc = o.mDesc;
    }
    return *this;
}

Image3D::~Image3D() { destroy(); }

void Image3D::destroy() {
    if (mSampler) vkDestroySampler(mDevice, mSampler, nullptr);
    if (mView) vkDestroyImageView(mDevice, mView, nullptr);
    if (mImage) vkDestroyImage(mDevice, mImage, nullptr);
    if (mMemory) vkFreeMemory(mDevice, mMemory, nullptr);
    mSampler = VK_NULL_HANDLE;
    mView = VK_NULL_HANDLE;
    mImage = VK_NULL_HANDLE;
    mMemory = VK_NULL_HANDLE;
}

}  // namespace brickray::vk
