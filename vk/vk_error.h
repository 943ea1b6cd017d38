#pragma once
/// Errors from the Vulkan layer: which step failed and the VkResult.
#include <vulkan/vulkan.h>

#include <string>

#include "core/error.h"

namespace brickray::vk {

class VulkanError : public Error {
  public:
    VulkanError(const std::string& step, VkResult r);
    VkResult result() const { return mResult; }

  private:
    VkResult mResult;
};

const char* resultName(VkResult r);

/// Throws VulkanError naming `step` unless r is VK_SUCCESS.
inline void check(VkResult r, const char* step) {
    if (r != VK_SUCCESS) throw VulkanError(step, r);
}

}  // namespace brickray::vk
