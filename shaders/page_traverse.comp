#version 450
// Ray-guided paging traversal (the raycaster's traversal core): for every pixel, march the
// ray through the volume in level-0 voxel space; per sample choose the level whose voxel size
// matches the pixel footprint (footprint = t * pixelAngle * lodBias, or the ortho pixel size),
// descend the octree to it, request the node when its brick is not resident, and sample the
// nearest resident ancestor instead. Writes a maximum-intensity projection (stored units) and
// the finest level used per pixel, stamps the slots it sampled.
#extension GL_GOOGLE_include_directive : require
#include "include/paging_layout.h"

layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, binding = 0) readonly buffer Params { FrameParams pBuf; };
FrameParams p;  // copied by main: lavapipe reloads a storage buffer in loops (raycast.comp)
layout(binding = 1) uniform usamplerBuffer nodeTexels;  // GpuNodes, two RGBA32UI texels each
layout(std430, binding = 2) buffer Requests {
    uint header[BRICKRAY_REQUEST_HEADER_UINTS];
    uint requests[];
};
layout(std430, binding = 3) buffer NodeStamps { uint requestedFrame[]; };
layout(std430, binding = 4) buffer SlotStamps { uint slotUsedFrame[]; };
layout(std430, binding = 5) writeonly buffer Output { vec2 pixels[]; };
layout(binding = 6) uniform sampler3D atlas;

#include "include/traversal.glsl"

void request(uint node) {
    if (atomicExchange(requestedFrame[node], p.frame) != p.frame) {
        uint i = atomicAdd(header[0], 1u);
        if (i < p.requestCapacity) requests[i] = node;
    }
}

#define BRICKRAY_NODE(v, i) BRICKRAY_NODE_TEXELS(nodeTexels, i)
#define BRICKRAY_REQUEST(v, i) request(i)
#define BRICKRAY_SKIP(v, n, best) false  // the pager's own traversal takes every region
#include "include/descent.glsl"

void main() {
    p = pBuf;
    uvec2 px = gl_WorkGroupID.xy * 8u + tilePixel();
    if (px.x >= p.width || px.y >= p.height) return;
    vec3 dir, origin;
    cameraRay(p, px, origin, dir);
    bool persp = p.perspective != 0u;
    // Ray in level-0 "corner" coordinates u = voxel + 0.5, box [0, dims0].
    vec3 o = worldToVoxel(p, origin) + 0.5;
    vec3 d = worldToVoxel(p, origin + dir) + 0.5 - o;  // per world mm
    float tn, tf;
    boxInterval(o, d, p.dims0.xyz, tn, tf);
    float best = p.background;
    float finest = -1.0;
    uint pix = px.y * p.width + px.x;
    if (tf <= tn || p.nodeCount == 0u) {
        pixels[pix] = vec2(best, finest);
        return;
    }
    float stepWorld = p.stepVoxels / length(d);  // world mm per step of stepVoxels level-0 voxels
    int levels = int(p.levels);
    float B = p.brickEdge;
    uint steps = 0u;
    // The last descent, reused while the samples stay in the same brick of the same level.
    int cachedWant = -1;
    uvec3 cachedBrick = uvec3(0u);
    Descent at;
    for (float t = tn + 0.5 * stepWorld; t < tf && steps < p.maxSteps; t += stepWorld, ++steps) {
        vec3 u = o + t * d;
        int want = wantLevel(p, t, persp);
        uvec3 wantBrick = uvec3(floor(u / (exp2(float(want)) * B)));
        if (want != cachedWant || wantBrick != cachedBrick) {
            cachedWant = want;
            cachedBrick = wantBrick;
            DescentStart kept;
            at = descend(0, u, want, B, p.background, best, descentRoot(levels), -1, kept);
        }
        // Absent (background all the way down: a level above the wanted one) or nothing
        // resident: nothing to sample. Otherwise sample the resident node (the wanted one, an
        // ancestor, or a constant).
        float v;
        if (at.kind == REGION_CONST) {
            if (at.level != want) continue;
            v = at.value;
            finest = finest < 0.0 ? float(at.level) : min(finest, float(at.level));
        } else if (at.kind == REGION_SAMPLE) {
            GpuNode un = BRICKRAY_NODE(0, at.node);
            if ((un.childMask & BRICKRAY_NODE_CONSTANT) != 0u) {
                v = un.constantValue;
            } else {
                vec3 tcScale, tcOffset;
                brickTexture(p, un.slot, at.level, u, tcScale, tcOffset);
                v = texture(atlas, u * tcScale + tcOffset).r * p.valueScale + p.valueOffset;
                slotUsedFrame[un.slot] = p.frame;
            }
            finest = finest < 0.0 ? float(at.level) : min(finest, float(at.level));
        } else {
            continue;
        }
        best = max(best, v);
    }
    pixels[pix] = vec2(best, finest);
}
