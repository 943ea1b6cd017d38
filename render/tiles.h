#pragma once
/// Images larger than one pass: the image is cut into tiles (each a Camera of the same
/// camera, see Camera::tileX), each rendered to convergence in turn with the caches kept
/// warm, and assembled. Keeps every GPU output buffer within the device's limits and lets an
/// image of any size (up to host memory) be drawn, with progress per tile.
#include <cstdint>
#include <functional>
#include <vector>

#include "core/progress.h"
#include "render/raycaster.h"

namespace brickray {

/// The largest tile edge (pixels) for a device whose storage buffers reach maxBufferRangeBytes:
/// a square tile whose output buffer fits, at most 1024 (a 32 MiB output).
uint32_t maxTileEdge(uint64_t maxBufferRangeBytes);

/// The tiles of cam's image, row by row from the top, each at most maxEdge on a side. A view
/// that fits one tile is returned as it is.
std::vector<Camera> imageTiles(const Camera& cam, uint32_t maxEdge);

/// Copies tile (rendered for view `tile`) into its place in full.
void placeTile(RenderImage& full, const RenderImage& tile, const Camera& view);

/// Host bytes an image of w x h pixels needs while it is rendered and written (the render
/// image and the writer's copy).
uint64_t imageHostBytes(uint32_t w, uint32_t h);

/// Renders cam's image tile by tile with renderTile (called once per tile, in order),
/// reporting progress per tile when there are several.
RenderImage renderInTiles(const Camera& cam, uint32_t maxEdge, ProgressReporter& progress,
                          const std::function<RenderImage(const Camera&)>& renderTile);

}  // namespace brickray
