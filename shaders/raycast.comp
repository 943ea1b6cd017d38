#version 450
// The octree raycaster: one invocation per pixel marches its ray through the paged brick pool.
// Per sample it picks the level whose voxel size matches the pixel footprint (t * pixel angle *
// lod bias; orthographic: the pixel size), descends the octree to it, samples the brick (or the
// nearest resident ancestor, requesting the missing one) and composites by MODE. The step follows
// the level (step voxels * 2^level, with opacity correction); boxes that cannot change the image
// (absent = background, constant, transparent under the TF, or unable to beat the running MIP /
// MinIP) are crossed in one move (brick-level DDA) and never requested. Equations: README
// "Rendering"; the CPU reference (render/reference.cpp) implements the same ones in double.
#extension GL_GOOGLE_include_directive : require
#include "include/render_layout.h"

layout(local_size_x = 8, local_size_y = 8) in;

layout(constant_id = 0) const int MODE = BRICKRAY_MODE_DVR;
layout(constant_id = 1) const int CLASSIFY = BRICKRAY_CLASSIFY_POST;
layout(constant_id = 2) const bool SHADE = false;
layout(constant_id = 3) const int CLIPS = 0;
layout(constant_id = 4) const bool DEPTH_CUE = false;
layout(constant_id = 5) const bool CAP = false;
layout(constant_id = 6) const bool NEAREST = false;  // nearest-neighbour samples (comparison)
// Development only: a path under evaluation, compiled as its own variant where nonzero
// (`bench render --ab --experiment N` times it against 0, frames alternated); 0 in the product.
layout(constant_id = 7) const uint EXPERIMENT = 0u;
// A region render (one rank's part of a distributed render; R.regionLo/Hi, RenderPixel).
layout(constant_id = 8) const bool REGION = false;
// Volumetric lighting: the pass that fills the light grid, or the raycast that reads it.
layout(constant_id = 9) const int LIGHTING = BRICKRAY_LIGHTING_NONE;
// An orthographic camera (FrameParams::perspective 0): the level never changes along a ray, so
// the loop drops its level step (lavapipe runs it, untaken, on every segment: 0.91-0.95x).
layout(constant_id = 10) const bool ORTHO = false;

layout(std430, binding = 0) readonly buffer Params { FrameParams pBuf; };
// The parameter blocks as copied by main (p = pBuf, R = RBuf): lavapipe loads a storage
// buffer's words again on every pass of a loop that reads them (ch2better 512^2 DVR 0.85x,
// MIP 0.92x, MinIP 0.78x the frame that read the buffers); a GPU keeps them in registers
// either way.
FrameParams p;
layout(binding = 1) uniform usamplerBuffer nodeTexels;  // GpuNodes, two RGBA32UI texels each
layout(std430, binding = 2) buffer Requests {
    uint header[BRICKRAY_REQUEST_HEADER_UINTS];
    uint requests[];
};
layout(std430, binding = 3) buffer NodeStamps { uint requestedFrame[]; };
layout(std430, binding = 4) buffer SlotStamps { uint slotUsedFrame[]; };
layout(std430, binding = 5) writeonly buffer Output { RenderPixel pixels[]; };
layout(binding = 6) uniform sampler3D atlas;
layout(std430, binding = 7) readonly buffer Render { RenderParams RBuf; };
RenderParams R;  // (see p)
// The transfer functions' tables: RGBA32F texels (a texel read is one vector gather; see
// nodeFromTexels).
layout(binding = 8) uniform samplerBuffer tableTexels;
#define BRICKRAY_TABLE(i) texelFetch(tableTexels, int(i))
// The 8x8 tiles to draw: tiles[0 .. dispatched) are tile indices (row-major over the image);
// tiles[tileCount + i] is stamped with the frame when a ray of tile i met a missing brick, so
// the next frame of an offline render redraws only those (README "convergence").
layout(std430, binding = 9) buffer Tiles { uint tiles[]; };
layout(binding = 10) uniform samplerBuffer cellTexels;  // CellRanges: RG32F texels (lo, hi)
#ifndef BRICKRAY_DENSE_BASELINE
// Region renders behind others (R.regionFront): the opacity in front of each pixel.
layout(std430, binding = 11) readonly buffer Front { float frontOpacity[]; };
// The light grid (see "Light grid" below).
// The grid pass writes the buffer; the host copies its nodes into the texture the rays sample.
layout(std430, binding = 12) buffer LightGrid {
    uint lightMissed;  // 1: this grid pass met a missing brick (the host clears it before)
    uint lightPad0, lightPad1, lightPad2;
    uint lightCells[];  // packUnorm2x16(transmittance towards the light, occlusion), x fastest
};
layout(binding = 13) uniform sampler3D lightTexture;  // the same nodes, RG16 unorm, trilinear
const bool LIT = LIGHTING == BRICKRAY_LIGHTING_LIT;
// Hybrid rendering: meshes composited in depth order (dvr and iso; see "Meshes" below), in a
// SPIR-V of its own (-DBRICKRAY_MESH): a specialization constant left the code in every
// variant, and lavapipe took 0.8 s longer to compile each.
#ifdef BRICKRAY_MESH
const bool MESH = true;
layout(std430, binding = 14) readonly buffer MeshLayers { uvec4 meshWords[]; };
#define MESH_WORD(i) meshWords[i]
#include "include/mesh.glsl"
#else
const bool MESH = false;
#endif
#else
const bool LIT = false;
const bool MESH = false;
#endif

#include "include/traversal.glsl"
#include "include/classify.glsl"

const bool NEEDS_TF = CLASSIFY != BRICKRAY_CLASSIFY_NONE;
// (Iso takes its gradient only at the hit: isoColorAt.)
const bool NEEDS_GRADIENT = SHADE || CLASSIFY == BRICKRAY_CLASSIFY_2D;
// Variants whose samples inside a brick need nothing but the fetch, the TF (with shading and
// depth cue) and the composite (MIP and MinIP, whose TF if any classifies only the result,
// post-classified DVR with trilinear samples, and iso, whose samples only tell the side of the
// value) march each brick segment in a tight loop (see main).
// (Named parts: glslang 11 emits an undefined id for a nested || inside && here.)
// Average and DRR integrate the raw values along the ray (through the window at the end).
const bool EXTREMUM = MODE == BRICKRAY_MODE_MIP || MODE == BRICKRAY_MODE_MINIP;
const bool INTEGRAL = MODE == BRICKRAY_MODE_AVERAGE || MODE == BRICKRAY_MODE_DRR;
const bool RESULT_CLASSIFIED =
    CLASSIFY == BRICKRAY_CLASSIFY_NONE || CLASSIFY == BRICKRAY_CLASSIFY_POST;
const bool RAW_SAMPLES = EXTREMUM || INTEGRAL;
// Composited front to back through the 1D TF (MIDA and MIP-DVR with their own rules).
const bool DVR_LIKE =
    MODE == BRICKRAY_MODE_DVR || MODE == BRICKRAY_MODE_MIDA || MODE == BRICKRAY_MODE_MIPDVR;
const bool ISO = MODE == BRICKRAY_MODE_ISO;
const bool TIGHT_RAW = RAW_SAMPLES && RESULT_CLASSIFIED;
const bool TIGHT_DVR = DVR_LIKE && CLASSIFY == BRICKRAY_CLASSIFY_POST;
const bool TIGHT_RAW_OR_DVR = TIGHT_RAW || TIGHT_DVR;
const bool TIGHT_MODE = TIGHT_RAW_OR_DVR || ISO;
const bool TIGHT = !NEAREST && !CAP && TIGHT_MODE;

// ---- Octree location ---------------------------------------------------------------------

// A descent's answer (include/descent.glsl: REGION_*) with what sampling the brick needs.
struct Located {
    int kind;
    uint node;
    int level;
    float value;    // REGION_CONST
    vec3 lo, hi;    // the box (level-0 corner coordinates) of CONST and SKIP regions
    float rangeLo;  // REGION_SKIP: the skipped subtree's smallest value (iso: which side it is on)
    // REGION_SAMPLE, computed once per brick (the samples in it need no node, slot or level
    // arithmetic): a constant node's value, or the atlas texture coordinate tc = u * tcScale +
    // tcOffset of level-0 corner position u.
    bool constant;
    uint slot;
    vec3 tcScale, tcOffset;
    vec3 brickLo;    // the brick's lowest corner (level-0 corner coordinates)
    float cellSize;  // edge of its min/max cells in level-0 voxels
};

