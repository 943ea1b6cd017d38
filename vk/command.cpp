#include "vk/command.h"

#include "vk/vk_error.h"

namespace brickray::vk {

Commands::Commands(const Context& ctx, uint32_t maxTimestamps)
    : mCtx(ctx), mMaxStamps(maxTimestamps) {
    VkDevice dev = ctx.device();
    try {
        VkCommandPoolCreateInfo pi{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
        pi.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
        pi.queueFamilyIndex = ctx.queueFamily();
        check(vkCreateCommandPool(dev, &pi, nullptr, &mPool), "vkCreateCommandPool");
        VkCommandBufferAllocateInfo ai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
        ai.commandPool = mPool;
        ai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
        ai.commandBufferCount = 1;
        check(vkAllocateCommandBuffers(dev, &ai, &mCmd), "vkAllocateCommandBuffers");
        VkFenceCreateInfo fi{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
        check(vkCreateFence(dev, &fi, nullptr, &mFence), "vkCreateFence");
        VkQueryPoolCreateInfo qi{VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO};
        qi.queryType = VK_QUERY_TYPE_TIMESTAMP;
        qi.queryCount = maxTimestamps;
        check(vkCreateQueryPool(dev, &qi, nullptr, &mQueries), "vkCreateQueryPool");
    } catch (...) {
        release();  // (not ~Commands: the members' destructors run as the exception leaves)
        throw;
    }
}

Commands::~Commands() {
    // A submission still running reads the command buffer: let it finish first.
    if (mSubmitted && mFence) vkWaitForFences(mCtx.device(), 1, &mFence, VK_TRUE, UINT64_MAX);
    release();
}

void Commands::release() {
    VkDevice dev = mCtx.device();
    if (mQueries) vkDestroyQueryPool(dev, mQueries, nullptr);
    if (mFence) vkDestroyFence(dev, mFence, nullptr);
    if (mPool) vkDestroyCommandPool(dev, mPool, nullptr);
    mQueries = VK_NULL_HANDLE;
    mFence = VK_NULL_HANDLE;
    mPool = VK_NULL_HANDLE;
}

void Commands::begin() {
    if (mSubmitted) throw Error("vkResetCommandBuffer: the last submission was not waited for");
    check(vkResetCommandBuffer(mCmd, 0), "vkResetCommandBuffer");
    VkCommandBufferBeginInfo bi{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
    bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
    check(vkBeginCommandBuffer(mCmd, &bi), "vkBeginCommandBuffer");
    vkCmdResetQueryPool(mCmd, mQueries, 0, mMaxStamps);
    mStampNames.clear();
    stamp("begin");
}

void Commands::stamp(const std::string& name) {
    if (mStampNames.size() >= mMaxStamps) return;
    vkCmdWriteTimestamp(mCmd, VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT, mQueries,
                        uint32_t(mStampNames.size()));
    mStampNames.push_back(name);
}

void Commands::dispatch(const ComputePipeline& p, uint32_t x, uint32_t y, uint32_t z,
                        const void* push, uint32_t pushBytes) {
    vkCmdBindPipeline(mCmd, VK_PIPELINE_BIND_POINT_COMPUTE, p.handle());
    VkDescriptorSet set = p.set();
    vkCmdBindDescriptorSets(mCmd, VK_PIPELINE_BIND_POINT_COMPUTE, p.layout(), 0, 1, &set, 0,
                            nullptr);
    if (push && pushBytes)
        vkCmdPushConstants(mCmd, p.layout(), VK_SHADER_STAGE_COMPUTE_BIT, 0, pushBytes, push);
    vkCmdDispatch(mCmd, x, y, z);
    stamp(p.name());
}

void Commands::fillBuffer(const Buffer& b, uint32_t value, const char* name, uint64_t offset,
                          uint64_t size) {
    vkCmdFillBuffer(mCmd, b.handle(), offset, size ? size : VK_WHOLE_SIZE, value);
    stamp(name);
}

void Commands::copyBuffer(const Buffer& src, const Buffer& dst, uint64_t bytes, const char* name) {
    VkBufferCopy c{0, 0, bytes};
    vkCmdCopyBuffer(mCmd, src.handle(), dst.handle(), 1, &c);
    stamp(name);
}

void Commands::copyBufferToImage(const Buffer& src, uint64_t srcOffset, const Image3D& image,
                                 int32_t x, int32_t y, int32_t z, uint32_t w, uint32_t h,
                                 uint32_t d) {
    VkBufferImageCopy c{};
    c.bufferOffset = srcOffset;
    c.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
    c.imageOffset = {x, y, z};
    c.imageExtent = {w, h, d};
    vkCmdCopyBufferToImage(mCmd, src.handle(), image.handle(), VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                           1, &c);
}

static void transition(VkCommandBuffer cmd, VkImage image, VkImageLayout from, VkImageLayout to) {
    VkImageMemoryBarrier b{VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER};
    b.srcAccessMask = VK_ACCESS_MEMORY_WRITE_BIT | VK_ACCESS_MEMORY_READ_BIT;
    b.dstAccessMask = VK_ACCESS_MEMORY_WRITE_BIT | VK_ACCESS_MEMORY_READ_BIT;
    b.oldLayout = from;
    b.newLayout = to;
    b.srcQueueFamilyIndex = b.dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
    b.image = image;
    b.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
    vkCmdPipelineBarrier(cmd, VK_PIPELINE_STAGE_ALL_COMMANDS_BIT,
                         VK_PIPELINE_STAGE_ALL_COMMANDS_BIT, 0, 0, nullptr, 0, nullptr, 1, &b);
}

void Commands::imageToShaderRead(const Image3D& image, bool fromUndefined) {
    transition(mCmd, image.handle(),
               fromUndefined ? VK_IMAGE_LAYOUT_UNDEFINED : VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
               VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL);
}

void Commands::imageToTransferDst(const Image3D& image) {
    transition(mCmd, image.handle(), VK_IMAGE_LAYOUT_SHADER_READ_ONLY_OPTIMAL,
               VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL);
}

void Commands::barrier() {
    VkMemoryBarrier b{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
    b.srcAccessMask = VK_ACCESS_MEMORY_WRITE_BIT | VK_ACCESS_MEMORY_READ_BIT;
    b.dstAccessMask =
        VK_ACCESS_MEMORY_WRITE_BIT | VK_ACCESS_MEMORY_READ_BIT | VK_ACCESS_HOST_READ_BIT;
    vkCmdPipelineBarrier(mCmd, VK_PIPELINE_STAGE_ALL_COMMANDS_BIT,
                         VK_PIPELINE_STAGE_ALL_COMMANDS_BIT | VK_PIPELINE_STAGE_HOST_BIT, 0, 1, &b,
                         0, nullptr, 0, nullptr);
}

std::vector<std::pair<std::string, double>> Commands::submitAndWait() {
    submit();
    return wait();
}

void Commands::submit() {
    if (mSubmitted) throw Error("vkQueueSubmit: the last submission was not waited for");
    check(vkEndCommandBuffer(mCmd), "vkEndCommandBuffer");
    VkSubmitInfo si{VK_STRUCTURE_TYPE_SUBMIT_INFO};
    si.commandBufferCount = 1;
    si.pCommandBuffers = &mCmd;
    check(vkResetFences(mCtx.device(), 1, &mFence), "vkResetFences");
    check(vkQueueSubmit(mCtx.queue(), 1, &si, mFence), "vkQueueSubmit");
    mSubmitted = true;
}

std::vector<std::pair<std::string, double>> Commands::wait() {
    if (!mSubmitted) return {};
    mSubmitted = false;
    check(vkWaitForFences(mCtx.device(), 1, &mFence, VK_TRUE, UINT64_MAX), "vkWaitForFences");
    std::vector<uint64_t> ts(mStampNames.size());
    std::vector<std::pair<std::string, double>> out;
    if (ts.size() > 1 &&
        vkGetQueryPoolResults(mCtx.device(), mQueries, 0, uint32_t(ts.size()), ts.size() * 8,
                              ts.data(), 8,
                              VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WAIT_BIT) == VK_SUCCESS) {
        double period = mCtx.properties().limits.timestampPeriod * 1e-6;
        for (size_t i = 1; i < ts.size(); ++i)
            out.emplace_back(mStampNames[i], double(ts[i] - ts[i - 1]) * period);
    }
    return out;
}

}  // namespace brickray::vk
