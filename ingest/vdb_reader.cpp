// OpenVDB float grids. The grid's active bounding box becomes the volume (level-0 voxel v is
// VDB index bboxMin + v); regions without leaves or non-background tiles report as background,
// so empty space is never scanned or stored (sparse in, sparse out).
#include <openvdb/openvdb.h>
#include <tbb/parallel_for.h>

#include <mutex>

#include "readers.h"

namespace brickray {

namespace {

/// v rounded down to a multiple of n (n > 0), also for negative v.
int64_t floorTo(int64_t v, int64_t n) { return (v >= 0 ? v : v - n + 1) / n * n; }

class VdbSource : public VolumeSource {
  public:
    VdbSource(openvdb::FloatGrid::Ptr grid, const std::string& path) : mGrid(std::move(grid)) {
        openvdb::CoordBBox bbox = mGrid->evalActiveVoxelBoundingBox();
        if (bbox.empty())
            throw FormatError(
                fmt::format("'{}': grid '{}' has no active voxels", path, mGrid->getName()));
        mMin = bbox.min();
        openvdb::Coord dim = bbox.dim();
        mInfo.dims = {dim.x(), dim.y(), dim.z()};
        validateDims(mInfo.dims, path);
        mInfo.dtype = DType::Float32;
        mInfo.background = double(mGrid->background());
        // OpenVDB maps row vectors: world = index * M. Transpose into our column form.
        openvdb::math::Mat4d m = mGrid->transform().baseMap()->getAffineMap()->getMat4();
        Mat4 a;
        for (int r = 0; r < 4; ++r)
            for (int c = 0; c < 4; ++c) a(r, c) = m(c, r);
        mInfo.affine = a * Mat4::translate(mMin.x(), mMin.y(), mMin.z());
        mInfo.sourcePath = path;
        mInfo.sourceFormat = "vdb";
        mInfo.sourceFile = path;
        if (mGrid->getGridClass() == openvdb::GRID_LEVEL_SET) {
            mInfo.notes.push_back(
                "level-set grid: values are signed distances (rendered as the zero surface)");
            mInfo.gridClass = "level_set";
        }
    }
    const VolumeInfo& info() const override { return mInfo; }
    bool threadSafe() const override { return true; }
    bool backgroundKnown() const override { return true; }

    void read(const Box3& box, void* dst) override {
        // By leaf-sized blocks: a leaf's voxels are copied, a block without a leaf takes the
        // tile value over it (the background, or e.g. a level set's inside), so a large box of
        // mostly empty space costs one lookup per 8^3 voxels, not one per voxel.
        if (box.empty()) return;
        float* out = static_cast<float*>(dst);
        const int64_t nx = box.extent(0), ny = box.extent(1);
        const int kLeaf = openvdb::FloatTree::LeafNodeType::DIM;
        const int64_t z0 = floorTo(box.lo[2] + mMin.z(), kLeaf) - mMin.z();
        const int64_t slabs = (box.hi[2] - z0 + kLeaf - 1) / kLeaf;
        tbb::parallel_for(int64_t(0), slabs, [&](int64_t s) {
            auto acc = mGrid->getConstAccessor();
            const int64_t bz = z0 + s * kLeaf;
            const int64_t zlo = std::max(bz, box.lo[2]), zhi = std::min(bz + kLeaf, box.hi[2]);
            for (int64_t by = floorTo(box.lo[1] + mMin.y(), kLeaf) - mMin.y(); by < box.hi[1];
                 by += kLeaf)
                for (int64_t bx = floorTo(box.lo[0] + mMin.x(), kLeaf) - mMin.x(); bx < box.hi[0];
                     bx += kLeaf) {
                    const int64_t ylo = std::max(by, box.lo[1]),
                                  yhi = std::min(by + kLeaf, box.hi[1]);
                    const int64_t xlo = std::max(bx, box.lo[0]),
                                  xhi = std::min(bx + kLeaf, box.hi[0]);
                    const openvdb::Coord c(int(bx + mMin.x()), int(by + mMin.y()),
                                           int(bz + mMin.z()));
                    const auto* leaf = acc.probeConstLeaf(c);
                    const float tile = leaf ? 0.0f : acc.getValue(c);
                    for (int64_t z = zlo; z < zhi; ++z)
                        for (int64_t y = ylo; y < yhi; ++y) {
                            float* o = out + ((z - box.lo[2]) * ny + (y - box.lo[1])) * nx +
                                       (xlo - box.lo[0]);
                            if (!leaf) {
                                std::fill(o, o + (xhi - xlo), tile);
                                continue;
                            }
                            for (int64_t x = xlo; x < xhi; ++x)
                                *o++ = leaf->getValue(openvdb::Coord(
                                    int(x + mMin.x()), int(y + mMin.y()), int(z + mMin.z())));
                        }
                }
        });
    }

