#include "render/mesh.h"

#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/VolumeToMesh.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>

#include "core/error.h"
#include "core/morton.h"
#include "ingest/file_io.h"

namespace brickray {

namespace {

std::array<float, 3> f3(const openvdb::Vec3s& v) { return {v[0], v[1], v[2]}; }

}  // namespace

Mesh extractIsosurface(const Store& store, double iso, int level, std::optional<uint32_t> label) {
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
    auto shifted = [&](double stored) {
        if (label) return double(std::lround(stored)) == double(*label) ? -0.5 : 0.5;
        const double d = toData(stored) - iso;
        return levelSet ? d : -d;
    };
    openvdb::FloatGrid::Ptr grid = openvdb::FloatGrid::create(float(shifted(m.background)));
    auto acc = grid->getAccessor();
    const LevelMeta& lm = m.levels[size_t(level)];
    const int B = m.brickEdge, E = B + 2 * m.apron;
    std::vector<char> buf(m.brickBytes());
    for (const BrickRecord& rec : store.records(level)) {
        store.readBrick(level, rec, buf.data());
        const Vec3i b = mortonDecode(rec.morton);
        for (int z = 0; z < B; ++z)
            for (int y = 0; y < B; ++y)
                for (int x = 0; x < B; ++x) {
                    const int64_t gx = b[0] * B + x, gy = b[1] * B + y, gz = b[2] * B + z;
                    if (gx >= lm.dims[0] || gy >= lm.dims[1] || gz >= lm.dims[2]) continue;
                    const size_t i = size_t(((z + 1) * E + (y + 1)) * E + (x + 1));
                    const double s = voxelAt(m.dtype, buf.data(), i);
                    acc.setValue(openvdb::Coord(int(gx), int(gy), int(gz)), float(shifted(s)));
                }
    }
    // Level voxel i sits at level-0 index (i + 0.5) 2^l - 0.5; the affine takes it to world.
    const double f = std::exp2(level);
    const Mat4 toWorld = m.affine * Mat4::translate(0.5 * f - 0.5, 0.5 * f - 0.5, 0.5 * f - 0.5) *
                         Mat4::scale(f, f, f);
    openvdb::math::Mat4d vm;
    for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) vm(c, r) = toWorld(r, c);  // VDB multiplies row vectors
    grid->setTransform(openvdb::math::Transform::createLinearTransform(vm));

    std::vector<openvdb::Vec3s> points;
    std::vector<openvdb::Vec3I> tris;
    std::vector<openvdb::Vec4I> quads;
    openvdb::tools::volumeToMesh(*grid, points, tris, quads, 0.0, 0.0);
    Mesh out;
    out.points.reserve(points.size());
    for (const auto& p : points) out.points.push_back(f3(p));
    // Normals: the gradient of the shifted field points outwards (inside is negative).
    openvdb::tools::GridSampler<openvdb::FloatGrid, openvdb::tools::BoxSampler> sampler(*grid);
    double h = 1e300;
    for (int c = 0; c < 3; ++c)
        h = std::min(h, std::hypot(toWorld(0, c), toWorld(1, c), toWorld(2, c)));
    h *= 0.5;
    out.normals.resize(points.size());
    for (size_t i = 0; i < points.size(); ++i) {
        const openvdb::Vec3d p = points[i];
        openvdb::Vec3d g(0);
        for (int a = 0; a < 3; ++a) {
            openvdb::Vec3d e(0);
            e[a] = h;
            g[a] = (sampler.wsSample(p + e) - sampler.wsSample(p - e)) / (2 * h);
        }
        const double n = g.length();
        out.normals[i] =
            n > 0 ? std::array<float, 3>{float(g[0] / n), float(g[1] / n), float(g[2] / n)}
                  : std::array<float, 3>{0, 0, 0};
    }
    auto addTri = [&](uint32_t a, uint32_t b, uint32_t c) {
        // Wind counter-clockwise seen from outside: the face normal agrees with the gradient.
        const openvdb::Vec3d pa = points[a], pb = points[b], pc = points[c];
        const openvdb::Vec3d fn = (pb - pa).cross(pc - pa);
        const auto& na = out.normals[a];
        const auto& nb = out.normals[b];
        const auto& nc = out.normals[c];
        const double d = fn[0] * (na[0] + nb[0] + nc[0]) + fn[1] * (na[1] + nb[1] + nc[1]) +
                         fn[2] * (na[2] + nb[2] + nc[2]);
        if (d < 0) std::swap(b, c);
        out.triangles.push_back({a, b, c});
    };
    for (const auto& t : tris) addTri(t[0], t[1], t[2]);
    for (const auto& q : quads) {
        addTri(q[0], q[1], q[2]);
        addTri(q[0], q[2], q[3]);
    }
    return out;
}

MeshStats meshStats(const Mesh& m) {
    MeshStats s;
    s.vertices = m.points.size();
    s.triangles = m.triangles.size();
    std::map<std::pair<uint32_t, uint32_t>, int> edges;
    for (const auto& t : m.triangles) {
        for (int e = 0; e < 3; ++e) {
            uint32_t a = t[size_t(e)], b = t[size_t((e + 1) % 3)];
            if (a > b) std::swap(a, b);
            ++edges[{a, b}];
        }
        const auto& p0 = m.points[t[0]];
        const auto& p1 = m.points[t[1]];
        const auto& p2 = m.points[t[2]];
        const Vec3d a{p0[0], p0[1], p0[2]}, b{p1[0], p1[1], p1[2]}, c{p2[0], p2[1], p2[2]};
        const Vec3d n = cross(sub(b, a), sub(c, a));
        s.area += 0.5 * norm(n);
        s.volume += dot(a, cross(b, c)) / 6;
    }
    s.edges = edges.size();
    for (const auto& [e, n] : edges) {
        s.boundaryEdges += n == 1;
        s.nonManifoldEdges += n > 2;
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
