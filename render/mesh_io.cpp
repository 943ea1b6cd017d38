#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <assimp/Importer.hpp>
#include <cmath>
#include <filesystem>

#include "core/error.h"
#include "render/mesh.h"

namespace brickray {

Mesh readMeshFile(const std::string& path) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec))
        throw IoError(fmt::format("read mesh '{}': no such file", path));
    // Assimp reads OBJ, PLY, STL, OFF, glTF...: triangulated, identical vertices joined, smooth
    // normals where the file has none; degenerate triangles and lines/points dropped.
    Assimp::Importer importer;
    importer.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE,
                                aiPrimitiveType_POINT | aiPrimitiveType_LINE);
    const unsigned flags = aiProcess_Triangulate | aiProcess_JoinIdenticalVertices |
                           aiProcess_GenSmoothNormals | aiProcess_SortByPType |
                           aiProcess_FindDegenerates;
    const aiScene* scene = importer.ReadFile(path, flags);
    if (!scene || !scene->mRootNode)
        throw IoError(fmt::format("read mesh '{}': {}", path, importer.GetErrorString()));
    Mesh out;
    out.name = std::filesystem::path(path).stem().string();
    // Every mesh of every node, through the node transforms (units as in the file: world mm).
    auto visit = [&](auto&& self, const aiNode* node, const aiMatrix4x4& parent) -> void {
        const aiMatrix4x4 m = parent * node->mTransformation;
        aiMatrix3x3 nm(m);
        nm.Inverse().Transpose();
        for (unsigned i = 0; i < node->mNumMeshes; ++i) {
            const aiMesh* mesh = scene->mMeshes[node->mMeshes[i]];
            if (!(mesh->mPrimitiveTypes & aiPrimitiveType_TRIANGLE)) continue;
            const uint32_t base = uint32_t(out.points.size());
            for (unsigned v = 0; v < mesh->mNumVertices; ++v) {
                const aiVector3D p = m * mesh->mVertices[v];
                aiVector3D n = mesh->mNormals ? nm * mesh->mNormals[v] : aiVector3D(0, 0, 0);
                if (n.Length() > 0) n.Normalize();
                out.points.push_back({p.x, p.y, p.z});
                out.normals.push_back({n.x, n.y, n.z});
            }
            for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
                const aiFace& face = mesh->mFaces[f];
                if (face.mNumIndices != 3) continue;
                out.triangles.push_back(
                    {base + face.mIndices[0], base + face.mIndices[1], base + face.mIndices[2]});
            }
        }
        for (unsigned c = 0; c < node->mNumChildren; ++c) self(self, node->mChildren[c], m);
    };
    visit(visit, scene->mRootNode, aiMatrix4x4());
    if (out.triangles.empty()) throw IoError(fmt::format("read mesh '{}': no triangles", path));
    for (const auto& p : out.points)
        for (float c : p)
            if (!std::isfinite(c))
                throw IoError(fmt::format("read mesh '{}': a vertex is not finite", path));
    return out;
}

}  // namespace brickray
