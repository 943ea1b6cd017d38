#include "render/mesh.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/VolumeToMesh.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <mutex>
#include <unordered_map>

#include "core/bytes.h"
#include "core/error.h"
#include "core/morton.h"
#include "ingest/file_io.h"

namespace brickray {

namespace {

std::array<float, 3> f3(const openvdb::Vec3s& v) { return {v[0], v[1], v[2]}; }

}  // namespace

namespace {

/// A world point's bits and its rank among the slab's points at that position: the key that
/// welds the points two slabs both computed. (Cells sharing a face can put their points at
/// the same position, e.g. where voxels hold the iso value; OpenVDB lists a slab's points in
/// the order of their cells, so the j-th point at a position is the same cell's in both.)
struct PointKey {
    uint32_t x, y, z, rank = 0;
    bool operator==(const PointKey&) const = default;
};
struct PointKeyHash {
    size_t operator()(const PointKey& k) const {
        return size_t(k.x) * 0x9E3779B97F4A7C15ull ^ (size_t(k.y) << 21) ^ (size_t(k.z) << 42) ^
               size_t(k.z) ^ (size_t(k.rank) << 7);
    }
};
PointKey keyOf(const openvdb::Vec3s& p) {
    const float c[3] = {p[0], p[1], p[2]};
    PointKey k;
    std::memcpy(&k.x, &c[0], 4);
    std::memcpy(&k.y, &c[1], 4);
    std::memcpy(&k.z, &c[2], 4);
    return k;
}

}  // namespace

Mesh extractIsosurface(const Store& store, double iso, int level, std::optional<uint32_t> label,
                       const MeshOptions& opts) {
    static std::once_flag init;
    std::call_once(init, [] { openvdb::initialize(); });
    const StoreMeta& m = store.meta();
    if (level < 0 || level >= m.levelCount())
        throw SettingError(
            "level", fmt::format(" {}: the store has levels 0..{}", level, m.levelCount() - 1));
    const bool levelSet = m.gridClass == "level_set";
    auto toData = [&](double s) { return s * m.valueScale + m.valueOffset; };
    // Values meshed: data units, or a label's indicator (1 inside, 0 outside), shifted so that
    // the surface is at 0 and inside is negative (VDB's level-set convention).
    // A value exactly at the iso value counts as outside, as OpenVDB's test (v < 0) counts
    // it, but a hair off it (1e-7 of the data's span): a crossing exactly at a voxel would put
    // the points of the cells around it at the same position, which no weld could tell apart.
    const double span = std::abs(toData(m.histogram.hi) - toData(m.histogram.lo));
    const double hair = 1e-7 * (span > 0 ? span : 1.0);
    auto shifted = [&](double stored) {
        if (label) return double(std::lround(stored)) == double(*label) ? -0.5 : 0.5;
        const double d = toData(stored) - iso;
        const double v = levelSet ? d : -d;
        return v == 0 ? hair : v;
    };
    // A brick holds part of the surface (is "needed") when its values, apron included, reach
    // both sides; then every edge the surface crosses has both ends in needed bricks. Else
    // `side` is the one side its values are on.
    auto needed = [&](const BrickRecord& r, double& side) {
        if (label) {
            const double id = double(*label);
            if (r.minValue == id && r.maxValue == id) return side = -0.5, false;
            if (id < std::floor(r.minValue) || id > std::ceil(r.maxValue)) return side = 0.5, false;
            return true;
        }
        const double a = shifted(r.minValue), b = shifted(r.maxValue);
        side = a;
        return std::min(a, b) <= 0 && std::max(a, b) >= 0;
    };

    const LevelMeta& lm = m.levels[size_t(level)];
    const int B = m.brickEdge, E = B + 2 * m.apron;
    // Level voxel i sits at level-0 index (i + 0.5) 2^l - 0.5; the affine takes it to world.
    const double f = std::exp2(level);
    const Mat4 toWorld = m.affine * Mat4::translate(0.5 * f - 0.5, 0.5 * f - 0.5, 0.5 * f - 0.5) *
                         Mat4::scale(f, f, f);
    openvdb::math::Mat4d vm;
    for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) vm(c, r) = toWorld(r, c);  // VDB multiplies row vectors
    const openvdb::math::Transform::Ptr xform = openvdb::math::Transform::createLinearTransform(vm);
    double h = 1e300;
    for (int c = 0; c < 3; ++c)
        h = std::min(h, std::hypot(toWorld(0, c), toWorld(1, c), toWorld(2, c)));
    h *= 0.5;

