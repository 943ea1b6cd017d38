#include "render/tiles.h"

#include <algorithm>
#include <cstring>

#include "shaders/include/render_layout.h"

namespace brickray {

uint32_t maxTileEdge(uint64_t maxBufferRangeBytes) {
    uint32_t edge = 1024;
    while (edge > 8 && uint64_t(edge) * edge * sizeof(gpu::RenderPixel) > maxBufferRangeBytes)
        edge /= 2;
    return edge;
}

std::vector<Camera> imageTiles(const Camera& cam, uint32_t maxEdge) {
    const uint32_t w = cam.imageWidth(), h = cam.imageHeight();
    if (cam.width <= maxEdge && cam.height <= maxEdge) return {cam};
    std::vector<Camera> tiles;
    for (uint32_t y = 0; y < h; y += maxEdge)
        for (uint32_t x = 0; x < w; x += maxEdge) {
            Camera t = cam;
            t.fullWidth = w;
            t.fullHeight = h;
            t.tileX = cam.tileX + x;
            t.tileY = cam.tileY + y;
            t.width = std::min(maxEdge, w - x);
            t.height = std::min(maxEdge, h - y);
            tiles.push_back(t);
        }
    return tiles;
}

void placeTile(RenderImage& full, const RenderImage& tile, const Camera& view) {
    for (uint32_t y = 0; y < tile.height; ++y) {
        const size_t dst = (size_t(view.tileY + y) * full.width + view.tileX) * 4;
        const size_t src = size_t(y) * tile.width * 4;
        std::memcpy(&full.rgba[dst], &tile.rgba[src], size_t(tile.width) * 4 * sizeof(float));
        std::memcpy(&full.aux[dst], &tile.aux[src], size_t(tile.width) * 4 * sizeof(float));
    }
}

uint64_t imageHostBytes(uint32_t w, uint32_t h) {
    return uint64_t(w) * h * (sizeof(float) * 8 + sizeof(float) * 5);
}

RenderImage renderInTiles(const Camera& cam, uint32_t maxEdge, ProgressReporter& progress,
                          const std::function<RenderImage(const Camera&)>& renderTile) {
    const std::vector<Camera> tiles = imageTiles(cam, maxEdge);
    if (tiles.size() == 1) return renderTile(tiles[0]);
    RenderImage full;
    full.width = cam.width;
    full.height = cam.height;
    full.rgba.assign(size_t(full.width) * full.height * 4, 0.f);
    full.aux.assign(size_t(full.width) * full.height * 4, 0.f);
    progress.begin(fmt::format("render {} tiles", tiles.size()), tiles.size());
    for (const Camera& t : tiles) {
        placeTile(full, renderTile(t), t);
        progress.update(1, uint64_t(t.width) * t.height * sizeof(gpu::RenderPixel));
    }
    progress.end();
    return full;
}

}  // namespace brickray
