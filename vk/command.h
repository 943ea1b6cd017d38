#pragma once
/// Recording and submitting work: one command buffer, a fence and named timestamps. Every
/// dispatch and transfer has a name, reported with its GPU time.
#include <vulkan/vulkan.h>

#include <string>
#include <utility>
#include <vector>

#include "vk/buffer.h"
#include "vk/image.h"
#include "vk/pipeline.h"

namespace brickray::vk {

class Commands {
  public:
    explicit Commands(const Context& ctx, uint32_t maxTimestamps = 64);
    ~Commands();
    Commands(const Commands&) = delete;
    Commands& operator=(const Commands&) = delete;

    void begin();
    void dispatch(const ComputePipeline& p, uint32_t x, uint32_t y, uint32_t z,
                  const void* push = nullptr, uint32_t pushBytes = 0);
    /// Fills bytes [offset, offset + size) of b (size 0: to the end) with the 32-bit value.
    void fillBuffer(const Buffer& b, uint32_t value, const char* name, uint64_t offset = 0,
                    uint64_t size = 0);
    void copyBuffer(const Buffer& src, const Buffer& dst, uint64_t bytes, const char* name);
    /// Copies a tightly packed (w, h, d) block from src at srcOffset into image at (x, y, z).
    void copyBufferToImage(const Buffer& src, uint64_t srcOffset, const Image3D& image, int32_t x,
                           int32_t y, int32_t z, uint32_t w, uint32_t h, uint32_t d);
    void imageToShaderRead(const Image3D& image, bool fromUndefined);
    void imageToTransferDst(const Image3D& image);
    /// Full memory barrier between all previous and all later commands (compute, transfer,
    /// host): simple and correct; the frame has few phases.
    void barrier();
    /// The command buffer being recorded (vk/ code that records its own commands: raster.cpp),
    /// and a named timestamp after what it recorded.
    VkCommandBuffer handle() const { return mCmd; }
    void mark(const std::string& name) { stamp(name); }
    /// Ends, submits and waits for completion; returns per-name GPU milliseconds.
    std::vector<std::pair<std::string, double>> submitAndWait();
    /// Ends and submits without waiting (the CPU goes on while the device works); wait()
    /// then waits for it and returns what submitAndWait would have. begin() must not be
    /// called in between.
    void submit();
    std::vector<std::pair<std::string, double>> wait();

  private:
    void release();  ///< destroys the Vulkan handles made so far
    void stamp(const std::string& name);
    const Context& mCtx;
    VkCommandPool mPool = VK_NULL_HANDLE;
    VkCommandBuffer mCmd = VK_NULL_HANDLE;
    VkFence mFence = VK_NULL_HANDLE;
    VkQueryPool mQueries = VK_NULL_HANDLE;
    uint32_t mMaxStamps;
    std::vector<std::string> mStampNames;
    bool mSubmitted = false;
};

}  // namespace brickray::vk
