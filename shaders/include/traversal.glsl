// The traversal core shared by raycast.comp, fuse.comp and page_traverse.comp: the camera ray,
// ray/box intervals, the LOD rule, octree child steps and atlas addressing. Pure functions of
// a pager's FrameParams (paging_layout.h); each shader owns its bindings.
#ifndef BRICKRAY_TRAVERSAL_GLSL
#define BRICKRAY_TRAVERSAL_GLSL

// The world-space ray through the centre of pixel px of q's camera (perspective: from the eye,
// normalised; orthographic: from the image plane along the view direction).
void cameraRay(FrameParams q, uvec2 px, out vec3 origin, out vec3 dir) {
    vec2 c = vec2(px) + 0.5 - 0.5 * vec2(q.width, q.height);
    if (q.perspective != 0u) {
        origin = q.eyeWorld.xyz;
        dir = normalize(q.forwardWorld.xyz + c.x * q.rightWorld.xyz - c.y * q.upWorld.xyz);
    } else {
        origin = q.eyeWorld.xyz + c.x * q.rightWorld.xyz - c.y * q.upWorld.xyz;
        dir = q.forwardWorld.xyz;
    }
}

// This invocation's pixel in its 8x8 workgroup tile. Lavapipe runs 8 consecutive invocations
// as the lanes of one SIMD group (a GPU 32 or 64); as a 4x2 block rather than a row of 8 their
// rays stay closer, so they cross the same bricks and leave their loops together more often
// (ch2better 512^2, alternated in one run: DVR 0.93-0.95x, MIP 0.97x; a 2x4 block 0.95x, 0.98x).
uvec2 tilePixel() {
    uint i = gl_LocalInvocationIndex, g = i >> 3u, j = i & 7u;
    return uvec2((g & 1u) * 4u + (j & 3u), (g >> 1u) * 2u + (j >> 2u));
}

// World position -> level-0 voxel coordinates (the inverse affine's rows).
vec3 worldToVoxel(FrameParams q, vec3 w) {
    vec4 h = vec4(w, 1.0);
    return vec3(dot(q.worldToVoxel0, h), dot(q.worldToVoxel1, h), dot(q.worldToVoxel2, h));
}

// The interval [tn, tf] (tn >= 0) of the ray o + t d inside the box [0, dims]; empty: tf <= tn.
void boxInterval(vec3 o, vec3 d, vec3 dims, out float tn, out float tf) {
    vec3 inv = 1.0 / d;
    vec3 t0 = -o * inv, t1 = (dims - o) * inv;
    vec3 a = min(t0, t1), b = max(t0, t1);
    tn = max(max(a.x, a.y), max(a.z, 0.0));
    tf = min(min(b.x, b.y), b.z);
}

// Clips the ray interval [tn, tf] of origin + t dir to the half-space dot(pl.xyz, x) + pl.w
// >= 0 (a ray parallel to the plane and outside it: empty); returns whether the plane is now
// the near end (the ray enters through it).
bool clipByPlane(vec4 pl, vec3 origin, vec3 dir, inout float tn, inout float tf) {
    float f0 = dot(pl.xyz, origin) + pl.w, fd = dot(pl.xyz, dir);
    if (fd > 0.0) {
        float te = -f0 / fd;
        if (te > tn) {
            tn = te;
            return true;
        }
    } else if (fd < 0.0) {
        tf = min(tf, -f0 / fd);
    } else if (f0 < 0.0) {
        tf = -1.0;
    }
    return false;
}

// Where the ray o + t d (inv = 1 / d) leaves the box [lo, hi].
float boxExit(vec3 lo, vec3 hi, vec3 o, vec3 d, vec3 inv) {
    vec3 te = (mix(lo, hi, greaterThan(d, vec3(0.0))) - o) * inv;
    return min(min(d.x != 0.0 ? te.x : 3e38, d.y != 0.0 ? te.y : 3e38), d.z != 0.0 ? te.z : 3e38);
}

// ---- Lattice and regions (distributed renders) --------------------------------------------

// Sample k of the lattice base + k ds. One expression (no contraction into a fused multiply-add
// at some call sites only), so every place that asks which samples lie before a ray parameter
// gets the same answer: a region render and its neighbour split the samples exactly.
float latticeT(float base, float k, float ds) {
    precise float t = base + k * ds;
    return t;
}

// The first lattice index whose sample lies at or after t (the samples before it: [0, index)).
float latticeEnd(float base, float ds, float t) {
    if (t >= 3.0e38) return 3.0e38;
    float k = max(ceil((t - base) / ds), 0.0);
    if (k > 0.0 && latticeT(base, k - 1.0, ds) >= t)
        k -= 1.0;
    else if (latticeT(base, k, ds) < t)
        k += 1.0;
    return k;
}

