#pragma once
/// Moving voxels between dense regions and (B+2)^3 bricks. Brick (i, j, k) of a level stores
/// level voxels [B*i - 1, B*(i+1) + 1) per axis; coordinates outside the level are clamped to
/// [0, dims - 1] (apron at the volume's faces and bricks overhanging the far faces replicate
/// the edge voxel).
#include <functional>

#include "store_format.h"
#include "types.h"

namespace brickray {

/// Voxel box (interior, no apron) covered by brick b of a level, clipped to the level.
Box3 brickInteriorBox(const Vec3i& brick, int brickEdge, const Vec3i& levelDims);
/// Voxel box of brick b including its apron, clipped to the level (what must be read to fill it).
Box3 brickApronBox(const Vec3i& brick, int brickEdge, const Vec3i& levelDims);

/// Fills dst ((B+2)^3 elements of elemBytes) from a dense region buffer covering regionBox,
/// which must contain brickApronBox(brick).
void extractBrick(const void* region, const Box3& regionBox, size_t elemBytes, const Vec3i& brick,
                  int brickEdge, const Vec3i& levelDims, void* dst);

/// Copies the part of brick b's interior that lies in box from a decoded brick into a dense
/// buffer covering box.
void copyBrickToRegion(const void* brickData, const Vec3i& brick, int brickEdge, size_t elemBytes,
                       const Box3& box, void* region);

/// Fills the part of box that brick b's interior covers with one value.
void fillBrickInRegion(double value, DType dtype, const Vec3i& brick, int brickEdge,
                       const Box3& box, void* region);

/// Minimum and maximum of n voxels of type t.
void brickMinMax(DType t, const void* data, size_t n, double& minValue, double& maxValue);

/// Bricks of a level whose interiors overlap a voxel box.
Box3 bricksOverlapping(const Box3& voxelBox, int brickEdge);

}  // namespace brickray
