#include "render/decompose.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include "core/error.h"
#include "core/morton.h"
#include "ingest/store_reader.h"

namespace brickray {

namespace {

struct Grid {
    Vec3i bricks;
    const std::vector<uint64_t>& w;
    uint64_t at(int64_t x, int64_t y, int64_t z) const {
        return w[size_t((z * bricks[1] + y) * bricks[0] + x)];
    }
    /// Weight of the brick box [lo, hi).
    uint64_t sum(const Vec3i& lo, const Vec3i& hi) const {
        uint64_t s = 0;
        for (int64_t z = lo[2]; z < hi[2]; ++z)
            for (int64_t y = lo[1]; y < hi[1]; ++y)
                for (int64_t x = lo[0]; x < hi[0]; ++x) s += at(x, y, z);
        return s;
    }
    /// Weights of the slabs of [lo, hi) along axis a, one per brick layer.
    std::vector<uint64_t> slabs(const Vec3i& lo, const Vec3i& hi, int a) const {
        std::vector<uint64_t> s(size_t(hi[a] - lo[a]), 0);
        for (int64_t z = lo[2]; z < hi[2]; ++z)
            for (int64_t y = lo[1]; y < hi[1]; ++y)
                for (int64_t x = lo[0]; x < hi[0]; ++x) {
                    const int64_t c[3] = {x, y, z};
                    s[size_t(c[a] - lo[a])] += at(x, y, z);
                }
        return s;
    }
};

struct Builder {
    const Grid& g;
    int maxLevel;
    KdDecomposition& out;
    int align = 1 << 30;

