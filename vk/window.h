#pragma once
/// A GLFW window with a Vulkan swapchain and a Dear ImGui overlay (1.86 GLFW + Vulkan
/// backends): each frame copies an RGBA8 image into the next swapchain image, draws the UI on
/// top in a render pass and presents (FIFO). Optionally reads the presented pixels back (the
/// viewer's screenshots). Works under Xvfb on lavapipe and on real GPUs; needs a display.
#include <vulkan/vulkan.h>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "vk/buffer.h"
#include "vk/context.h"

struct GLFWwindow;

namespace brickray::vk {

class Window {
  public:
    struct Desc {
        uint32_t width = 800, height = 600;
        std::string title = "brickray";
    };
    /// Initialises GLFW and returns the instance extensions a window surface needs; throws
    /// Error naming the reason when there is no display or no Vulkan support.
    static std::vector<const char*> instanceExtensions();

    Window(Context& ctx, const Desc& desc);
    ~Window();
    Window(const Window&) = delete;
    Window& operator=(const Window&) = delete;

    GLFWwindow* handle() const { return mWindow; }
    bool shouldClose() const;
    void requestClose();
    /// Polls input; recreates the swapchain after a resize.
    void pollEvents();
    /// The framebuffer size images should be rendered at.
    uint32_t width() const { return mExtent.width; }
    uint32_t height() const { return mExtent.height; }
    /// Starts an ImGui frame (between this and present the UI may be built).
    void beginUi();
    /// Presents rgba (width() x height() RGBA8, row 0 at the top) with the UI on top when
    /// drawUi (ImGui::Render is called either way). capture (optional) receives the presented
    /// pixels as RGBA8.
    void present(const std::vector<uint8_t>& rgba, bool drawUi,
                 std::vector<uint8_t>* capture = nullptr);
    uint64_t framesPresented() const { return mPresented; }

  private:
    void release();  ///< destroys what was made so far (window, swapchain, ImGui, handles)
    void createSwapchain();
    void destroySwapchain();

    Context& mCtx;
    GLFWwindow* mWindow = nullptr;
    VkSurfaceKHR mSurface = VK_NULL_HANDLE;
    VkSwapchainKHR mSwapchain = VK_NULL_HANDLE;
    VkFormat mFormat = VK_FORMAT_B8G8R8A8_UNORM;
    VkExtent2D mExtent{0, 0};
    std::vector<VkImage> mImages;
    std::vector<VkImageView> mViews;
    std::vector<VkFramebuffer> mFramebuffers;
    VkRenderPass mRenderPass = VK_NULL_HANDLE;
    VkDescriptorPool mUiPool = VK_NULL_HANDLE;
    VkCommandPool mPool = VK_NULL_HANDLE;
    VkCommandBuffer mCmd = VK_NULL_HANDLE;
    VkFence mFence = VK_NULL_HANDLE;
    bool mPresentPending = false;  ///< the last present's submission, not yet waited for
    void finishPresent();          ///< waits for it
    VkSemaphore mAcquired = VK_NULL_HANDLE, mRendered = VK_NULL_HANDLE;
    Buffer mUpload, mReadback;
    bool mResized = false, mUiStarted = false, mImgui = false;
    uint64_t mPresented = 0;
};

}  // namespace brickray::vk
