#include "vk/buffer.h"

#include <fmt/format.h>

#include <utility>

#include "vk/vk_error.h"

namespace brickray::vk {

namespace {
uint64_t texelBytes(VkFormat f) {
    switch (f) {
        case VK_FORMAT_R32_SFLOAT:
        case VK_FORMAT_R32_UINT:
            return 4;
        case VK_FORMAT_R32G32_SFLOAT:
            return 8;
        case VK_FORMAT_R32G32B32A32_SFLOAT:
        case VK_FORMAT_R32G32B32A32_UINT:
            return 16;
        default:
            throw Error("texel buffers of VkFormat " + std::to_string(int(f)) +
                        " are not supported here");
    }
}
}  // namespace

Buffer::Buffer(const Context& ctx, const BufferDesc& desc)
    : mDevice(ctx.device()), mSize(desc.size) {
    VkBufferCreateInfo bi{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
    bi.size = std::max<uint64_t>(desc.size, 4);
    bi.usage = desc.usage;
    if (desc.texelFormat != VK_FORMAT_UNDEFINED) {
        VkFormatProperties fp;
        vkGetPhysicalDeviceFormatProperties(ctx.physicalDevice(), desc.texelFormat, &fp);
        if (!(fp.bufferFeatures & VK_FORMAT_FEATURE_UNIFORM_TEXEL_BUFFER_BIT))
            throw Error(fmt::format("'{}': the device cannot read VkFormat {} as a texel buffer",
                                    desc.name, int(desc.texelFormat)));
        const uint64_t texels = bi.size / texelBytes(desc.texelFormat);
        if (texels > ctx.properties().limits.maxTexelBufferElements)
            throw Error(fmt::format("'{}': {} texels exceed the device's texel buffer limit {}",
                                    desc.name, texels,
                                    ctx.properties().limits.maxTexelBufferElements));
        bi.usage |= VK_BUFFER_USAGE_UNIFORM_TEXEL_BUFFER_BIT;
        if (desc.storageTexels) {
            if (!(fp.bufferFeatures & VK_FORMAT_FEATURE_STORAGE_TEXEL_BUFFER_BIT))
                throw Error(
                    fmt::format("'{}': the device cannot write VkFormat {} as a texel buffer",
                                desc.name, int(desc.texelFormat)));
            bi.usage |= VK_BUFFER_USAGE_STORAGE_TEXEL_BUFFER_BIT;
        }
    }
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
        if (desc.texelFormat != VK_FORMAT_UNDEFINED) {
            VkBufferViewCreateInfo vi{VK_STRUCTURE_TYPE_BUFFER_VIEW_CREATE_INFO};
            vi.buffer = mBuffer;
            vi.format = desc.texelFormat;
            vi.range = VK_WHOLE_SIZE;
            step = "vkCreateBufferView for '" + desc.name + "'";
            check(vkCreateBufferView(mDevice, &vi, nullptr, &mView), step.c_str());
        }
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
        mView = std::exchange(o.mView, VK_NULL_HANDLE);
        mSize = o.mSize;
        mMapped = std::exchange(o.mMapped, nullptr);
        mCoherent = o.mCoherent;
    }
    return *this;
}

Buffer::~Buffer() { destroy(); }

void Buffer::destroy() {
    if (mView) vkDestroyBufferView(mDevice, mView, nullptr);
    if (mBuffer) vkDestroyBuffer(mDevice, mBuffer, nullptr);
    if (mMemory) vkFreeMemory(mDevice, mMemory, nullptr);
    mBuffer = VK_NULL_HANDLE;
    mMemory = VK_NULL_HANDLE;
    mView = VK_NULL_HANDLE;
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
