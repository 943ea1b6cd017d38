#include "render/mesh_layers.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/error.h"
#include "render/mesh.h"
#include "shaders/include/render_layout.h"
#include "shaders/mesh_frag.spv.h"
#include "shaders/mesh_vert.spv.h"

namespace brickray {

namespace {

constexpr uint32_t kVertexBytes = 24;  // position, normal (world)

/// The world -> clip-space rows for rays r over the depth range [nearMm, farMm] along forward:
/// pixel (x, y)'s centre is its ray, clip depth runs 0 ... 1 over the range.
std::array<std::array<double, 4>, 4> clipRows(const FrameRays& r, double nearMm, double farMm) {
    const Vec3d& R = r.rightPixel;
    const Vec3d& U = r.upPixel;
    const Vec3d& F = r.forward;
    const double rr = dot(R, R), uu = dot(U, U);
    const double W = double(r.width), H = double(r.height);
    auto row = [&](const Vec3d& v, double s, double add) {
        const Vec3d a = scale(v, s);
        return std::array<double, 4>{a[0], a[1], a[2], add - dot(a, r.origin)};
    };
    // x_ndc = 2 c.x / W, y_ndc = 2 c.y / H (row 0 at the top is y_ndc = -1, as in Vulkan),
    // with c the pixel offset of cameraRay: c.x = q.R / |R|^2, c.y = -q.U / |U|^2 (divided by
    // the depth q.F when perspective).
    std::array<std::array<double, 4>, 4> m;
    m[0] = row(R, 2 / (W * rr), 0);
    m[1] = row(U, -2 / (H * uu), 0);
    const double span = std::max(farMm - nearMm, 1e-9);
    if (r.perspective) {
        m[2] = row(F, farMm / span, -farMm * nearMm / span);
        m[3] = row(F, 1, 0);
    } else {
        m[2] = row(F, 1 / span, -nearMm / span);
        m[3] = {0, 0, 0, 1};
    }
    return m;
}

}  // namespace

MeshLayers::MeshLayers(vk::Context& ctx, bool texelView)
    : mCtx(ctx), mTexelFormat(texelView ? VK_FORMAT_R32G32B32A32_UINT : VK_FORMAT_UNDEFINED) {
    mLayers =
        vk::Buffer(ctx, vk::BufferDesc{32, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT,
                                       vk::MemoryUse::DeviceOnly, "mesh layers", mTexelFormat});
}

MeshLayers::~MeshLayers() = default;

const MeshLayers::Uploaded& MeshLayers::upload(const Mesh& mesh) {
    auto it = mUploaded.find(&mesh);
    if (it != mUploaded.end()) return it->second;
    Uploaded u;
    const size_t n = mesh.points.size();
    const bool normals = mesh.normals.size() == n;
    u.vertices = vk::Buffer(mCtx, vk::BufferDesc{std::max<uint64_t>(n * kVertexBytes, 16),
                                                 VK_BUFFER_USAGE_VERTEX_BUFFER_BIT,
                                                 vk::MemoryUse::Upload, "mesh vertices"});
    float* v = u.vertices.as<float>();
    u.lo = {INFINITY, INFINITY, INFINITY};
    u.hi = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t i = 0; i < n; ++i) {
        const auto& p = mesh.points[i];
        for (int a = 0; a < 3; ++a) {
            v[i * 6 + a] = p[a];
            v[i * 6 + 3 + a] = normals ? mesh.normals[i][a] : 0.f;
            u.lo[a] = std::min(u.lo[a], p[a]);
            u.hi[a] = std::max(u.hi[a], p[a]);
        }
    }
    u.vertices.flush();
    u.indexCount = uint32_t(mesh.triangles.size() * 3);
    u.indices = vk::Buffer(mCtx, vk::BufferDesc{std::max<uint64_t>(uint64_t(u.indexCount) * 4, 16),
                                                VK_BUFFER_USAGE_INDEX_BUFFER_BIT,
                                                vk::MemoryUse::Upload, "mesh indices"});
    uint32_t* idx = u.indices.as<uint32_t>();
    for (size_t t = 0; t < mesh.triangles.size(); ++t)
        for (int c = 0; c < 3; ++c) {
            const uint32_t i = mesh.triangles[t][c];
            if (i >= n)
                throw Error(fmt::format("mesh '{}': triangle {} names vertex {} of {}", mesh.name,
                                        t, i, n));
            idx[t * 3 + c] = i;
        }
    u.indices.flush();
    return mUploaded.emplace(&mesh, std::move(u)).first->second;
}

