// Raycaster parameters shared by C++ and GLSL (std430), beside paging_layout.h's FrameParams.
// Compositing modes and classification schemes are specialization constants (pipeline variants);
// everything here may change per frame without a new pipeline.
#ifndef BRICKRAY_RENDER_LAYOUT_H
#define BRICKRAY_RENDER_LAYOUT_H

#include "paging_layout.h"

#ifdef __cplusplus
namespace brickray::gpu {
#endif

// Compositing modes (specialization constant 0).
#define BRICKRAY_MODE_DVR 0
#define BRICKRAY_MODE_MIP 1
#define BRICKRAY_MODE_MINIP 2
#define BRICKRAY_MODE_AVERAGE 3
#define BRICKRAY_MODE_DRR 4
#define BRICKRAY_MODE_ISO 5
#define BRICKRAY_MODE_CVP 6
#define BRICKRAY_MODE_MIDA 7
#define BRICKRAY_MODE_MIPDVR 8
#define BRICKRAY_MODE_DEPTH 9

// Classification (specialization constant 1).
#define BRICKRAY_CLASSIFY_NONE 0  // raw values through the grey window (MIP and kin)
#define BRICKRAY_CLASSIFY_POST 1  // post-classified 1D transfer function
#define BRICKRAY_CLASSIFY_PREINT 2
#define BRICKRAY_CLASSIFY_2D 3   // value x gradient magnitude
#define BRICKRAY_CLASSIFY_PRE 4  // classify voxels, then interpolate colours (comparison only)

#define BRICKRAY_MAX_CLIP_PLANES 6

// Lighting passes (specialization constant 9).
#define BRICKRAY_LIGHTING_NONE 0
#define BRICKRAY_LIGHTING_GRID 1  // the pass that fills the light grid (binding 12)
#define BRICKRAY_LIGHTING_LIT 2   // the raycast that reads it
#define BRICKRAY_AO_MAX_DIRECTIONS 26

/// Per-render parameters. Values are in stored units (the shader's sample units); lengths in
/// world millimetres.
struct RenderParams {
    vec4 tfDomain;    // the 1D TF table: x value low, y entries / (high - low), z entries,
                      // w reference length (mm) of its opacities
    vec4 light;       // x: ambient, y: diffuse, z: specular, w: shininess
    vec4 background;  // rgb background colour (a unused)
    vec4 isoColor;    // rgb surface colour of iso mode (a unused)
    vec4 clip[BRICKRAY_MAX_CLIP_PLANES];  // world planes n.x + w >= 0 are kept
    float windowLo, windowScale;          // grey window: low, 1 / (high - low)
    float isoValue, cvpThreshold;
    float terminateOpacity;    // early ray termination
    float depthOpacity;        // depth mode (and hit distances): the opacity that counts as a hit
    float cueRate, cueOrigin;  // depth cue: rate p (1/mm), origin (mm from the eye)
    float midaGamma, mipDvrWeight;
    float drrMuLow, drrMuScale;  // DRR: mu above low (stored), per mm at 1/(window) above low
    float gradHigh;              // 2D TF: gradient magnitude of the table's last row (per mm)
    float preintLengthMm;        // segment length of the pre-integrated table
    // MIP (MinIP): a ray stops once its maximum reaches (minimum falls to) this stored value,
    // past which its colour cannot change (the TF's or the grey window's clamped end);
    // +-3e38: never.
    float extremumStop;
    uint meshLayerCount;       // the MESH variant: mesh layers drawn (binding 14)
    uint clipCount, capPlane;  // capPlane: plane index drawn as a cut face, or 0xffffffff
    uint preintEntries, gradEntries;
    uint visibleTable;        // tables[visibleTable + i].x: 1D TF entries before i with alpha > 0
    uint skipCells;           // 1: skip brick cells whose value range cannot change the image
    uint regionFront;         // 1: rays start at the opacity in front of them (binding 11; DVR)
    uint meshLayerPixels;     // the MESH variant: pixels per mesh layer
    vec4 regionLo, regionHi;  // region renders (the REGION variant; see RenderPixel): the box
                              // [lo, hi) in level-0 corner coordinates
    // Volumetric lighting (the LIGHTING variants; see raycast.comp "Light grid"): a grid of
    // (transmittance towards the light, ambient occlusion) at the voxel centres of one level.
    vec4 lightDir;          // xyz: unit world direction towards the light (w unused)
    uint shadows;           // 1: shadows towards lightDir
    uint aoDirections;      // ambient occlusion's directions (0: no AO)
    uint aoSteps;           // its steps per direction
    int lightLevel;         // the level of the light grid
    float lightCellVoxels;  // level-0 voxels per grid cell (2^lightLevel)
    float shadowStepMm;     // the shadow ray's step (one cell, mm)
    float aoStrength;       // in [0, 1]
    float aoInnerMm;        // AO: inner radius (mm, where its steps start)
    float aoStepMm;         // AO: step (mm)
    uint lightPad0, lightPad1, lightPad2;
    uvec4 lightDims;                           // xyz: grid nodes per axis (w unused)
    vec4 clipVoxel[BRICKRAY_MAX_CLIP_PLANES];  // the clip planes in level-0 corner coordinates
    // (Everything from lightDir to here is what the light grid depends on: see Raycaster.)
};

/// One output pixel: colour (premultiplied over the background, alpha = coverage) and the raw
/// results the tests compare: x distance (mm) to the first hit (-1: none), y finest level
/// sampled (-1: none), z the mode's scalar (max, min, mean, integral of mu...), w samples.
/// Region renders (one rank's part of a distributed render, composited sort-last afterwards)
/// take the lattice samples whose ray parameter lies in the region's half-open interval and
/// leave colour premultiplied over nothing (the background comes after compositing). With
/// regionFront, a DVR ray starts at the opacity the regions in front left (so that early
/// termination stops where the whole ray would) and leaves its own part of the composite.
/// Average and DRR leave their partial integrals instead of a colour: x the integral of the
/// value (DRR: of mu) over the ray, y its length (mm).
struct RenderPixel {
    vec4 color;
    vec4 aux;
};

// ---- Meshes (hybrid rendering: shaders/mesh.vert, mesh.frag; render/mesh_layers.h) --------

#define BRICKRAY_MAX_MESH_LAYERS 8

/// Push constants of one mesh's draw into a depth-peeled layer.
struct MeshPush {
    vec4 clipRow[4];  // rows of the world -> clip-space matrix
    vec4 color;       // the mesh's colour and opacity (not premultiplied)
    uint peel;        // 0: the first layer; else fragments at or before the last layer's depth go
    uint mesh;        // the mesh's index (fragments keep mesh + 1)
    uint pad0, pad1;
};

/// A mesh layer buffer holds, for layer k (front to back) and pixel i of the dispatch (row
/// major, row 0 at the top), two uvec4 at [(2k + 0) * pixels + i] and [(2k + 1) * pixels + i]:
/// the fragment's world position (float bits) and colour (packUnorm4x8), and its unit world
/// normal (float bits) and mesh + 1 (0: no fragment in this layer).
#define BRICKRAY_MESH_WORDS 2

// ---- Fusion (shaders/fuse.comp) ----------------------------------------------------------

// Volumes one fused pass intermixes: 4 storage-buffer arrays of this size plus 3 buffers stay
// within maxPerStageDescriptorStorageBuffers = 32 (lavapipe; the spec's minimum is 4).
#define BRICKRAY_MAX_FUSED 7
#define BRICKRAY_FUSED_INTENSITY 0
#define BRICKRAY_FUSED_LABEL 1  // nearest-sampled ids through a colour lookup table
#define BRICKRAY_FUSED_MASK 2   // nearest-sampled ids; only selected ids let intensities show

/// One fused volume. Its paging tables are element v of bindings 1-4 and 6, its cell ranges
/// element v of binding 9 (a uniform texel buffer: storage buffers are all taken).
struct FusedVolume {
    vec4 tfDomain;      // intensity: x table value low (stored), y entries / (high - low),
                        // z entries, w TF reference length (mm); label/mask: z LUT entries
    float weight;       // opacity factor
    uint firstEntry;    // its table's first entry in the tables buffer
    uint greyWindow;    // 1: MIP without a TF, through the grey window below
    uint visibleTable;  // tables[visibleTable + i].x: entries of its table before i with alpha > 0
    float windowLo, windowScale;  // stored units: low, 1 / (high - low)
    // MIP: once its maximum reaches this stored value (where its TF or grey window clamps) the
    // volume's colour cannot change: its maximum becomes 3e38 and it samples no more.
    float extremumStop;
    float pad2;
};

struct FuseParams {
    vec4 light;  // ambient, diffuse, specular, shininess
    vec4 clip[BRICKRAY_MAX_CLIP_PLANES];
    float terminateOpacity;  // early ray termination (the host composes the background)
    uint clipCount, volumeCount;
    uint skipCells;  // 1: skip brick cells whose value range cannot change the image
    // Region renders (the REGION variant): the box [lo, hi) (xyz; w unused) in the level-0
    // corner coordinates of fused volume regionVolume (the ray parameter t is every volume's),
    // see RenderPixel.
    vec4 regionLo, regionHi;
    uint regionFront;  // 1: rays start at the opacity in front (binding 0)
    uint regionVolume;
    uint meshLayerCount;   // the MESH variant: mesh layers drawn (binding 10)
    uint meshLayerPixels;  // and pixels per layer
    // The 8x8 tiles drawn (their indices follow FuseParams in its buffer, row-major over the
    // image, tilesX per row); a tile whose rays met a missing brick is stamped with tileFrame
    // (binding 11), so that the next frame draws only those again.
    uint tilesX, tileFrame;
    uint tilePad0, tilePad1;
    FusedVolume vol[BRICKRAY_MAX_FUSED];
    FrameParams frame[BRICKRAY_MAX_FUSED];  // each volume's pager parameters this frame
};

#ifdef __cplusplus
static_assert(sizeof(FusedVolume) == 48);
static_assert(sizeof(FuseParams) == 7 * 16 + 16 + 32 + 16 + 16 + BRICKRAY_MAX_FUSED * (48 + 224));
static_assert(sizeof(RenderParams) ==
              10 * 16 + 4 * 16 + 32 + 2 * 16 + 5 * 16 + BRICKRAY_MAX_CLIP_PLANES * 16);
static_assert(sizeof(MeshPush) == 96);
static_assert(sizeof(RenderPixel) == 32);
}  // namespace brickray::gpu
#endif

#endif
