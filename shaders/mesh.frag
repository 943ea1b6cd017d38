#version 450
// Hybrid rendering, one depth-peeled layer: the nearest fragment behind the last layer's
// (binding 0 holds its depths; the depth test keeps the nearest of the rest). Writes what the
// raycaster composites (render_layout.h "mesh layer buffer"): world position and colour, unit
// normal and mesh + 1.
#extension GL_GOOGLE_include_directive : require
#include "include/render_layout.h"

layout(binding = 0) uniform sampler2D lastDepth;
layout(push_constant) uniform Push { MeshPush pc; };
layout(location = 0) in vec3 fragWorld;
layout(location = 1) in vec3 fragNormal;
layout(location = 0) out uvec4 positionColor;
layout(location = 1) out uvec4 normalMesh;

void main() {
    if (pc.peel != 0u && gl_FragCoord.z <= texelFetch(lastDepth, ivec2(gl_FragCoord.xy), 0).r)
        discard;
    vec3 n = fragNormal;
    float l = length(n);
    n = l > 0.0 ? n / l : vec3(0.0);
    positionColor = uvec4(floatBitsToUint(fragWorld), packUnorm4x8(pc.color));
    normalMesh = uvec4(floatBitsToUint(n), pc.mesh + 1u);
}
