// A level-set sphere written by OpenVDB's own tools (createLevelSetSphere), for the CLI tests:
// kept in its own translation unit because OpenVDB's headers cost ~15 s to compile.
#include <openvdb/openvdb.h>
#include <openvdb/tools/LevelSetSphere.h>

#include <string>

namespace brickray {

void writeLevelSetSphere(const std::string& path, float radiusMm, float voxelMm) {
    openvdb::initialize();
    auto grid = openvdb::tools::createLevelSetSphere<openvdb::FloatGrid>(
        radiusMm, openvdb::Vec3f(0, 0, 0), voxelMm, 3.0f);
    grid->setName("sphere");
    openvdb::io::File(path).write({grid});
}

}  // namespace brickray
