#include "volume_writer.h"

#include <nifti/nifti1_io.h>
#include <unistd.h>
#include <zstd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <vector>

#include "file_io.h"

namespace brickray {

namespace {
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

namespace {
/// OME-Zarr v0.4 group with one level ("0"), axes z, y, x in millimetres, zstd chunks of 64^3,
/// written under a temporary name and renamed.
void writeZarr(const std::string& path, const Vec3i& dims, DType dtype, const Mat4& affine,
               const std::function<void(int64_t, int64_t, void*)>& readSlab) {
    namespace fs = std::filesystem;
    const int64_t C = 64;
    const size_t eb = dtypeBytes(dtype);
    std::string tmp = path + ".partial-" + std::to_string(::getpid());
    std::error_code ec;
    fs::remove_all(tmp, ec);
    if (!fs::create_directories(tmp + "/0", ec))
        throw IoError(fmt::format("create '{}': {}", tmp, ec.message()));
    auto writeText = [&](const std::string& p, const std::string& text) {
        File f = File::create(p);
        f.writeAt(text.data(), text.size(), 0);
    };
    const char* zdt = dtype == DType::UInt8    ? "|u1"
                      : dtype == DType::UInt16 ? "<u2"
                      : dtype == DType::Int16  ? "<i2"
                                               : "<f4";
    auto sp = [&](int c) { return std::hypot(affine(0, c), affine(1, c), affine(2, c)); };
    nlohmann::json za = {{"zarr_format", 2},
                         {"shape", {dims[2], dims[1], dims[0]}},
                         {"chunks", {C, C, C}},
                         {"dtype", zdt},
                         {"compressor", {{"id", "zstd"}, {"level", 3}}},
                         {"fill_value", 0},
                         {"order", "C"},
                         {"filters", nullptr},
                         {"dimension_separator", "/"}};
    nlohmann::json attrs = {
        {"multiscales",
         {{{"version", "0.4"},
           {"axes",
            {{{"name", "z"}, {"type", "space"}, {"unit", "millimeter"}},
             {{"name", "y"}, {"type", "space"}, {"unit", "millimeter"}},
             {{"name", "x"}, {"type", "space"}, {"unit", "millimeter"}}}},
           {"datasets",
            {{{"path", "0"},
              {"coordinateTransformations",
               {{{"type", "scale"}, {"scale", {sp(2), sp(1), sp(0)}}},
                {{"type", "translation"},
                 {"translation", {affine(2, 3), affine(1, 3), affine(0, 3)}}}}}}}}}}}};
    writeText(tmp + "/.zgroup", R"({"zarr_format": 2})");
    writeText(tmp + "/.zattrs", attrs.dump(1));
    writeText(tmp + "/0/.zarray", za.dump(1));
    const uint64_t plane = uint64_t(dims[0]) * dims[1] * eb;
    std::vector<char> slab, chunk(size_t(C * C * C) * eb), comp;
    for (int64_t z0 = 0; z0 < dims[2]; z0 += C) {
        int64_t nz = std::min(C, dims[2] - z0);
        slab.resize(size_t(nz) * plane);
        readSlab(z0, nz, slab.data());
        for (int64_t y0 = 0; y0 < dims[1]; y0 += C)
            for (int64_t x0 = 0; x0 < dims[0]; x0 += C) {
                std::fill(chunk.begin(), chunk.end(), 0);
                bool any = false;
                for (int64_t z = 0; z < nz; ++z)
                    for (int64_t y = y0; y < std::min(y0 + C, dims[1]); ++y) {
                        const char* src = slab.data() +
                                          (size_t(z) * dims[1] + size_t(y)) * dims[0] * eb +
                                          size_t(x0) * eb;
                        size_t n = size_t(std::min(C, dims[0] - x0)) * eb;
                        char* d = chunk.data() + ((size_t(z) * C + size_t(y - y0)) * C) * eb;
                        std::memcpy(d, src, n);
                        for (size_t i = 0; i < n && !any; ++i) any = src[i] != 0;
                    }
                if (!any) continue;  // absent chunks read as fill_value (0)
                comp.resize(ZSTD_compressBound(chunk.size()));
                comp.resize(ZSTD_compress(comp.data(), comp.size(), chunk.data(), chunk.size(), 3));
                std::string dir = fmt::format("{}/0/{}/{}", tmp, z0 / C, y0 / C);
                fs::create_directories(dir, ec);
                File f = File::create(fmt::format("{}/{}", dir, x0 / C));
                f.writeAt(comp.data(), comp.size(), 0);
            }
    }
    fs::remove_all(path, ec);
    fs::rename(tmp, path, ec);
    if (ec) {
        fs::remove_all(tmp);
        throw IoError(fmt::format("rename '{}' to '{}': {}", tmp, path, ec.message()));
    }
}
}  // namespace

void writeVolume(const std::string& path, const Vec3i& dims, DType dtype, const Mat4& affine,
                 double valueScale, double valueOffset,
                 const std::function<void(int64_t, int64_t, void*)>& readSlab,
                 uint64_t slabBudgetBytes) {
    if (!endsWith(path, ".raw") && !endsWith(path, ".nii") && !endsWith(path, ".nii.gz") &&
        !endsWith(path, ".zarr"))
        throw UsageError(fmt::format(
            "'{}': cannot write this format; the output must end in .raw, .nii, .nii.gz or .zarr",
            path));
    if (endsWith(path, ".zarr")) return writeZarr(path, dims, dtype, affine, readSlab);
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