float B;      // brick edge
int levels;   // pyramid levels
bool missed;  // this ray met a brick it wanted and found missing
float best;   // running MIP maximum / MinIP minimum (stored units), for dynamic skipping

void request(uint node) {
    missed = true;
    if (atomicExchange(requestedFrame[node], p.frame) != p.frame) {
        uint i = atomicAdd(header[0], 1u);
        if (i < p.requestCapacity) requests[i] = node;
    }
}

bool dynamicSkip(GpuNode n) {
    if (MODE == BRICKRAY_MODE_MIP) return n.subtreeMax <= best;
    if (MODE == BRICKRAY_MODE_MINIP) return n.subtreeMin >= best;
    return false;
}

#define BRICKRAY_NODE(v, i) BRICKRAY_NODE_TEXELS(nodeTexels, i)
#define BRICKRAY_REQUEST(v, i) request(i)
#define BRICKRAY_SKIP(v, n, best) ((n.childMask & BRICKRAY_NODE_INVISIBLE) != 0u || dynamicSkip(n))
#include "include/descent.glsl"

#ifdef BRICKRAY_DENSE_BASELINE
// Benchmark baseline only (compiled separately, never in the product): binding 6 is one dense
// 3D texture of the whole level 0; every sample reads it directly.
Located locate(vec3 u, int want) {
    Located r;
    r.kind = REGION_SAMPLE;
    r.node = 0u;
    r.level = 0;
    r.value = 0.0;
    r.rangeLo = 0.0;
    r.constant = false;
    r.slot = 0u;
    r.tcScale = 1.0 / p.dims0.xyz;
    r.tcOffset = vec3(0.0);
    r.brickLo = vec3(0.0);
    r.cellSize = 0.0;
    return r;
}
#else
// The sampled node's per-brick constants (see Located), and its slot stamped as used.
void bindSample(inout Located r, GpuNode n, int level, vec3 u) {
    r.constant = (n.childMask & BRICKRAY_NODE_CONSTANT) != 0u;
    r.value = n.constantValue;
    r.slot = n.slot;
    if (r.constant) return;
    slotUsedFrame[n.slot] = p.frame;
    brickTexture(p, n.slot, level, u, r.tcScale, r.tcOffset);
    float size = exp2(float(level));
    r.brickLo = floor(u / (size * B)) * (size * B);  // the node's brick at its level
    r.cellSize = size * float(p.cellEdge);
}

// The last descent's state at the parent level of the brick it wanted (see DescentStart): the
// next descent to a brick under the same parent starts there instead of at the root.
int parentLevel = -1;
uvec3 parentBrick;
DescentStart parentStart;

// Descends from the root (or the kept parent) towards level `want` at corner position u.
Located locate(vec3 u, int want) {
    Located r;
    r.constant = false;
    r.slot = BRICKRAY_NO_SLOT;
    r.tcScale = vec3(0.0);
    r.tcOffset = vec3(0.0);
    r.brickLo = vec3(0.0);
    r.cellSize = 0.0;
    DescentStart start = descentRoot(levels);
    const int pl = want + 1;
    uvec3 pb = uvec3(0u);
    if (pl < levels) {
        pb = uvec3(floor(u / (exp2(float(pl)) * B)));
        if (pl == parentLevel && pb == parentBrick) start = parentStart;
    }
    DescentStart kept;
    Descent dd = descend(0, u, want, B, p.background, best, start, pl, kept);
    if (kept.level == pl) {
        parentLevel = pl;
        parentBrick = pb;
        parentStart = kept;
    }
    r.kind = dd.kind;
    r.node = dd.node;
    r.level = dd.level;
    r.value = dd.value;
    r.rangeLo = dd.rangeLo;
    r.lo = dd.lo;
    r.hi = dd.hi;
    if (r.kind == REGION_SAMPLE) bindSample(r, BRICKRAY_NODE(0, r.node), r.level, u);
    return r;
}
#endif

// locate() with the last answer kept while samples stay in the same brick of the wanted level.
int cachedWant = -1;
uvec3 cachedBrick;
Located cached;

Located locateCached(vec3 u, int want) {
    uvec3 b = uvec3(floor(u / (exp2(float(want)) * B)));
    if (want == cachedWant && b == cachedBrick) return cached;
    Located r = locate(u, want);
    // Constant boxes cover the whole brick of the wanted level too. (Fewer descents also
    // matter on lavapipe, which ends a shader's loops after 65535 iterations in all.)
    if (r.kind == REGION_SAMPLE || r.kind == REGION_CONST) {
        cachedWant = want;
        cachedBrick = b;
        cached = r;
    } else {
        cachedWant = -1;
    }
    return r;
}

float texelValue(vec3 tc) {
    if (NEAREST) {
        ivec3 i = ivec3(floor(tc * vec3(textureSize(atlas, 0))));
        return texelFetch(atlas, i, 0).r * p.valueScale + p.valueOffset;
    }
    return texture(atlas, tc).r * p.valueScale + p.valueOffset;
}

// ---- Classification ----------------------------------------------------------------------

vec4 tf1(float v) { return tfLookup(0, R.tfDomain, v); }

// Bilinear lookup in a row-major table of RGBA at BRICKRAY_TABLE(base...) with `row` entries per
// row, at fractional entry coordinates x (already clamped to the table).
vec4 bilinear(int base, int row, vec2 x, ivec2 last) {
    ivec2 i = min(ivec2(x), last - 1);
    vec2 f = x - vec2(i);
    int r0 = base + i.y * row + i.x, r1 = r0 + row;
    return mix(mix(BRICKRAY_TABLE(r0), BRICKRAY_TABLE(r0 + 1), f.x),
               mix(BRICKRAY_TABLE(r1), BRICKRAY_TABLE(r1 + 1), f.x), f.y);
}

// Pre-integrated segment (front value sf, back value sb): premultiplied rgb, alpha, for the
// TF's reference length.
vec4 preint(float sf, float sb) {
    float n = float(R.preintEntries);
    float scale = R.tfDomain.y * (n - 1.0) / (R.tfDomain.z - 1.0);
    vec2 x = clamp((vec2(sf, sb) - R.tfDomain.x) * scale, 0.0, n - 1.0);
    return bilinear(int(R.tfDomain.z), int(n), x, ivec2(int(n) - 1));
}

// 2D TF: value x gradient magnitude (stored units per mm).
vec4 tf2(float v, float g) {
    float nv = R.tfDomain.z, ng = float(R.gradEntries);
    vec2 x = vec2(clamp((v - R.tfDomain.x) * R.tfDomain.y, 0.0, nv - 1.0),
                  clamp(g / R.gradHigh * (ng - 1.0), 0.0, ng - 1.0));
    int base = int(R.tfDomain.z) + int(R.preintEntries * R.preintEntries);
    return bilinear(base, int(nv), x, ivec2(int(nv) - 1, int(ng) - 1));
}

float grey(float v) { return clamp((v - R.windowLo) * R.windowScale, 0.0, 1.0); }

float correctAlpha(float a, float ds) { return correctAlphaTo(a, ds, R.tfDomain.w); }

// One MIDA step (maximum intensity difference accumulation): premultiplied k at grey value f
// (windowed), weighted by how far f raises the running maximum midaMax.
void midaComposite(inout vec3 C, inout float A, inout float midaMax, float f, vec4 k) {
    float delta = f > midaMax ? f - midaMax : 0.0;
    midaMax = max(midaMax, f);
    if (R.midaGamma < 0.0) delta *= 1.0 + R.midaGamma;
    float beta = 1.0 - delta;
    C = beta * C + (1.0 - beta * A) * k.rgb;
    A = beta * A + (1.0 - beta * A) * k.a;
}

// ---- Cells ---------------------------------------------------------------------------------

#ifdef BRICKRAY_DENSE_BASELINE
const bool CELLS = false;
#else
const bool CELLS = TIGHT;
#endif

// Cell i of the pool's cell ranges.
CellRange cellAt(uint i) {
    vec2 t = texelFetch(cellTexels, int(i)).xy;
    CellRange c;
    c.lo = t.x;
    c.hi = t.y;
    return c;
}

