#version 450
// Fusion: one ray marches several co-registered volumes (each with its own dims, affine,
// pyramid, paging tables and transfer function) and mixes their optical properties per sample
// (accumulation-level intermixing). Per sample every volume picks its own level from the pixel
// footprint (label volumes, nearest: level 0, or any level of a mode pyramid), the step is the
// finest any volume needs, and
// when no volume can contribute (absent, transparent, masked out) the ray jumps to the nearest
// box exit among them (a multi-volume brick DDA). Equations: README "Fusion"; the CPU
// reference (render/fusion_reference.cpp) implements the same ones in double, at level 0.
#extension GL_GOOGLE_include_directive : require
#include "include/render_layout.h"

layout(local_size_x = 8, local_size_y = 8) in;

layout(constant_id = 0) const int MODE = BRICKRAY_MODE_DVR;  // DVR or MIP
layout(constant_id = 2) const bool SHADE = false;
layout(constant_id = 3) const int CLIPS = 0;
layout(constant_id = 6) const int VOLUMES = 2;
layout(constant_id = 7) const bool MASKED = false;  // some volume is a label mask
// Volume v's kind (BRICKRAY_FUSED_*) in bits 2v, 2v + 1; bit 16 + v: a label drawn as outlines;
// bit 24 + v: label ids at every level (a mode pyramid), so the label follows the LOD rule.
// Constant per pipeline, so each volume's sampling is compiled for its kind alone.
layout(constant_id = 8) const uint KINDS = 0u;
// A region render (one rank's part of a distributed render; FuseParams.regionLo/Hi).
layout(constant_id = 9) const bool REGION = false;
// Hybrid rendering: meshes composited in depth order (DVR; as raycast.comp's "Meshes"), in a
// SPIR-V of its own (-DBRICKRAY_MESH).
#ifdef BRICKRAY_MESH
const bool MESH = true;
#else
const bool MESH = false;
#endif

float kindOf(int v) { return float((KINDS >> (2u * uint(v))) & 3u); }
bool outlined(int v) { return ((KINDS >> (16u + uint(v))) & 1u) != 0u; }
bool leveled(int v) { return ((KINDS >> (24u + uint(v))) & 1u) != 0u; }
// Whether volume v takes its level by the LOD rule (intensities and leveled labels), not 0.
bool followsLod(int v) { return kindOf(v) == float(BRICKRAY_FUSED_INTENSITY) || leveled(v); }

// Arrays of blocks (C++ has no such declaration, so the formatter leaves them alone):
// clang-format off
// Each volume's GpuNodes, two RGBA32UI texels each.
layout(binding = 1) uniform usamplerBuffer nodeTexels[BRICKRAY_MAX_FUSED];
layout(std430, binding = 2) buffer Requests {
    uint header[BRICKRAY_REQUEST_HEADER_UINTS];
    uint list[];
} Q[BRICKRAY_MAX_FUSED];
layout(std430, binding = 3) buffer NodeStamps { uint requestedFrame[]; } NS[BRICKRAY_MAX_FUSED];
layout(std430, binding = 4) buffer SlotStamps { uint slotUsedFrame[]; } SS[BRICKRAY_MAX_FUSED];
// clang-format on
layout(std430, binding = 5) writeonly buffer Output { RenderPixel pixels[]; };
layout(binding = 6) uniform sampler3D atlas[BRICKRAY_MAX_FUSED];
// The parameters, then the indices of the tiles this dispatch draws (one workgroup each).
layout(std430, binding = 7) readonly buffer Fuse {
    FuseParams FBuf;
    uint drawTiles[];
};
// The parameters as copied by main (F = FBuf): lavapipe loads a storage buffer's words again on
// every pass of a loop that reads them (as raycast.comp's p and R).
FuseParams F;
// The transfer functions' tables: RGBA32F texels (a texel read is one vector gather; see
// nodeFromTexels).
layout(binding = 8) uniform samplerBuffer tableTexels;
#define BRICKRAY_TABLE(i) texelFetch(tableTexels, int(i))
// Each volume's cell ranges (CellRange as x = lo, y = hi), by slot: texel buffers (see
// nodeFromTexels).
layout(binding = 9) uniform samplerBuffer cellTex[BRICKRAY_MAX_FUSED];
// Region renders behind others: the opacity in front of each pixel (binding 0, which the
// traversal's own parameters take in raycast.comp). The pass binds 18 storage buffers with 7
// volumes (Vulkan's minimum per stage is 4, lavapipe's 32; vk::ComputePipeline refuses a
// device with fewer, by name).
layout(std430, binding = 0) readonly buffer Front { float frontOpacity[]; };
#ifdef BRICKRAY_MESH
// The mesh layers (a texel buffer: one fetch per texel, where lavapipe reads a storage buffer
// word by word).
layout(binding = 10) uniform usamplerBuffer meshTex;
#define MESH_WORD(i) texelFetch(meshTex, int(i))
#endif
// Per tile: the frame (F.tileFrame) in which one of its rays met a missing brick (a storage
// texel buffer, written by the rays that missed).
layout(binding = 11, r32ui) uniform writeonly uimageBuffer tileMissed;
bool missed = false;  // this ray met a brick it wanted and found missing

#include "include/traversal.glsl"
#include "include/classify.glsl"
#ifdef BRICKRAY_MESH
#include "include/mesh.glsl"
#endif

// ---- Meshes (hybrid rendering) -------------------------------------------------------------
// As in raycast.comp: a fragment at ray parameter t goes before every sample at or past t; no
// sample past the first opaque one; shaded by the headlight.
vec3 rayDir;
#ifdef BRICKRAY_MESH
MeshRay meshes;

