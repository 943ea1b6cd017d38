#pragma once
/// Buffers: move-only owners created from a description.
#include <vulkan/vulkan.h>

#include <cstdint>
#include <string>

#include "vk/context.h"

namespace brickray::vk {

enum class MemoryUse {
    DeviceOnly,  ///< fastest for the GPU; not mappable (on UMA devices it may still be)
    Upload,      ///< host-visible, written by the CPU (staging, uniforms)
    Readback,    ///< host-visible and cached, read by the CPU (requests, results)
};

struct BufferDesc {
    uint64_t size = 0;
    VkBufferUsageFlags usage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT;
    MemoryUse memory = MemoryUse::DeviceOnly;
    std::string name;  ///< for messages and debug labels
    /// Not VK_FORMAT_UNDEFINED: the buffer is also a uniform texel buffer of this format, and
    /// owns a view of all of it (texelView()).
    VkFormat texelFormat = VK_FORMAT_UNDEFINED;
    /// With texelFormat: the view is also a storage texel buffer (written by shaders; it takes
    /// no storage-buffer binding, of which a stage has few).
    bool storageTexels = false;
};

class Buffer {
  public:
    Buffer() = default;
    Buffer(const Context& ctx, const BufferDesc& desc);
    ~Buffer();
    Buffer(Buffer&& o) noexcept { *this = std::move(o); }
    Buffer& operator=(Buffer&& o) noexcept;
    Buffer(const Buffer&) = delete;
    Buffer& operator=(const Buffer&) = delete;

    VkBuffer handle() const { return mBuffer; }
    /// The texel-buffer view (BufferDesc::texelFormat), else VK_NULL_HANDLE.
    VkBufferView texelView() const { return mView; }
    uint64_t size() const { return mSize; }
    /// Host pointer for Upload/Readback buffers (persistently mapped), else nullptr.
    void* mapped() const { return mMapped; }
    template <typename T>
    T* as() const {
        return static_cast<T*>(mMapped);
    }
    /// Makes host writes visible to the device / device writes visible to the host (no-ops on
    /// coherent memory).
    void flush() const;
    void invalidate() const;

  private:
    void destroy();
    VkDevice mDevice = VK_NULL_HANDLE;
    VkBuffer mBuffer = VK_NULL_HANDLE;
    VkDeviceMemory mMemory = VK_NULL_HANDLE;
    VkBufferView mView = VK_NULL_HANDLE;
    uint64_t mSize = 0;
    void* mMapped = nullptr;
    bool mCoherent = true;
};

}  // namespace brickray::vk
