#version 450
// The bare-fetch ceiling of `brickray bench render` (benchmark only): the raycaster's rays and
// sample lattice (level 0, the same step) through one dense 3D texture, and nothing per
// sample but the trilinear fetch (summed so the fetch is kept). Its samples/s is what this
// device's texture path gives; the raycaster's samples/s is reported against it.
#extension GL_GOOGLE_include_directive : require
#include "include/paging_layout.h"

layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, binding = 0) readonly buffer Params { FrameParams p; };
layout(std430, binding = 1) writeonly buffer Output { vec2 pixels[]; };  // x: sum, y: samples
layout(binding = 2) uniform sampler3D volume;

vec3 toVoxel(vec3 w) {
    vec4 h = vec4(w, 1.0);
    return vec3(dot(p.worldToVoxel0, h), dot(p.worldToVoxel1, h), dot(p.worldToVoxel2, h));
}

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= p.width || px.y >= p.height) return;
    vec2 c = vec2(px) + 0.5 - 0.5 * vec2(p.width, p.height);
    vec3 dir, origin;
    if (p.eyeWorld.w > 0.5) {
        origin = p.eyeWorld.xyz;
        dir = normalize(p.forwardWorld.xyz + c.x * p.rightWorld.xyz - c.y * p.upWorld.xyz);
    } else {
        origin = p.eyeWorld.xyz + c.x * p.rightWorld.xyz - c.y * p.upWorld.xyz;
        dir = p.forwardWorld.xyz;
    }
    vec3 o = toVoxel(origin) + 0.5;
    vec3 d = toVoxel(origin + dir) + 0.5 - o;
    vec3 inv = 1.0 / d;
    vec3 t0 = -o * inv, t1 = (p.dims0.xyz - o) * inv;
    vec3 tmin = min(t0, t1), tmax = max(t0, t1);
    float tn = max(max(tmin.x, tmin.y), max(tmin.z, 0.0));
    float tf = min(min(tmax.x, tmax.y), tmax.z);
    float ds = p.lod.z / length(d);  // the raycaster's level-0 step (world mm)
    vec3 scale = 1.0 / p.dims0.xyz;
    float sum = 0.0, n = 0.0;
    for (float t = tn + 0.5 * ds; t < tf; t += ds) {
        sum += texture(volume, (o + t * d) * scale).r;
        n += 1.0;
    }
    pixels[px.y * p.width + px.x] = vec2(sum, n);
}