uint32_t MeshLayers::prepare(const std::vector<SceneMesh>& meshes, uint32_t layers,
                             const FrameRays& rays) {
    if (meshes.empty()) {
        mLayerCount = 0;
        return 0;
    }
    // Depth range: the meshes' box corners along the view.
    double dMin = INFINITY, dMax = -INFINITY;
    bool opaque = true;
    for (const SceneMesh& m : meshes) {
        mKeep[m.mesh.get()] = m.mesh;
        const Uploaded& u = upload(*m.mesh);
        opaque = opaque && m.color[3] >= 1;
        for (int c = 0; c < 8; ++c) {
            const Vec3d p{(c & 1) ? u.hi[0] : u.lo[0], (c & 2) ? u.hi[1] : u.lo[1],
                          (c & 4) ? u.hi[2] : u.lo[2]};
            const double d = dot(sub(p, rays.origin), rays.forward);
            dMin = std::min(dMin, d);
            dMax = std::max(dMax, d);
        }
    }
    const uint32_t wanted = opaque ? 1 : std::clamp<uint32_t>(layers, 1, BRICKRAY_MAX_MESH_LAYERS);
    const double margin = 1e-3 * std::max(1.0, std::abs(dMax));
    const double farMm = dMax + margin;
    const double nearMm =
        rays.perspective ? std::max(dMin - margin, 1e-3 * farMm) : std::max(dMin - margin, 0.0);
    const bool behind = farMm <= nearMm || dMax <= 0;  // nothing in front of the eye

    std::unique_ptr<vk::PeelRaster>& raster = mRasters[{rays.width, rays.height}];
    if (!raster) {
        if (mRasters.size() > 4) {
            // (Drawn and waited for: a raster is never in flight outside record's submit.)
            for (auto it = mRasters.begin(); it != mRasters.end();)
                it = it->second && it->second.get() != mRaster ? mRasters.erase(it) : std::next(it);
        }
        vk::PeelRasterDesc d;
        d.name = "mesh";
        d.vertexSpirv = kMeshVertSpv;
        d.vertexSpirvBytes = sizeof(kMeshVertSpv);
        d.fragmentSpirv = kMeshFragSpv;
        d.fragmentSpirvBytes = sizeof(kMeshFragSpv);
        d.vertexStrideBytes = kVertexBytes;
        d.attributes = {{VK_FORMAT_R32G32B32_SFLOAT, 0}, {VK_FORMAT_R32G32B32_SFLOAT, 12}};
        d.colourAttachments = BRICKRAY_MESH_WORDS;
        d.pushConstantBytes = sizeof(gpu::MeshPush);
        d.width = rays.width;
        d.height = rays.height;
        raster = std::make_unique<vk::PeelRaster>(mCtx, d);
    }
    if (mRaster != raster.get()) mKeyDrawn.clear();
    mRaster = raster.get();
    const uint64_t bytes = mRaster->layerBytes() * wanted;
    if (mLayers.size() < bytes) {
        mLayers = vk::Buffer(
            mCtx, vk::BufferDesc{
                      bytes, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT,
                      vk::MemoryUse::DeviceOnly, "mesh layers", mTexelFormat});
        mKeyDrawn.clear();
    }
    mLayerCount = wanted;

    const auto rows = clipRows(rays, nearMm, farMm);
    mDrawList.clear();
    std::string key;
    auto addKey = [&](const void* p, size_t n) { key.append(static_cast<const char*>(p), n); };
    for (size_t i = 0; i < meshes.size() && !behind; ++i) {
        const SceneMesh& m = meshes[i];
        const Uploaded& u = upload(*m.mesh);
        gpu::MeshPush push{};
        for (int r = 0; r < 4; ++r)
            push.clipRow[r] = {float(rows[r][0]), float(rows[r][1]), float(rows[r][2]),
                               float(rows[r][3])};
        push.color = {float(m.color[0]), float(m.color[1]), float(m.color[2]), float(m.color[3])};
        push.mesh = uint32_t(i);
        vk::RasterDraw d;
        d.vertices = &u.vertices;
        d.indices = &u.indices;
        d.indexCount = u.indexCount;
        d.push.resize(sizeof push);
        std::memcpy(d.push.data(), &push, sizeof push);
        mDrawList.push_back(std::move(d));
        const Mesh* ptr = m.mesh.get();
        addKey(&ptr, sizeof ptr);
        addKey(&push, sizeof push);
    }
    addKey(&wanted, sizeof wanted);
    addKey(&rays.width, sizeof rays.width);
    addKey(&rays.height, sizeof rays.height);
    mKey = key;
    return mLayerCount;
}

void MeshLayers::record(vk::Commands& cmd) {
    if (mLayerCount == 0 || mKey == mKeyDrawn) return;
    for (uint32_t k = 0; k < mLayerCount; ++k) {
        // The peel flag: layer 0 discards nothing.
        for (vk::RasterDraw& d : mDrawList) {
            const uint32_t peel = k > 0 ? 1u : 0u;
            std::memcpy(d.push.data() + offsetof(gpu::MeshPush, peel), &peel, 4);
        }
        mRaster->recordLayer(cmd, k, mDrawList, mLayers);
    }
    mKeyDrawn = mKey;
    ++mDraws;
}

}  // namespace brickray