void meshesBefore(float t, vec3 origin, inout vec3 C, inout float A, inout vec3 cC, inout float cA,
                  inout float hitT) {
    while (meshes.nextT < 3.0e38 && meshes.nextT <= t) {
        vec4 c;
        vec3 n;
        meshLayerSurface(meshes, meshes.next, c, n);
        vec3 nf = dot(n, rayDir) > 0.0 ? -n : n;
        over(C, A, cC, cA, vec4(shadeHeadlight(F.light, c.rgb, nf, rayDir) * c.a, c.a));
        if (hitT < 0.0 && A >= 0.5) hitT = meshes.nextT;
        meshAdvance(meshes, origin, rayDir);
    }
}
#else
void meshesBefore(float t, vec3 origin, inout vec3 C, inout float A, inout vec3 cC, inout float cA,
                  inout float hitT) {}
#endif

void request(int v, uint node) {
    missed = true;
    if (atomicExchange(NS[v].requestedFrame[node], F.frame[v].frame) != F.frame[v].frame) {
        uint i = atomicAdd(Q[v].header[0], 1u);
        if (i < F.frame[v].requestCapacity) Q[v].list[i] = node;
    }
}

// Returns AT(k) for volume v = k: arrays of texel buffers take constant indices only (every v
// is a literal in EACH, so the switch folds away).
#define BY_VOLUME(v, AT)  \
    switch (v) {          \
        case 0:           \
            return AT(0); \
        case 1:           \
            return AT(1); \
        case 2:           \
            return AT(2); \
        case 3:           \
            return AT(3); \
        case 4:           \
            return AT(4); \
        case 5:           \
            return AT(5); \
        default:          \
            return AT(6); \
    }

// Node i of volume v.
GpuNode fusedNode(int v, uint i) {
#define NODE_AT(k) BRICKRAY_NODE_TEXELS(nodeTexels[k], i)
    BY_VOLUME(v, NODE_AT)
#undef NODE_AT
}
#define BRICKRAY_NODE(v, i) fusedNode(v, i)
#define BRICKRAY_REQUEST(v, i) request(v, i)
// MIP: a subtree that cannot beat the volume's running maximum is crossed whole.
#define BRICKRAY_SKIP(v, n, best)                     \
    ((n.childMask & BRICKRAY_NODE_INVISIBLE) != 0u || \
     MODE == BRICKRAY_MODE_MIP && n.subtreeMax <= best)
#include "include/descent.glsl"

// Everything one volume carries along the ray. Each volume's state is its own variable and
// every function gets v as a literal (see EACH below): after inlining all indexing into the
// binding arrays and per-volume state is constant, which keeps CPU implementations (lavapipe)
// from spilling per-lane arrays to memory, and costs a GPU nothing.
struct Vol {
    vec3 o, d;     // the ray in level-0 corner coordinates (per world mm)
    vec3 inv;      // 1 / d
    float vn, vf;  // its box interval
    float invD;    // world mm per level-0 voxel along the ray
    int want;      // the wanted level (its own LOD rule) until levelEnd, and its step
    float levelEnd, ds;
    // The located region, unchanged until rEnd (a brick of the wanted level, a constant or
    // skipped box, the volume's box): the samples in it take no level choice, descent or
    // atlas arithmetic. REGION_OUT: outside the volume's box.
    int rKind;
    float rEnd;
    float rValue;  // REGION_CONST, or a constant sampled node (rConstant)
    bool rConstant;
    int rLevel;              // REGION_SAMPLE: the sampled node's level, and the texture coordinate
    vec3 tcScale, tcOffset;  // tc = u * tcScale + tcOffset of level-0 corner position u
    ivec3 rTexel;            // the slot's first texel (labels)
    float best;              // running MIP maximum
    // MIP in a tight segment: the texture coordinate of its first sample and the step, the
    // largest stored value fetched and its lattice index.
    vec3 mTc0, mDtc;
    float mExt, mK;
    bool seen;  // sampled at least once
    float sv;   // this sample: value, gradient, contributes
    vec3 sg;
    bool live;
    int seg;  // its part of a tight segment (SEG_*), and a constant contribution
    float segA;
    vec3 segCol;
    // REGION_SAMPLE: the sampled brick's min/max cells (lowest corner and cell edge in level-0
    // voxels, first cell index); in a tight segment the lattice index where the current cell
    // ends and whether it is idle (no sample in it can change the image).
    vec3 cLo;
    float cSize;
    uint cBase;
    float kCell;
    bool cIdle;
};

// MIP: past its extremumStop a volume's colour is its TF's (grey window's) clamped end, which
// a maximum of 3e38 gives too; then every subtree is skipped as unable to beat it. Whether so.
bool saturate(int v, inout Vol s) {
    if (s.best < F.vol[v].extremumStop) return false;
    s.best = 3.0e38;
    return true;
}

const int REGION_OUT = 4;

// The atlases by constant index: lavapipe samples a dynamically indexed sampler array through
// a generic path whose filtering differs from the constant-index one by up to ~1/4 of a grey
// level per sample (measured: 12x the mean error against the reference). v is uniform, so the
// switch costs a real GPU nothing.
vec4 sampleAtlas(int v, vec3 tc) {
    switch (v) {
        case 0:
            return texture(atlas[0], tc);
        case 1:
            return texture(atlas[1], tc);
        case 2:
            return texture(atlas[2], tc);
        case 3:
            return texture(atlas[3], tc);
        case 4:
            return texture(atlas[4], tc);
        case 5:
            return texture(atlas[5], tc);
        default:
            return texture(atlas[6], tc);
    }
}