    // Slabs of one brick layer each (all of them at once unless opts.slabs): the layer's
    // needed bricks with their aprons, its neighbour layers' within 2 voxels, the other stored
    // bricks as tiles of their side (absent ones are the background already).
    const int64_t layersZ = (lm.dims[2] + B - 1) / B;
    std::vector<std::vector<const BrickRecord*>> layers;
    layers.resize(size_t(layersZ));
    for (const BrickRecord& rec : store.records(level))
        layers[size_t(mortonDecode(rec.morton)[2])].push_back(&rec);
    const int64_t slab = opts.slabs ? 1 : layersZ;
    std::vector<char> buf(m.brickBytes());
    Mesh out;
    std::unordered_map<PointKey, uint32_t, PointKeyHash> seam, nextSeam;
    uint64_t peakVoxels = 0;
    for (int64_t kz = 0; kz < layersZ; kz += slab) {
        const int64_t z0 = kz * B, z1 = std::min<int64_t>((kz + slab) * B, lm.dims[2]);  // [z0, z1)
        bool any = false;
        for (int64_t k = kz; k < kz + slab && k < layersZ && !any; ++k)
            for (const BrickRecord* r : layers[size_t(k)]) {
                double side;
                if (needed(*r, side)) {
                    any = true;
                    break;
                }
            }
        if (!any) continue;
        const int64_t wLo = std::max<int64_t>(z0 - 2, 0), wHi = std::min(z1 + 2, lm.dims[2]);
        openvdb::FloatGrid::Ptr grid = openvdb::FloatGrid::create(float(shifted(m.background)));
        grid->setTransform(xform);
        auto acc = grid->getAccessor();
        uint64_t voxels = 0;
        for (int pass = 0; pass < 2; ++pass)  // tiles first, then the needed bricks over them
            for (int64_t k = std::max<int64_t>(kz - 1, 0); k <= std::min(kz + slab, layersZ - 1);
                 ++k)
                for (const BrickRecord* r : layers[size_t(k)]) {
                    double side;
                    const bool need = needed(*r, side);
                    const Vec3i b = mortonDecode(r->morton);
                    if (pass == 0 && !need) {
                        const int64_t zlo = std::max<int64_t>(wLo, b[2] * B);
                        const int64_t zhi = std::min<int64_t>(wHi, (b[2] + 1) * B) - 1;
                        if (zhi < zlo) continue;
                        const openvdb::Coord lo(int(b[0] * B), int(b[1] * B), int(zlo));
                        const openvdb::Coord hi(
                            int(std::min<int64_t>((b[0] + 1) * B, lm.dims[0]) - 1),
                            int(std::min<int64_t>((b[1] + 1) * B, lm.dims[1]) - 1), int(zhi));
                        grid->tree().fill(openvdb::CoordBBox(lo, hi), float(side), true);
                        continue;
                    }
                    if (pass == 0 || !need) continue;
                    store.readBrick(level, *r, buf.data());
                    // The brick's voxels and apron inside the window and the volume.
                    for (int z = 0; z < E; ++z) {
                        const int64_t gz = b[2] * B + z - m.apron;
                        if (gz < wLo || gz >= wHi) continue;
                        for (int y = 0; y < E; ++y) {
                            const int64_t gy = b[1] * B + y - m.apron;
                            if (gy < 0 || gy >= lm.dims[1]) continue;
                            for (int x = 0; x < E; ++x) {
                                const int64_t gx = b[0] * B + x - m.apron;
                                if (gx < 0 || gx >= lm.dims[0]) continue;
                                const size_t i = size_t((z * E + y) * E + x);
                                acc.setValue(openvdb::Coord(int(gx), int(gy), int(gz)),
                                             float(shifted(voxelAt(m.dtype, buf.data(), i))));
                                ++voxels;
                            }
                        }
                    }
                }
        peakVoxels = std::max(peakVoxels, voxels);
        if (opts.memoryBudgetBytes && voxels * 4 > opts.memoryBudgetBytes)
            throw UsageError(fmt::format(
                "'{}': meshing level {} needs {} of voxels for one brick layer, more than "
                "--memory-budget {}",
                store.path(), level, formatBytes(double(voxels * 4)),
                formatBytes(double(opts.memoryBudgetBytes))));

        std::vector<openvdb::Vec3s> points;
        std::vector<openvdb::Vec3I> tris;
        std::vector<openvdb::Vec4I> quads;
        openvdb::tools::volumeToMesh(*grid, points, tris, quads, 0.0, 0.0, false);
        // A polygon is this slab's when all its points lie in [z0 - 1, z1] (index space: the
        // cells whose corners are all loaded) and not all in the last slab's [.., z0].
        std::vector<double> pz(points.size());
        for (size_t i = 0; i < points.size(); ++i)
            pz[i] = grid->transform().worldToIndex(openvdb::Vec3d(points[i]))[2];
        auto ours = [&](const uint32_t* idx, int n) {
            bool inside = true, before = kz > 0;
            for (int c = 0; c < n; ++c) {
                const double z = pz[idx[c]];
                inside = inside && z >= double(z0 - 1) && z <= double(z1);
                before = before && z <= double(z0);
            }
            return inside && !before;
        };
        // Normals: the gradient of the shifted field points outwards (inside is negative).
        openvdb::tools::GridSampler<openvdb::FloatGrid, openvdb::tools::BoxSampler> sampler(*grid);
        // The points where this slab meets the last one or the next: their keys with ranks.
        std::vector<PointKey> keys(points.size());
        {
            std::unordered_map<PointKey, uint32_t, PointKeyHash> seen;
            for (size_t i = 0; i < points.size(); ++i) {
                if (pz[i] > double(z0) && pz[i] < double(z1 - 1)) continue;
                keys[i] = keyOf(points[i]);
                keys[i].rank = seen[keys[i]]++;
            }
        }
        std::vector<uint32_t> global(points.size(), UINT32_MAX);
        auto index = [&](uint32_t i) {
            if (global[i] != UINT32_MAX) return global[i];
            const PointKey key = keys[i];
            auto it = seam.find(key);
            uint32_t g;
            if (it != seam.end()) {
                g = it->second;
            } else {
                g = uint32_t(out.points.size());
                out.points.push_back(f3(points[i]));
                const openvdb::Vec3d p = points[i];
                openvdb::Vec3d grad(0);
                for (int a = 0; a < 3; ++a) {
                    openvdb::Vec3d e(0);
                    e[a] = h;
                    grad[a] = (sampler.wsSample(p + e) - sampler.wsSample(p - e)) / (2 * h);
                }
                const double n = grad.length();
                out.normals.push_back(n > 0 ? std::array<float, 3>{float(grad[0] / n),
                                                                   float(grad[1] / n),
                                                                   float(grad[2] / n)}
                                            : std::array<float, 3>{0, 0, 0});
            }
            if (pz[i] >= double(z1 - 1)) nextSeam.emplace(key, g);
            return global[i] = g;
        };
        auto addTri = [&](uint32_t a, uint32_t b, uint32_t c) {
            // Wind counter-clockwise seen from outside: the face normal agrees with the
            // gradient.
            const uint32_t ga = index(a), gb = index(b), gc = index(c);
            const openvdb::Vec3d pa = points[a], pb = points[b], pc = points[c];
            const openvdb::Vec3d fn = (pb - pa).cross(pc - pa);
            const auto& na = out.normals[ga];
            const auto& nb = out.normals[gb];
            const auto& nc = out.normals[gc];
            const double d = fn[0] * (na[0] + nb[0] + nc[0]) + fn[1] * (na[1] + nb[1] + nc[1]) +
                             fn[2] * (na[2] + nb[2] + nc[2]);
            if (d < 0)
                out.triangles.push_back({ga, gc, gb});
            else
                out.triangles.push_back({ga, gb, gc});
        };
        for (const auto& t : tris) {
            const uint32_t idx[3] = {t[0], t[1], t[2]};
            if (ours(idx, 3)) addTri(t[0], t[1], t[2]);
        }
        for (const auto& q : quads) {
            const uint32_t idx[4] = {q[0], q[1], q[2], q[3]};
            if (ours(idx, 4)) {
                addTri(q[0], q[1], q[2]);
                addTri(q[0], q[2], q[3]);
            }
        }
        seam.swap(nextSeam);
        nextSeam.clear();
    }
    if (opts.stats) opts.stats->peakSlabVoxels = peakVoxels;
    return out;
}

