#version 450
// Hybrid rendering: a mesh's triangles in world millimetres, projected by the camera of the
// raycaster's dispatch (render/mesh_layers.cpp builds the matrix from its rays, so pixel
// centres are the rays' pixels). The world position and normal go to the fragment stage.
#extension GL_GOOGLE_include_directive : require
#include "include/render_layout.h"

layout(location = 0) in vec3 posWorld;
layout(location = 1) in vec3 normalWorld;
layout(push_constant) uniform Push { MeshPush pc; };
layout(location = 0) out vec3 fragWorld;
layout(location = 1) out vec3 fragNormal;

void main() {
    vec4 h = vec4(posWorld, 1.0);
    gl_Position = vec4(dot(pc.clipRow[0], h), dot(pc.clipRow[1], h), dot(pc.clipRow[2], h),
                       dot(pc.clipRow[3], h));
    fragWorld = posWorld;
    fragNormal = normalWorld;
}
