#pragma once
/// Why a render may have come out empty: a picture with nothing in it is almost always a
/// setting that misses the data (a transfer function transparent over the data's values, an
/// iso value or window outside them, a camera that sees no part of the volume). The tools warn
/// with this text rather than write a black image in silence.
#include <string>

#include "render/raycaster.h"

namespace brickray {

/// True when no pixel of img shows anything (every alpha below half a PNG step).
bool imageIsEmpty(const RenderImage& img);

/// The likely reason an image of this scene is empty, in one sentence naming the setting and
/// the data's range (data units); a generic sentence when no setting explains it.
/// samples: those the render took (0: no ray met anything it had to sample).
std::string emptyImageReason(const ResolvedSettings& r, const StoreMeta& meta, uint64_t samples);

}  // namespace brickray
