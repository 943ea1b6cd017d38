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

layout(std430, binding = 0) readonly buffer Params { FrameParams p; };
layout(std430, binding = 1) readonly buffer Nodes { GpuNode nodes[]; };
layout(std430, binding = 2) buffer Requests { uint header[BRICKRAY_REQUEST_HEADER_UINTS]; uint requests[]; };
layout(std430, binding = 3) buffer NodeStamps { uint requestedFrame[]; };
layout(std430, binding = 4) buffer SlotStamps { uint slotUsedFrame[]; };
layout(std430, binding = 5) writeonly buffer Output { vec2 pixels[]; };
layout(binding = 6) uniform sampler3D atlas;

vec3 toVoxel(vec3 w) {
    vec4 h = vec4(w, 1.0);
    return vec3(dot(p.worldToVoxel0, h), dot(p.worldToVoxel1, h), dot(p.worldToVoxel2, h));
}

void request(uint node) {
    if (atomicExchange(requestedFrame[node], p.frame) != p.frame) {
        uint i = atomicAdd(header[0], 1u);
        if (i < p.requestCapacity) requests[i] = node;
    }
}

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= p.width || px.y >= p.height) return;
    vec2 c = vec2(px) + 0.5 - 0.5 * vec2(p.width, p.height);
    vec3 dir, origin;
    bool persp = p.eyeWorld.w > 0.5;
    if (persp) {
        origin = p.eyeWorld.xyz;
        dir = normalize(p.forwardWorld.xyz + c.x * p.rightWorld.xyz - c.y * p.upWorld.xyz);
    } else {
        origin = p.eyeWorld.xyz + c.x * p.rightWorld.xyz - c.y * p.upWorld.xyz;
        dir = p.forwardWorld.xyz;
    }
    // Ray in level-0 "corner" coordinates u = voxel + 0.5, box [0, dims0].
    vec3 o = toVoxel(origin) + 0.5;
    vec3 d = toVoxel(origin + dir) + 0.5 - o;  // per world mm
    vec3 dims = p.dims0.xyz;
    vec3 inv = 1.0 / d;
    vec3 t0 = (vec3(0.0) - o) * inv, t1 = (dims - o) * inv;
    vec3 tmin = min(t0, t1), tmax = max(t0, t1);
    float tn = max(max(tmin.x, tmin.y), max(tmin.z, 0.0));
    float tf = min(min(tmax.x, tmax.y), tmax.z);
    float best = p.valueMap.z;
    float finest = -1.0;
    uint pix = px.y * p.width + px.x;
    if (tf <= tn || p.nodeCount == 0u) {
        pixels[pix] = vec2(best, finest);
        return;
    }
    float stepWorld = p.lod.z / length(d);  // world mm per step of lod.z level-0 voxels
    int levels = int(p.lod.w);
    float B = p.dims0.w;
    float E = p.atlasSlots.w;
    uint steps = 0u;
    // The last descent, reused while the samples stay in the same brick of the same level.
    int cachedWant = -1;
    uvec3 cachedBrick = uvec3(0u);
    uint useNode = BRICKRAY_NO_SLOT;
    int useLevel = 0;
    bool empty = false;
    for (float t = tn + 0.5 * stepWorld; t < tf && steps < p.maxSteps; t += stepWorld, ++steps) {
        vec3 u = o + t * d;
        float footprint = persp ? t * p.forwardWorld.w * p.lod.x : p.forwardWorld.w * p.lod.x;
        int want = int(clamp(floor(log2(max(footprint / p.lod.y, 1e-30))), 0.0, float(levels - 1)));
        uvec3 wantBrick = uvec3(floor(u / (exp2(float(want)) * B)));
        if (want != cachedWant || wantBrick != cachedBrick) {
        cachedWant = want;
        cachedBrick = wantBrick;
        // Descend from the root to `want`, remembering the deepest resident node.
        uint node = 0u;
        int level = levels - 1;
        useNode = BRICKRAY_NO_SLOT;
        useLevel = level;
        empty = false;
        while (true) {
            GpuNode n = nodes[node];
            if (n.slot != BRICKRAY_NO_SLOT || (n.childMask & BRICKRAY_NODE_CONSTANT) != 0u) {
                useNode = node;
                useLevel = level;
            }
            if (level == want) {
                if (n.slot == BRICKRAY_NO_SLOT && (n.childMask & BRICKRAY_NODE_CONSTANT) == 0u) request(node);
                break;
            }
            float sParent = exp2(float(level));
            float sChild = exp2(float(level - 1));
            uvec3 bp = uvec3(floor(u / (sParent * B)));
            uvec3 bc = uvec3(floor(u / (sChild * B)));
            uvec3 ci = min(bc - 2u * bp, uvec3(1u));
            uint bit = ci.x + 2u * ci.y + 4u * ci.z;
            uint mask = n.childMask & 0xffu;
            if ((mask & (1u << bit)) == 0u) {
                // No child there: if the wanted level is below, the region is background there.
                empty = true;
                break;
            }
            node = n.firstChild + bitCount(mask & ((1u << bit) - 1u));
            --level;
        }
        }
        // An absent child means background all the way down: nothing to sample. Otherwise
        // sample the deepest resident node on the path (the wanted one, or an ancestor).
        if (empty || useNode == BRICKRAY_NO_SLOT) continue;
        GpuNode un = nodes[useNode];
        float v;
        if ((un.childMask & BRICKRAY_NODE_CONSTANT) != 0u) {
            v = un.constantValue;
        } else {
            float s = exp2(float(useLevel));
            vec3 ul = u / s;
            vec3 b = floor(ul / B);
            vec3 local = ul - B * b + 1.0;  // texel coordinate within the slot
            uint slot = un.slot;
            uvec3 sc = uvec3(slot % uint(p.atlasSlots.x), (slot / uint(p.atlasSlots.x)) % uint(p.atlasSlots.y),
                             slot / (uint(p.atlasSlots.x) * uint(p.atlasSlots.y)));
            vec3 tc = (vec3(sc) * E + local) / (p.atlasSlots.xyz * E);
            v = texture(atlas, tc).r * p.valueMap.x + p.valueMap.y;
            slotUsedFrame[slot] = p.frame;
        }
        best = max(best, v);
        finest = finest < 0.0 ? float(useLevel) : min(finest, float(useLevel));
    }
    pixels[pix] = vec2(best, finest);
}