vec4 fetchAtlas(int v, ivec3 c) {
    switch (v) {
        case 0:
            return texelFetch(atlas[0], c, 0);
        case 1:
            return texelFetch(atlas[1], c, 0);
        case 2:
            return texelFetch(atlas[2], c, 0);
        case 3:
            return texelFetch(atlas[3], c, 0);
        case 4:
            return texelFetch(atlas[4], c, 0);
        case 5:
            return texelFetch(atlas[5], c, 0);
        default:
            return texelFetch(atlas[6], c, 0);
    }
}

float texelValue(int v, vec3 tc) {
    return sampleAtlas(v, tc).r * F.frame[v].valueScale + F.frame[v].valueOffset;
}

// The id of the level-`level` voxel containing level-0 corner position u (u inside the node's
// brick), and whether a face neighbour (inside the apron) holds another id.
float labelAt(int v, ivec3 base, vec3 u, int level, out bool edge) {
    float B = F.frame[v].brickEdge;
    u *= exp2(-float(level));
    ivec3 local = ivec3(floor(u - B * floor(u / B))) + 1;
    vec2 vm = vec2(F.frame[v].valueScale, F.frame[v].valueOffset);
    float id = round(fetchAtlas(v, base + local).r * vm.x + vm.y);
    edge = false;
    if (outlined(v)) {
        for (int a = 0; a < 6; ++a) {
            ivec3 o = ivec3(0);
            o[a >> 1] = (a & 1) == 0 ? -1 : 1;
            float nb = round(fetchAtlas(v, base + local + o).r * vm.x + vm.y);
            edge = edge || nb != id;
        }
    }
    return id;
}

vec4 tf1(int v, float s) { return tfLookup(int(F.vol[v].firstEntry), F.vol[v].tfDomain, s); }

// Volume v's TF reference length (mm; labels: 1).
float refMmOf(int v) {
    return kindOf(v) == float(BRICKRAY_FUSED_INTENSITY) ? F.vol[v].tfDomain.w : 1.0;
}

vec4 lut(int v, float id) {
    float n = F.vol[v].tfDomain.z;
    if (id < 0.0 || id >= n) return vec4(0.0);
    return BRICKRAY_TABLE(int(F.vol[v].firstEntry) + int(id));
}

// Volume v's LOD rule (labels without ids at every level: always level 0).
int volumeLevel(int v, float t, bool persp) {
    return followsLod(v) ? wantLevel(F.frame[v], t, persp) : 0;
}

// Where volume v's wanted level leaves `want`; never for labels kept at level 0.
float volumeLevelEnd(int v, int want, bool persp) {
    return followsLod(v) ? levelEnd(F.frame[v], want, persp) : 3e38;
}

// Sets up volume v's ray; widens the union interval [tn, tf] (masks do not extend it).
void setupVol(int v, inout Vol s, vec3 origin, vec3 dir, inout float tn, inout float tf) {
    s.o = worldToVoxel(F.frame[v], origin) + 0.5;
    s.d = worldToVoxel(F.frame[v], origin + dir) + 0.5 - s.o;
    s.inv = 1.0 / s.d;
    boxInterval(s.o, s.d, F.frame[v].dims0.xyz, s.vn, s.vf);
    s.invD = 1.0 / length(s.d);
    s.want = -1;
    s.levelEnd = -1.0;
    s.ds = 0.0;
    s.rKind = REGION_NONE;
    s.rEnd = -1.0;
    s.best = -3.0e38;
    s.seen = false;
    if (s.vf > s.vn && kindOf(v) != float(BRICKRAY_FUSED_MASK)) {
        tn = min(tn, s.vn);
        tf = max(tf, s.vf);
    }
}

// Volume v's wanted level and step at t, kept until its level end; a new level drops the
// located region.
void levelFor(int v, inout Vol s, float t, bool persp) {
    if (t < s.levelEnd) return;
    int want = volumeLevel(v, t, persp);
    s.levelEnd = volumeLevelEnd(v, want, persp);
    if (want != s.want) s.rEnd = -1.0;
    s.want = want;
    s.ds = F.frame[v].stepVoxels * exp2(float(want)) * s.invD;
}

// Locates volume v's region at t (where the last one ended).
void relocate(int v, inout Vol s, float t) {
    if (t >= s.vf || s.vf <= s.vn) {
        s.rKind = REGION_OUT;
        s.rEnd = 3e38;
        return;
    }
    if (t < s.vn) {
        s.rKind = REGION_OUT;
        s.rEnd = s.vn;
        return;
    }
    vec3 u = s.o + t * s.d;
    DescentStart kept;
    Descent L = descend(v, u, s.want, F.frame[v].brickEdge, F.frame[v].background, s.best,
                        descentRoot(int(F.frame[v].levels)), -1, kept);
    s.rKind = L.kind;
    if (L.kind == REGION_NONE) {
        s.rEnd = t;  // nothing resident on the path: located again at the next sample
        return;
    }
    s.rValue = L.value;
    if (L.kind == REGION_SAMPLE) {
        // The region is the brick of the wanted level (the sampled node may be an ancestor).
        float B = F.frame[v].brickEdge;
        nodeBox(u, s.want, B, L.lo, L.hi);
        GpuNode n = BRICKRAY_NODE(v, L.node);
        s.rLevel = L.level;
        s.rConstant = (n.childMask & BRICKRAY_NODE_CONSTANT) != 0u;
        s.rValue = n.constantValue;
        if (!s.rConstant) {
            SS[v].slotUsedFrame[n.slot] = F.frame[v].frame;
            brickTexture(F.frame[v], n.slot, L.level, u, s.tcScale, s.tcOffset);
            s.rTexel = ivec3(slotCorner(F.frame[v], n.slot)) * int(F.frame[v].slotEdge);
            float size = exp2(float(L.level)) * B;  // the sampled node's brick at its level
            uint cpa = F.frame[v].cellsPerAxis;
            s.cLo = floor(u / size) * size;
            s.cSize = exp2(float(L.level)) * float(F.frame[v].cellEdge);
            s.cBase = n.slot * cpa * cpa * cpa;
        }
    }
    s.rEnd = min(boxExit(L.lo, L.hi, s.o, s.d, s.inv), s.vf);
}

