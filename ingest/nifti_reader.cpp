// NIfTI-1 (.nii, .nii.gz, .hdr/.img) input through niftilib. The header is parsed by niftilib;
// voxels are read by RasterSource (pread for plain files, one streaming gzip pass otherwise).
#include <fcntl.h>
#include <nifti/nifti1_io.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <cstring>
#include <memory>

#include "raster_source.h"
#include "readers.h"

namespace brickray {

namespace {
/// niftilib reports errors by printing to stderr even at debug level 0; while it parses a
/// header, stderr is pointed at /dev/null so the tool's own one-line error is all users see.
class SilenceStderr {
  public:
    SilenceStderr() {
        std::fflush(stderr);
        mSaved = ::dup(2);
        int devnull = ::open("/dev/null", O_WRONLY | O_CLOEXEC);
        if (devnull >= 0) {
            ::dup2(devnull, 2);
            ::close(devnull);
        }
    }
    ~SilenceStderr() {
        std::fflush(stderr);
        if (mSaved >= 0) {
            ::dup2(mSaved, 2);
            ::close(mSaved);
        }
    }

  private:
    int mSaved = -1;
};

/// Checks the magic of the NIfTI-1 header of path (gzip or not): "n+1" for a single file,
/// "ni1" for a .hdr of a .hdr/.img pair; a .hdr without magic is ANALYZE 7.5 (returns false:
/// no orientation). niftilib reads a wrong magic as ANALYZE and silently drops the sform and
/// qform, so a .nii without "n+1" is refused (nibabel refuses it too).
bool checkNiftiMagic(const std::string& path) {
    znzFile f = znzopen(path.c_str(), "rb", endsWith(path, ".gz") ? 1 : 0);
    if (znz_isnull(f)) throw IoError(fmt::format("open '{}': cannot read the header", path));
    char hdr[348] = {};
    const size_t n = znzread(hdr, 1, sizeof hdr, f);
    znzclose(f);
    if (n != sizeof hdr)
        throw FormatError(
            fmt::format("'{}': {} bytes, shorter than a NIfTI-1 header (348)", path, n));
    const std::string magic(hdr + 344, strnlen(hdr + 344, 4));
    const bool pair = endsWith(path, ".hdr") || endsWith(path, ".hdr.gz");
    if (magic == (pair ? "ni1" : "n+1")) return true;
    if (pair && magic.empty()) return false;
    std::string shown;
    for (int i = 344; i < 348; ++i)
        shown += std::isprint(static_cast<unsigned char>(hdr[i]))
                     ? std::string(1, hdr[i])
                     : fmt::format("\\x{:02x}", static_cast<unsigned char>(hdr[i]));
    throw FormatError(fmt::format(
        "'{}': bad NIfTI-1 magic \"{}\" at byte 344 (expected \"{}\"): not a NIfTI-1 file, or a "
        "damaged one",
        path, shown, pair ? "ni1" : "n+1"));
}

}  // namespace

std::unique_ptr<VolumeSource> openNifti(const std::string& path, const SourceOptions& opts) {
    if (!fileExists(path)) throw IoError(fmt::format("open '{}': No such file or directory", path));
    const bool nifti = checkNiftiMagic(path);
    nifti_set_debug_level(0);
    std::unique_ptr<nifti_image, void (*)(nifti_image*)> nim(nullptr, nifti_image_free);
    {
        SilenceStderr quiet;
        nim.reset(nifti_image_read(path.c_str(), 0));
    }
    if (!nim) throw FormatError(fmt::format("'{}': not a readable NIfTI-1 header", path));
    FileElem elem;
    int samples = 1;  // RGB24 and RGBA32 voxels: 3 or 4 interleaved uint8 channels
    switch (nim->datatype) {
        case DT_UINT8:
            elem = FileElem::U8;
            break;
        case DT_RGB24:
            elem = FileElem::U8;
            samples = 3;
            break;
        case DT_RGBA32:
            elem = FileElem::U8;
            samples = 4;
            break;
        case DT_INT8:
            elem = FileElem::I8;
            break;
        case DT_UINT16:
            elem = FileElem::U16;
            break;
        case DT_INT16:
            elem = FileElem::I16;
            break;
        case DT_UINT32:
            elem = FileElem::U32;
            break;
        case DT_INT32:
            elem = FileElem::I32;
            break;
        case DT_FLOAT32:
            elem = FileElem::F32;
            break;
        case DT_FLOAT64:
            elem = FileElem::F64;
            break;
        default:
            throw FormatError(fmt::format(
                "'{}': unsupported NIfTI datatype {} ({}); supported: uint8, int8, uint16, "
                "int16, uint32, int32, float32, float64, RGB24, RGBA32",
                path, nim->datatype, nifti_datatype_string(nim->datatype)));
    }
    if (nim->ndim < 1 || nim->dim[1] <= 0 || nim->dim[2] <= 0 || nim->dim[3] <= 0)
        throw FormatError(fmt::format("'{}': NIfTI dims {}x{}x{} must all be positive", path,
                                      nim->dim[1], nim->dim[2], nim->dim[3]));
    VolumeInfo info;
    info.dims = {nim->nx, nim->ny, nim->ndim >= 3 ? nim->nz : 1};
    if (nim->ndim < 3) info.dims[2] = 1;
    if (nim->ndim < 2) info.dims[1] = 1;
    info.sourcePath = path;
    info.sourceFormat = "nifti";
    info.sourceFile = nim->iname ? nim->iname : path;
    // Dimension 4 is time, 5 the components (channels) of a voxel; 6 and 7 must be 1.
    const int64_t nt = nim->ndim >= 4 ? std::max<int64_t>(1, nim->dim[4]) : 1;
    const int64_t components = nim->ndim >= 5 ? std::max<int64_t>(1, nim->dim[5]) : 1;
    if (samples > 1 && components > 1)
        throw FormatError(fmt::format(
            "'{}': {} voxels with {} components (dimension 5): only one of the two is read", path,
            nifti_datatype_string(nim->datatype), components));
    const int64_t nu = samples > 1 ? samples : components;
    for (int d = 6; d <= nim->ndim && d <= 7; ++d)
        if (nim->dim[d] > 1)
            throw FormatError(fmt::format(
                "'{}': NIfTI dimension {} has {} entries; only time (4) and components (5) are "
                "read",
                path, d, nim->dim[d]));
    auto pickIn = [&](int64_t index, int64_t count, const char* what, const char* field) {
        if (index < 0 || index >= count)
            throw SettingError(field, fmt::format(" {}: '{}' has {} {}{} (0..{})", index, path,
                                                  count, what, count == 1 ? "" : "s", count - 1));
        return index;
    };
    info.timePoint = pickIn(opts.timeIndex, nt, "time point", "timeIndex");
    info.channel =
        pickIn(opts.channelIndex, nu, samples > 1 ? "channel" : "component", "channelIndex");
    info.timePoints = nt;
    info.channels = nu;
    if (nt > 1) info.notes.push_back(fmt::format("time point {} of {}", info.timePoint, nt));
    if (samples > 1) {
        static const char* kNames[] = {"red", "green", "blue", "alpha"};
        info.channelName = kNames[info.channel];
        info.notes.push_back(fmt::format("{} channel of {} voxels", info.channelName,
                                         nifti_datatype_string(nim->datatype)));
    } else if (nu > 1) {
        info.notes.push_back(fmt::format("component {} of {}", info.channel, nu));
    }
    // Affine: sform when set, else qform, else pixdim scaling (NIfTI method 1).
    const mat44* m = nullptr;
    if (nim->sform_code > 0)
        m = &nim->sto_xyz;
    else if (nim->qform_code > 0)
        m = &nim->qto_xyz;
    if (m) {
        for (int r = 0; r < 4; ++r)
            for (int c = 0; c < 4; ++c) info.affine(r, c) = m->m[r][c];
    } else {
        info.affine = Mat4::scale(nim->dx > 0 ? nim->dx : 1, nim->dy > 0 ? nim->dy : 1,
                                  nim->dz > 0 ? nim->dz : 1);
        info.notes.push_back(nifti ? "NIfTI has neither sform nor qform; affine from pixdim"
                                   : "ANALYZE 7.5 header (no NIfTI magic): no orientation, "
                                     "affine from pixdim");
    }
    // scl_slope/scl_inter are kept as metadata: stored voxels stay the raw file values.
    if (nim->scl_slope != 0 && std::isfinite(nim->scl_slope) && std::isfinite(nim->scl_inter) &&
        !(nim->scl_slope == 1 && nim->scl_inter == 0)) {
        info.valueScale = nim->scl_slope;
        info.valueOffset = nim->scl_inter;
    }
    bool swap = nim->byteorder != nifti_short_order();
    bool gz = endsWith(info.sourceFile, ".gz");
    // The chosen volume: NIfTI orders x, y, z, t, then components.
    const uint64_t volumeBytes = uint64_t(info.dims[0]) * uint64_t(info.dims[1]) *
                                 uint64_t(info.dims[2]) * uint64_t(nim->nbyper);
    const int64_t planar = samples > 1 ? 0 : info.channel;  // RGB samples are interleaved
    const uint64_t voxOffset =
        uint64_t(nim->iname_offset) + uint64_t(info.timePoint + nt * planar) * volumeBytes;
    const int sample = samples > 1 ? int(info.channel) : 0;
    if (gz)
        return openRasterFile(info, elem, swap, info.sourceFile, 0, true, opts, voxOffset, samples,
                              sample);
    return openRasterFile(info, elem, swap, info.sourceFile, voxOffset, false, opts, 0, samples,
                          sample);
}

}  // namespace brickray
