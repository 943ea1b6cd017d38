#pragma once
/// The input side of ingest: a volume that can be read box by box, whatever its file format.
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "file_io.h"
#include "types.h"

namespace brickray {

/// What a source knows about its volume (all in level-0 voxel space).
struct VolumeInfo {
    Vec3i dims{0, 0, 0};
    DType dtype = DType::UInt8;
    Mat4 affine;            ///< voxel index -> world (mm, RAS+)
    double background = 0;  ///< value of voxels that are "empty"
    double valueScale = 1;  ///< data units = stored * valueScale + valueOffset
    double valueOffset = 0;
    std::string sourcePath;          ///< as given by the user
    std::string sourceFormat;        ///< "nifti", "nrrd", "raw", "tiff", "vdb", "synthetic"
    std::string sourceFile;          ///< file to checksum ("" when there is none, e.g. synthetic)
    std::vector<std::string> notes;  ///< conversions applied, reported in the summary
    std::string gridClass;           ///< "level_set" for signed distances (StoreMeta::gridClass)
    /// Multi-channel and time-series inputs (OME-Zarr c and t axes, NIfTI dims 5 and 4): the
    /// channel and time point this source reads, and how many the input holds.
    int64_t channel = 0, channels = 1, timePoint = 0, timePoints = 1;
    std::string channelName;  ///< red, green, blue, alpha for RGB(A) inputs
};

/// Voxels of a volume in level-0 voxel space. read() may be called from several threads at
/// once only if threadSafe() says so; the builder serialises otherwise.
class VolumeSource {
  public:
    virtual ~VolumeSource() = default;
    virtual const VolumeInfo& info() const = 0;
    /// Reads the voxels of box (inside the volume) into dst, x fastest, then y, then z, in
    /// info().dtype. Throws FormatError/IoError naming the file on truncation or corruption.
    virtual void read(const Box3& box, void* dst) = 0;
    /// Cheap hint: true only if every voxel in box is certainly the background value.
    virtual bool isBackground(const Box3& box) const { return false; }
    virtual bool threadSafe() const { return false; }
    /// True when the format itself defines the background (an OpenVDB grid's background, a
    /// procedural volume's zero); otherwise ingest chooses it from the data (edgeBackground).
    virtual bool backgroundKnown() const { return false; }
};

/// The value most of the voxels on the volume's 12 edges hold, when at least minFraction of
/// them (NaN left out) hold it: the air of a CT (-1024) or the zero around an MRI. Reads
/// 4 * (X + Y + Z) voxels; nullopt when no value dominates.
std::optional<double> edgeBackground(VolumeSource& src, double minFraction = 0.5);

/// A source seen with another background value: its emptiness hint is dropped (the source's
/// own hint refers to its own background), everything else is the source's.
class BackgroundOverride : public VolumeSource {
  public:
    BackgroundOverride(VolumeSource& src, double background);
    const VolumeInfo& info() const override { return mInfo; }
    void read(const Box3& box, void* dst) override { mSrc.read(box, dst); }
    bool threadSafe() const override { return mSrc.threadSafe(); }

  private:
    VolumeSource& mSrc;
    VolumeInfo mInfo;
};

/// Options that select and interpret an input.
struct SourceOptions {
    // raw input (and spacing override for TIFF)
    Vec3i rawDims{0, 0, 0};
    std::string rawDType;    ///< required for raw
    Vec3d spacing{0, 0, 0};  ///< mm; 0 = from the file or 1
    bool bigEndian = false;
    uint64_t rawOffset = 0;    ///< bytes to skip at the start of a raw file
    std::string vdbGrid;       ///< grid name for .vdb ("" = first float grid)
    int64_t channelIndex = 0;  ///< OME-Zarr, NIfTI (dim 5): channel to ingest
    int64_t timeIndex = 0;     ///< OME-Zarr, NIfTI (dim 4): time point to ingest
    std::string dicomSeries;   ///< DICOM: SeriesInstanceUID when a folder holds several
    bool allowUneven = false;  ///< DICOM: accept uneven slice spacing (mean spacing is used)
    uint64_t memoryBudgetBytes = uint64_t(2) << 30;
    std::string tempDir = ".";  ///< for spilling decompressed streams
};

/// Opens a source by path: "synthetic:..." specs, NIfTI (.nii, .nii.gz), NRRD (.nrrd, .nhdr),
/// raw (.raw or any file with SourceOptions::rawDims set), TIFF stack (folder of .tif/.tiff or
/// multi-page .tif), OpenVDB (.vdb). Throws FormatError/IoError/UsageError naming the path.
std::unique_ptr<VolumeSource> openSource(const std::string& path, const SourceOptions& opts);

/// Largest accepted extent per axis (brick coordinates must fit the 21-bit Morton code).
constexpr int64_t kMaxDim = int64_t(1) << 22;
/// Checks dims are positive and within kMaxDim; throws FormatError naming the file.
void validateDims(const Vec3i& dims, const std::string& path);

/// The label list (MRIcron .txt: "id name" lines) beside a volume file, or "": for `X.nii.gz`
/// the first of `X.nii.txt` and `X.txt` that exists. A volume with one holds label ids.
std::string labelListBeside(const std::string& volumePath);

/// Random access over a byte stream that can only be read front to back (gzip). Keeps the
/// decoded bytes in memory when they fit in budgetBytes, else spills them to a temporary file
/// that is removed on destruction. The stream is decoded fully at construction.
class SpilledStream {
  public:
    using ReadFn = std::function<size_t(void* dst, size_t n)>;  ///< returns bytes read, 0 at end
    SpilledStream(uint64_t expectedBytes, uint64_t budgetBytes, const std::string& tempDir,
                  const std::string& sourcePath, const ReadFn& read);
    ~SpilledStream();
    void readAt(void* dst, size_t n, uint64_t offset) const;

  private:
    std::vector<char> mMemory;
    File mFile;
    std::string mTempPath;
};

/// Copies a box of a raster of elemBytes-wide elements with the given row/plane layout
/// (rows of dims[0] elements, planes of dims[1] rows) from a byte-addressable reader.
/// read(offset, n, dst) must deliver n bytes at offset of the raster.
void readBoxFromRaster(const Vec3i& dims, size_t elemBytes, const Box3& box, void* dst,
                       const std::function<void(uint64_t, size_t, void*)>& read);

/// Reverses the byte order of count elements of elemBytes each, in place.
void byteSwapInPlace(void* data, size_t count, size_t elemBytes);

}  // namespace brickray
