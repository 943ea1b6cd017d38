#include "render/diagnostics.h"

#include <fmt/format.h>

#include <algorithm>

namespace brickray {

bool imageIsEmpty(const RenderImage& img) {
    for (size_t i = 3; i < img.rgba.size(); i += 4)
        if (img.rgba[i] >= 0.5f / 255) return false;
    return true;
}

std::string emptyImageReason(const ResolvedSettings& r, const StoreMeta& meta, uint64_t samples) {
    const Mode mode = r.s.mode;
    // The data's values (the finite ones the histogram spans), in data units.
    double lo = meta.histogram.lo * meta.valueScale + meta.valueOffset;
    double hi = meta.histogram.hi * meta.valueScale + meta.valueOffset;
    if (lo > hi) std::swap(lo, hi);
    const std::string range = fmt::format("the data's values [{:g}, {:g}]", lo, hi);
    const bool colour =
        mode == Mode::Dvr || mode == Mode::Depth || mode == Mode::Mida || mode == Mode::MipDvr;
    if (colour && r.tf.maxAlpha(lo, hi) <= 0)
        return fmt::format(
            "the transfer function is transparent over {} (it is visible over "
            "[{:g}, {:g}]; see the transfer function)",
            range, r.tf.lo(), r.tf.hi());
    if (mode == Mode::Iso && (r.iso > hi || r.iso < lo))
        return fmt::format("the iso value {:g} lies outside {} (see the iso value)", r.iso, range);
    if (mode == Mode::Cvp && r.threshold > hi)
        return fmt::format("the threshold {:g} lies above {} (see the threshold)", r.threshold,
                           range);
    const bool grey =
        mode == Mode::Mip || mode == Mode::MinIp || mode == Mode::Average || mode == Mode::Drr;
    if (grey && r.classify == Classify::None && r.windowLo >= hi)
        return fmt::format("the window [{:g}, {:g}] lies above {} (see the window)", r.windowLo,
                           r.windowHi, range);
    if (grey && r.classify != Classify::None && r.tf.maxAlpha(lo, hi) <= 0)
        return fmt::format("the transfer function is transparent over {}", range);
    // (Boxes invisible under the settings are never sampled, so this test comes after those.)
    if (samples == 0) return "no ray meets the volume (check the camera and the clip planes)";
    return fmt::format(
        "nothing in view is visible under these settings ({}; see the transfer function, the "
        "window, the iso value and the camera)",
        range);
}

}  // namespace brickray
