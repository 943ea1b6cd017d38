// The octree descent shared by raycast.comp, fuse.comp and page_traverse.comp: from the root
// (or a kept ancestor) towards the wanted level at one position, remembering the deepest
// resident node on the path (sampled while the wanted one is missing) and requesting the
// missing one. Include after traversal.glsl, with these defined by the including shader:
//   BRICKRAY_NODE(v, i)     the GpuNode i of volume v (v: 0 where a shader has one volume;
//                           BRICKRAY_NODE_TEXELS reads it from a node texel buffer)
//   BRICKRAY_REQUEST(v, i)  a statement requesting node i of volume v
//   BRICKRAY_SKIP(v, n, best)  whether node n's subtree is crossed whole (it cannot change the
//                           image: marked invisible, or unable to beat the running extremum)
#ifndef BRICKRAY_DESCENT_GLSL
#define BRICKRAY_DESCENT_GLSL

const int REGION_SAMPLE = 0;  // sample node `node` (level `level`): the wanted one or an ancestor
const int REGION_CONST = 1;   // the whole box holds one value (absent = background, constant)
const int REGION_SKIP = 2;    // nothing in the box can change the image
const int REGION_NONE = 3;    // nothing resident on the path (cannot happen once the root is in)

struct Descent {
    int kind;   // REGION_*
    uint node;  // REGION_SAMPLE: the node to sample and its level
    int level;
    float value;    // REGION_CONST
    float rangeLo;  // REGION_SKIP: the skipped subtree's smallest value (iso: which side)
    vec3 lo, hi;    // REGION_CONST, REGION_SKIP: the box (level-0 corner coordinates)
};

// Where a descent is (re)started: a node, its level, and the answer so far (the deepest
// resident node above it). keepLevel in descend() reports the one at that level, so that the
// next descent to a brick under the same node may start there instead of at the root. (Nodes
// and marks do not change within a frame; a kept ancestor that the running extremum could now
// skip is merely descended through.)
struct DescentStart {
    uint node;
    int level;
    int kind;
    uint sampledNode;
    int sampledLevel;
};

DescentStart descentRoot(int levels) {
    DescentStart s;
    s.node = 0u;
    s.level = levels - 1;
    s.kind = REGION_NONE;
    s.sampledNode = BRICKRAY_NO_SLOT;
    s.sampledLevel = levels - 1;
    return s;
}

// Volume v's octree (brick edge B, background value) descended from s towards level `want`
// at corner position u; `best` is the running extremum BRICKRAY_SKIP may test. kept: the state
// at level keepLevel where the descent passed it (kept.level is -1 otherwise).
Descent descend(int v, vec3 u, int want, float B, float background, float best, DescentStart s,
                int keepLevel, out DescentStart kept) {
    Descent r;
    r.kind = s.kind;
    r.node = s.sampledNode;
    r.level = s.sampledLevel;
    r.value = 0.0;
    r.rangeLo = 0.0;
    r.lo = vec3(0.0);
    r.hi = vec3(0.0);
    kept.level = -1;
    uint node = s.node;
    int level = s.level;
    // The level whose node box is the answer's (REGION_CONST, REGION_SKIP), taken once after
    // the loop: lavapipe runs every branch of a loop's body on each pass.
    int boxLevel = -1;
    while (true) {
        if (level == keepLevel) {
            kept.node = node;
            kept.level = level;
            kept.kind = r.kind;
            kept.sampledNode = r.node;
            kept.sampledLevel = r.level;
        }
        GpuNode n = BRICKRAY_NODE(v, node);
        if (BRICKRAY_SKIP(v, n, best)) {
            r.kind = REGION_SKIP;
            r.rangeLo = n.subtreeMin;
            boxLevel = level;
            break;
        }
        bool constant = (n.childMask & BRICKRAY_NODE_CONSTANT) != 0u;
        if (n.slot != BRICKRAY_NO_SLOT || constant) {
            r.kind = REGION_SAMPLE;
            r.node = node;
            r.level = level;
        }
        if (level == want) {
            if (constant) {
                r.kind = REGION_CONST;
                r.value = n.constantValue;
                boxLevel = level;
            } else if (n.slot == BRICKRAY_NO_SLOT) {
                BRICKRAY_REQUEST(v, node);
            }
            break;
        }
        uint child = childNode(n, u, level, B);
        if (child == BRICKRAY_NO_SLOT) {
            // No record: background all the way down (apron included).
            r.kind = REGION_CONST;
            r.value = background;
            boxLevel = level - 1;
            break;
        }
        node = child;
        --level;
    }
    if (boxLevel >= 0) nodeBox(u, boxLevel, B, r.lo, r.hi);
    return r;
}

#endif
