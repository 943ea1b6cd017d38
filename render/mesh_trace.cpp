#include "render/mesh_trace.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "render/mesh.h"

namespace brickray {

double firstOpaqueT(const std::vector<MeshHit>& hits, double tf) {
    for (const MeshHit& h : hits)
        if (h.color[3] >= 1) return std::min(tf, h.t);
    return tf;
}

MeshTracer::MeshTracer(const std::vector<SceneMesh>& meshes) {
    for (uint32_t m = 0; m < meshes.size(); ++m) {
        const Mesh& mesh = *meshes[m].mesh;
        mColors.push_back(meshes[m].color);
        const bool normals = mesh.normals.size() == mesh.points.size();
        for (const auto& t : mesh.triangles) {
            Tri tri;
            for (int c = 0; c < 3; ++c) {
                const auto& p = mesh.points[t[c]];
                tri.p[c] = {p[0], p[1], p[2]};
                if (normals) {
                    const auto& n = mesh.normals[t[c]];
                    tri.n[c] = {n[0], n[1], n[2]};
                } else {
                    tri.n[c] = {0, 0, 0};
                }
            }
            tri.mesh = m;
            mTris.push_back(tri);
        }
    }
    if (!mTris.empty()) build(0, uint32_t(mTris.size()));
}

uint32_t MeshTracer::build(uint32_t first, uint32_t count) {
    const uint32_t index = uint32_t(mNodes.size());
    mNodes.push_back({});
    Vec3d lo{INFINITY, INFINITY, INFINITY}, hi{-INFINITY, -INFINITY, -INFINITY};
    for (uint32_t i = first; i < first + count; ++i)
        for (const Vec3d& p : mTris[i].p)
            for (size_t a = 0; a < 3; ++a)
                lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]);
    mNodes[index].lo = lo;
    mNodes[index].hi = hi;
    if (count <= 4) {
        mNodes[index].first = first;
        mNodes[index].count = count;
        return index;
    }
    size_t axis = 0;
    for (size_t a = 1; a < 3; ++a)
        if (hi[a] - lo[a] > hi[axis] - lo[axis]) axis = a;
    auto centre = [axis](const Tri& t) { return t.p[0][axis] + t.p[1][axis] + t.p[2][axis]; };
    const uint32_t half = count / 2;
    std::nth_element(mTris.begin() + first, mTris.begin() + first + half,
                     mTris.begin() + first + count,
                     [&](const Tri& a, const Tri& b) { return centre(a) < centre(b); });
    const uint32_t left = build(first, half);
    const uint32_t right = build(first + half, count - half);
    mNodes[index].left = left;
    mNodes[index].right = right;
    return index;
}

std::vector<MeshHit> MeshTracer::hits(const Vec3d& origin, const Vec3d& dir, size_t maxHits) const {
    std::vector<MeshHit> out;
    if (mTris.empty() || maxHits == 0) return out;
    const Vec3d inv{1 / dir[0], 1 / dir[1], 1 / dir[2]};
    std::vector<uint32_t> stack{0};
    while (!stack.empty()) {
        const Node& n = mNodes[stack.back()];
        stack.pop_back();
        double t0 = 0, t1 = std::numeric_limits<double>::infinity();
        bool miss = false;
        for (size_t a = 0; a < 3 && !miss; ++a) {
            double ta = (n.lo[a] - origin[a]) * inv[a], tb = (n.hi[a] - origin[a]) * inv[a];
            if (std::isnan(ta) || std::isnan(tb)) {  // parallel, on the slab's plane
                miss = origin[a] < n.lo[a] || origin[a] > n.hi[a];
                continue;
            }
            if (ta > tb) std::swap(ta, tb);
            t0 = std::max(t0, ta);
            t1 = std::min(t1, tb);
            miss = t0 > t1 * (1 + 1e-12) + 1e-12;
        }
        if (miss) continue;
        if (n.count == 0) {
            stack.push_back(n.left);
            stack.push_back(n.right);
            continue;
        }
        for (uint32_t i = n.first; i < n.first + n.count; ++i) {
            const Tri& tr = mTris[i];
            const Vec3d e1 = sub(tr.p[1], tr.p[0]), e2 = sub(tr.p[2], tr.p[0]);
            const Vec3d pv = cross(dir, e2);
            const double det = dot(e1, pv);
            if (std::abs(det) < 1e-300) continue;
            const double id = 1 / det;
            const Vec3d tv = sub(origin, tr.p[0]);
            const double u = dot(tv, pv) * id;
            if (u < 0 || u > 1) continue;
            const Vec3d qv = cross(tv, e1);
            const double v = dot(dir, qv) * id;
            if (v < 0 || u + v > 1) continue;
            const double t = dot(e2, qv) * id;
            if (t < 0) continue;
            MeshHit h;
            h.t = t;
            Vec3d nrm = add(add(scale(tr.n[0], 1 - u - v), scale(tr.n[1], u)), scale(tr.n[2], v));
            const double l = norm(nrm);
            h.normal = l > 0 ? scale(nrm, 1 / l) : Vec3d{0, 0, 0};
            h.color = mColors[tr.mesh];
            out.push_back(h);
        }
    }
    std::sort(out.begin(), out.end(), [](const MeshHit& a, const MeshHit& b) { return a.t < b.t; });
    std::vector<MeshHit> kept;
    for (const MeshHit& h : out) {
        if (!kept.empty() && h.t - kept.back().t < 1e-9) continue;
        kept.push_back(h);
        if (kept.size() == maxHits) break;
    }
    return kept;
}

}  // namespace brickray