// What volume v's current region holds for the ray (decided once per region or sample by both
// paths below): nothing resident yet (pending), nothing that can change the image until rEnd
// (silent: outside, skipped, or a constant that adds nothing), one value c (a constant box or
// constant node), or bricks to sample.
const int ROLE_PENDING = 0, ROLE_SILENT = 1, ROLE_CONST = 2, ROLE_SAMPLE = 3;

int regionRole(int v, Vol s, out float c) {
    bool intensity = kindOf(v) == float(BRICKRAY_FUSED_INTENSITY);
    c = intensity ? s.rValue : round(s.rValue);
    if (s.rKind == REGION_NONE) return ROLE_PENDING;
    if (s.rKind == REGION_SKIP || s.rKind == REGION_OUT) return ROLE_SILENT;
    if (s.rKind == REGION_CONST) {
        // A constant box: silent when the constant contributes nothing.
        bool empty = intensity ? (MODE == BRICKRAY_MODE_MIP ? c <= s.best : tf1(v, c).a <= 0.0)
                               : lut(v, c).a <= 0.0 || outlined(v);
        return empty ? ROLE_SILENT : ROLE_CONST;
    }
    if (s.rConstant && !intensity) {
        // A constant sampled node stands in for a missing finer one. Above level 0 the ids of
        // a label without ids at every level are averages: the rule of a sampled coarse node
        // takes it (sampleVol, segmentVol: it waits, a mask hides). Outlines need faces the
        // constant does not have.
        if (s.rLevel != 0 && !leveled(v)) return ROLE_SAMPLE;
        if (outlined(v)) return ROLE_SILENT;
    }
    return s.rConstant ? ROLE_CONST : ROLE_SAMPLE;
}

// Samples volume v at t (inside its region). Empty volumes (nothing can change until tQuiet)
// leave allEmpty alone.
void sampleVol(int v, inout Vol s, float t, inout float tQuiet, inout bool allEmpty,
               inout bool masked, inout bool pending, inout float finest) {
    s.live = false;
    s.sg = vec3(0.0);
    s.sv = 0.0;
    float kind = kindOf(v);
    if (MASKED && masked && kind != float(BRICKRAY_FUSED_MASK)) return;
    float c;
    int role = regionRole(v, s, c);
    if (role == ROLE_PENDING) {
        pending = true;
        return;
    }
    if (role == ROLE_SILENT) {
        tQuiet = min(tQuiet, s.rEnd);
        if (kind == float(BRICKRAY_FUSED_MASK)) masked = true;
        return;
    }
    allEmpty = false;
    s.sv = c;
    if (role == ROLE_SAMPLE) {
        finest = finest < 0.0 ? float(s.rLevel) : min(finest, float(s.rLevel));
        vec3 u = s.o + t * s.d;
        if (kind == float(BRICKRAY_FUSED_INTENSITY)) {
            vec3 tc = u * s.tcScale + s.tcOffset;
            s.sv = texelValue(v, tc);
            if (SHADE) {
                vec3 h = 0.5 / (F.frame[v].atlasSlots.xyz * F.frame[v].slotEdge);
                vec3 g =
                    vec3(texelValue(v, tc + vec3(h.x, 0, 0)) - texelValue(v, tc - vec3(h.x, 0, 0)),
                         texelValue(v, tc + vec3(0, h.y, 0)) - texelValue(v, tc - vec3(0, h.y, 0)),
                         texelValue(v, tc + vec3(0, 0, h.z)) - texelValue(v, tc - vec3(0, 0, h.z)));
                g /= exp2(float(s.rLevel));
                FrameParams q = F.frame[v];
                s.sg = g.x * q.worldToVoxel0.xyz + g.y * q.worldToVoxel1.xyz +
                       g.z * q.worldToVoxel2.xyz;
            }
        } else if (s.rLevel != 0 && !leveled(v)) {
            // Only level 0 holds ids (coarser levels average them): until it is resident
            // the label draws nothing and the mask hides everything.
            s.sv = -1.0;
            pending = true;
        } else {
            bool edge;
            s.sv = labelAt(v, s.rTexel, u, s.rLevel, edge);
            if (outlined(v) && !edge) s.sv = -1.0;  // outline only
        }
    }
    if (kind == float(BRICKRAY_FUSED_MASK)) {
        // Outside the selection here, perhaps not at the next sample: one step only.
        if (lut(v, s.sv).a <= 0.0) {
            masked = true;
            tQuiet = t;
        }
        return;
    }
    s.live = true;
}

