#pragma once
/// Perceptual colour maps generated from their published definitions: viridis, magma, inferno
/// and plasma (van der Walt, Smith and Firing, 2015) are each a Bézier curve in the (a', b')
/// plane of CAM02-UCS (Luo, Cui and Li, 2006), with the lightness J' rising linearly along the
/// curve's normalised arc length. The maps were designed under sRGB viewing conditions whose
/// adapting luminance was 125 times too bright (L_A = 5 * 64/pi cd/m^2 instead of 64/(5 pi));
/// the same conditions reproduce the published 256-entry tables (to within 0.1/255 here).
#include <array>
#include <string>
#include <vector>

namespace brickray {

/// CIECAM02 viewing conditions, with the average surround (F = 1, c = 0.69, N_c = 1).
struct Cam02Viewing {
    std::array<double, 3> whiteXyz = {95.047, 100.0, 108.883};         ///< D65, Y = 100
    double adaptingLuminance = 64.0 / (5.0 * 3.14159265358979323846);  ///< L_A, cd/m^2
    double backgroundY = 20.0;                                         ///< Y_b
};
/// The conditions the viridis family was designed under (see the file comment).
Cam02Viewing colormapDesignViewing();

/// sRGB (gamma-encoded, nominally in [0, 1]; out-of-gamut colours fall outside) of the
/// CAM02-UCS colour (J', a', b') under `viewing`; D65-white sRGB primaries (IEC 61966-2-1).
std::array<double, 3> cam02UcsToSrgb(double jPrime, double aPrime, double bPrime,
                                     const Cam02Viewing& viewing);

/// The perceptual maps this file generates: viridis, magma, inferno, plasma.
std::vector<std::string> perceptualColormapNames();
bool isPerceptualColormap(const std::string& name);
/// `count` (>= 2) evenly spaced sRGB colours of the map, from its dark end to its light end,
/// clamped to [0, 1]. Throws UsageError for another name.
std::vector<std::array<double, 3>> perceptualColormap(const std::string& name, int count = 256);

}  // namespace brickray
