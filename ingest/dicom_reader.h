#pragma once
/// DICOM series input (GDCM): a folder (or list of files) grouped by SeriesInstanceUID, slices
/// sorted by ImagePositionPatient along the slice normal, the affine from
/// ImageOrientationPatient, PixelSpacing and the measured slice spacing (LPS flipped to RAS),
/// RescaleSlope/Intercept applied (CT becomes int16 Hounsfield units when exact), any transfer
/// syntax GDCM decodes, and single multi-frame files.
#include <string>
#include <vector>

#include "volume_source.h"

namespace brickray {

struct DicomSeriesInfo {
    std::string uid, description, modality;
    std::vector<std::string> files;
    uint32_t rows = 0, columns = 0, frames = 0;
};

/// Series found in a folder (not recursive), largest first. Throws IoError/FormatError.
std::vector<DicomSeriesInfo> listDicomSeries(const std::string& dir);
/// True if the folder holds at least one DICOM file (checks the "DICM" preamble).
bool looksLikeDicomFolder(const std::string& dir);

struct DicomOptions {
    std::string seriesUid;     ///< required when the folder holds several series
    bool allowUneven = false;  ///< accept uneven slice spacing (uses the mean; noted)
};

std::unique_ptr<VolumeSource> openDicom(const std::string& dir, const SourceOptions& opts,
                                        const DicomOptions& dopts);

}  // namespace brickray
