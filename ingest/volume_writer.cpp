#include "volume_writer.h"

#include <nifti/nifti1_io.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <vector>

#include "file_io.h"

namespace brickray {

namespace {
bool endsWith(const std::string& s, const std::string& suf) {
    return s.size() >= suf.size() && s.compare(s.size() - suf.size(), suf.size(), suf) == 0;
}
int niftiType(DType t) {
    switch (t) {
        case DType::UInt8:
            return DT_UINT8;
        case DType::UInt16:
            return DT_UINT16;
        case DType::Int16:
            return DT_INT16;
        case DType::Float32:
            return DT_FLOAT32;
    }
    return DT_UNKNOWN;
}
}  // namespace

void writeVolume(const std::string& path, const Vec3i& dims, DType dtype, const Mat4& affine,
                 double valueScale, double valueOffset,
                 const std::function<void(int64_t, int64_t, void*)>& readSlab,
                 uint64_t slabBudgetBytes) {
    const size_t eb = dtypeBytes(dtype);
    const uint64_t planeBytes = uint64_t(dims[0]) * dims[1] * eb;
    const int64_t slab =
        std::max<int64_t>(1, int64_t(slabBudgetBytes / std::max<uint64_t>(planeBytes, 1)));
    std::vector<char> buf(size_t(std::min(slab, dims[2])) * planeBytes);
    const bool nii = endsWith(path, ".nii") || endsWith(path, ".nii.gz");
    if (!nii) {
        AtomicOutputFile out(path);
        uint64_t off = 0;
        for (int64_t z = 0; z < dims[2]; z += slab) {
            int64_t nz = std::min(slab, dims[2] - z);
            readSlab(z, nz, buf.data());
            out.file().writeAt(buf.data(), size_t(nz) * planeBytes, off);
            off += uint64_t(nz) * planeBytes;
        }
        out.commit();
        return;
    }
    // NIfTI: header from niftilib, then the voxels streamed through znzlib.
    int d[8] = {3, int(dims[0]), int(dims[1]), int(dims[2]), 1, 1, 1, 1};
    nifti_image* nim = nifti_make_new_nim(d, niftiType(dtype), 0);
    if (!nim) throw IoError(fmt::format("create NIfTI header for '{}' failed", path));
    for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) nim->sto_xyz.m[r][c] = float(affine(r, c));
    nim->sform_code = NIFTI_XFORM_SCANNER_ANAT;
    nim->qform_code = 0;
    nim->dx = float(std::hypot(affine(0, 0), affine(1, 0), affine(2, 0)));
    nim->dy = float(std::hypot(affine(0, 1), affine(1, 1), affine(2, 1)));
    nim->dz = float(std::hypot(affine(0, 2), affine(1, 2), affine(2, 2)));
    nim->pixdim[1] = nim->dx;
    nim->pixdim[2] = nim->dy;
    nim->pixdim[3] = nim->dz;
    if (!(valueScale == 1 && valueOffset == 0)) {
        nim->scl_slope = float(valueScale);
        nim->scl_inter = float(valueOffset);
    }
    nifti_1_header hdr = nifti_convert_nim2nhdr(nim);
    nifti_image_free(nim);
    hdr.vox_offset = 352;
    std::memcpy(hdr.magic, "n+1\0", 4);
    std::string tmp = path + ".partial-" + std::to_string(::getpid());
    const bool gz = endsWith(path, ".gz");
    znzFile zf = znzopen(tmp.c_str(), gz ? "wb6" : "wb", gz ? 1 : 0);
    if (znz_isnull(zf)) throwErrno("create", tmp, errno);
    auto fail = [&](const char* what) {
        znzclose(zf);
        removeQuietly(tmp);
        throw IoError(
            fmt::format("write {} of '{}' failed (disk full or not writable)", what, path));
    };
    char ext[4] = {0, 0, 0, 0};
    if (znzwrite(&hdr, 1, sizeof hdr, zf) != sizeof hdr || znzwrite(ext, 1, 4, zf) != 4)
        fail("header");
    try {
        for (int64_t z = 0; z < dims[2]; z += slab) {
            int64_t nz = std::min(slab, dims[2] - z);
            readSlab(z, nz, buf.data());
            size_t n = size_t(nz) * planeBytes;
            if (znzwrite(buf.data(), 1, n, zf) != n) fail("voxels");
        }
    } catch (const IoError&) {
        throw;
    } catch (...) {
        znzclose(zf);
        removeQuietly(tmp);
        throw;
    }
    if (znzclose(zf) != 0) {
        removeQuietly(tmp);
        throw IoError(fmt::format("write '{}' failed at close (disk full?)", path));
    }
    if (::rename(tmp.c_str(), path.c_str()) != 0) {
        int err = errno;
        removeQuietly(tmp);
        throwErrno("rename to", path, err);
    }
}

}  // namespace brickray
