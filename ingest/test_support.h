#pragma once
/// Helpers shared by the unit tests of every layer (header-only; include from tests only).
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <functional>
#include <string>

#include "ingest/pyramid_builder.h"
#include "ingest/volume_source.h"

namespace brickray::testing_support {

/// This process's folder in the test temporary directory, created on first use and removed
/// with everything in it when the process exits normally (a crash leaves it, to look at).
inline const std::string& processTempDir() {
    struct Dir {
        std::string path = testing::TempDir() + "/brickray-test-" + std::to_string(::getpid());
        Dir() { std::filesystem::create_directories(path); }
        ~Dir() {
            std::error_code ec;
            if (::getpid() == owner) std::filesystem::remove_all(path, ec);  // not in a fork
        }
        pid_t owner = ::getpid();
    };
    static Dir dir;
    return dir.path;
}

/// A path in this process's temporary folder (processTempDir).
inline std::string tempPath(const std::string& name) { return processTempDir() + "/" + name; }

/// A volume given by a function of the level-0 voxel index (x, y, z).
class FunctionSource : public VolumeSource {
  public:
    FunctionSource(Vec3i dims, DType t, std::function<double(int64_t, int64_t, int64_t)> f,
                   const std::string& name = "function", Mat4 affine = Mat4())
        : mF(std::move(f)) {
        mInfo.dims = dims;
        mInfo.dtype = t;
        mInfo.affine = affine;
        mInfo.sourcePath = mInfo.sourceFormat = name;
    }
    const VolumeInfo& info() const override { return mInfo; }
    bool backgroundKnown() const override { return true; }  // tests set what they expect
    void read(const Box3& box, void* dst) override {
        dispatchDType(mInfo.dtype, [&](auto tag) {
            using T = decltype(tag);
            T* o = static_cast<T*>(dst);
            for (int64_t z = box.lo[2]; z < box.hi[2]; ++z)
                for (int64_t y = box.lo[1]; y < box.hi[1]; ++y)
                    for (int64_t x = box.lo[0]; x < box.hi[0]; ++x) *o++ = T(mF(x, y, z));
        });
    }

  private:
    VolumeInfo mInfo;
    std::function<double(int64_t, int64_t, int64_t)> mF;
};

/// Builds a store of src with brick edge B at tempPath(name) (quiet) and returns the path.
inline std::string buildTestStore(VolumeSource& src, const std::string& name, int B,
                                  int threads = 0) {
    const std::string path = tempPath(name);
    BuildOptions o;
    o.brickEdge = B;
    o.progress = false;
    o.threads = threads;
    buildStore(src, path, o);
    return path;
}

}  // namespace brickray::testing_support
