#include "render/vk/buffer.h"

#include <utility>

#include "render/vk/vk_error.h"

namespace brickray::vk {

Buffer::Buffer(const Context& ctx, const BufferDesc& desc)
    : mDevice(ctx.device()), mSize(desc.size) {
    VkBufferCreateInfo bi{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
    bi.size = std::max<uint64_t>(desc.size, 4);
    bi.usage = desc.usage;
    bi.sharingMode = VK_SHARING_MODE_EXCLUSIVE;
    std::string step = "vkCreateBuffer '" + desc.name + "'";
    check(vkCreateBuffer(mDevice, &bi, nullptr, &mBuffer), step.c_str());
    try {
        VkMemoryRequirements req;
        vkGetBufferMemoryRequirements(mDevice, mBuffer, &req);
        VkMemoryPropertyFlags required = 0, preferred = 0;
        switch (desc.memory) {
            case MemoryUse::DeviceOnly:
                preferred = VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT;
                break;
            case MemoryUse::Upload:
                required = VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT;
                preferred = VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
                break;
            case MemoryUse::Readback:
                required = VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT;
                preferred =
                    VK_MEMORY_PROPERTY_HOST_CACHED_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
                break;
        }
        uint32_t type = ctx.findMemoryType(req.memoryTypeBits, required, preferred);
        mCoherent = ctx.memoryProperties().memoryTypes[type].propertyFlags &
                    VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
        VkMemoryAllocateInfo ai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
        ai.allocationSize = req.size;
        ai.memoryTypeIndex = type;
        step = "vkAllocateMemory for '" + desc.name + "'";
        check(vkAllocateMemory(mDevice, &ai, nullptr, &mMemory), step.c_str());
        check(vkBindBufferMemory(mDevice, mBuffer, mMemory, 0), "vkBindBufferMemory");
        if (required & VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT)
            check(vkMapMemory(mDevice, mMemory, 0, VK_WHOLE_SIZE, 0, &mMapped), "vkMapMemory");
    } catch (...) {
        destroy();
        throw;
    }
}

Buffer& Buffer::operator=(Buffer&& o) noexcept {
    if (this != &o) {
        destroy();
        mDevice = o.mDevice;
        mBuffer = std::exchange(o.mBuffer, VK_NULL_HANDLE);
        mMemory = std::exchange(o.mMemory, VK_NULL_HANDLE);
        mSize = o.mSize;
        mMapped = std::exchange(o.mMapped, nullptr);
        mCoherent = o.mCoherent;
    }
    return *this;
}

Buffer::~Buffer() { destroy(); }

void Buffer::destroy() {
    if (mBuffer) vkDestroyBuffer(mDevice, mBuffer, nullptr);
    if (mMemory) vkFreeMemory(mDevice, mMemory, nullptr);
    mBuffer = VK_NULL_HANDLE;
    mMemory = VK_NULL_HANDLE;
    mMapped = nullptr;
}

void Buffer::flush() const {
    if (mCoherent || !mMapped) return;
    VkMappedMemoryRange r{VK_STRUCTURE_TYPE_MAPPED_MEMORY_RANGE, nullptr, mMemory, 0,
                          VK_WHOLE_SIZE};
    vkFlushMappedMemoryRanges(mDevice, 1, &r);
}

void Buffer::invalidate() const {
    if (mCoherent || !mMapped) return;
    VkMappedMemoryRange r{VK_STRUCTURE_TYPE_MAPPED_MEMORY_RANGE, nullptr, mMemory, 0,
                          VK_WHOLE_SIZE};
    vkInvalidateMappedMemoryRanges(mDevice, 1, &r);
}

}  // namespace brickray::vk