MeshStats meshStats(const Mesh& m) {
    MeshStats s;
    s.vertices = m.points.size();
    s.triangles = m.triangles.size();
    // Edges as sorted 64-bit keys, in passes over ranges of their first vertex so that the
    // keys held stay near 32 MB (a map of millions of edges would take ten times the mesh).
    const uint64_t allKeys = m.triangles.size() * 3;
    const uint64_t passes = std::max<uint64_t>(1, (allKeys * 8 + (32u << 20) - 1) / (32u << 20));
    const uint64_t span = (m.points.size() + passes - 1) / passes + 1;
    std::vector<uint64_t> keys;
    for (uint64_t p = 0; p < passes; ++p) {
        const uint64_t lo = p * span, hi = lo + span;
        keys.clear();
        for (const auto& t : m.triangles)
            for (int e = 0; e < 3; ++e) {
                uint32_t a = t[size_t(e)], b = t[size_t((e + 1) % 3)];
                if (a > b) std::swap(a, b);
                if (a >= lo && a < hi) keys.push_back(uint64_t(a) << 32 | b);
            }
        std::sort(keys.begin(), keys.end());
        for (size_t i = 0; i < keys.size();) {
            size_t j = i;
            while (j < keys.size() && keys[j] == keys[i]) ++j;
            ++s.edges;
            s.boundaryEdges += j - i == 1;
            s.nonManifoldEdges += j - i > 2;
            i = j;
        }
    }
    for (const auto& t : m.triangles) {
        const auto& p0 = m.points[t[0]];
        const auto& p1 = m.points[t[1]];
        const auto& p2 = m.points[t[2]];
        const Vec3d a{p0[0], p0[1], p0[2]}, b{p1[0], p1[1], p1[2]}, c{p2[0], p2[1], p2[2]};
        const Vec3d n = cross(sub(b, a), sub(c, a));
        s.area += 0.5 * norm(n);
        s.volume += dot(a, cross(b, c)) / 6;
    }
    s.euler = int64_t(s.vertices) - int64_t(s.edges) + int64_t(s.triangles);
    return s;
}