    bool isBackground(const Box3& box) const override {
        auto acc = mGrid->getConstAccessor();
        const float bg = mGrid->background();
        const int kLeaf = openvdb::FloatTree::LeafNodeType::DIM;
        openvdb::Coord lo(int(box.lo[0] + mMin.x()), int(box.lo[1] + mMin.y()),
                          int(box.lo[2] + mMin.z()));
        openvdb::Coord hi(int(box.hi[0] + mMin.x() - 1), int(box.hi[1] + mMin.y() - 1),
                          int(box.hi[2] + mMin.z() - 1));
        for (int z = int(floorTo(lo.z(), kLeaf)); z <= hi.z(); z += kLeaf)
            for (int y = int(floorTo(lo.y(), kLeaf)); y <= hi.y(); y += kLeaf)
                for (int x = int(floorTo(lo.x(), kLeaf)); x <= hi.x(); x += kLeaf) {
                    openvdb::Coord c(x, y, z);
                    if (acc.probeConstLeaf(c)) return false;
                    if (acc.getValue(c) != bg) return false;  // a tile of another value
                }
        return true;
    }

  private:
    openvdb::FloatGrid::Ptr mGrid;
    openvdb::Coord mMin;
    VolumeInfo mInfo;
};

std::once_flag gInitOnce;

}  // namespace

std::unique_ptr<VolumeSource> openVdb(const std::string& path, const SourceOptions& opts) {
    std::call_once(gInitOnce, [] { openvdb::initialize(); });
    if (!fileExists(path)) throw IoError(fmt::format("open '{}': No such file or directory", path));
    try {
        openvdb::io::File file(path);
        file.open(false);
        openvdb::GridBase::Ptr base;
        std::string names;
        for (auto it = file.beginName(); it != file.endName(); ++it) {
            names += (names.empty() ? "" : ", ") + it.gridName();
            if (base) continue;
            if (!opts.vdbGrid.empty() && it.gridName() != opts.vdbGrid) continue;
            openvdb::GridBase::Ptr g = file.readGrid(it.gridName());
            if (g->isType<openvdb::FloatGrid>())
                base = g;
            else if (!opts.vdbGrid.empty())
                throw FormatError(
                    fmt::format("'{}': grid '{}' is of type {}, only float grids "
                                "are supported",
                                path, it.gridName(), g->type()));
        }
        file.close();
        if (!base)
            throw FormatError(
                fmt::format("'{}': no float grid{} found (grids: {})", path,
                            opts.vdbGrid.empty() ? "" : " named '" + opts.vdbGrid + "'",
                            names.empty() ? "none" : names));
        return std::make_unique<VdbSource>(openvdb::gridPtrCast<openvdb::FloatGrid>(base), path);
    } catch (const openvdb::Exception& e) {
        throw FormatError(fmt::format("'{}': OpenVDB: {}", path, e.what()));
    }
}

}  // namespace brickray
