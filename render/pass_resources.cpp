#include "render/pass_resources.h"

#include <cstring>

#include "shaders/include/render_layout.h"

namespace brickray {

std::vector<uint32_t> allTiles(uint32_t n) {
    std::vector<uint32_t> all(n);
    for (uint32_t i = 0; i < n; ++i) all[i] = i;
    return all;
}

std::vector<uint32_t> tilesStamped(const uint32_t* stamps, uint32_t n, uint32_t frame) {
    std::vector<uint32_t> out;
    for (uint32_t i = 0; i < n; ++i)
        if (stamps[i] == frame) out.push_back(i);
    return out;
}

vk::ComputePipeline& PassResources::pipeline(
    const std::string& name, const std::function<vk::ComputePipelineDesc()>& make,
    const std::function<void(vk::ComputePipeline&)>& onCreate) {
    auto it = mPipelines.find(name);
    if (it != mPipelines.end()) return *it->second;
    auto p = std::make_unique<vk::ComputePipeline>(mCtx, make());
    if (onCreate) onCreate(*p);
    auto& ref = *p;
    mPipelines[name] = std::move(p);
    return ref;
}

void PassResources::uploadTables(const std::string& key,
                                 const std::vector<std::array<float, 4>>& entries) {
    const uint64_t bytes = std::max<uint64_t>(entries.size(), 1) * 16;
    if (mTables.size() < bytes)
        mTables = vk::Buffer(
            mCtx, vk::BufferDesc{bytes, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, vk::MemoryUse::Upload,
                                 "render tables", VK_FORMAT_R32G32B32A32_SFLOAT});
    if (!entries.empty()) std::memcpy(mTables.mapped(), entries.data(), entries.size() * 16);
    mTables.flush();
    mTablesKey = key;
}

const vk::Buffer& PassResources::output(uint64_t pixels) {
    if (pixels != mOutputPixels) {
        mOutput = vk::Buffer(mCtx, vk::BufferDesc{pixels * sizeof(gpu::RenderPixel),
                                                  VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
                                                  vk::MemoryUse::Readback, "render output"});
        mOutputPixels = pixels;
    }
    return mOutput;
}

bool PassResources::uploadFront(uint64_t pixels, bool use) {
    const bool upload = use && hasFront(pixels);
    const uint64_t bytes = upload ? pixels * 4 : 4;
    if (mFront.handle() == VK_NULL_HANDLE || mFront.size() < bytes)
        mFront = vk::Buffer(mCtx, vk::BufferDesc{bytes, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
                                                 vk::MemoryUse::Upload, "front opacity"});
    if (upload) {
        std::memcpy(mFront.mapped(), mFrontOpacity.data(), bytes);
        mFront.flush();
    }
    return upload;
}

}  // namespace brickray
