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

#include "include/traversal.glsl"

void main() {
    uvec2 px = gl_WorkGroupID.xy * 8u + tilePixel();
    if (px.x >= p.width || px.y >= p.height) return;
    vec3 dir, origin;
    cameraRay(p, px, origin, dir);
    vec3 o = worldToVoxel(p, origin) + 0.5;
    vec3 d = worldToVoxel(p, origin + dir) + 0.5 - o;
    float tn, tf;
    boxInterval(o, d, p.dims0.xyz, tn, tf);
    float ds = p.stepVoxels / length(d);  // the raycaster's level-0 step (world mm)
    vec3 scale = 1.0 / p.dims0.xyz;
    float sum = 0.0, n = 0.0;
    for (float t = tn + 0.5 * ds; t < tf; t += ds) {
        sum += texture(volume, (o + t * d) * scale).r;
        n += 1.0;
    }
    pixels[px.y * p.width + px.x] = vec2(sum, n);
}
