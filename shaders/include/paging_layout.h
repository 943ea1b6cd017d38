// Layouts shared by C++ and GLSL (std430). Compiles as both: C++ sees brickray::gpu structs with
// static_asserts on sizes and offsets; GLSL sees the same structs for its buffers.
#ifndef BRICKRAY_PAGING_LAYOUT_H
#define BRICKRAY_PAGING_LAYOUT_H

#ifdef __cplusplus
#include <cstddef>
#include <cstdint>
namespace brickray::gpu {
using uint = uint32_t;
struct vec4 {
    float x, y, z, w;
};
struct uvec4 {
    uint x, y, z, w;
};
#endif

#define BRICKRAY_NO_SLOT 0xFFFFFFFFu
#define BRICKRAY_NODE_CONSTANT 0x100u
#define BRICKRAY_NODE_INVISIBLE 0x200u  // subtree cannot change the image: skip, never request

/// One octree node (one recorded brick). Nodes of the whole pyramid sit in one array; the
/// root (coarsest level, brick 0,0,0) is node 0. Children present are marked in childMask
/// (bit a + 2b + 4c for child (2i+a, 2j+b, 2k+c)); they are stored consecutively from
/// firstChild in that bit order.
struct GpuNode {
    uint firstChild;   // index of the first present child (when childMask & 0xff != 0)
    uint childMask;    // bits 0-7: children present; BRICKRAY_NODE_CONSTANT: no voxel data;
                       // BRICKRAY_NODE_INVISIBLE: set by the renderer per transfer function
    uint slot;         // brick-pool slot, or BRICKRAY_NO_SLOT when not resident
    uint level;        // 0 = finest
    float subtreeMin;  // stored units, over this brick and its descendants
    float subtreeMax;
    float constantValue;  // value of a constant brick
    uint morton;          // low 32 bits of the brick's Morton code (debugging)
};

/// Per-frame parameters (one storage buffer).
struct FrameParams {
    vec4 eyeWorld;       // xyz: the eye (perspective) or the image centre's ray origin (w unused)
    vec4 forwardWorld;   // xyz: unit view direction (w unused)
    vec4 rightWorld;     // xyz: world offset per pixel column at unit distance (or ortho mm)
    vec4 upWorld;        // xyz: world offset per pixel row (row 0 at the top)
    vec4 worldToVoxel0;  // rows of the 3x4 world -> level-0 voxel affine
    vec4 worldToVoxel1;
    vec4 worldToVoxel2;
    vec4 dims0;           // xyz: level-0 dims (w unused)
    vec4 atlasSlots;      // xyz: slots per axis in the atlas (w unused)
    float pixelSize;      // pixel angle (radians, perspective) or pixel size (mm, orthographic)
    uint perspective;     // 1: perspective, 0: orthographic
    float brickEdge;      // B (voxels, without apron)
    float slotEdge;       // B + 2: a slot's edge in the atlas (texels)
    float lodBias;        // footprint multiplier of the LOD rule
    float finestVoxelMm;  // finest voxel size (mm)
    float stepVoxels;     // sample step (voxels of the sampled level)
    float levels;         // pyramid levels
    float valueScale, valueOffset;  // stored = texel * valueScale + valueOffset
    float background;               // stored units
    float pad0;
    uint width, height, frame, requestCapacity;
    uint nodeCount, maxSteps;
    uint cellEdge;      // edge (voxels of the brick's level) of its min/max cells (see CellRange)
    uint cellsPerAxis;  // brick edge / cellEdge
};

/// Value range of one cell of a resident brick: the voxels trilinear samples inside the cell
/// can read (the cell and one voxel around it, apron included), stored units. Slot s's cells
/// are cellRanges[s * cellsPerAxis^3 ...] in x-fastest order; the shaders skip cells whose
/// range cannot change the image (transparent under the TF, below the running MIP...).
struct CellRange {
    float lo, hi;
};

/// Request list: count, then node indices (deduplicated per frame).
#define BRICKRAY_REQUEST_HEADER_UINTS 4

#ifdef __cplusplus
static_assert(sizeof(GpuNode) == 32);
static_assert(offsetof(GpuNode, subtreeMin) == 16);
static_assert(sizeof(FrameParams) == 12 * 16 + 32);
static_assert(offsetof(FrameParams, width) == 192);
static_assert(sizeof(CellRange) == 8);
}  // namespace brickray::gpu
#endif

#endif
