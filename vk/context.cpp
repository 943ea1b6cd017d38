#include "vk/context.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <vector>

#include "vk/vk_error.h"

namespace brickray::vk {

const char* resultName(VkResult r) {
    switch (r) {
        case VK_SUCCESS:
            return "VK_SUCCESS";
        case VK_NOT_READY:
            return "VK_NOT_READY";
        case VK_TIMEOUT:
            return "VK_TIMEOUT";
        case VK_ERROR_OUT_OF_HOST_MEMORY:
            return "VK_ERROR_OUT_OF_HOST_MEMORY";
        case VK_ERROR_OUT_OF_DEVICE_MEMORY:
            return "VK_ERROR_OUT_OF_DEVICE_MEMORY";
        case VK_ERROR_INITIALIZATION_FAILED:
            return "VK_ERROR_INITIALIZATION_FAILED";
        case VK_ERROR_DEVICE_LOST:
            return "VK_ERROR_DEVICE_LOST";
        case VK_ERROR_LAYER_NOT_PRESENT:
            return "VK_ERROR_LAYER_NOT_PRESENT";
        case VK_ERROR_EXTENSION_NOT_PRESENT:
            return "VK_ERROR_EXTENSION_NOT_PRESENT";
        case VK_ERROR_FEATURE_NOT_PRESENT:
            return "VK_ERROR_FEATURE_NOT_PRESENT";
        case VK_ERROR_INCOMPATIBLE_DRIVER:
            return "VK_ERROR_INCOMPATIBLE_DRIVER";
        case VK_ERROR_FORMAT_NOT_SUPPORTED:
            return "VK_ERROR_FORMAT_NOT_SUPPORTED";
        default:
            return "VkResult";
    }
}

VulkanError::VulkanError(const std::string& step, VkResult r)
    : Error(fmt::format("Vulkan: {} failed: {} ({})", step, resultName(r), int(r))), mResult(r) {}

namespace {
VkInstance createInstance(bool validation, const std::vector<const char*>& extensions = {}) {
    VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
    app.pApplicationName = "brickray";
    app.apiVersion = VK_API_VERSION_1_2;
    std::vector<const char*> layers;
    if (validation) {
        uint32_t n = 0;
        vkEnumerateInstanceLayerProperties(&n, nullptr);
        std::vector<VkLayerProperties> props(n);
        vkEnumerateInstanceLayerProperties(&n, props.data());
        for (const auto& p : props)
            if (std::strcmp(p.layerName, "VK_LAYER_KHRONOS_validation") == 0)
                layers.push_back("VK_LAYER_KHRONOS_validation");
    }
    VkInstanceCreateInfo ci{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
    ci.pApplicationInfo = &app;
    ci.enabledLayerCount = uint32_t(layers.size());
    ci.ppEnabledLayerNames = layers.data();
    ci.enabledExtensionCount = uint32_t(extensions.size());
    ci.ppEnabledExtensionNames = extensions.data();
    VkInstance inst = VK_NULL_HANDLE;
    check(vkCreateInstance(&ci, nullptr, &inst), "vkCreateInstance");
    return inst;
}
}  // namespace

bool Context::available(std::string* reason) {
    VkInstance inst = VK_NULL_HANDLE;
    try {
        inst = createInstance(false);
    } catch (const Error& e) {
        if (reason) *reason = e.what();
        return false;
    }
    uint32_t n = 0;
    vkEnumeratePhysicalDevices(inst, &n, nullptr);
    vkDestroyInstance(inst, nullptr);
    if (n == 0 && reason) *reason = "no Vulkan physical device";
    return n > 0;
}

Context::Context(const ContextDesc& desc) {
    bool validation = desc.validation;
    if (const char* v = std::getenv("BRICKRAY_VALIDATION")) validation = std::atoi(v) != 0;
    mInstance = createInstance(validation, desc.instanceExtensions);
    try {
        uint32_t n = 0;
        check(vkEnumeratePhysicalDevices(mInstance, &n, nullptr), "vkEnumeratePhysicalDevices");
        if (n == 0)
            throw Error("Vulkan: no physical device (install mesa-vulkan-drivers for lavapipe)");
        std::vector<VkPhysicalDevice> devs(n);
        vkEnumeratePhysicalDevices(mInstance, &n, devs.data());
        int index = desc.deviceIndex;
        if (const char* d = std::getenv("BRICKRAY_DEVICE")) index = std::atoi(d);
        if (index >= int(n)) throw Error(fmt::format("Vulkan: device index {} of {}", index, n));
        if (index < 0) {
            int best = -1, bestRank = -1;
            std::vector<int> kind(n);
            for (uint32_t i = 0; i < n; ++i) {
                VkPhysicalDeviceProperties p;
                vkGetPhysicalDeviceProperties(devs[i], &p);
                int rank = p.deviceType == VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU     ? 3
                           : p.deviceType == VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU ? 2
                           : p.deviceType == VK_PHYSICAL_DEVICE_TYPE_CPU            ? 1
                                                                                    : 0;
                kind[i] = rank;
                if (rank > bestRank) best = int(i), bestRank = rank;
            }
            index = best;
            if (desc.deviceRank >= 0) {
                std::vector<int> same;
                for (uint32_t i = 0; i < n; ++i)
                    if (kind[i] == bestRank) same.push_back(int(i));
                index = same[size_t(desc.deviceRank) % same.size()];
            }
        }
        mPhysical = devs[size_t(index)];
        vkGetPhysicalDeviceProperties(mPhysical, &mProps);
        vkGetPhysicalDeviceMemoryProperties(mPhysical, &mMemProps);
        uint32_t qn = 0;
        vkGetPhysicalDeviceQueueFamilyProperties(mPhysical, &qn, nullptr);
        std::vector<VkQueueFamilyProperties> qf(qn);
        vkGetPhysicalDeviceQueueFamilyProperties(mPhysical, &qn, qf.data());
        // A family with graphics and compute when there is one (meshes are rasterised; every
        // device with graphics has such a family), else any compute family.
        bool found = false;
        const VkQueueFlags both = VK_QUEUE_COMPUTE_BIT | VK_QUEUE_GRAPHICS_BIT;
        for (uint32_t i = 0; i < qn && !found; ++i)
            if ((qf[i].queueFlags & both) == both) mQueueFamily = i, found = mGraphics = true;
        for (uint32_t i = 0; i < qn && !found; ++i)
            if (qf[i].queueFlags & VK_QUEUE_COMPUTE_BIT) mQueueFamily = i, found = true;
        if (!found)
            throw Error(fmt::format("Vulkan: '{}' has no compute queue", mProps.deviceName));
        float prio = 1.0f;
        VkDeviceQueueCreateInfo qci{VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO};
        qci.queueFamilyIndex = mQueueFamily;
        qci.queueCount = 1;
        qci.pQueuePriorities = &prio;
        // Fusion indexes arrays of buffers and textures by volume (a dynamically uniform
        // index); every Vulkan 1.2 implementation we target has both features.
        VkPhysicalDeviceFeatures have{}, want{};
        vkGetPhysicalDeviceFeatures(mPhysical, &have);
        want.shaderStorageBufferArrayDynamicIndexing = have.shaderStorageBufferArrayDynamicIndexing;
        want.shaderSampledImageArrayDynamicIndexing = have.shaderSampledImageArrayDynamicIndexing;
        mArrayIndexing = have.shaderStorageBufferArrayDynamicIndexing &&
                         have.shaderSampledImageArrayDynamicIndexing;
        VkDeviceCreateInfo dci{VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO};
        dci.queueCreateInfoCount = 1;
        dci.pQueueCreateInfos = &qci;
        dci.pEnabledFeatures = &want;
        const char* swapchain = VK_KHR_SWAPCHAIN_EXTENSION_NAME;
        if (!desc.instanceExtensions.empty()) {
            dci.enabledExtensionCount = 1;
            dci.ppEnabledExtensionNames = &swapchain;
        }
        check(vkCreateDevice(mPhysical, &dci, nullptr, &mDevice), "vkCreateDevice");
        vkGetDeviceQueue(mDevice, mQueueFamily, 0, &mQueue);
        const char* off = std::getenv("BRICKRAY_PIPELINE_CACHE");
        if (desc.pipelineCache && !(off && std::strcmp(off, "0") == 0)) openPipelineCache();
    } catch (...) {
        vkDestroyInstance(mInstance, nullptr);
        throw;
    }
}

void Context::openPipelineCache() {
    // One file per device and driver version (the driver also checks the header's UUID and
    // ignores data that is not its own).
    namespace fs = std::filesystem;
    const char* xdg = std::getenv("XDG_CACHE_HOME");
    const char* home = std::getenv("HOME");
    fs::path dir = xdg && *xdg     ? fs::path(xdg)
                   : home && *home ? fs::path(home) / ".cache"
                                   : fs::path();
    if (dir.empty()) return;
    dir /= "brickray";
    char name[96];
    std::snprintf(name, sizeof name, "pipelines-%04x-%04x-%08x.bin", mProps.vendorID,
                  mProps.deviceID, mProps.driverVersion);
    mPipelineCachePath = (dir / name).string();
    std::vector<char> data;
    if (std::ifstream in{mPipelineCachePath, std::ios::binary})
        data.assign(std::istreambuf_iterator<char>(in), {});
    VkPipelineCacheCreateInfo ci{VK_STRUCTURE_TYPE_PIPELINE_CACHE_CREATE_INFO};
    ci.initialDataSize = data.size();
    ci.pInitialData = data.empty() ? nullptr : data.data();
    if (vkCreatePipelineCache(mDevice, &ci, nullptr, &mPipelineCache) != VK_SUCCESS) {
        ci.initialDataSize = 0;  // unusable data: start empty
        ci.pInitialData = nullptr;
        if (vkCreatePipelineCache(mDevice, &ci, nullptr, &mPipelineCache) != VK_SUCCESS)
            mPipelineCache = VK_NULL_HANDLE;
    }
}

void Context::savePipelineCache() {
    // Best effort: a cache that cannot be written costs the next run its compile time only.
    if (!mPipelineCache || mPipelineCachePath.empty()) return;
    size_t size = 0;
    if (vkGetPipelineCacheData(mDevice, mPipelineCache, &size, nullptr) != VK_SUCCESS || !size)
        return;
    std::vector<char> data(size);
    if (vkGetPipelineCacheData(mDevice, mPipelineCache, &size, data.data()) != VK_SUCCESS) return;
    std::error_code ec;
    std::filesystem::create_directories(std::filesystem::path(mPipelineCachePath).parent_path(),
                                        ec);
    const std::string tmp = mPipelineCachePath + ".tmp-" + std::to_string(::getpid());
    {
        std::ofstream out(tmp, std::ios::binary);
        out.write(data.data(), std::streamsize(size));
        if (!out) {
            std::remove(tmp.c_str());
            return;
        }
    }
    if (std::rename(tmp.c_str(), mPipelineCachePath.c_str()) != 0) std::remove(tmp.c_str());
}

Context::~Context() {
    if (mDevice) {
        vkDeviceWaitIdle(mDevice);  // teardown only
        savePipelineCache();
        if (mPipelineCache) vkDestroyPipelineCache(mDevice, mPipelineCache, nullptr);
        vkDestroyDevice(mDevice, nullptr);
    }
    if (mInstance) vkDestroyInstance(mInstance, nullptr);
}

uint32_t Context::findMemoryType(uint32_t typeBits, VkMemoryPropertyFlags required,
                                 VkMemoryPropertyFlags preferred) const {
    int fallback = -1;
    for (uint32_t i = 0; i < mMemProps.memoryTypeCount; ++i) {
        if (!(typeBits & (1u << i))) continue;
        VkMemoryPropertyFlags f = mMemProps.memoryTypes[i].propertyFlags;
        if ((f & required) != required) continue;
        if ((f & preferred) == preferred) return i;
        if (fallback < 0) fallback = int(i);
    }
    if (fallback < 0) throw VulkanError("find memory type", VK_ERROR_OUT_OF_DEVICE_MEMORY);
    return uint32_t(fallback);
}

}  // namespace brickray::vk
