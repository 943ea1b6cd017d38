// Hybrid rendering: the rasterised mesh layers of a ray's pixel (render_layout.h "mesh layer
// buffer"), visited front to back as the ray's samples pass them. The including shader defines
// MESH_WORD(i), the buffer's uvec4 i (a storage buffer or a uniform texel buffer of its own).
#ifndef BRICKRAY_MESH_GLSL
#define BRICKRAY_MESH_GLSL

struct MeshRay {
    uint pixel, pixels, layers;  // this ray's pixel, pixels per layer, layers drawn
    uint next;                   // the next layer to composite
    float nextT;                 // its ray parameter (3e38: none left)
};

// The ray parameter (world mm along the unit dir from origin) of layer k's fragment (3e38:
// none in this or any later layer).
float meshLayerT(MeshRay m, uint k, vec3 origin, vec3 dir) {
    if (k >= m.layers) return 3.0e38;
    if (MESH_WORD((2u * k + 1u) * m.pixels + m.pixel).w == 0u) return 3.0e38;
    vec3 w = uintBitsToFloat(MESH_WORD(2u * k * m.pixels + m.pixel).xyz);
    return max(dot(w - origin, dir), 0.0);
}

MeshRay meshRay(uint pixel, uint pixels, uint layers, vec3 origin, vec3 dir) {
    MeshRay m = MeshRay(pixel, pixels, layers, 0u, 3.0e38);
    m.nextT = meshLayerT(m, 0u, origin, dir);
    return m;
}

// Layer k's colour and opacity (not premultiplied) and unit world normal (0: none).
void meshLayerSurface(MeshRay m, uint k, out vec4 color, out vec3 normal) {
    color = unpackUnorm4x8(MESH_WORD(2u * k * m.pixels + m.pixel).w);
    normal = uintBitsToFloat(MESH_WORD((2u * k + 1u) * m.pixels + m.pixel).xyz);
}

// Where the ray meets its first opaque mesh (3e38: nowhere): it takes no sample from there on.
float meshOpaqueT(MeshRay m, vec3 origin, vec3 dir) {
    for (uint k = 0u; k < m.layers; ++k) {
        float t = meshLayerT(m, k, origin, dir);
        if (t >= 3.0e38) break;
        vec4 c;
        vec3 n;
        meshLayerSurface(m, k, c, n);
        if (c.a >= 1.0) return t;
    }
    return 3.0e38;
}

void meshAdvance(inout MeshRay m, vec3 origin, vec3 dir) {
    ++m.next;
    m.nextT = meshLayerT(m, m.next, origin, dir);
}

#endif
