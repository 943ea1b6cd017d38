#pragma once
/// Transfer functions from and to the tools users already work in:
/// - ParaView colour-map presets (JSON: an array of objects, or one object, with "RGBPoints"
///   [x, r, g, b, ...], optional "Points" [x, opacity, midpoint, sharpness, ...] and
///   "ColorSpace" RGB | HSV | Lab | Diverging | Step). Colours between nodes follow the colour
///   space, opacity the midpoint and sharpness of vtkPiecewiseFunction; both are sampled into
///   our piecewise-linear points where they are not linear. Without "Points" the opacity is
///   ParaView's default, a ramp from 0 to 1 over the colour range.
/// - Slicer volume property files (`.vp`: interpolation, shading, diffuse, ambient, specular,
///   power, then the scalar opacity, gradient opacity and colour functions, each as a count
///   followed by that many numbers).
/// Values are data values as the files hold them; opacity is per mm unless the file says
/// otherwise (our ParaView export keeps distance and gradient ramp under "brickray").
#include <array>
#include <string>
#include <vector>

#include "render/transfer_function.h"

namespace brickray {

/// Whether the text is a ParaView preset rather than our TF JSON (an array, or "RGBPoints").
bool isParaViewPreset(const std::string& json);
/// Parses a ParaView preset (the first entry of an array, or the one named `name`); errors
/// name `source` and the problem.
TransferFunction parseParaViewPreset(const std::string& json, const std::string& source,
                                     const std::string& name = "");
/// Our TF as a ParaView preset (one-entry array, RGB space, linear opacity); reading it back
/// with parseParaViewPreset gives the same TF.
std::string transferFunctionToParaView(const TransferFunction& tf);

/// HSV (hue in [0, 1), saturation, value) to RGB, as the colour spaces here and the generated
/// label colours use it.
std::array<double, 3> hsvToRgb(const std::array<double, 3>& hsv);

/// Parses a Slicer `.vp` volume property; errors name `source`, the line and the problem.
TransferFunction parseSlicerVolumeProperty(const std::string& text, const std::string& source);

}  // namespace brickray
