#pragma once
/// Per-format openers behind openSource(); each throws FormatError/IoError naming the path.
#include <memory>
#include <string>

#include "volume_source.h"

namespace brickray {

std::unique_ptr<VolumeSource> openNifti(const std::string& path, const SourceOptions& opts);
std::unique_ptr<VolumeSource> openNrrd(const std::string& path, const SourceOptions& opts);
std::unique_ptr<VolumeSource> openRaw(const std::string& path, const SourceOptions& opts);
/// A folder of single-page TIFFs (sorted by name; one page = one z plane) or one multi-page TIFF.
std::unique_ptr<VolumeSource> openTiff(const std::string& path, const SourceOptions& opts);
/// An OpenVDB float grid: the active bounding box becomes the volume; sparse in, sparse out.
std::unique_ptr<VolumeSource> openVdb(const std::string& path, const SourceOptions& opts);
/// OME-Zarr v0.4 (multiscales group; the finest level) or a plain Zarr v2 array folder.
std::unique_ptr<VolumeSource> openZarr(const std::string& path, const SourceOptions& opts);
bool isZarr(const std::string& path);
/// "synthetic:NAME[?key=value&...]": see synthetic_source.h.
std::unique_ptr<VolumeSource> openSynthetic(const std::string& spec, const SourceOptions& opts);

}  // namespace brickray