// Whether no sample inside a cell of value range c can change the result: under the TF every
// entry its values reach is transparent (DVR), all lie below DRR's window, or all lie on the
// iso side the ray is on (isoSide: +1 at or above the value, -1 below, 0 unknown). The range is
// widened by the float roundings of texel conversion and filtering.
bool cellIdle(CellRange c, float isoSide) {
    if (!(c.lo <= c.hi)) return false;  // no finite voxels recorded: always sampled
    float pad = 1e-6 * (abs(c.lo) + abs(c.hi) + abs(p.valueScale) + abs(p.valueOffset));
    if (MODE == BRICKRAY_MODE_DRR) return c.hi + pad <= R.drrMuLow;  // attenuates nothing
    if (MODE == BRICKRAY_MODE_AVERAGE) return false;                 // every sample counts
    if (MODE == BRICKRAY_MODE_MIDA || MODE == BRICKRAY_MODE_MIPDVR) return false;  // maxima too
    if (MODE == BRICKRAY_MODE_ISO) {  // wholly on the side the ray is on: no crossing in it
        if (isoSide > 0.0) return c.lo - pad >= R.isoValue;
        if (isoSide < 0.0) return c.hi + pad < R.isoValue;
        return false;
    }
    return tfRangeInvisible(R.visibleTable, R.tfDomain, c.lo - pad, c.hi + pad);
}

#define BRICKRAY_CELL_IDLE(v, i, side) cellIdle(cellAt(i), side)
#include "include/cells.glsl"

// ---- Samples -----------------------------------------------------------------------------

struct Sample {
    float v;
    vec3 grad;      // world gradient (stored units per mm); zero in constant regions
    vec4 preColor;  // CLASSIFY_PRE: classified then interpolated, premultiplied
};

vec3 toWorldGradient(vec3 gLevel, int level) {
    // Level-l voxel gradient -> level-0 voxel gradient -> world (the inverse affine's rows).
    vec3 g0 = gLevel / exp2(float(level));
    return g0.x * p.worldToVoxel0.xyz + g0.y * p.worldToVoxel1.xyz + g0.z * p.worldToVoxel2.xyz;
}

vec4 preClassified(uint slot, int level, vec3 u) {
    // Classify the 8 voxels around u, then interpolate the premultiplied colours.
    vec3 ul = u / exp2(float(level));
    vec3 local = ul - B * floor(ul / B) + 1.0 - 0.5;  // texel-index space
    vec3 f = fract(local);
    ivec3 i0 = ivec3(floor(local));
    float E = p.slotEdge;
    ivec3 sc = ivec3(slotCorner(p, slot)) * int(E);
    vec4 acc = vec4(0.0);
    for (int c = 0; c < 8; ++c) {
        ivec3 o = ivec3(c & 1, (c >> 1) & 1, c >> 2);
        ivec3 t = clamp(i0 + o, ivec3(0), ivec3(int(E) - 1));
        float v = texelFetch(atlas, sc + t, 0).r * p.valueScale + p.valueOffset;
        vec4 k = tf1(v);
        vec3 w3 = mix(1.0 - f, f, vec3(o));
        acc += w3.x * w3.y * w3.z * vec4(k.rgb * k.a, k.a);
    }
    return acc;
}

// A value with no gradient: constant regions and constant ancestors.
Sample constantSample(float v) {
    Sample s;
    s.v = v;
    s.grad = vec3(0.0);
    s.preColor = vec4(0.0);
    if (CLASSIFY == BRICKRAY_CLASSIFY_PRE) {
        vec4 k = tf1(v);
        s.preColor = vec4(k.rgb * k.a, k.a);
    }
    return s;
}

// The value at texture coordinate tc and, when needed, the world gradient from central
// differences at +-h (texture units: half a voxel of the sampled level).
// The world gradient at tc by central differences at +-h (texture units) of a level's texels.
vec3 gradientAt(vec3 tc, vec3 h, int level) {
    vec3 g = vec3(texelValue(tc + vec3(h.x, 0, 0)) - texelValue(tc - vec3(h.x, 0, 0)),
                  texelValue(tc + vec3(0, h.y, 0)) - texelValue(tc - vec3(0, h.y, 0)),
                  texelValue(tc + vec3(0, 0, h.z)) - texelValue(tc - vec3(0, 0, h.z)));
    return toWorldGradient(g, level);
}

Sample textureSample(vec3 tc, vec3 h, int level) {
    Sample s;
    s.v = texelValue(tc);
    s.grad = vec3(0.0);
    s.preColor = vec4(0.0);
    if (NEEDS_GRADIENT) s.grad = gradientAt(tc, h, level);
    return s;
}

Sample sampleNode(Located L, vec3 u) {
    if (L.kind == REGION_CONST) return constantSample(L.value);
#ifdef BRICKRAY_DENSE_BASELINE
    return textureSample(u / p.dims0.xyz, 0.5 / p.dims0.xyz, 0);
#else
    if (L.constant) return constantSample(L.value);
    // Half a voxel either side stays inside the brick's apron.
    Sample s =
        textureSample(u * L.tcScale + L.tcOffset, 0.5 / (p.atlasSlots.xyz * p.slotEdge), L.level);
    if (CLASSIFY == BRICKRAY_CLASSIFY_PRE) s.preColor = preClassified(L.slot, L.level, u);
    return s;
#endif
}

// The value alone (no gradient, whatever the variant samples with).
float valueNode(Located L, vec3 u) {
    if (L.kind == REGION_CONST) return L.value;
#ifdef BRICKRAY_DENSE_BASELINE
    return texelValue(u / p.dims0.xyz);
#else
    if (L.constant) return L.value;
    return texelValue(u * L.tcScale + L.tcOffset);
#endif
}

// The world gradient at u (zero in constant regions), as sampleNode takes it.
vec3 gradientNode(Located L, vec3 u) {
    if (L.kind != REGION_SAMPLE) return vec3(0.0);
#ifdef BRICKRAY_DENSE_BASELINE
    return gradientAt(u / p.dims0.xyz, 0.5 / p.dims0.xyz, 0);
#else
    if (L.constant) return vec3(0.0);
    return gradientAt(u * L.tcScale + L.tcOffset, 0.5 / (p.atlasSlots.xyz * p.slotEdge), L.level);
#endif
}

// ---- Shading -----------------------------------------------------------------------------

vec3 shade(vec3 color, vec3 grad, vec3 dir) { return shadeHeadlight(R.light, color, grad, dir); }

// ---- Light grid ----------------------------------------------------------------------------
// Shadows and ambient occlusion come from a grid whose nodes are the voxel centres of one level
// (R.lightLevel; node g at level-0 corner position (g + 1/2) 2^level), filled each frame by a
// pass of its own (LIGHTING_GRID) from that level's resident bricks (missing ones requested,
// their resident ancestors sampled meanwhile; the host keeps a grid that met none for as long as
// what it depends on stays the same). A node holds the transmittance of the 1D TF's
// opacity along the ray towards the light (samples at (j + 1/2) step, to the volume's edge) and
// the unoccluded fraction min(1, 2 mean T) of the AO directions: T between the inner radius (a
// finest voxel: a surface's own boundary layer does not occlude it) and the AO radius, relative
// to a half space (an open flat surface is unoccluded). A DVR sample takes both by
// trilinear interpolation (lightSample; shadows march their first cell at the sample's level,
// shadowAt). The CPU reference marches the same rays exactly from every sample.

#ifndef BRICKRAY_DENSE_BASELINE
// The AO directions (world, unnormalised): the 6 axes, the 8 cube corners, the 12 edges;
// R.aoDirections of them are used (render_settings.h aoDirectionTable lists the same groups).
const vec3 AO_DIRS[BRICKRAY_AO_MAX_DIRECTIONS] = vec3[](
    vec3(1, 0, 0), vec3(-1, 0, 0), vec3(0, 1, 0), vec3(0, -1, 0), vec3(0, 0, 1), vec3(0, 0, -1),
    vec3(1, 1, 1), vec3(-1, 1, 1), vec3(1, -1, 1), vec3(-1, -1, 1), vec3(1, 1, -1), vec3(-1, 1, -1),
    vec3(1, -1, -1), vec3(-1, -1, -1), vec3(1, 1, 0), vec3(-1, 1, 0), vec3(1, -1, 0),
    vec3(-1, -1, 0), vec3(1, 0, 1), vec3(-1, 0, 1), vec3(1, 0, -1), vec3(-1, 0, -1), vec3(0, 1, 1),
    vec3(0, -1, 1), vec3(0, 1, -1), vec3(0, -1, -1));

// A world direction's change of level-0 corner coordinates per mm.
vec3 voxelDirection(vec3 w) {
    return vec3(dot(p.worldToVoxel0.xyz, w), dot(p.worldToVoxel1.xyz, w),
                dot(p.worldToVoxel2.xyz, w));
}

