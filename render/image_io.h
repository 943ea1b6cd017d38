#pragma once
/// Writing rendered images through OpenImageIO: PNG (8 or 16 bit RGB) and OpenEXR (float
/// R, G, B, A and Z = first-hit distance in mm, -1 where none).
#include <string>

#include "render/raycaster.h"

namespace brickray {

enum class ImageKind { Colour, Depth };

/// Writes img to path (format by extension: .png, .exr). Depth: the first-hit distance
/// mapped near = white to far = black over the image's range of hits (PNG), raw mm (EXR).
/// Writes to a temporary name and renames, so a failed write leaves no partial image.
void writeImage(const std::string& path, const RenderImage& img, int bits = 8,
                ImageKind kind = ImageKind::Colour);

/// img resampled to width x height: colour bilinearly between pixel centres (edges clamped),
/// aux from the nearest pixel.
RenderImage resizeImage(const RenderImage& img, uint32_t width, uint32_t height);

/// Every channel of an image, interleaved (tests and tools): channels receives how many.
std::vector<float> readImageChannels(const std::string& path, uint32_t& width, uint32_t& height,
                                     int& channels);

/// Decodes an 8/16-bit PNG (for tests and comparisons) into RGB floats in [0, 1].
std::vector<float> readImageRgb(const std::string& path, uint32_t& width, uint32_t& height);

}  // namespace brickray
