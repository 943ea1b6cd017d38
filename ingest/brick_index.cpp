#include "brick_index.h"

#include <openvdb/openvdb.h>

#include "core/morton.h"

namespace brickray {

struct BrickIndex::Impl {
    openvdb::Int32Tree tree{-1};
};

BrickIndex::BrickIndex() : mImpl(std::make_unique<Impl>()) {}
BrickIndex::~BrickIndex() = default;
BrickIndex::BrickIndex(BrickIndex&&) noexcept = default;
BrickIndex& BrickIndex::operator=(BrickIndex&&) noexcept = default;

void BrickIndex::build(const std::vector<BrickRecord>& records) {
    mImpl->tree.clear();
    openvdb::tree::ValueAccessor<openvdb::Int32Tree> acc(mImpl->tree);
    for (size_t n = 0; n < records.size(); ++n) {
        Vec3i c = mortonDecode(records[n].morton);
        acc.setValue(openvdb::Coord(int(c[0]), int(c[1]), int(c[2])), int32_t(n));
    }
}

int64_t BrickIndex::find(const Vec3i& b) const {
    return mImpl->tree.getValue(openvdb::Coord(int(b[0]), int(b[1]), int(b[2])));
}

uint64_t BrickIndex::memoryBytes() const { return uint64_t(mImpl->tree.memUsage()); }

}  // namespace brickray
