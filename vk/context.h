#pragma once
/// The Vulkan instance, the chosen physical device, one compute queue and the logical device.
/// Headless unless instance extensions for a surface are asked for (the viewer). The only owner of
/// VkInstance/VkDevice; everything else in vk/ borrows it. Move-only.
#include <vulkan/vulkan.h>

#include <memory>
#include <string>
#include <vector>

namespace brickray::vk {

struct ContextDesc {
    bool validation = false;  ///< enable VK_LAYER_KHRONOS_validation when installed
    int deviceIndex = -1;     ///< -1: first discrete, then integrated, then any (BRICKRAY_DEVICE)
    /// >= 0 (a rank of a distributed render) with deviceIndex -1: the (rank mod count)-th of
    /// the devices of the best kind, so ranks on one node spread over its GPUs.
    int deviceRank = -1;
    /// For a window (the viewer): instance extensions the windowing system needs (surface
    /// ones); the device then also enables VK_KHR_swapchain.
    std::vector<const char*> instanceExtensions;
    /// Keep compiled pipelines on disk between runs (VkPipelineCache in
    /// $XDG_CACHE_HOME/brickray or ~/.cache/brickray, one file per device and driver);
    /// BRICKRAY_PIPELINE_CACHE=0 turns it off.
    bool pipelineCache = true;
};

class Context {
  public:
    /// Creates instance and device; throws VulkanError naming the step, or Error when there is
    /// no Vulkan device at all (see noDeviceReason()).
    explicit Context(const ContextDesc& desc = {});
    ~Context();
    Context(const Context&) = delete;
    Context& operator=(const Context&) = delete;

    VkInstance instance() const { return mInstance; }
    VkPhysicalDevice physicalDevice() const { return mPhysical; }
    VkDevice device() const { return mDevice; }
    VkQueue queue() const { return mQueue; }
    uint32_t queueFamily() const { return mQueueFamily; }
    const VkPhysicalDeviceProperties& properties() const { return mProps; }
    /// Arrays of buffers and textures may be indexed by a dynamically uniform index (fusion).
    bool arrayIndexing() const { return mArrayIndexing; }
    /// The queue also takes graphics work (vk::PeelRaster: meshes).
    bool graphics() const { return mGraphics; }
    const VkPhysicalDeviceMemoryProperties& memoryProperties() const { return mMemProps; }
    std::string deviceName() const { return mProps.deviceName; }
    /// Memory type index with all of `required` (and preferably `preferred`) flags.
    uint32_t findMemoryType(uint32_t typeBits, VkMemoryPropertyFlags required,
                            VkMemoryPropertyFlags preferred = 0) const;
    /// True when a Vulkan device exists (cheap probe used by tests to skip).
    static bool available(std::string* reason = nullptr);
    /// The pipeline cache pipelines are created through (VK_NULL_HANDLE: none).
    VkPipelineCache pipelineCache() const { return mPipelineCache; }

  private:
    void openPipelineCache();
    void savePipelineCache();
    VkInstance mInstance = VK_NULL_HANDLE;
    VkPhysicalDevice mPhysical = VK_NULL_HANDLE;
    VkDevice mDevice = VK_NULL_HANDLE;
    VkQueue mQueue = VK_NULL_HANDLE;
    VkPipelineCache mPipelineCache = VK_NULL_HANDLE;
    std::string mPipelineCachePath;  ///< where the cache is loaded from and saved to
    uint32_t mQueueFamily = 0;
    bool mArrayIndexing = false;
    bool mGraphics = false;
    VkPhysicalDeviceProperties mProps{};
    VkPhysicalDeviceMemoryProperties mMemProps{};
};

}  // namespace brickray::vk
