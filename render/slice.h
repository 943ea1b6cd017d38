#pragma once
/// Slices through a fused scene (`brickray slice`, the viewer's slice views): a plane
/// in world mm drawn as an image with the fusion's rules for a slice: the first intensity
/// volume in its grey window, the other intensity volumes over it through their TFs (alpha
/// times weight), label volumes in their table's colours at their label opacity (outlines:
/// boundary voxels only), masks hiding what lies outside their selected labels. Each volume is
/// sampled from its bricks at the level the pixel size needs (the render's footprint rule with
/// the LOD bias), through a bounded cache of decoded bricks: never a dense copy of a volume.
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <tuple>

#include "render/camera.h"
#include "render/fusion.h"

namespace brickray {

/// A slice as the orthographic camera that looks at it along its normal: the plane passes
/// through cam.lookAt (its normal is the camera's forward), the image spans width x height
/// pixels of pixelMm.
struct SlicePlane {
    Camera camera;
    double pixelMm = 1;
};

/// The plane of `plane`: axial, coronal or sagittal (seen as --view inferior, anterior and left
/// show them: the patient's right on the image's left, anterior or superior up), at world
/// coordinate `at` (mm along z, y or x; default: the centre of the first volume), or
/// "A,B,C,D" (the plane A x + B y + C z = D; `at` must be empty). The image covers the visible
/// volumes' world box projected on the plane at the first volume's finest voxel (pixelMm > 0:
/// that size instead), or width x height pixels when given. SettingError fields: plane, at,
/// size.
SlicePlane slicePlane(const FusionSettings& fs, const std::string& plane, std::optional<double> at,
                      uint32_t width = 0, uint32_t height = 0);

class BrickSampler;

/// Draws slices and keeps each volume level's decoded-brick cache between them (the viewer's
/// slice views page through slices without decoding a brick twice while it stays cached).
/// Not thread-safe: one renderer per thread.
class SliceRenderer {
  public:
    /// cacheBytes bounds each (volume, level) cache of decoded bricks; a render keeps only the
    /// caches it used (one per visible volume).
    explicit SliceRenderer(uint64_t cacheBytes = uint64_t(256) << 20);
    ~SliceRenderer();
    /// The slice image (RGBA over the scene's background; alpha 1 where some volume drew).
    RenderImage render(const FusionSettings& fs, const SlicePlane& plane);
    /// The level volume `layer` of fs is sampled at for this plane (the footprint rule).
    static int levelFor(const FusionSettings& fs, size_t layer, const SlicePlane& plane);

  private:
    uint64_t mCacheBytes;
    std::map<std::tuple<const Store*, int>, std::unique_ptr<BrickSampler>> mSamplers;
};

/// One slice from a fresh SliceRenderer.
RenderImage renderSlice(const FusionSettings& fs, const SlicePlane& plane,
                        uint64_t cacheBytes = uint64_t(256) << 20);

}  // namespace brickray
