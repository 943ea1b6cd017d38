#pragma once
/// The CPU double-precision reference of a fused render: level 0 of every layer, no LOD, no
/// paging, no skipping; the intermixing, masking and label rules of fusion.h, with the single-
/// volume reference's rays, gradients, shading and opacity correction (reference.h).
#include <vector>

#include "render/fusion.h"
#include "render/reference.h"

namespace brickray {

/// Renders the fused scene (overlays through renderReference). volumes[i] is layer i's level 0;
/// threads: 0 = all cores.
RenderImage renderFusionReference(const FusionSettings& settings,
                                  const std::vector<const DenseVolume*>& volumes, int threads = 0);

}  // namespace brickray
