#pragma once
/// 3D images (the brick atlas) with a view and a sampler. Move-only.
#include <vulkan/vulkan.h>

#include <string>

#include "vk/context.h"

namespace brickray::vk {

struct Image3DDesc {
    uint32_t width = 1, height = 1, depth = 1;
    VkFormat format = VK_FORMAT_R8_UNORM;
    VkImageUsageFlags usage = VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT;
    VkFilter filter = VK_FILTER_LINEAR;
    std::string name;
};

class Image3D {
  public:
    Image3D() = default;
    Image3D(const Context& ctx, const Image3DDesc& desc);
    ~Image3D();
    Image3D(Image3D&& o) noexcept { *this = std::move(o); }
    Image3D& operator=(Image3D&& o) noexcept;
    Image3D(const Image3D&) = delete;
    Image3D& operator=(const Image3D&) = delete;

    VkImage handle() const { return mImage; }
    VkImageView view() const { return mView; }
    VkSampler sampler() const { return mSampler; }
    const Image3DDesc& desc() const { return mDesc; }

  private:
    void destroy();
    VkDevice mDevice = VK_NULL_HANDLE;
    VkImage mImage = VK_NULL_HANDLE;
    VkDeviceMemory mMemory = VK_NULL_HANDLE;
    VkImageView mView = VK_NULL_HANDLE;
    VkSampler mSampler = VK_NULL_HANDLE;
    Image3DDesc mDesc;
};

}  // namespace brickray::vk
