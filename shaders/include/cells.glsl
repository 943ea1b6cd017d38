// The run of like min/max cells a ray crosses, shared by raycast.comp and fuse.comp. Include
// after traversal.glsl, with BRICKRAY_CELL_IDLE(v, i, side) defined by the including shader:
// whether cell i of volume v's cell ranges (side: the iso side the ray is on, where the shader
// has iso) cannot change the image.
#ifndef BRICKRAY_CELLS_GLSL
#define BRICKRAY_CELLS_GLSL

// From lattice index k (samples at base + k ds on the ray o + t d, inv = 1 / d): the cells of a
// brick (lowest corner lo, cell edge size, cpa per axis, its first cell `first`) that are all
// idle or all busy, tested in a loop of cell tests alone (lavapipe runs every branch of a loop's
// body on each pass: a run of busy cells is one loop of samples). Returns the index where the
// run ends (past k, at most where it reaches kEnd); idle: the run's state.
float cellRunEnd(int v, float side, vec3 o, vec3 d, vec3 inv, float base, float ds, float k,
                 float kEnd, vec3 lo, float size, uint cpa, uint first, out bool idle) {
    idle = false;
    float kc = k;
    for (int i = 0; i < int(3u * cpa); ++i) {  // (a ray crosses at most 3 cpa cells)
        vec3 ci =
            clamp(floor((o + (base + kc * ds) * d - lo) / size), vec3(0.0), vec3(float(cpa - 1u)));
        vec3 clo = lo + ci * size;
        uvec3 cu = uvec3(ci);
        bool here = BRICKRAY_CELL_IDLE(v, first + cu.x + cpa * (cu.y + cpa * cu.z), side);
        if (i == 0)
            idle = here;
        else if (here != idle)
            break;
        kc = max(kc + 1.0, ceil((boxExit(clo, clo + size, o, d, inv) - base) / ds));
        if (kc >= kEnd) break;
    }
    return kc;
}

#endif
