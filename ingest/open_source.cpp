// Input dispatch by name, and the raw reader (which needs nothing but the user's flags).
#include <filesystem>

#include "dicom_reader.h"
#include "raster_source.h"
#include "readers.h"

namespace brickray {

namespace {

std::string lower(std::string s) {
    for (auto& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

}  // namespace

std::unique_ptr<VolumeSource> openRaw(const std::string& path, const SourceOptions& opts) {
    if (opts.rawDims[0] == 0 || opts.rawDType.empty())
        throw UsageError(fmt::format("'{}': raw input needs its dimensions and data type", path),
                         {"rawDims", "rawDType"}, "give them");
    FileElem elem;
    std::string t = lower(opts.rawDType);
    if (t == "uint8")
        elem = FileElem::U8;
    else if (t == "int8")
        elem = FileElem::I8;
    else if (t == "uint16")
        elem = FileElem::U16;
    else if (t == "int16")
        elem = FileElem::I16;
    else if (t == "uint32")
        elem = FileElem::U32;
    else if (t == "int32")
        elem = FileElem::I32;
    else if (t == "float32" || t == "float")
        elem = FileElem::F32;
    else if (t == "float64" || t == "double")
        elem = FileElem::F64;
    else
        throw UsageError(
            fmt::format("'{}': unsupported raw dtype '{}' (uint8, int8, uint16, "
                        "int16, uint32, int32, float32, float64)",
                        path, opts.rawDType));
    VolumeInfo info;
    info.dims = opts.rawDims;
    Vec3d sp = opts.spacing;
    for (auto& s : sp)
        if (!(s > 0)) s = 1;
    info.affine = Mat4::scale(sp[0], sp[1], sp[2]);
    info.sourcePath = path;
    info.sourceFormat = "raw";
    info.sourceFile = path;
    bool swap = opts.bigEndian && fileElemBytes(elem) > 1;
    bool gz = endsWith(lower(path), ".gz");
    return openRasterFile(info, elem, swap, path, opts.rawOffset, gz, opts);
}

std::unique_ptr<VolumeSource> openSource(const std::string& path, const SourceOptions& opts) {
    if (path.rfind("synthetic:", 0) == 0) return openSynthetic(path, opts);
    std::error_code ec;
    if (std::filesystem::is_directory(path, ec)) {
        if (isZarr(path)) return openZarr(path, opts);
        if (looksLikeDicomFolder(path))
            return openDicom(path, opts, {opts.dicomSeries, opts.allowUneven});
        return openTiff(path, opts);
    }
    std::string l = lower(path);
    if (opts.rawDims[0] != 0) return openRaw(path, opts);
    if (endsWith(l, ".nii") || endsWith(l, ".nii.gz") || endsWith(l, ".hdr") ||
        endsWith(l, ".img") || endsWith(l, ".img.gz"))
        return openNifti(path, opts);
    if (endsWith(l, ".nrrd") || endsWith(l, ".nhdr")) return openNrrd(path, opts);
    if (endsWith(l, ".tif") || endsWith(l, ".tiff")) return openTiff(path, opts);
    if (endsWith(l, ".vdb")) return openVdb(path, opts);
    if (endsWith(l, ".raw") || endsWith(l, ".raw.gz") || endsWith(l, ".bin"))
        return openRaw(path, opts);
    if (!fileExists(path)) throw IoError(fmt::format("open '{}': No such file or directory", path));
    throw UsageError(fmt::format("'{}': unknown input format (expected .nii[.gz], .nrrd, .nhdr, "
                                 ".raw, .tif[f] or a folder of them, .vdb, or synthetic:NAME)",
                                 path),
                     {"rawDims", "rawDType"}, "describe a .raw");
}

}  // namespace brickray
