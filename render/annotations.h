#pragma once
/// Annotations drawn into a rendered image: a scale bar in mm (at the look-at point for
/// perspective cameras), the anatomical orientation letters (R/L, A/P, S/I) at the image's
/// edges from the camera in the RAS+ world, and a colour bar of the transfer function with its
/// value range. Text is drawn by OpenImageIO with DejaVu Sans (Debian fonts-dejavu-core).
#include <array>
#include <string>

#include "render/camera.h"
#include "render/raycaster.h"
#include "render/transfer_function.h"

namespace brickray {

struct Annotations {
    bool scaleBar = false, orientation = false, colorBar = false;
    bool any() const { return scaleBar || orientation || colorBar; }
    bool operator==(const Annotations&) const = default;
};
/// "scale,orientation,colorbar" in any order, or "all", or "none"; SettingError("annotate").
Annotations parseAnnotations(const std::string& text);

/// The letters of a world direction (RAS+): the dominant axis first, a second one where it is
/// more than half the first (e.g. "RA" for a direction between right and anterior).
std::string anatomicalLetters(const Vec3d& worldDir);
/// The letters at the image's left, right, top and bottom edges.
std::array<std::string, 4> edgeLetters(const Camera& cam);
/// Millimetres one pixel spans at the look-at point.
double millimetresPerPixel(const Camera& cam);
/// A round bar length (1, 2 or 5 times a power of ten, mm) near a fifth of `widthPx` pixels.
double scaleBarMillimetres(double mmPerPixel, uint32_t widthPx);

/// Draws the annotations into img (the whole image of cam); the colour bar shows tf over
/// [tf.lo(), tf.hi()] (data units). Throws Error when the font is missing.
void drawAnnotations(RenderImage& img, const Camera& cam, const Annotations& a,
                     const TransferFunction& tf);

}  // namespace brickray