    int build(const Vec3i& lo, const Vec3i& hi, int n, int firstRegion) {
        const int id = int(out.nodes.size());
        out.nodes.emplace_back();
        if (n == 1) {
            out.nodes[size_t(id)].leaf = firstRegion;
            out.regions[size_t(firstRegion)] = {lo, hi, g.sum(lo, hi)};
            return id;
        }
        const int nLeft = n / 2;
        // Axes by extent, longest first (ties: x, y, z).
        int axes[3] = {0, 1, 2};
        std::stable_sort(axes, axes + 3,
                         [&](int a, int b) { return hi[a] - lo[a] > hi[b] - lo[b]; });
        int axis = -1;
        int64_t split = 0;
        for (int a : axes) {
            if (hi[a] - lo[a] < 2) continue;
            const std::vector<uint64_t> s = g.slabs(lo, hi, a);
            uint64_t total = 0;
            for (uint64_t v : s) total += v;
            const double target = double(total) * nLeft / n;
            // The coarsest alignment whose best plane is within 5% of the ideal balance.
            for (int level = maxLevel; level >= 0; --level) {
                const int64_t step = int64_t(1) << level;
                int64_t bestPos = -1;
                double bestErr = 0;
                uint64_t acc = 0;
                for (int64_t p = lo[a] + 1; p < hi[a]; ++p) {
                    acc += s[size_t(p - 1 - lo[a])];
                    if (p % step != 0) continue;
                    const double err = std::abs(double(acc) - target);
                    if (bestPos < 0 || err < bestErr) bestPos = p, bestErr = err;
                }
                if (bestPos >= 0 && (bestErr <= 0.05 * double(total) || level == 0)) {
                    axis = a;
                    split = bestPos;
                    align = std::min(align, level);
                    break;
                }
            }
            break;
        }
        if (axis < 0) {
            // One brick left and several processes: the first takes it, the rest nothing.
            out.nodes[size_t(id)].leaf = firstRegion;
            out.regions[size_t(firstRegion)] = {lo, hi, g.sum(lo, hi)};
            for (int r = firstRegion + 1; r < firstRegion + n; ++r)
                out.regions[size_t(r)] = {hi, hi, 0};
            // (The empty regions still need leaves for the visibility order.)
            int prev = id;
            for (int r = firstRegion + 1; r < firstRegion + n; ++r) {
                KdDecomposition::Node inner;
                inner.axis = 0;
                inner.split = hi[0];
                const int innerId = int(out.nodes.size());
                out.nodes.push_back(inner);
                KdDecomposition::Node leaf;
                leaf.leaf = r;
                out.nodes.push_back(leaf);
                out.nodes[size_t(innerId)].left = prev;
                out.nodes[size_t(innerId)].right = innerId + 1;
                prev = innerId;
            }
            return prev;
        }
        Vec3i midHi = hi, midLo = lo;
        midHi[axis] = split;
        midLo[axis] = split;
        const int l = build(lo, midHi, nLeft, firstRegion);
        const int r = build(midLo, hi, n - nLeft, firstRegion + nLeft);
        KdDecomposition::Node& node = out.nodes[size_t(id)];
        node.axis = axis;
        node.split = split;
        node.left = l;
        node.right = r;
        return id;
    }
};

}  // namespace

KdDecomposition decomposeGrid(const Vec3i& bricks, const std::vector<uint64_t>& weights, int n,
                              int maxLevel) {
    if (n < 1) throw Error(fmt::format("decomposition into {} regions", n));
    if (weights.size() != size_t(bricks[0] * bricks[1] * bricks[2]))
        throw Error("decomposition: one weight per brick expected");
    KdDecomposition d;
    d.regions.resize(size_t(n));
    Grid g{bricks, weights};
    Builder b{g, std::max(maxLevel, 0), d};
    const int root = b.build({0, 0, 0}, bricks, n, 0);
    if (root != 0) {
        // The root of a degenerate split was appended: move it to the front.
        std::swap(d.nodes[0], d.nodes[size_t(root)]);
        for (KdDecomposition::Node& node : d.nodes) {
            for (int* c : {&node.left, &node.right})
                if (*c == 0)
                    *c = root;
                else if (*c == root)
                    *c = 0;
        }
    }
    d.alignLevel = n == 1 ? maxLevel : std::min(b.align, maxLevel);
    return d;
}

KdDecomposition decomposeStore(const Store& store, int n) {
    const StoreMeta& m = store.meta();
    const Vec3i bricks = m.levels.at(0).bricks;
    std::vector<uint64_t> w(size_t(bricks[0] * bricks[1] * bricks[2]), 1);
    for (const BrickRecord& r : store.records(0)) {
        const Vec3i c = mortonDecode(r.morton);
        w[size_t((c[2] * bricks[1] + c[1]) * bricks[0] + c[0])] += r.size;
    }
    KdDecomposition d = decomposeGrid(bricks, w, n, int(m.levels.size()) - 1);
    d.brickEdge = m.brickEdge;
    d.dims = m.dims;
    return d;
}

void addWeights(const Vec3i& bricks, int brickEdge, std::vector<uint64_t>& weights,
                const Mat4& toGrid, int otherBrickEdge,
                const std::vector<std::pair<Vec3i, uint64_t>>& otherBricks) {
    for (const auto& [b, bytes] : otherBricks) {
        const double h = 0.5 * otherBrickEdge;
        const Vec3d c =
            toGrid.transformPoint({b[0] * otherBrickEdge + h - 0.5, b[1] * otherBrickEdge + h - 0.5,
                                   b[2] * otherBrickEdge + h - 0.5});
        int64_t g[3];
        for (int a = 0; a < 3; ++a)
            g[a] = std::clamp<int64_t>(int64_t(std::floor((c[a] + 0.5) / brickEdge)), 0,
                                       bricks[a] - 1);
        weights[size_t((g[2] * bricks[1] + g[1]) * bricks[0] + g[0])] += bytes;
    }
}

KdDecomposition decomposeScene(const std::vector<const Store*>& stores,
                               const std::vector<Mat4>& worldFromVoxel, int n) {
    BRICKRAY_CHECK(!stores.empty() && stores.size() == worldFromVoxel.size());
    const StoreMeta& m = stores[0]->meta();
    const Vec3i bricks = m.levels.at(0).bricks;
    std::vector<uint64_t> w(size_t(bricks[0] * bricks[1] * bricks[2]), 1);
    const Mat4 gridFromWorld = worldFromVoxel[0].inverseAffine();
    for (size_t i = 0; i < stores.size(); ++i) {
        std::vector<std::pair<Vec3i, uint64_t>> list;
        for (const BrickRecord& r : stores[i]->records(0))
            if (r.size) list.push_back({mortonDecode(r.morton), r.size});
        addWeights(bricks, m.brickEdge, w, gridFromWorld * worldFromVoxel[i],
                   stores[i]->meta().brickEdge, list);
    }
    KdDecomposition d = decomposeGrid(bricks, w, n, int(m.levels.size()) - 1);
    d.brickEdge = m.brickEdge;
    d.dims = m.dims;
    return d;
}

RenderRegion KdDecomposition::renderRegion(int i) const {
    const Region& r = regions.at(size_t(i));
    RenderRegion g;
    for (int a = 0; a < 3; ++a) {
        g.lo[a] = double(std::min<int64_t>(r.lo[a] * brickEdge, dims[a]));
        g.hi[a] = double(std::min<int64_t>(r.hi[a] * brickEdge, dims[a]));
    }
    // The volume's own faces bound the rays already: only the faces regions share cut.
    for (int a = 0; a < 3; ++a)
        if (r.hi[a] > r.lo[a]) {
            if (r.lo[a] == 0) g.lo[a] = -1.0;
            if (r.hi[a] * brickEdge >= dims[a]) g.hi[a] = double(dims[a]) + 1.0;
        }
    return g;
}

std::vector<int> KdDecomposition::visibilityOrder(const Camera& v, const Mat4& m) const {
    // The eye (perspective) or the view direction (orthographic) in level-0 corner coordinates.
    const Mat4 inv = m.inverseAffine();
    const Vec3d eye = inv.transformPoint(v.eye);
    const Vec3d at = inv.transformPoint(v.lookAt);
    const bool ortho = v.orthoHalfHeight > 0;
    std::vector<int> order;
    // Depth first, the near child first.
    std::function<void(int)> visit = [&](int id) {
        const Node& node = nodes.at(size_t(id));
        if (node.leaf >= 0) {
            order.push_back(node.leaf);
            return;
        }
        const double plane = double(node.split * brickEdge) - 0.5;  // voxel-index coordinates
        bool leftFirst;
        if (ortho)
            leftFirst = at[node.axis] - eye[node.axis] >= 0;
        else
            leftFirst = eye[node.axis] < plane;
        visit(leftFirst ? node.left : node.right);
        visit(leftFirst ? node.right : node.left);
    };
    visit(0);
    return order;
}

}  // namespace brickray