// Adds volume v's contribution at this sample (alpha += a (1 - alpha); colour sums).
void mixVol(int v, inout Vol s, float t, float ds, vec3 dir, inout float alpha, inout float aSum,
            inout vec3 cSum, inout float nSamples, inout float hitT) {
    if (!s.live) return;
    ++nSamples;
    s.seen = true;
    float kind = kindOf(v), w = F.vol[v].weight;
    if (MODE == BRICKRAY_MODE_MIP) {
        if (kind == float(BRICKRAY_FUSED_INTENSITY) && s.sv > s.best) {
            s.best = s.sv;
            if (v == 0) hitT = t;
            saturate(v, s);
        }
        return;
    }
    vec4 q = kind == float(BRICKRAY_FUSED_INTENSITY) ? tf1(v, s.sv) : lut(v, s.sv);
    float a = correctAlphaTo(min(1.0, q.a * w), ds, refMmOf(v));
    if (a <= 0.0) return;
    vec3 col = q.rgb;
    if (SHADE && kind == float(BRICKRAY_FUSED_INTENSITY))
        col = shadeHeadlight(F.light, col, s.sg, dir);
    alpha += a * (1.0 - alpha);
    aSum += a;
    cSum += a * col;
}

// MIP: volume v's maximum through its TF (or grey window), mixed by the same rule.
void mipVol(int v, inout Vol s, inout float alpha, inout float aSum, inout vec3 cSum) {
    if (!s.seen || kindOf(v) != float(BRICKRAY_FUSED_INTENSITY)) return;
    vec4 q;
    if (F.vol[v].greyWindow != 0u) {
        float g = clamp((s.best - F.vol[v].windowLo) * F.vol[v].windowScale, 0.0, 1.0);
        q = vec4(1.0, 1.0, 1.0, g);
    } else {
        q = tf1(v, s.best);
    }
    float a = clamp(q.a * F.vol[v].weight, 0.0, 1.0);
    alpha += a * (1.0 - alpha);
    aSum += a;
    cSum += a * q.rgb;
}

// ---- Tight segments (unshaded, unmasked variants) ------------------------------------------
// Between region ends no volume changes what it does: each is silent (outside, skipped, a
// constant that adds nothing), a constant contribution (computed once), or sampled (a fetch at
// its precomputed texture coordinates). The samples of such a segment are one tight loop:
// fetch, classify, mix, composite, terminate.
const bool TIGHT = !SHADE && !MASKED;
const int SEG_SILENT = 0, SEG_CONST = 1, SEG_SAMPLE = 2;

// Volume v's part of the segment starting at t (its regionRole, once per segment): silent volumes
// give the point where they may change (tQuiet); pending volumes (nothing resident, labels above
// level 0) keep the ray from skipping.
void segmentVol(int v, inout Vol s, float t, float ds, inout float tQuiet, inout bool pending,
                inout float live, inout float finest, inout float hitT) {
    s.seg = SEG_SILENT;
    bool intensity = kindOf(v) == float(BRICKRAY_FUSED_INTENSITY);
    float c;
    int role = regionRole(v, s, c);
    if (role == ROLE_PENDING) {
        pending = true;
        return;
    }
    if (role == ROLE_SILENT) {
        tQuiet = min(tQuiet, s.rEnd);
        return;
    }
    if (role == ROLE_CONST) {
        vec4 q = intensity ? tf1(v, c) : lut(v, c);
        s.seg = SEG_CONST;
        s.seen = true;
        ++live;
        if (MODE == BRICKRAY_MODE_MIP) {
            if (intensity && c > s.best) {
                s.best = c;
                if (v == 0) hitT = t;
                saturate(v, s);
            }
        } else {
            s.segA = correctAlphaTo(min(1.0, q.a * F.vol[v].weight), ds, refMmOf(v));
            s.segCol = q.rgb;
        }
        return;
    }
    finest = finest < 0.0 ? float(s.rLevel) : min(finest, float(s.rLevel));
    if (!intensity && s.rLevel != 0 && !leveled(v)) {
        pending = true;  // only level 0 holds ids (see sampleVol)
        return;
    }
    s.seg = SEG_SAMPLE;
    s.seen = true;
    s.kCell = -1.0;  // its cell is tested at the segment's first sample
    s.cIdle = false;
    ++live;
}

// Cell i of volume v's cell ranges (stored units: lo, hi).
vec2 cellRange(int v, int i) {
#define CELL_AT(k) texelFetch(cellTex[k], i).xy
    BY_VOLUME(v, CELL_AT)
#undef CELL_AT
}

// Whether no sample of volume v inside a cell of value range c can change the DVR image: every
// TF entry (labels: every id) its values reach is transparent. Widened by the roundings of
// texel conversion and filtering.
bool cellIdle(int v, vec2 c) {
    if (!(c.x <= c.y)) return false;  // no finite voxels recorded: always sampled
    if (kindOf(v) != float(BRICKRAY_FUSED_INTENSITY)) {
        // Ids are the stored values (nearest): none in [lo, hi] has a visible entry.
        float n = F.vol[v].tfDomain.z;
        uint a = uint(clamp(round(c.x) - 1.0, 0.0, n)), b = uint(clamp(round(c.y) + 2.0, 0.0, n));
        return BRICKRAY_TABLE(F.vol[v].visibleTable + b).x ==
               BRICKRAY_TABLE(F.vol[v].visibleTable + a).x;
    }
    float pad =
        1e-6 * (abs(c.x) + abs(c.y) + abs(F.frame[v].valueScale) + abs(F.frame[v].valueOffset));
    return tfRangeInvisible(F.vol[v].visibleTable, F.vol[v].tfDomain, c.x - pad, c.y + pad);
}

#define BRICKRAY_CELL_IDLE(v, i, side) cellIdle(v, cellRange(v, int(i)))
#include "include/cells.glsl"

