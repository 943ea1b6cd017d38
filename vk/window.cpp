#include "vk/window.h"

#define GLFW_INCLUDE_VULKAN
#include <GLFW/glfw3.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_vulkan.h>
#include <imgui.h>

#include <algorithm>
#include <cstring>

#include "vk/vk_error.h"

namespace brickray::vk {

namespace {

void checkUi(VkResult r) {
    if (r != VK_SUCCESS) throw VulkanError("ImGui Vulkan backend", r);
}

void imageBarrier(VkCommandBuffer cmd, VkImage image, VkImageLayout from, VkImageLayout to,
                  VkAccessFlags srcAccess, VkAccessFlags dstAccess, VkPipelineStageFlags srcStage,
                  VkPipelineStageFlags dstStage) {
    VkImageMemoryBarrier b{VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER};
    b.oldLayout = from;
    b.newLayout = to;
    b.srcAccessMask = srcAccess;
    b.dstAccessMask = dstAccess;
    b.srcQueueFamilyIndex = b.dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
    b.image = image;
    b.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
    vkCmdPipelineBarrier(cmd, srcStage, dstStage, 0, 0, nullptr, 0, nullptr, 1, &b);
}

}  // namespace

std::vector<const char*> Window::instanceExtensions() {
    if (!glfwInit()) {
        const char* why = nullptr;
        glfwGetError(&why);
        throw Error(
            fmt::format("window: cannot initialise GLFW ({}); is DISPLAY set (run under "
                        "xvfb-run for a virtual one)?",
                        why ? why : "no reason given"));
    }
    if (!glfwVulkanSupported()) throw Error("window: GLFW finds no Vulkan loader");
    uint32_t n = 0;
    const char** ext = glfwGetRequiredInstanceExtensions(&n);
    if (!ext) throw Error("window: no Vulkan surface extensions for this display");
    return std::vector<const char*>(ext, ext + n);
}

Window::Window(Context& ctx, const Desc& desc) : mCtx(ctx) {
    VkDevice dev = ctx.device();
    // (Not ~Window: the members' destructors run as the exception leaves the constructor.)
    auto cleanup = [&] { release(); };
    try {
        glfwWindowHint(GLFW_CLIENT_API, GLFW_NO_API);
        mWindow = glfwCreateWindow(int(desc.width), int(desc.height), desc.title.c_str(), nullptr,
                                   nullptr);
        if (!mWindow) throw Error("window: glfwCreateWindow failed");
        glfwSetWindowUserPointer(mWindow, this);
        glfwSetFramebufferSizeCallback(mWindow, [](GLFWwindow* w, int, int) {
            static_cast<Window*>(glfwGetWindowUserPointer(w))->mResized = true;
        });
        check(glfwCreateWindowSurface(ctx.instance(), mWindow, nullptr, &mSurface),
              "glfwCreateWindowSurface");
        VkBool32 present = VK_FALSE;
        vkGetPhysicalDeviceSurfaceSupportKHR(ctx.physicalDevice(), ctx.queueFamily(), mSurface,
                                             &present);
        uint32_t qn = 0;
        vkGetPhysicalDeviceQueueFamilyProperties(ctx.physicalDevice(), &qn, nullptr);
        std::vector<VkQueueFamilyProperties> qf(qn);
        vkGetPhysicalDeviceQueueFamilyProperties(ctx.physicalDevice(), &qn, qf.data());
        if (!present || !(qf[ctx.queueFamily()].queueFlags & VK_QUEUE_GRAPHICS_BIT))
            throw Error(fmt::format("window: queue family {} of '{}' cannot present and draw",
                                    ctx.queueFamily(), ctx.deviceName()));
        uint32_t nf = 0;
        vkGetPhysicalDeviceSurfaceFormatsKHR(ctx.physicalDevice(), mSurface, &nf, nullptr);
        std::vector<VkSurfaceFormatKHR> formats(nf);
        vkGetPhysicalDeviceSurfaceFormatsKHR(ctx.physicalDevice(), mSurface, &nf, formats.data());
        // UNORM: the raycaster's colours are written as they are (no sRGB re-encoding).
        bool found = false;
        for (const auto& f : formats)
            if (f.format == VK_FORMAT_B8G8R8A8_UNORM || f.format == VK_FORMAT_R8G8B8A8_UNORM) {
                mFormat = f.format;
                found = true;
                break;
            }
        if (!found) throw Error("window: the surface offers no 8-bit UNORM RGBA/BGRA format");

        VkAttachmentDescription att{};
        att.format = mFormat;
        att.samples = VK_SAMPLE_COUNT_1_BIT;
        att.loadOp = VK_ATTACHMENT_LOAD_OP_LOAD;  // the copied image stays under the UI
        att.storeOp = VK_ATTACHMENT_STORE_OP_STORE;
        att.stencilLoadOp = VK_ATTACHMENT_LOAD_OP_DONT_CARE;
        att.stencilStoreOp = VK_ATTACHMENT_STORE_OP_DONT_CARE;
        att.initialLayout = VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL;
        att.finalLayout = VK_IMAGE_LAYOUT_PRESENT_SRC_KHR;
        VkAttachmentReference ref{0, VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL};
        VkSubpassDescription sub{};
        sub.pipelineBindPoint = VK_PIPELINE_BIND_POINT_GRAPHICS;
        sub.colorAttachmentCount = 1;
        sub.pColorAttachments = &ref;
        VkRenderPassCreateInfo rp{VK_STRUCTURE_TYPE_RENDER_PASS_CREATE_INFO};
        rp.attachmentCount = 1;
        rp.pAttachments = &att;
        rp.subpassCount = 1;
        rp.pSubpasses = &sub;
        check(vkCreateRenderPass(dev, &rp, nullptr, &mRenderPass), "vkCreateRenderPass");

        VkCommandPoolCreateInfo pi{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
        pi.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
        pi.queueFamilyIndex = ctx.queueFamily();
        check(vkCreateCommandPool(dev, &pi, nullptr, &mPool), "vkCreateCommandPool (window)");
        VkCommandBufferAllocateInfo ai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
        ai.commandPool = mPool;
        ai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
        ai.commandBufferCount = 1;
        check(vkAllocateCommandBuffers(dev, &ai, &mCmd), "vkAllocateCommandBuffers (window)");
        VkFenceCreateInfo fi{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
        check(vkCreateFence(dev, &fi, nullptr, &mFence), "vkCreateFence (window)");
        VkSemaphoreCreateInfo si{VK_STRUCTURE_TYPE_SEMAPHORE_CREATE_INFO};
        check(vkCreateSemaphore(dev, &si, nullptr, &mAcquired), "vkCreateSemaphore");
        check(vkCreateSemaphore(dev, &si, nullptr, &mRendered), "vkCreateSemaphore");
        createSwapchain();

        // Dear ImGui: context, GLFW input, Vulkan drawing into our render pass.
        VkDescriptorPoolSize ps{VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, 16};
        VkDescriptorPoolCreateInfo dpi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
        dpi.flags = VK_DESCRIPTOR_POOL_CREATE_FREE_DESCRIPTOR_SET_BIT;
        dpi.maxSets = 16;
        dpi.poolSizeCount = 1;
        dpi.pPoolSizes = &ps;
        check(vkCreateDescriptorPool(dev, &dpi, nullptr, &mUiPool), "vkCreateDescriptorPool (ui)");
        IMGUI_CHECKVERSION();
        ImGui::CreateContext();
        ImGui::GetIO().IniFilename = nullptr;  // no imgui.ini beside the user's files
        ImGui::StyleColorsDark();
        ImGui_ImplGlfw_InitForVulkan(mWindow, true);
        ImGui_ImplVulkan_InitInfo ii{};
        ii.Instance = ctx.instance();
        ii.PhysicalDevice = ctx.physicalDevice();
        ii.Device = dev;
        ii.QueueFamily = ctx.queueFamily();
        ii.Queue = ctx.queue();
        ii.DescriptorPool = mUiPool;
        ii.MinImageCount = 2;
        ii.ImageCount = uint32_t(mImages.size());
        ii.MSAASamples = VK_SAMPLE_COUNT_1_BIT;
        ii.CheckVkResultFn = checkUi;
        ImGui_ImplVulkan_Init(&ii, mRenderPass);
        mImgui = true;
        VkCommandBufferBeginInfo bi{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
        bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
        check(vkBeginCommandBuffer(mCmd, &bi), "vkBeginCommandBuffer (fonts)");
        ImGui_ImplVulkan_CreateFontsTexture(mCmd);
        check(vkEndCommandBuffer(mCmd), "vkEndCommandBuffer (fonts)");
        VkSubmitInfo sub2{VK_STRUCTURE_TYPE_SUBMIT_INFO};
        sub2.commandBufferCount = 1;
        sub2.pCommandBuffers = &mCmd;
        check(vkQueueSubmit(ctx.queue(), 1, &sub2, mFence), "vkQueueSubmit (fonts)");
        check(vkWaitForFences(dev, 1, &mFence, VK_TRUE, UINT64_MAX), "vkWaitForFences (fonts)");
        vkResetFences(dev, 1, &mFence);
        ImGui_ImplVulkan_DestroyFontUploadObjects();
    } catch (...) {
        cleanup();
        throw;
    }
}

void Window::createSwapchain() {
    VkDevice dev = mCtx.device();
    VkSurfaceCapabilitiesKHR caps;
    check(vkGetPhysicalDeviceSurfaceCapabilitiesKHR(mCtx.physicalDevice(), mSurface, &caps),
          "vkGetPhysicalDeviceSurfaceCapabilitiesKHR");
    int fw = 0, fh = 0;
    glfwGetFramebufferSize(mWindow, &fw, &fh);
    mExtent = caps.currentExtent.width != 0xFFFFFFFFu
                  ? caps.currentExtent
                  : VkExtent2D{uint32_t(std::max(fw, 1)), uint32_t(std::max(fh, 1))};
    const VkImageUsageFlags usage = VK_IMAGE_USAGE_COLOR_ATTACHMENT_BIT |
                                    VK_IMAGE_USAGE_TRANSFER_DST_BIT |
                                    VK_IMAGE_USAGE_TRANSFER_SRC_BIT;
    if ((caps.supportedUsageFlags & usage) != usage)
        throw Error("window: swapchain images cannot be copied to and from");
    VkSwapchainCreateInfoKHR ci{VK_STRUCTURE_TYPE_SWAPCHAIN_CREATE_INFO_KHR};
    ci.surface = mSurface;
    ci.minImageCount = std::max(caps.minImageCount, 2u);
    if (caps.maxImageCount) ci.minImageCount = std::min(ci.minImageCount, caps.maxImageCount);
    ci.imageFormat = mFormat;
    ci.imageColorSpace = VK_COLOR_SPACE_SRGB_NONLINEAR_KHR;
    ci.imageExtent = mExtent;
    ci.imageArrayLayers = 1;
    ci.imageUsage = usage;
    ci.imageSharingMode = VK_SHARING_MODE_EXCLUSIVE;
    ci.preTransform = caps.currentTransform;
    ci.compositeAlpha = VK_COMPOSITE_ALPHA_OPAQUE_BIT_KHR;
    ci.presentMode = VK_PRESENT_MODE_FIFO_KHR;  // always available
    ci.clipped = VK_TRUE;
    check(vkCreateSwapchainKHR(dev, &ci, nullptr, &mSwapchain), "vkCreateSwapchainKHR");
    uint32_t n = 0;
    vkGetSwapchainImagesKHR(dev, mSwapchain, &n, nullptr);
    mImages.resize(n);
    vkGetSwapchainImagesKHR(dev, mSwapchain, &n, mImages.data());
    for (VkImage img : mImages) {
        VkImageViewCreateInfo vi{VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO};
        vi.image = img;
        vi.viewType = VK_IMAGE_VIEW_TYPE_2D;
        vi.format = mFormat;
        vi.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
        VkImageView view;
        check(vkCreateImageView(dev, &vi, nullptr, &view), "vkCreateImageView (swapchain)");
        mViews.push_back(view);
        VkFramebufferCreateInfo fbi{VK_STRUCTURE_TYPE_FRAMEBUFFER_CREATE_INFO};
        fbi.renderPass = mRenderPass;
        fbi.attachmentCount = 1;
        fbi.pAttachments = &view;
        fbi.width = mExtent.width;
        fbi.height = mExtent.height;
        fbi.layers = 1;
        VkFramebuffer fb;
        check(vkCreateFramebuffer(dev, &fbi, nullptr, &fb), "vkCreateFramebuffer");
        mFramebuffers.push_back(fb);
    }
    const uint64_t bytes = uint64_t(mExtent.width) * mExtent.height * 4;
    mUpload = Buffer(mCtx, BufferDesc{bytes, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, MemoryUse::Upload,
                                      "window upload"});
    mReadback = Buffer(mCtx, BufferDesc{bytes, VK_BUFFER_USAGE_TRANSFER_DST_BIT,
                                        MemoryUse::Readback, "window readback"});
}

void Window::destroySwapchain() {
    VkDevice dev = mCtx.device();
    vkDeviceWaitIdle(dev);  // teardown and resize only
    for (VkFramebuffer fb : mFramebuffers) vkDestroyFramebuffer(dev, fb, nullptr);
    for (VkImageView v : mViews) vkDestroyImageView(dev, v, nullptr);
    mFramebuffers.clear();
    mViews.clear();
    mImages.clear();
    if (mSwapchain) vkDestroySwapchainKHR(dev, mSwapchain, nullptr);
    mSwapchain = VK_NULL_HANDLE;
}

Window::~Window() { release(); }

void Window::release() {
    VkDevice dev = mCtx.device();
    if (dev) vkDeviceWaitIdle(dev);
    if (mImgui) {
        if (mUiStarted) ImGui::EndFrame();
        ImGui_ImplVulkan_Shutdown();
        ImGui_ImplGlfw_Shutdown();
        ImGui::DestroyContext();
        mImgui = false;
    }
    destroySwapchain();
    mUpload = Buffer();
    mReadback = Buffer();
    if (mUiPool) vkDestroyDescriptorPool(dev, mUiPool, nullptr);
    if (mAcquired) vkDestroySemaphore(dev, mAcquired, nullptr);
    if (mRendered) vkDestroySemaphore(dev, mRendered, nullptr);
    if (mFence) vkDestroyFence(dev, mFence, nullptr);
    if (mPool) vkDestroyCommandPool(dev, mPool, nullptr);
    if (mRenderPass) vkDestroyRenderPass(dev, mRenderPass, nullptr);
    if (mSurface) vkDestroySurfaceKHR(mCtx.instance(), mSurface, nullptr);
    if (mWindow) glfwDestroyWindow(mWindow);
    mUiPool = VK_NULL_HANDLE;
    mAcquired = mRendered = VK_NULL_HANDLE;
    mFence = VK_NULL_HANDLE;
    mPool = VK_NULL_HANDLE;
    mRenderPass = VK_NULL_HANDLE;
    mSurface = VK_NULL_HANDLE;
    mWindow = nullptr;
}

bool Window::shouldClose() const { return glfwWindowShouldClose(mWindow); }
void Window::requestClose() { glfwSetWindowShouldClose(mWindow, GLFW_TRUE); }

void Window::pollEvents() {
    glfwPollEvents();
    int w = 0, h = 0;
    glfwGetFramebufferSize(mWindow, &w, &h);
    if ((mResized || uint32_t(w) != mExtent.width || uint32_t(h) != mExtent.height) && w > 0 &&
        h > 0) {
        destroySwapchain();
        createSwapchain();
        ImGui_ImplVulkan_SetMinImageCount(2);
        mResized = false;
    }
}

void Window::beginUi() {
    if (mUiStarted) return;
    ImGui_ImplVulkan_NewFrame();
    ImGui_ImplGlfw_NewFrame();
    ImGui::NewFrame();
    mUiStarted = true;
}

void Window::present(const std::vector<uint8_t>& rgba, bool drawUi, std::vector<uint8_t>* capture) {
    VkDevice dev = mCtx.device();
    const size_t n = size_t(mExtent.width) * mExtent.height;
    if (rgba.size() != n * 4)
        throw Error(fmt::format("window: image of {} bytes for a {}x{} swapchain", rgba.size(),
                                mExtent.width, mExtent.height));
    // The last presentation's copy and UI draw must be done before their command buffer,
    // staging buffer and semaphores are reused (it was not waited for, see below).
    finishPresent();
    beginUi();
    ImGui::Render();
    mUiStarted = false;
    // RGBA -> the swapchain's byte order.
    uint8_t* up = mUpload.as<uint8_t>();
    if (mFormat == VK_FORMAT_B8G8R8A8_UNORM) {
        for (size_t i = 0; i < n; ++i) {
            up[i * 4 + 0] = rgba[i * 4 + 2];
            up[i * 4 + 1] = rgba[i * 4 + 1];
            up[i * 4 + 2] = rgba[i * 4 + 0];
            up[i * 4 + 3] = 255;
        }
    } else {
        std::memcpy(up, rgba.data(), n * 4);
    }
    mUpload.flush();

    uint32_t index = 0;
    VkResult ar =
        vkAcquireNextImageKHR(dev, mSwapchain, UINT64_MAX, mAcquired, VK_NULL_HANDLE, &index);
    if (ar == VK_ERROR_OUT_OF_DATE_KHR) {
        mResized = true;
        return;  // recreated by the next pollEvents
    }
    if (ar != VK_SUBOPTIMAL_KHR) check(ar, "vkAcquireNextImageKHR");
    VkImage img = mImages[index];
    vkResetCommandBuffer(mCmd, 0);
    VkCommandBufferBeginInfo bi{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
    bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
    check(vkBeginCommandBuffer(mCmd, &bi), "vkBeginCommandBuffer (present)");
    imageBarrier(mCmd, img, VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 0,
                 VK_ACCESS_TRANSFER_WRITE_BIT, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT,
                 VK_PIPELINE_STAGE_TRANSFER_BIT);
    VkBufferImageCopy copy{};
    copy.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
    copy.imageExtent = {mExtent.width, mExtent.height, 1};
    vkCmdCopyBufferToImage(mCmd, mUpload.handle(), img, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1,
                           &copy);
    imageBarrier(mCmd, img, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                 VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL, VK_ACCESS_TRANSFER_WRITE_BIT,
                 VK_ACCESS_COLOR_ATTACHMENT_READ_BIT | VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT,
                 VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT);
    VkRenderPassBeginInfo rb{VK_STRUCTURE_TYPE_RENDER_PASS_BEGIN_INFO};
    rb.renderPass = mRenderPass;
    rb.framebuffer = mFramebuffers[index];
    rb.renderArea = {{0, 0}, mExtent};
    vkCmdBeginRenderPass(mCmd, &rb, VK_SUBPASS_CONTENTS_INLINE);
    if (drawUi) ImGui_ImplVulkan_RenderDrawData(ImGui::GetDrawData(), mCmd);
    vkCmdEndRenderPass(mCmd);
    if (capture) {
        imageBarrier(mCmd, img, VK_IMAGE_LAYOUT_PRESENT_SRC_KHR,
                     VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT,
                     VK_ACCESS_TRANSFER_READ_BIT, VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT,
                     VK_PIPELINE_STAGE_TRANSFER_BIT);
        vkCmdCopyImageToBuffer(mCmd, img, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, mReadback.handle(),
                               1, &copy);
        imageBarrier(mCmd, img, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL,
                     VK_IMAGE_LAYOUT_PRESENT_SRC_KHR, VK_ACCESS_TRANSFER_READ_BIT, 0,
                     VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT);
    }
    check(vkEndCommandBuffer(mCmd), "vkEndCommandBuffer (present)");
    const VkPipelineStageFlags wait = VK_PIPELINE_STAGE_TRANSFER_BIT;
    VkSubmitInfo si{VK_STRUCTURE_TYPE_SUBMIT_INFO};
    si.waitSemaphoreCount = 1;
    si.pWaitSemaphores = &mAcquired;
    si.pWaitDstStageMask = &wait;
    si.commandBufferCount = 1;
    si.pCommandBuffers = &mCmd;
    si.signalSemaphoreCount = 1;
    si.pSignalSemaphores = &mRendered;
    check(vkQueueSubmit(mCtx.queue(), 1, &si, mFence), "vkQueueSubmit (present)");
    VkPresentInfoKHR pi{VK_STRUCTURE_TYPE_PRESENT_INFO_KHR};
    pi.waitSemaphoreCount = 1;
    pi.pWaitSemaphores = &mRendered;
    pi.swapchainCount = 1;
    pi.pSwapchains = &mSwapchain;
    pi.pImageIndices = &index;
    VkResult pr = vkQueuePresentKHR(mCtx.queue(), &pi);
    if (pr == VK_ERROR_OUT_OF_DATE_KHR || pr == VK_SUBOPTIMAL_KHR)
        mResized = true;
    else
        check(pr, "vkQueuePresentKHR");
    ++mPresented;
    // Not waited for here unless the image is read back: with one queue the copy runs after
    // whatever was submitted before it (the viewer's next frame), and the CPU goes on meanwhile.
    mPresentPending = true;
    if (capture) {
        finishPresent();
        mReadback.invalidate();
        const uint8_t* px = mReadback.as<uint8_t>();
        capture->resize(n * 4);
        for (size_t i = 0; i < n; ++i) {
            const bool bgra = mFormat == VK_FORMAT_B8G8R8A8_UNORM;
            (*capture)[i * 4 + 0] = px[i * 4 + (bgra ? 2 : 0)];
            (*capture)[i * 4 + 1] = px[i * 4 + 1];
            (*capture)[i * 4 + 2] = px[i * 4 + (bgra ? 0 : 2)];
            (*capture)[i * 4 + 3] = 255;
        }
    }
}

void Window::finishPresent() {
    if (!mPresentPending) return;
    VkDevice dev = mCtx.device();
    check(vkWaitForFences(dev, 1, &mFence, VK_TRUE, UINT64_MAX), "vkWaitForFences (present)");
    vkResetFences(dev, 1, &mFence);
    mPresentPending = false;
}

}  // namespace brickray::vk
