#pragma once
/// A volume stored as one dense raster (x fastest) in some element type and byte order,
/// behind a byte-addressable backing (a file read with pread, or a decompressed stream).
/// NIfTI, NRRD and raw inputs are all this, differing only in how the header is parsed.
#include <functional>
#include <memory>

#include "volume_source.h"

namespace brickray {

/// Element types found in files; converted to a stored DType on read.
enum class FileElem { U8, I8, U16, I16, U32, I32, F32, F64 };
size_t fileElemBytes(FileElem e);
const char* fileElemName(FileElem e);
/// Calls f with a value of the C++ type of a file element type.
template <typename F>
decltype(auto) dispatchFileElem(FileElem e, F&& f) {
    switch (e) {
        case FileElem::U8:
            return f(uint8_t{});
        case FileElem::I8:
            return f(int8_t{});
        case FileElem::U16:
            return f(uint16_t{});
        case FileElem::I16:
            return f(int16_t{});
        case FileElem::U32:
            return f(uint32_t{});
        case FileElem::I32:
            return f(int32_t{});
        case FileElem::F32:
            return f(float{});
        case FileElem::F64:
            return f(double{});
    }
    throw std::logic_error("bad file element type");
}

/// The stored type for a file type: u8,u16,i16,f32 as is; i8 -> int16 (exact);
/// u32, i32, f64 -> float32 (lossy beyond 2^24 / float range; noted in VolumeInfo::notes).
DType storedTypeFor(FileElem e);

class RasterSource : public VolumeSource {
  public:
    /// read(offset, n, dst): n bytes at offset of the raster (offset 0 = first voxel).
    using ByteReader = std::function<void(uint64_t offset, size_t n, void* dst)>;
    RasterSource(VolumeInfo info, FileElem elem, bool swapBytes, ByteReader reader,
                 std::shared_ptr<void> keepAlive);
    const VolumeInfo& info() const override { return mInfo; }
    void read(const Box3& box, void* dst) override;
    bool threadSafe() const override { return true; }

  private:
    VolumeInfo mInfo;
    FileElem mElem;
    bool mSwap;
    ByteReader mReader;
    std::shared_ptr<void> mKeepAlive;
};

/// Opens a raster whose voxels start at byte dataOffset of path; with gz set, a gzip stream
/// starts at dataOffset and the voxels start decodedSkip bytes into the decoded stream (NIfTI's
/// vox_offset counts decoded bytes). Compressed data is decoded once into memory or a spill
/// file, within the memory budget. Checks the file holds all voxels (FormatError otherwise).
/// samples > 1: each voxel holds that many interleaved elements (NIfTI RGB24: 3 uint8) and the
/// source reads the one at index sample.
std::unique_ptr<VolumeSource> openRasterFile(VolumeInfo info, FileElem elem, bool swapBytes,
                                             const std::string& path, uint64_t dataOffset, bool gz,
                                             const SourceOptions& opts, uint64_t decodedSkip = 0,
                                             int samples = 1, int sample = 0);

}  // namespace brickray