// Volume v's run of cells from lattice index k of a tight DVR segment (tested again where the
// last run ended): the cells the ray crosses from k that are all idle, or all busy (some
// sample in them may change the image), up to the segment's end kEnd; kNext: the nearest index
// where some volume's run ends. Each cell is tested in a loop of this volume's tests alone, so
// a run of like cells is one sub-segment: where two grids of cells cut each other's segments
// (another volume's idle cells across this one's busy ones) the samples are not split at
// every cell face. MIP tests no cells: against the running maxima they cost more than they
// save (two volumes, 34.7 M instead of 45.3 M samples but 420 instead of 335 ms on lavapipe).
void cellStep(int v, inout Vol s, float k, float base, float ds, float kEnd, inout float kNext,
              inout bool busy) {
    if (s.seg == SEG_SILENT) return;
    if (MODE == BRICKRAY_MODE_MIP || s.seg == SEG_CONST || F.skipCells == 0u) {
        busy = true;
        return;
    }
    if (k >= s.kCell) {
        s.kCell = cellRunEnd(v, 0.0, s.o, s.d, s.inv, base, ds, k, kEnd, s.cLo, s.cSize,
                             F.frame[v].cellsPerAxis, s.cBase, s.cIdle);
    }
    if (!s.cIdle) busy = true;
    kNext = min(kNext, s.kCell);
}

// Volume v's DVR contribution at tk inside a tight segment.
void segmentMix(int v, inout Vol s, float tk, float ds, inout float alpha, inout float aSum,
                inout vec3 cSum, inout float nSamples) {
    if (s.seg == SEG_SILENT || (s.seg == SEG_SAMPLE && s.cIdle)) return;
    ++nSamples;
    float a = s.segA;
    vec3 col = s.segCol;
    if (s.seg == SEG_SAMPLE) {
        vec3 u = s.o + tk * s.d;
        vec4 q;
        if (kindOf(v) == float(BRICKRAY_FUSED_INTENSITY)) {
            q = tf1(v, texelValue(v, u * s.tcScale + s.tcOffset));
        } else {
            bool edge;
            float id = labelAt(v, s.rTexel, u, s.rLevel, edge);
            q = lut(v, outlined(v) && !edge ? -1.0 : id);
        }
        a = correctAlphaTo(min(1.0, q.a * F.vol[v].weight), ds, refMmOf(v));
        col = q.rgb;
    }
    if (a <= 0.0) return;
    alpha += a * (1.0 - alpha);
    aSum += a;
    cSum += a * col;
}

// MIP in a tight segment from lattice index k: the loop of samples fetches and compares stored
// values only (no per-sample test of what the volume does: on lavapipe every branch in a loop
// runs); maxEnd maps the largest to a value once (raw * valueScale + valueOffset increases)
// and applies it where the volume was sampled.
void maxStart(int v, inout Vol s, float base, float ds, float k) {
    bool sampled = s.seg == SEG_SAMPLE;  // (other coordinates may be stale: fetched, unused)
    s.mTc0 = sampled ? (s.o + (base + k * ds) * s.d) * s.tcScale + s.tcOffset : vec3(0.5);
    s.mDtc = sampled ? ds * s.d * s.tcScale : vec3(0.0);
    s.mExt = -3.0e38;
    s.mK = k;
}

void maxStep(int v, inout Vol s, float dk, float k) {
    if (kindOf(v) != float(BRICKRAY_FUSED_INTENSITY)) return;  // labels add nothing to a MIP
    float raw = sampleAtlas(v, s.mTc0 + dk * s.mDtc).r;
    if (raw > s.mExt) s.mExt = raw, s.mK = k;
}

// n: the samples the run took (from the index maxStart was given).
void maxEnd(int v, inout Vol s, float base, float ds, float n, inout float hitT,
            inout float nSamples) {
    if (s.seg == SEG_CONST) nSamples += n;
    if (s.seg != SEG_SAMPLE || s.cIdle || kindOf(v) != float(BRICKRAY_FUSED_INTENSITY)) return;
    nSamples += n;
    float val = s.mExt * F.frame[v].valueScale + F.frame[v].valueOffset;
    if (n > 0.0 && val > s.best) {
        s.best = val;
        if (v == 0) hitT = base + s.mK * ds;
    }
}

// X(v, state) for every volume, v a literal.
#define EACH(X)                \
    X(0, V0);                  \
    if (VOLUMES > 1) X(1, V1); \
    if (VOLUMES > 2) X(2, V2); \
    if (VOLUMES > 3) X(3, V3); \
    if (VOLUMES > 4) X(4, V4); \
    if (VOLUMES > 5) X(5, V5); \
    if (VOLUMES > 6) X(6, V6)