// The ray's half-open interval [rn, rf) inside the region box [lo, hi) (a ray parallel to a
// face: inside when lo <= o < hi on that axis). The faces two regions share give both the same
// parameter (the same expression of the same numbers), so no sample falls in both or neither.
void regionInterval(vec3 lo3, vec3 hi3, vec3 o, vec3 d, vec3 inv, out float rn, out float rf) {
    rn = -3.0e38;
    rf = 3.0e38;
    for (int i = 0; i < 3; ++i) {
        float lo = lo3[i], hi = hi3[i];
        if (d[i] == 0.0) {
            if (o[i] < lo || o[i] >= hi) rf = -3.0e38;
        } else {
            float a = (lo - o[i]) * inv[i], b = (hi - o[i]) * inv[i];
            rn = max(rn, min(a, b));
            rf = min(rf, max(a, b));
        }
    }
}

// The LOD rule: the level whose voxel matches the pixel footprint at ray parameter t (t * pixel
// angle * bias; orthographic: the pixel size * bias), clamped to the pyramid.
int wantLevel(FrameParams q, float t, bool persp) {
    float footprint = (persp ? t * q.pixelSize : q.pixelSize) * q.lodBias;
    return int(clamp(floor(log2(max(footprint / q.finestVoxelMm, 1e-30))), 0.0, q.levels - 1.0));
}

// The ray parameter where wantLevel leaves level `want` (the footprint reaches 2^(want+1)
// voxels); never for orthographic views or the coarsest level.
float levelEnd(FrameParams q, int want, bool persp) {
    float perT = q.pixelSize * q.lodBias;
    if (!persp || float(want) >= q.levels - 1.0 || perT <= 0.0) return 3e38;
    return exp2(float(want + 1)) * q.finestVoxelMm / perT;
}

// The box (level-0 corner coordinates) of the level-`level` brick containing u.
void nodeBox(vec3 u, int level, float B, out vec3 lo, out vec3 hi) {
    float size = exp2(float(level)) * B;
    lo = floor(u / size) * size;
    hi = lo + size;
}

// A node of the pool from its two RGBA32UI texels (the node buffer's texel view; GpuNode is
// 32 bytes). A texel read is one vector gather, where lavapipe reads a storage buffer's words
// one lane at a time (ch2better 512^2 frames, alternated in one run: see the README).
GpuNode nodeFromTexels(uvec4 a, uvec4 b) {
    GpuNode n;
    n.firstChild = a.x;
    n.childMask = a.y;
    n.slot = a.z;
    n.level = a.w;
    n.subtreeMin = uintBitsToFloat(b.x);
    n.subtreeMax = uintBitsToFloat(b.y);
    n.constantValue = uintBitsToFloat(b.z);
    n.morton = b.w;
    return n;
}
#define BRICKRAY_NODE_TEXELS(tex, i) \
    nodeFromTexels(texelFetch(tex, 2 * int(i)), texelFetch(tex, 2 * int(i) + 1))

// One descent step: the child of node n (at `level` > 0) whose box contains u, or
// BRICKRAY_NO_SLOT where the child has no record (background all the way down).
uint childNode(GpuNode n, vec3 u, int level, float B) {
    float sParent = exp2(float(level)), sChild = exp2(float(level - 1));
    uvec3 bp = uvec3(floor(u / (sParent * B)));
    uvec3 bc = uvec3(floor(u / (sChild * B)));
    uvec3 ci = min(bc - 2u * bp, uvec3(1u));
    uint bit = ci.x + 2u * ci.y + 4u * ci.z;
    uint mask = n.childMask & 0xffu;
    if ((mask & (1u << bit)) == 0u) return BRICKRAY_NO_SLOT;
    return n.firstChild + bitCount(mask & ((1u << bit) - 1u));
}

// a / b for a quotient known to be exact after one correction: float quotients (SIMD CPUs have
// no vector integer division) corrected to the integer ones.
uint divExact(uint a, uint b, float invB) {
    uint q = uint(float(a) * invB);
    if (q * b > a)
        --q;
    else if ((q + 1u) * b <= a)
        ++q;
    return q;
}

// A slot's position (x, y, z) in the atlas's grid of slots, x fastest.
uvec3 slotCorner(FrameParams q, uint slot) {
    uint X = uint(q.atlasSlots.x), Y = uint(q.atlasSlots.y);
    uint row = divExact(slot, X, 1.0 / q.atlasSlots.x);
    uint layer = divExact(row, Y, 1.0 / q.atlasSlots.y);
    return uvec3(slot - row * X, row - layer * Y, layer);
}

// The atlas texture coordinate tc = u * tcScale + tcOffset of level-0 corner position u inside
// the level-`level` brick held in `slot` (its apron of one texel included).
void brickTexture(FrameParams q, uint slot, int level, vec3 u, out vec3 tcScale,
                  out vec3 tcOffset) {
    float B = q.brickEdge, E = q.slotEdge;
    vec3 texels = q.atlasSlots.xyz * E;  // atlas size in texels
    float size = exp2(float(level));
    vec3 brick = floor(u / (size * B));
    tcScale = 1.0 / (size * texels);
    tcOffset = (vec3(slotCorner(q, slot)) * E + 1.0 - B * brick) / texels;
}

#endif