void writeMeshes(const std::string& path, const std::vector<Mesh>& meshes) {
    const bool ply = endsWith(path, ".ply");
    if (!ply && !endsWith(path, ".obj"))
        throw UsageError(fmt::format("'{}': mesh output must be .obj or .ply", path));
    const std::string temp = path + ".partial";
    {
        std::ofstream f(temp, std::ios::binary);
        if (!f) throwErrno("create", temp, errno);
        if (ply) {
            uint64_t nv = 0, nt = 0;
            for (const Mesh& m : meshes) nv += m.points.size(), nt += m.triangles.size();
            f << "ply\nformat binary_little_endian 1.0\ncomment brickray mesh\nelement vertex "
              << nv << "\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\n"
              << "property float ny\nproperty float nz\nelement face " << nt
              << "\nproperty list uchar int vertex_indices\nend_header\n";
            for (const Mesh& m : meshes)
                for (size_t i = 0; i < m.points.size(); ++i) {
                    f.write(reinterpret_cast<const char*>(m.points[i].data()), 12);
                    f.write(reinterpret_cast<const char*>(m.normals[i].data()), 12);
                }
            uint32_t base = 0;
            for (const Mesh& m : meshes) {
                for (const auto& t : m.triangles) {
                    const unsigned char three = 3;
                    f.write(reinterpret_cast<const char*>(&three), 1);
                    const int32_t idx[3] = {int32_t(t[0] + base), int32_t(t[1] + base),
                                            int32_t(t[2] + base)};
                    f.write(reinterpret_cast<const char*>(idx), 12);
                }
                base += uint32_t(m.points.size());
            }
        } else {
            f << "# brickray mesh\n";
            uint64_t base = 1;
            char line[160];
            for (size_t k = 0; k < meshes.size(); ++k) {
                const Mesh& m = meshes[k];
                f << "o " << (m.name.empty() ? "surface" + std::to_string(k) : m.name) << "\n";
                for (const auto& p : m.points) {
                    std::snprintf(line, sizeof line, "v %.9g %.9g %.9g\n", p[0], p[1], p[2]);
                    f << line;
                }
                for (const auto& n : m.normals) {
                    std::snprintf(line, sizeof line, "vn %.6g %.6g %.6g\n", n[0], n[1], n[2]);
                    f << line;
                }
                for (const auto& t : m.triangles) {
                    const uint64_t a = t[0] + base, b = t[1] + base, c = t[2] + base;
                    std::snprintf(line, sizeof line, "f %llu//%llu %llu//%llu %llu//%llu\n",
                                  (unsigned long long)a, (unsigned long long)a,
                                  (unsigned long long)b, (unsigned long long)b,
                                  (unsigned long long)c, (unsigned long long)c);
                    f << line;
                }
                base += m.points.size();
            }
        }
        f.close();
        if (!f) {
            std::remove(temp.c_str());
            throw IoError(fmt::format("'{}': cannot write the mesh", path));
        }
    }
    if (std::rename(temp.c_str(), path.c_str()) != 0)
        throwErrno("rename '" + temp + "' to", path, errno);
}

}  // namespace brickray