void main() {
    F = FBuf;
    uint tile = drawTiles[gl_WorkGroupID.x];
    uvec2 px = uvec2(tile % F.tilesX, tile / F.tilesX) * 8u + tilePixel();
    FrameParams p0 = F.frame[0];
    if (px.x >= p0.width || px.y >= p0.height) return;
    uint pix = px.y * p0.width + px.x;
    vec3 dir, origin;
    cameraRay(p0, px, origin, dir);
    bool persp = p0.perspective != 0u;

    Vol V0, V1, V2, V3, V4, V5, V6;
    float tn = 3e38, tf = -3e38;
    uint maxSteps = 0u;
#define SETUP(v, s)                          \
    {                                        \
        setupVol(v, s, origin, dir, tn, tf); \
        maxSteps += F.frame[v].maxSteps;     \
    }
    EACH(SETUP);
    for (int i = 0; i < CLIPS; ++i) clipByPlane(F.clip[i], origin, dir, tn, tf);

    // A region render takes the samples in [rn, rf) of the lattice the whole ray would have.
    float rn = -3.0e38, rf = 3.0e38;
    if (REGION) {
        // (In the corner coordinates of the volume the split was made over.)
        FrameParams q = FBuf.frame[F.regionVolume];  // (not the copy: a dynamic index)
        vec3 ro = worldToVoxel(q, origin) + 0.5;
        vec3 rd = worldToVoxel(q, origin + dir) + 0.5 - ro;
        regionInterval(F.regionLo.xyz, F.regionHi.xyz, ro, rd, 1.0 / rd, rn, rf);
    }
    float tEnd = min(tf, rf);
    rayDir = dir;
#ifdef BRICKRAY_MESH
    meshes = meshRay(pix, F.meshLayerPixels, F.meshLayerCount, origin, dir);
    tEnd = min(tEnd, meshOpaqueT(meshes, origin, dir));
#endif

    RenderPixel outp;
    outp.color = vec4(0.0);
    outp.aux = vec4(-1.0, -1.0, 0.0, 0.0);
    if (tf <= tn || tEnd <= max(tn, rn)) {
        if (MESH) {
            // No samples: the meshes alone.
            vec3 C = vec3(0.0), cC = vec3(0.0);
            float A = 0.0, cA = 0.0, hitT = -1.0;
            meshesBefore(3.0e38, origin, C, A, cC, cA, hitT);
            outp.color = vec4(C, A);
            outp.aux.x = hitT;
        }
        pixels[pix] = outp;
        return;
    }

    vec3 C = vec3(0.0);
    float A = 0.0, hitT = -1.0, finest = -1.0, nSamples = 0.0;
    // (A region behind others: composited on from the opacity in front, see RenderPixel.)
    if (REGION && MODE == BRICKRAY_MODE_DVR && F.regionFront != 0u) A = frontOpacity[pix];
    float A0 = A;
    vec3 cC = vec3(0.0);
    float cA = 0.0;
    // Samples at t = base + k ds (t: the next sample at the top of the loop). The step is the
    // finest any volume wants (each by its own LOD rule, kept until its level end); the lattice
    // restarts where it changes. Each volume's located region holds until its end, so the
    // samples between take no level choice, descent or atlas arithmetic.
    // The lattice changes only at its first sample past the nearest level end (every run
    // below stops there), so it is a function of the ray alone and a region render can start
    // it anywhere (see raycast.comp).
    float t = tn, base = tn, ds = 0.0, k = 0.0, dsNew = 3e38;
    float levelsEnd = -1.0, regionsEnd = -1.0;  // the nearest level and region end of any volume
#define LEVEL(v, s)                             \
    {                                           \
        levelFor(v, s, t, persp);               \
        dsNew = min(dsNew, s.ds);               \
        levelsEnd = min(levelsEnd, s.levelEnd); \
    }
    // Every volume's level at t, and the lattice step they give (the finest).
#define LEVELS()          \
    {                     \
        dsNew = 3e38;     \
        levelsEnd = 3e38; \
        EACH(LEVEL);      \
    }
    // The level change at the first lattice sample t past the nearest level end (the main
    // loop and a region render's replay of the ray before its region take the same steps).
#define LEVEL_STEP()                                            \
    {                                                           \
        LEVELS();                                               \
        if (dsNew != ds) {                                      \
            base = t;                                           \
            ds = dsNew;                                         \
            k = 0.0;                                            \
            kEndRay = latticeEnd(base, ds, tEnd);               \
        }                                                       \
        kLevel = max(latticeEnd(base, ds, levelsEnd), k + 1.0); \
    }
    LEVELS();
    ds = dsNew;
    base = tn + 0.5 * ds;
    float kEndRay = latticeEnd(base, ds, tEnd);
    float kLevel = max(latticeEnd(base, ds, levelsEnd), 1.0);
    if (REGION && rn > tn) {
        // To the region's first sample, through the level changes the ray makes before it.
        for (int i = 0; i < 64 && kLevel < 3.0e38; ++i) {
            k = kLevel;
            t = latticeT(base, k, ds);
            if (t >= rn) break;
            LEVEL_STEP();
        }
        k = latticeEnd(base, ds, rn);
    }
    uint steps = 0u;
    while (steps < maxSteps) {
        t = latticeT(base, k, ds);
        if (k >= kLevel) {
            LEVEL_STEP();
            regionsEnd = -1.0;  // a volume's new level dropped its region
        }
        if (k >= kEndRay) break;
        ++steps;
        float kStop = min(kEndRay, kLevel);  // samples this lattice takes at most
        if (t >= regionsEnd) {
            regionsEnd = 3e38;
#define REGION(v, s)                          \
    {                                         \
        if (t >= s.rEnd) relocate(v, s, t);   \
        regionsEnd = min(regionsEnd, s.rEnd); \
    }
            EACH(REGION);
        }

        if (TIGHT) {
            float tQuiet = 3e38, live = 0.0;
            bool pending = false;
#define SEGMENT(v, s) segmentVol(v, s, t, ds, tQuiet, pending, live, finest, hitT)
            EACH(SEGMENT);
            if (live == 0.0) {
                // Nothing can change before the nearest exit: cross to it in one move.
                k += pending ? 1.0 : max(1.0, min(ceil((tQuiet - t) / ds), kStop - k));
                continue;
            }
            // The segment's lattice samples k .. kEnd - 1 (at least this one; within the
            // ray's step bound).
            float k0 = k;
            float kEnd = min(min(max(k + 1.0, ceil((regionsEnd - base) / ds)), kStop),
                             k + float(maxSteps - steps + 1u));
            bool done = false;
            while (k < kEnd) {
                // In-brick empty-space skipping: each sampled volume's run of like min/max cells
                // from k (cellStep); where no volume's cell can change the image, on to the
                // nearest run end (on the lattice, never past the segment). Between run ends the
                // samples take no cell test: a sub-segment of fixed idle volumes.
                float kNext = 3e38;
                bool busy = false;
#define CELL(v, s) cellStep(v, s, k, base, ds, kEnd, kNext, busy)
                EACH(CELL);
                float kSub = min(kNext, kEnd);
                if (!busy) {
                    k = kSub;
                    continue;
                }
                if (MODE == BRICKRAY_MODE_MIP) {
                    float kFirst = k;
#define MAX_START(v, s) maxStart(v, s, base, ds, k)
                    EACH(MAX_START);
                    while (k < kSub) {
#define MAX_STEP(v, s) maxStep(v, s, k - kFirst, k)
                        EACH(MAX_STEP);
                        k += 1.0;
                    }
#define MAX_END(v, s) maxEnd(v, s, base, ds, k - kFirst, hitT, nSamples)
                    EACH(MAX_END);
                }
                // DVR: the samples k .. kSub - 1 while COND holds, mixing the volumes MIXES adds
                // (a loop tested at its end: lavapipe runs a loop tested at its top once more,
                // masked off, on leaving it; two volumes 0.97x, four 0.95x).
#define SEGMIX(v, s) segmentMix(v, s, tk, ds, alpha, aSum, cSum, nSamples)
#define DVR_SAMPLES(COND, MIXES)                                        \
    if (COND && k < kSub) do {                                          \
            float tk = base + k * ds;                                   \
            k += 1.0;                                                   \
            float alpha = 0.0, aSum = 0.0;                              \
            vec3 cSum = vec3(0.0);                                      \
            MIXES;                                                      \
            if (aSum > 0.0) {                                           \
                if (MESH) meshesBefore(tk, origin, C, A, cC, cA, hitT); \
                over(C, A, cC, cA, vec4(cSum*(alpha / aSum), alpha));   \
                if (hitT < 0.0 && A >= 0.5) hitT = tk;                  \
                if (A >= F.terminateOpacity) {                          \
                    done = true;                                        \
                    break;                                              \
                }                                                       \
            }                                                           \
        } while (COND && k < kSub);
                if (MODE != BRICKRAY_MODE_MIP) {
                    bool solo = VOLUMES > 1;  // only the first volume can change the image here
#define OTHERS_IDLE(v, s) \
    if (v > 0) solo = solo && (s.seg == SEG_SILENT || s.seg == SEG_SAMPLE && s.cIdle)
                    EACH(OTHERS_IDLE);
                    if (VOLUMES > 1) DVR_SAMPLES(solo, SEGMIX(0, V0));
                    if (!done) DVR_SAMPLES(true, EACH(SEGMIX));
                }
                if (done) break;
            }
            steps += uint(k - k0) - 1u;
            if (done) break;
            if (MODE == BRICKRAY_MODE_MIP) {
                // Once per segment, not per sample (in the loop the test cost fused MIP ~7%
                // where nothing stops): a volume past its stop samples no more after it.
#define SATURATE(v, s) saturate(v, s)
                EACH(SATURATE);
                // Every intensity volume the rest of the ray meets is past its stop: nothing
                // can change the image (labels add nothing to a MIP), so the ray ends here.
                bool open = false;
                float tNext = latticeT(base, k, ds);
#define OPEN(v, s)                                                                     \
    open = open || (kindOf(v) == float(BRICKRAY_FUSED_INTENSITY) && s.best < 3.0e38 && \
                    s.vf > max(s.vn, tNext))
                EACH(OPEN);
                if (!open) break;
            }
            continue;
        }

        float tQuiet = 3e38;  // the nearest point where an empty volume may change
        bool allEmpty = true, masked = false, pending = false;
#define SAMPLE(v, s) sampleVol(v, s, t, tQuiet, allEmpty, masked, pending, finest)
        EACH(SAMPLE);
        if (MASKED && masked) allEmpty = true;
        if (allEmpty && !pending) {
            // Nothing can change before the nearest exit: cross to it in one move.
            k += max(1.0, min(ceil((tQuiet - t) / ds), kStop - k));
            continue;
        }

        // Intermix: alpha = 1 - prod(1 - a_i), colour = the opacity-weighted mean colour.
        float alpha = 0.0, aSum = 0.0;
        vec3 cSum = vec3(0.0);
#define MIX(v, s) mixVol(v, s, t, ds, dir, alpha, aSum, cSum, nSamples, hitT)
        EACH(MIX);
        if (MODE != BRICKRAY_MODE_MIP && aSum > 0.0) {
            if (MESH) meshesBefore(t, origin, C, A, cC, cA, hitT);
            over(C, A, cC, cA, vec4(cSum * (alpha / aSum), alpha));
            if (hitT < 0.0 && A >= 0.5) hitT = t;
            if (A >= F.terminateOpacity) break;
        }
        k += 1.0;
    }

    if (MESH) {
        if (MODE == BRICKRAY_MODE_DVR) meshesBefore(3.0e38, origin, C, A, cC, cA, hitT);
    }
    if (MODE == BRICKRAY_MODE_MIP) {
        float alpha = 0.0, aSum = 0.0;
        vec3 cSum = vec3(0.0);
#define MIPMIX(v, s) mipVol(v, s, alpha, aSum, cSum)
        EACH(MIPMIX);
        A = alpha;
        C = aSum > 0.0 ? cSum * (A / aSum) : vec3(0.0);
    }
    outp.color = vec4(C, A);
    if (REGION && A0 > 0.0) outp.color = A0 < 1.0 ? vec4(C, A - A0) / (1.0 - A0) : vec4(0.0);
    outp.aux = vec4(hitT, finest, A, nSamples);
    pixels[pix] = outp;
    if (missed) imageStore(tileMissed, int(tile), uvec4(F.tileFrame));
}