// The TF's opacity of a step of ds mm at u from the level's resident bricks (0 where clipped
// away, skipped as invisible, or outside).
float opacityAt(vec3 u, int level, float ds) {
    for (int i = 0; i < CLIPS; ++i)
        if (dot(R.clipVoxel[i].xyz, u) + R.clipVoxel[i].w < 0.0) return 0.0;
    Located L = locateCached(u, level);
    if (L.kind != REGION_SAMPLE && L.kind != REGION_CONST) return 0.0;
    return correctAlpha(tf1(sampleNode(L, u).v).a, ds);
}

// Transmittance from u along dv (corner coordinates per mm) over at most n steps of ds mm,
// samples at s0 + (j + 1/2) ds, to the volume's edge; 0 below 1e-3.
float transmittance(vec3 u, vec3 dv, float s0, float ds, int level, int n) {
    float T = 1.0;
    for (int j = 0; j < n; ++j) {
        vec3 q = u + (s0 + (float(j) + 0.5) * ds) * dv;
        if (any(lessThan(q, vec3(0.0))) || any(greaterThan(q, p.dims0.xyz))) break;
        T *= 1.0 - opacityAt(q, level, ds);
        if (T < 1e-3) return 0.0;
    }
    return T;
}

void lightGridMain() {
    uvec3 n = R.lightDims.xyz;
    uint idx =
        (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * 64u + gl_LocalInvocationIndex;
    if (idx >= n.x * n.y * n.z) return;
    uvec3 g = uvec3(idx % n.x, (idx / n.x) % n.y, idx / (n.x * n.y));
    B = p.brickEdge;
    levels = int(p.levels);
    missed = false;
    best = -3.0e38;
    int level = R.lightLevel;
    vec3 u = min((vec3(g) + 0.5) * R.lightCellVoxels, p.dims0.xyz);
    float T = 1.0, ao = 1.0;
    if (R.shadows != 0u)
        T = transmittance(u, voxelDirection(R.lightDir.xyz), 0.0, R.shadowStepMm, level, 16384);
    int dirs = int(R.aoDirections);
    if (dirs > 0) {
        float sum = 0.0;
        for (int i = 0; i < dirs; ++i)
            sum += transmittance(u, voxelDirection(normalize(AO_DIRS[i])), R.aoInnerMm, R.aoStepMm,
                                 level, int(R.aoSteps));
        ao = min(1.0, 2.0 * sum / float(dirs));
    }
    lightCells[idx] = packUnorm2x16(vec2(T, ao));
    if (missed) lightMissed = 1u;
}

// The grid's (transmittance, occlusion) at u, trilinear between nodes (clamped at the edges):
// node g sits at texture coordinate (g + 1/2) / n.
vec2 lightAt(vec3 u) {
    return texture(lightTexture, u / (R.lightCellVoxels * vec3(R.lightDims.xyz))).rg;
}

// The transmittance towards the light at u of a sample at `level`: the first grid cell of the
// way is marched here at the sample's own level, one step per voxel of it (at most 8; a
// surface's semi-transparent layer shadows itself within a cell, which the grid alone would
// interpolate away), and the grid gives the rest from one cell on.
float shadowAt(vec3 u, int level) {
    vec3 dv = voxelDirection(R.lightDir.xyz);
    float span = R.shadowStepMm;  // one cell (mm)
    int n = clamp(int(exp2(float(R.lightLevel - level))), 1, 8);
    float T = transmittance(u, dv, 0.0, span / float(n), level, n);
    vec3 far = u + span * dv;
    if (T <= 0.0 || any(lessThan(far, vec3(0.0))) || any(greaterThan(far, p.dims0.xyz))) return T;
    return T * lightAt(far).x;
}

// Colour rgb lit with occlusion occ and transmittance T: ambient x (1 - strength (1 - occ)) +
// T x (diffuse, and with a normal Blinn-Phong's |n.l| diffuse and specular; two-sided) from
// light l (R.lightDir with shadows, the headlight otherwise). Clamped to [0, 1].
vec3 litColor(vec3 rgb, float occ, float T, bool hasNormal, vec3 nrm, vec3 dir) {
    float ambient = R.light.x * (1.0 - R.aoStrength * (1.0 - occ));
    if (!hasNormal) return min(rgb * (ambient + R.light.y * T), vec3(1.0));
    vec3 l = R.shadows != 0u ? R.lightDir.xyz : -dir;
    float nl = abs(dot(nrm, l)), nh = abs(dot(nrm, normalize(l - dir)));
    return min(rgb * (ambient + R.light.y * T * nl) + vec3(R.light.z * T * pow(nh, R.light.w)),
               vec3(1.0));
}

// A lit DVR sample's colour (litColor; unshaded: no normal).
vec3 lightSample(vec3 rgb, vec3 grad, vec3 u, vec3 dir, int level) {
    vec2 la = R.aoDirections > 0u ? lightAt(u) : vec2(1.0);
    float T = R.shadows != 0u ? shadowAt(u, level) : 1.0;
    float gl = length(grad);
    return litColor(rgb, la.y, T, SHADE && gl > 1e-20, grad / max(gl, 1e-30), dir);
}
#else
vec3 lightSample(vec3 rgb, vec3 grad, vec3 u, vec3 dir, int level) { return rgb; }
#endif

// ---- Iso surfaces ------------------------------------------------------------------------
// The surface is where the value crosses the iso value in either direction (a CT's bone from
// the air, a level set's zero from its positive outside): the first change of side along the
// ray.

// The side of the iso value v is on: +1 at or above it, -1 below.
float isoSideOf(float v) { return v >= R.isoValue ? 1.0 : -1.0; }

// Which side of the iso value position u is on (+1 at or above, -1 below), from a sample, or
// from the range of a box skipped there; sampled says whether v holds a value.
float isoSideAt(vec3 u, int want, out bool sampled, out float v) {
    Located L = locateCached(u, want);
    sampled = L.kind == REGION_SAMPLE || L.kind == REGION_CONST;
    v = sampled ? valueNode(L, u) : 0.0;
    return isoSideOf(L.kind == REGION_SKIP ? L.rangeLo : v);
}

// The crossing between ray parameters a (on side `from`, value fa when faKnown) and b (the
// other side): bisection over what is resident, then one secant step where both ends hold
// samples.
float isoCrossing(vec3 o, vec3 d, int want, float from, float a, float b, float fa, bool faKnown,
                  float fb, bool fbKnown) {
    for (int it = 0; it < 12; ++it) {
        float m = 0.5 * (a + b);
        bool sampled;
        float fm;
        if (isoSideAt(o + m * d, want, sampled, fm) == from) {
            a = m;
            fa = fm;
            faKnown = sampled;
        } else {
            b = m;
            fb = fm;
            fbKnown = sampled;
        }
    }
    if (faKnown && fbKnown && fb != fa)
        b = a + (b - a) * clamp((R.isoValue - fa) / (fb - fa), 0.0, 1.0);
    return b;
}

// The shaded surface colour at ray parameter t (unlit where no brick is sampled there).
#ifndef BRICKRAY_DENSE_BASELINE
// Lit iso surfaces (LIGHTING_LIT in iso mode; no light grid): rays from the hit at the ray's
// level. A ray is blocked where it meets the far side of the iso value (the side the viewer is
// not on); its samples start one voxel of the level off the surface, a voxel apart.
bool isoBlocked(vec3 u, vec3 w, float side, int want, float fromMm, float toMm) {
    vec3 dv = voxelDirection(w);
    float step = p.finestVoxelMm * exp2(float(want));
    for (int j = 0; j < 4096; ++j) {
        float s = fromMm + float(j) * step;
        if (s > toMm) break;
        vec3 q = u + s * dv;
        if (any(lessThan(q, vec3(0.0))) || any(greaterThan(q, p.dims0.xyz))) break;
        bool sampled;
        float v;
        if (isoSideAt(q, want, sampled, v) != side) return true;
    }
    return false;
}

// The surface colour at u (world gradient grad) lit as lightSample lights DVR: shadows from
// R.lightDir (0 or 1: the surface is opaque), occlusion as the open fraction of the AO
// directions in the hemisphere the viewer's side faces (from a voxel out to the radius).
vec3 isoLit(vec3 rgb, vec3 u, vec3 grad, vec3 dir, float side, int want) {
    float gl = length(grad);
    vec3 nrm = gl > 1e-20 ? side * grad / gl : -dir;  // towards the viewer's side
    float voxel = p.finestVoxelMm * exp2(float(want));
    bool shadows = R.shadows != 0u;
    vec3 l = shadows ? R.lightDir.xyz : -dir;
    float T = shadows && isoBlocked(u, l, side, want, voxel, 3.0e38) ? 0.0 : 1.0;
    float occ = 1.0;
    int dirs = int(R.aoDirections);
    if (dirs > 0) {
        float open = 0.0, count = 0.0;
        float radius = R.aoInnerMm + float(R.aoSteps) * R.aoStepMm;
        for (int i = 0; i < dirs; ++i) {
            vec3 w = normalize(AO_DIRS[i]);
            if (dot(w, nrm) <= 1e-6) continue;
            count += 1.0;
            if (!isoBlocked(u, w, side, want, max(voxel, R.aoInnerMm), radius)) open += 1.0;
        }
        if (count > 0.0) occ = open / count;
    }
    return litColor(rgb, occ, T, gl > 1e-20, nrm, dir);
}
#endif

// The iso surface's colour at ray parameter t, reached from `side` of the iso value.
vec3 isoColorAt(vec3 o, vec3 d, int want, float t, vec3 dir, float side) {
    vec3 u = o + t * d;
    Located L = locateCached(u, want);
    vec3 grad = gradientNode(L, u);
    vec3 col;
#ifndef BRICKRAY_DENSE_BASELINE
    if (LIT)
        col = isoLit(R.isoColor.rgb, u, grad, dir, side, want);
    else
#endif
        col = shade(R.isoColor.rgb, grad, dir);
    if (DEPTH_CUE) col *= exp(-R.cueRate * max(t - R.cueOrigin, 0.0));
    return col;
}

// ---- Meshes ------------------------------------------------------------------------------
// A ray composites its pixel's mesh layers (include/mesh.glsl) in depth order with its samples:
// a mesh fragment at ray parameter t goes before every sample at or past t, and a ray takes no
// sample past its first opaque fragment (the CPU reference intersects the triangles exactly and
// does the same). Fragments are shaded as the samples are: the headlight, or lit as the mode
// lights (the light grid in DVR, exact rays against the surface in iso); one outside the
// volume's box has no shadow or occlusion from it.

vec3 rayOrigin, rayDir;  // this ray (world)
#ifdef BRICKRAY_MESH
MeshRay meshes;

// The premultiplied colour of layer k's fragment at ray parameter t (u = o + t d).
vec4 meshSample(uint k, float t, vec3 o, vec3 d) {
    vec4 c;
    vec3 n;
    meshLayerSurface(meshes, k, c, n);
    vec3 dir = rayDir;
    bool hasNormal = dot(n, n) > 0.0;
    vec3 nf = dot(n, dir) > 0.0 ? -n : n;  // towards the viewer
    vec3 rgb;
    if (LIT) {
        vec3 u = o + t * d;
        int level = wantLevel(p, t, p.perspective != 0u);
        bool inside = all(greaterThanEqual(u, vec3(0.0))) && all(lessThanEqual(u, p.dims0.xyz));
        if (!inside) {
            rgb = litColor(c.rgb, 1.0, 1.0, hasNormal, nf, dir);
        } else if (MODE == BRICKRAY_MODE_ISO) {
            bool sampled;
            float v;
            float side = isoSideAt(u, level, sampled, v);
            rgb = isoLit(c.rgb, u, side * nf, dir, side, level);
        } else {
            float occ = R.aoDirections > 0u ? lightAt(u).y : 1.0;
            float T = R.shadows != 0u ? shadowAt(u, level) : 1.0;
            rgb = litColor(c.rgb, occ, T, hasNormal, nf, dir);
        }
    } else {
        rgb = shade(c.rgb, nf, dir);
    }
    if (DEPTH_CUE) rgb *= exp(-R.cueRate * max(t - R.cueOrigin, 0.0));
    return vec4(rgb * c.a, c.a);
}

// Composites the mesh fragments at or before ray parameter t not composited yet.
void meshesBefore(float t, vec3 o, vec3 d, inout vec3 C, inout float A, inout vec3 cC,
                  inout float cA, inout float hitT) {
    while (meshes.nextT < 3.0e38 && meshes.nextT <= t) {
        over(C, A, cC, cA, meshSample(meshes.next, meshes.nextT, o, d));
        if (hitT < 0.0 && A >= R.depthOpacity) hitT = meshes.nextT;
        meshAdvance(meshes, rayOrigin, rayDir);
    }
}
#else
void meshesBefore(float t, vec3 o, vec3 d, inout vec3 C, inout float A, inout vec3 cC,
                  inout float cA, inout float hitT) {}
#endif

// An opaque surface (an iso hit, the cut face) at t: the meshes in front of it, then it.
void opaqueSurface(float t, vec3 col, vec3 o, vec3 d, inout vec3 C, inout float A, inout vec3 cC,
                   inout float cA, inout float hitT) {
    if (MESH) meshesBefore(t, o, d, C, A, cC, cA, hitT);
    over(C, A, cC, cA, vec4(col, 1.0));
    if (hitT < 0.0) hitT = t;
}

// ---- Lattice -----------------------------------------------------------------------------

// The level change at the first lattice sample t past the level's end: the wanted level there
// and, when it differs, a new lattice from t (k = 0, the ray's end index again); then where
// this lattice's level ends (at least the next sample: a footprint that rounds to this level
// again). Returns whether the lattice changed. The main loop and a region render's replay of
// the ray before its region both take these steps, so both have the whole ray's lattice.
bool levelStep(float t, bool persp, float invD, float tEnd, inout int want, inout float tLevelEnd,
               inout float base, inout float ds, inout float k, inout float kEndRay,
               inout float kLevel) {
    int w = wantLevel(p, t, persp);
    tLevelEnd = levelEnd(p, w, persp);
    bool changed = w != want;
    if (changed) {
        want = w;
        ds = p.stepVoxels * exp2(float(want)) * invD;
        base = t;
        k = 0.0;
        kEndRay = latticeEnd(base, ds, tEnd);
    }
    kLevel = max(latticeEnd(base, ds, tLevelEnd), k + 1.0);
    return changed;
}

// ---- Main --------------------------------------------------------------------------------

void main() {
    p = pBuf;
    R = RBuf;
#ifndef BRICKRAY_DENSE_BASELINE
    if (LIGHTING == BRICKRAY_LIGHTING_GRID) {
        lightGridMain();
        return;
    }
#endif
    uint tilesX = (p.width + 7u) / 8u, tileCount = tilesX * ((p.height + 7u) / 8u);
    uint tile = tiles[gl_WorkGroupID.x];
    uvec2 px = uvec2(tile % tilesX, tile / tilesX) * 8u + tilePixel();
    if (px.x >= p.width || px.y >= p.height) return;
    missed = false;
    uint pix = px.y * p.width + px.x;
    B = p.brickEdge;
    levels = int(p.levels);
    vec3 dir, origin;
    cameraRay(p, px, origin, dir);
    bool persp = p.perspective != 0u;
    // Ray in level-0 corner coordinates u = voxel + 0.5 (box [0, dims0]); t in world mm.
    vec3 o = worldToVoxel(p, origin) + 0.5;
    vec3 d = worldToVoxel(p, origin + dir) + 0.5 - o;
    vec3 inv = 1.0 / d;
    float tn, tf;
    boxInterval(o, d, p.dims0.xyz, tn, tf);
    int capHit = -1;
    for (int i = 0; i < CLIPS; ++i)
        if (clipByPlane(R.clip[i], origin, dir, tn, tf)) capHit = i;
    // A region render takes the samples in [rn, rf) of the lattice the whole ray would have:
    // the lattice still starts at tn.
    const bool region = REGION;
    float rn = -3.0e38, rf = 3.0e38;
    if (region) regionInterval(R.regionLo.xyz, R.regionHi.xyz, o, d, inv, rn, rf);
    float tEnd = min(tf, rf);
    rayOrigin = origin;
    rayDir = dir;
#ifdef BRICKRAY_MESH
    meshes = meshRay(pix, R.meshLayerPixels, R.meshLayerCount, origin, dir);
    tEnd = min(tEnd, meshOpaqueT(meshes, origin, dir));
#endif

    RenderPixel outp;
    outp.color = vec4(R.background.rgb, 0.0);
    outp.aux = vec4(-1.0, -1.0, 0.0, 0.0);
    if (tf <= tn || p.nodeCount == 0u || tEnd <= max(tn, rn)) {
        if (region) outp.color = vec4(0.0);
        if (MESH) {
            // No samples: the meshes alone.
            vec3 C = vec3(0.0), cC = vec3(0.0);
            float A = 0.0, cA = 0.0, hitT = -1.0;
            meshesBefore(3.0e38, o, d, C, A, cC, cA, hitT);
            outp.color = vec4(C + (1.0 - A) * R.background.rgb, A);
            outp.aux.x = hitT;
        }
        pixels[pix] = outp;
        return;
    }

    vec3 C = vec3(0.0);
    float A = 0.0;
#ifndef BRICKRAY_DENSE_BASELINE
    // (A region behind others: composited on from the opacity in front, see RenderPixel.)
    if (MODE == BRICKRAY_MODE_DVR && region && R.regionFront != 0u) A = frontOpacity[pix];
#endif
    float A0 = A;
    float hitT = -1.0;
    float finest = -1.0;
    float nSamples = 0.0;
    best = MODE == BRICKRAY_MODE_MINIP ? 3.0e38 : -3.0e38;
    float bestT = -1.0;
    float sum = 0.0, len = 0.0;  // average, drr
    float prevV = 0.0;
    bool havePrev = false;
    float isoSide = 0.0;   // iso: +1 the ray so far is at or above the value, -1 below, 0 unknown
    float isoKnownT = tn;  // iso: the last position known to be on isoSide
    float cvpMax = -3.0e38;
    bool cvpRising = false, done = false;
    float midaMax = 0.0;
    vec3 cC = vec3(0.0);  // compensation of the colour and opacity sums (see over())
    float cA = 0.0;
    float invD = 1.0 / length(d);  // world mm per level-0 voxel along the ray

    if (CAP && capHit == int(R.capPlane) && tn >= rn) {
        // The cut face: original intensities on the plane, opaque.
        vec3 u = o + tn * d;
        Located L = locateCached(u, wantLevel(p, tn, persp));
        if (L.kind == REGION_SAMPLE || L.kind == REGION_CONST) {
            float g = grey(sampleNode(L, u).v);
            opaqueSurface(tn, vec3(g), o, d, C, A, cC, cA, hitT);
            done = true;
        }
    }

    // Samples at t = base + k * ds on a lattice that restarts at the first sample where the
    // level (and so the step) changes: positions carry one rounding, not the drift of repeated
    // additions, and the lattice is a function of the ray alone (every run below ends where
    // the level does), so a region render can start it anywhere.
    int want = wantLevel(p, tn, persp);
    float tLevelEnd = levelEnd(p, want, persp);
    float ds = p.stepVoxels * exp2(float(want)) * invD;
    float base = tn + 0.5 * ds, k = 0.0;
    // Lattice indices this lattice does not reach: the ray's (or region's) end, the level's end.
    float kEndRay = latticeEnd(base, ds, tEnd);
    float kLevel = max(latticeEnd(base, ds, tLevelEnd), 1.0);
    if (region && rn > tn) {
        // To the region's first sample, through the level changes the ray makes before it.
        float tPrev = -1.0;
        int wantPrev = want;
        for (int i = 0; i < 64 && kLevel < 3.0e38; ++i) {
            k = kLevel;
            float tSwitch = latticeT(base, k, ds);
            if (tSwitch >= rn) break;
            tPrev = latticeT(base, k - 1.0, ds);
            wantPrev = want;
            levelStep(tSwitch, persp, invD, tEnd, want, tLevelEnd, base, ds, k, kEndRay, kLevel);
        }
        k = latticeEnd(base, ds, rn);
        if (k > 0.0) {
            tPrev = latticeT(base, k - 1.0, ds);
            wantPrev = want;
        }
        // The sample before the region: the iso side and the previous value (pre-integration)
        // it leaves, as the whole ray would have them here.
        if (tPrev >= tn && (MODE == BRICKRAY_MODE_ISO || CLASSIFY == BRICKRAY_CLASSIFY_PREINT)) {
            bool sampled;
            float v;
            isoSide = isoSideAt(o + tPrev * d, wantPrev, sampled, v);
            isoKnownT = tPrev;
            prevV = v;
            havePrev = sampled;
        }
    }
    float t;
    uint steps = 0u;
    // Brick segments: the wanted level holds until tLevelEnd and the located region (a brick
    // of that level, or a constant or skipped box) until tRegionEnd, so the samples between
    // take no level choice, descent or atlas arithmetic: fetch, classify, composite.
    float tRegionEnd = -1.0;
    Located L;
    while (!done && steps < p.maxSteps) {
        t = latticeT(base, k, ds);
        if (!ORTHO && k >= kLevel &&
            levelStep(t, persp, invD, tEnd, want, tLevelEnd, base, ds, k, kEndRay, kLevel))
            tRegionEnd = -1.0;  // the located region was of the old level
        if (k >= kEndRay) break;
        ++steps;
        // Samples this lattice takes at most before the ray or the level ends.
        float kStop = min(kEndRay, kLevel);
        vec3 u = o + t * d;
        if (t >= tRegionEnd) {
            L = locate(u, want);
            vec3 lo = L.lo, hi = L.hi;
            if (L.kind == REGION_SAMPLE) nodeBox(u, want, B, lo, hi);
            tRegionEnd = L.kind == REGION_NONE ? t : boxExit(lo, hi, o, d, inv);
        }
        float run = 1.0;  // lattice samples this region covers (including this one)
        if (L.kind == REGION_CONST || L.kind == REGION_SKIP)
            run = max(1.0, min(ceil((tRegionEnd - t) / ds), kStop - k));
        if (L.kind == REGION_NONE) {
            k += 1.0;
            continue;
        }
        if (L.kind == REGION_SKIP) {
            if (MODE == BRICKRAY_MODE_CVP && cvpRising) {
                done = true;  // values fall below the threshold: the maximum was local
                break;
            }
            if (MODE == BRICKRAY_MODE_ISO) {
                // A skipped box lies wholly on one side of the iso value (see Raycaster). A ray
                // that arrives from the other side crossed just before it.
                float side = isoSideOf(L.rangeLo);
                if (isoSide != 0.0 && side != isoSide) {
                    float th =
                        isoCrossing(o, d, want, isoSide, isoKnownT, t, prevV, havePrev, 0.0, false);
                    opaqueSurface(th, isoColorAt(o, d, want, th, dir, isoSide), o, d, C, A, cC, cA,
                                  hitT);
                    done = true;
                    break;
                }
                isoSide = side;
                isoKnownT = t + (run - 1.0) * ds;
            }
            havePrev = false;
            k += run;
            continue;
        }
        if (TIGHT && (L.kind == REGION_SAMPLE || L.kind == REGION_CONST)) {
            // The tight loop of a brick segment: fetch, classify, composite, terminate. A
            // constant region is the same loop without the fetch, skipped when it cannot
            // change the result.
            bool constant = L.kind == REGION_CONST || L.constant;
            float v = L.value;
            if (constant) {
                float side = isoSideOf(v);
                bool idle = MODE == BRICKRAY_MODE_MIP       ? v <= best
                            : MODE == BRICKRAY_MODE_MINIP   ? v >= best
                            : MODE == BRICKRAY_MODE_DRR     ? v <= R.drrMuLow
                            : MODE == BRICKRAY_MODE_AVERAGE ? false
                            : ISO                           ? isoSide == 0.0 || side == isoSide
                                                            : tf1(v).a <= 0.0;
                if (ISO && idle) {
                    // No crossing in the run: it tells the side (the first sample does) and
                    // moves the last position known on it, as the generic path does.
                    ++nSamples;
                    if (L.kind == REGION_SAMPLE)
                        finest = finest < 0.0 ? float(L.level) : min(finest, float(L.level));
                    isoSide = side;
                    isoKnownT = L.kind == REGION_CONST ? t + (run - 1.0) * ds : t;
                }
                // MIDA and MIP-DVR: a transparent run changes the running maximum once (its first
                // sample, taken here), and nothing after it.
                if (MODE == BRICKRAY_MODE_MIDA && idle && grey(v) > midaMax) {
                    midaComposite(C, A, midaMax, grey(v), vec4(0.0));
                    ++nSamples;
                }
                if (MODE == BRICKRAY_MODE_MIDA && v > best) best = v;
                if (MODE == BRICKRAY_MODE_MIPDVR && idle && v > best) {
                    best = v;
                    ++nSamples;
                }
                if (INTEGRAL && !idle && L.kind == REGION_CONST) {
                    // The whole run at once (as the generic path does).
                    if (MODE == BRICKRAY_MODE_AVERAGE)
                        sum += v * ds * run, len += ds * run;
                    else
                        sum += max(v - R.drrMuLow, 0.0) * R.drrMuScale * ds * run;
                    ++nSamples;  // one value taken for the run, as the generic path counts
                    idle = true;
                }
                if (idle) {
                    k += run;
                    prevV = v;
                    havePrev = true;
                    continue;
                }
            }
            float vScale = p.valueScale, vOffset = p.valueOffset;
            vec3 h = 0.5 / (p.atlasSlots.xyz * p.slotEdge);  // half a texel (shaded DVR)
            // Sample k's texture coordinate is tc0 + (k - k0) dtc: one rounding, no drift, and
            // the same position whether or not cells before it were skipped (lavapipe's
            // filter weights have 8 bits: a sub-texel shift moves a steep edge's value by a
            // grey level).
            vec3 tc0 = u * L.tcScale + L.tcOffset, dtc = ds * d * L.tcScale;
            float n0 = nSamples;
            // The segment's lattice samples k .. kEnd - 1 (at least this one; within the
            // ray's step bound). The loop counts lattice indices: t is computed only where a
            // result needs it.
            float k0 = k;
            float kEnd = min(min(max(k + 1.0, ceil((tRegionEnd - base) / ds)), kStop),
                             k + float(p.maxSteps - steps));
            // In-brick empty-space skipping: the min/max cell of each sample's position is
            // tested once on entry (kCell: the first index past the tested cell); an idle
            // cell's samples are stepped over on the lattice.
            bool cells = CELLS && !constant && R.skipCells != 0u;
            // (glslang 11: no specialization-constant && here.)
            if (MODE == BRICKRAY_MODE_AVERAGE) cells = false;
            if (MODE == BRICKRAY_MODE_MIDA) cells = false;
            if (MODE == BRICKRAY_MODE_MIPDVR) cells = false;
            // MIP and MinIP test no cells: against the running extremum they cost more than
            // they save (ch2better 512^2, frames alternated: MIP 0.88x, MinIP 0.83x without;
            // 512^3 blobs MIP 0.80x; with the cells' own loop, 2026-12-24, MIP 1.17x), as in
            // fused MIP. Boxes of whole bricks are still skipped.
            if (MODE == BRICKRAY_MODE_MIP) cells = false;
            if (MODE == BRICKRAY_MODE_MINIP) cells = false;
            uint cpa = p.cellsPerAxis, cellBase = L.slot * cpa * cpa * cpa;
            // Runs of like cells, then the samples of each: the cell tests run once per cell in
            // a loop of their own, not in the loop of samples (lavapipe runs every branch of a
            // loop's body on each iteration), and consecutive busy cells are one loop of
            // samples, whose every entry costs a pass of its body (ch2 512^2 DVR 0.88-0.91x,
            // ch2better 0.97-0.98x against one loop of samples per cell; the same samples).
            // (Each entry of a loop counts towards lavapipe's loop limiter, 65535 iterations
            // per invocation in all.) Without cells the loop of runs is passed once (k < kEnd
            // holds on entry) and the compiler can drop it.
            do {
                float kRun = kEnd;  // the end of this run's samples (of the segment's: no cells)
                if (cells) {
                    // The run of like cells from k (all idle or all busy).
                    bool idle;
                    kRun = min(cellRunEnd(0, isoSide, o, d, inv, base, ds, k, kEnd, L.brickLo,
                                          L.cellSize, cpa, cellBase, idle),
                               kEnd);
                    if (idle) {
                        // Not past the segment: the cell may be an ancestor brick's, which
                        // says nothing of the next wanted brick's finer values.
                        k = kRun;
                        if (ISO) {
                            // Its samples are on the ray's side: the last one is the last
                            // position known there (its value is not).
                            isoKnownT = latticeT(base, k - 1.0, ds);
                            havePrev = false;
                        }
                        continue;
                    }
                }
                if (EXTREMUM) {
                    // MIP and MinIP: the run's extreme stored value and its first index, mapped
                    // to a value once after the loop (raw * valueScale + valueOffset increases:
                    // the scale is 255, 65535 or 1). A loop of bare fetches and compares, in
                    // one run 0.87x the frame of mapping and placing every sample (ch2better
                    // 512^2 MIP, step 1 and 0.5: 0.87x, 0.84x; the image is identical). Past
                    // the stop the colour cannot change: the ray ends with the segment (`done`
                    // below); tested once per segment, not per new extremum (in the loop it
                    // cost more than the samples it saved: MIP 163 -> 158 ms).
                    const bool MAX = MODE == BRICKRAY_MODE_MIP;
                    if (constant) {  // one value: the first sample places it
                        if (k < kRun && (MAX ? v > best : v < best))
                            best = v, bestT = base + k * ds;
                        nSamples += max(kRun - k, 0.0);
                        k = max(k, kRun);
                    } else {
                        float ext = MAX ? -3.0e38 : 3.0e38, kExt = k, kFirst = k;
                        while (k < kRun) {
                            float raw = texture(atlas, tc0 + (k - k0) * dtc).r;
                            if (MAX ? raw > ext : raw < ext) ext = raw, kExt = k;
                            k += 1.0;
                        }
                        nSamples += k - kFirst;
                        v = ext * vScale + vOffset;
                        if (k > kFirst && (MAX ? v > best : v < best))
                            best = v, bestT = base + kExt * ds;
                    }
                }
                // (A loop tested at its end: lavapipe runs the body of a loop tested at its top
                // once more, masked off, on leaving it; ch2better DVR 0.97-0.98x.)
                if (!EXTREMUM && k < kRun) do {
                        vec3 tc = tc0 + (k - k0) * dtc;
                        if (!constant) v = texture(atlas, tc).r * vScale + vOffset;
                        ++nSamples;
                        if (MODE == BRICKRAY_MODE_AVERAGE) {
                            sum += v * ds;
                            len += ds;
                        } else if (MODE == BRICKRAY_MODE_DRR) {
                            sum += max(v - R.drrMuLow, 0.0) * R.drrMuScale * ds;
                        } else if (ISO) {
                            // The first change of side is the surface (refined between this sample
                            // and the last position known on the other side), shaded there.
                            float tk = latticeT(base, k, ds);
                            float side = isoSideOf(v);
                            if (isoSide != 0.0 && side != isoSide) {
                                float th = isoCrossing(o, d, want, isoSide, isoKnownT, tk, prevV,
                                                       havePrev, v, true);
                                opaqueSurface(th, isoColorAt(o, d, want, th, dir, isoSide), o, d, C,
                                              A, cC, cA, hitT);
                                done = true;
                                break;
                            }
                            isoSide = side;
                            isoKnownT = tk;
                            prevV = v;
                            havePrev = true;
                        } else {
                            if (MESH) {
                                meshesBefore(base + k * ds, o, d, C, A, cC, cA, hitT);
                                if (A >= R.terminateOpacity) {
                                    done = true;
                                    break;
                                }
                            }
                            vec4 q = tf1(v);
                            float a = correctAlpha(q.a, ds);
                            vec3 rgb = q.rgb;
                            if (LIT && a > 0.0) {
                                vec3 g =
                                    SHADE && !constant ? gradientAt(tc, h, L.level) : vec3(0.0);
                                rgb = lightSample(rgb, g, o + (base + k * ds) * d, dir, want);
                            } else if (SHADE && a > 0.0) {
                                // The gradient by central differences at +-half a voxel of the
                                // level (inside the apron); constant regions have none (unlit by
                                // direction).
                                rgb = shade(rgb, constant ? vec3(0.0) : gradientAt(tc, h, L.level),
                                            dir);
                            }
                            if (DEPTH_CUE)
                                rgb *= exp(-R.cueRate * max(base + k * ds - R.cueOrigin, 0.0));
                            if (MODE == BRICKRAY_MODE_MIDA) {
                                midaComposite(C, A, midaMax, grey(v), vec4(rgb * a, a));
                                if (v > best) best = v;
                            } else {
                                over(C, A, cC, cA, vec4(rgb * a, a));
                                if (MODE == BRICKRAY_MODE_MIPDVR && v > best) best = v;
                                if (hitT < 0.0 && A >= R.depthOpacity) hitT = base + k * ds;
                                if (MODE == BRICKRAY_MODE_DVR && A >= R.terminateOpacity) {
                                    done = true;
                                    break;
                                }
                            }
                        }
                        k += 1.0;
                    } while (k < kRun);
                if (done) break;
            } while (cells && k < kEnd);
            steps += uint(k - k0);
            if (MODE == BRICKRAY_MODE_MIP && best >= R.extremumStop) done = true;
            if (MODE == BRICKRAY_MODE_MINIP && best <= R.extremumStop) done = true;
            if (nSamples > n0) {
                if (L.kind == REGION_SAMPLE)
                    finest = finest < 0.0 ? float(L.level) : min(finest, float(L.level));
                // (Iso keeps its previous value per sample: a skipped cell leaves none.)
                if (!ISO) {
                    prevV = v;
                    havePrev = true;
                }
            }
            continue;
        }
        // Tight variants never get here (the tight loop took the sample); saying so lets the
        // compiler drop the generic path from them (in one run: DVR 0.92x, MIP 0.97x).
        if (TIGHT) continue;
        Sample s = sampleNode(L, u);
        ++nSamples;
        finest = L.kind == REGION_CONST ? finest
                 : finest < 0.0         ? float(L.level)
                                        : min(finest, float(L.level));
        float v = s.v;
        // Whether the remaining samples of a constant region change nothing (then skipped).
        bool idempotent = true;

        if (MODE == BRICKRAY_MODE_MIP) {
            if (v > best) {
                best = v;
                bestT = t;
                done = best >= R.extremumStop;
            }
        } else if (MODE == BRICKRAY_MODE_MINIP) {
            if (v < best) {
                best = v;
                bestT = t;
                done = best <= R.extremumStop;
            }
        } else if (MODE == BRICKRAY_MODE_AVERAGE) {
            sum += v * ds * run;
            len += ds * run;
        } else if (MODE == BRICKRAY_MODE_DRR) {
            sum += max(v - R.drrMuLow, 0.0) * R.drrMuScale * ds * run;
        } else if (MODE == BRICKRAY_MODE_ISO) {
            float side = isoSideOf(v);
            if (isoSide == 0.0) {
                isoSide = side;  // the first sample tells which side the ray starts on
            } else if (side != isoSide) {
                float th = isoCrossing(o, d, want, isoSide, isoKnownT, t, prevV, havePrev, v, true);
                opaqueSurface(th, isoColorAt(o, d, want, th, dir, isoSide), o, d, C, A, cC, cA,
                              hitT);
                done = true;
            }
            isoKnownT = L.kind == REGION_CONST ? t + (run - 1.0) * ds : t;
        } else if (MODE == BRICKRAY_MODE_CVP) {
            if (v >= R.cvpThreshold) {
                if (v < cvpMax) {
                    done = true;
                } else {
                    cvpMax = v;
                    bestT = t;
                    cvpRising = true;
                }
            } else if (cvpRising) {
                done = true;
            }
        } else {
            // DVR, MIDA, MIP-DVR, depth: classify, correct, shade, composite front to back.
            if (MESH) meshesBefore(t, o, d, C, A, cC, cA, hitT);
            vec4 k;  // premultiplied rgb, alpha for this step
            if (CLASSIFY == BRICKRAY_CLASSIFY_PREINT) {
                // The table is for segments of the finest step: exact there, corrected above.
                vec4 q = preint(havePrev ? prevV : v, v);
                float a = ds == R.preintLengthMm ? q.a : correctAlphaTo(q.a, ds, R.preintLengthMm);
                k = vec4(q.a > 0.0 ? q.rgb * (a / q.a) : vec3(0.0), a);
            } else if (CLASSIFY == BRICKRAY_CLASSIFY_PRE) {
                float a = correctAlpha(s.preColor.a, ds);
                k = vec4(s.preColor.a > 0.0 ? s.preColor.rgb * (a / s.preColor.a) : vec3(0.0), a);
            } else {
                vec4 q = CLASSIFY == BRICKRAY_CLASSIFY_2D ? tf2(v, length(s.grad)) : tf1(v);
                float a = correctAlpha(q.a, ds);
                k = vec4(q.rgb * a, a);
            }
            if (LIT && k.a > 0.0)
                k.rgb = lightSample(k.rgb / k.a, s.grad, u, dir, want) * k.a;
            else if (SHADE && k.a > 0.0)
                k.rgb = shade(k.rgb / k.a, s.grad, dir) * k.a;
            if (DEPTH_CUE) k.rgb *= exp(-R.cueRate * max(t - R.cueOrigin, 0.0));
            idempotent = k.a <= 0.0;
            if (MODE == BRICKRAY_MODE_MIDA) {
                midaComposite(C, A, midaMax, grey(v), k);
                if (v > best) best = v;
            } else {
                over(C, A, cC, cA, k);
                if (MODE == BRICKRAY_MODE_MIPDVR && v > best) best = v;
                if (hitT < 0.0 && A >= R.depthOpacity) hitT = t;
                if (MODE == BRICKRAY_MODE_DEPTH && hitT >= 0.0) done = true;
                if ((MODE == BRICKRAY_MODE_DVR || MODE == BRICKRAY_MODE_DEPTH) &&
                    A >= R.terminateOpacity)
                    done = true;
            }
        }
        prevV = v;
        havePrev = true;
        // A constant region: skip the rest of it when its samples would change nothing more
        // (average and DRR have counted the whole run above).
        if (L.kind == REGION_CONST &&
            (idempotent || MODE == BRICKRAY_MODE_AVERAGE || MODE == BRICKRAY_MODE_DRR))
            k += run;
        else
            k += 1.0;
    }

    // The meshes behind the last sample (an iso hit hides them).
    if (MESH) {
        if (MODE == BRICKRAY_MODE_DVR || !done) meshesBefore(3.0e38, o, d, C, A, cC, cA, hitT);
    }

    // Resolve per mode into colour (premultiplied) and the scalar result.
    float scalar = 0.0;
    if (MODE == BRICKRAY_MODE_MIP || MODE == BRICKRAY_MODE_MINIP || MODE == BRICKRAY_MODE_CVP ||
        MODE == BRICKRAY_MODE_AVERAGE) {
        bool any = nSamples > 0.0;
        scalar = MODE == BRICKRAY_MODE_AVERAGE ? (len > 0.0 ? sum / len : 0.0)
                 : MODE == BRICKRAY_MODE_CVP   ? (cvpRising ? cvpMax : p.background)
                                               : best;
        if (MODE == BRICKRAY_MODE_CVP && !cvpRising) any = false;
        if (any) {
            if (NEEDS_TF) {
                vec4 k = tf1(scalar);
                C = k.rgb * k.a;
                A = k.a;
            } else {
                A = grey(scalar);
                C = vec3(A);
            }
            hitT = bestT;
        }
    } else if (MODE == BRICKRAY_MODE_DRR) {
        scalar = sum;
        A = 1.0 - exp(-sum);
        C = vec3(A);
    } else if (MODE == BRICKRAY_MODE_MIDA || MODE == BRICKRAY_MODE_MIPDVR) {
        float w = MODE == BRICKRAY_MODE_MIDA ? max(R.midaGamma, 0.0) : R.mipDvrWeight;
        scalar = best;
        if (w > 0.0 && nSamples > 0.0) {
            vec4 m;
            if (MODE == BRICKRAY_MODE_MIDA) {
                vec4 k = tf1(best);
                m = vec4(k.rgb * k.a, k.a);
            } else {
                float g = grey(best);
                m = vec4(g, g, g, g);
            }
            C = mix(C, m.rgb, w);
            A = mix(A, m.a, w);
        }
    } else {
        scalar = A;
    }
    outp.color = vec4(C + (1.0 - A) * R.background.rgb, A);
    if (region) {
        // A part of a sort-last composite (see RenderPixel).
        if (INTEGRAL)
            outp.color = vec4(sum, MODE == BRICKRAY_MODE_AVERAGE ? len : 0.0, 0.0, 0.0);
        else if (A0 > 0.0)
            outp.color = A0 < 1.0 ? vec4(C, A - A0) / (1.0 - A0) : vec4(0.0);
        else
            outp.color = vec4(C, A);
    }
    outp.aux = vec4(hitT, finest, scalar, nSamples);
    pixels[pix] = outp;
    // (A light grid that met a missing brick changes when it arrives: every tile again.)
#ifndef BRICKRAY_DENSE_BASELINE
    if (LIT && lightMissed != 0u) missed = true;
#endif
    if (missed) tiles[tileCount + tile] = p.frame;
}
