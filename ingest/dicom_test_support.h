#pragma once
// Test support: DICOM series written with GDCM from known voxels (rawValue), one file per
// slice, shuffled file names, optional defects (a skipped slice, a tilted or resized one).
#include <gdcmImageReader.h>
#include <gdcmImageWriter.h>
#include <gdcmReader.h>
#include <gdcmUIDGenerator.h>
#include <gdcmWriter.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "core/error.h"

namespace brickray {
namespace dicom_test {

struct SeriesSpec {
    std::string uid;
    uint32_t cols = 24, rows = 20, slices = 9;
    double rowDir[3] = {0.8, 0.6, 0.0};  // oblique in-plane rotation
    double colDir[3] = {-0.6, 0.8, 0.0};
    double spacing[2] = {0.7, 0.9};  // x (between columns), y (between rows)
    double sliceGap = 2.5;
    double origin[3] = {-40, 12.5, 300};
    double slope = 1, intercept = -1024;
    bool unsignedPixels = false;  // uint16 pixel data (common for CT with intercept -1024)
    bool mr = false;              // MR Image Storage (else CT)
    bool noPhotometric = false;   // leave out PhotometricInterpretation (GDCM warns per slice)
};

inline int16_t rawValue(uint32_t x, uint32_t y, uint32_t z) {
    return int16_t((x * 37 + y * 11 + z * 101) % 3000);
}

inline void writeSlice(const std::string& path, const SeriesSpec& s, uint32_t z,
                       const double* origin, const double* rowDir, const double* colDir,
                       uint32_t cols, uint32_t rows) {
    gdcm::ImageWriter w;
    gdcm::Image& im = w.GetImage();
    im.SetNumberOfDimensions(2);
    im.SetDimension(0, cols);
    im.SetDimension(1, rows);
    im.SetPixelFormat(
        gdcm::PixelFormat(s.unsignedPixels ? gdcm::PixelFormat::UINT16 : gdcm::PixelFormat::INT16));
    im.SetPhotometricInterpretation(gdcm::PhotometricInterpretation::MONOCHROME2);
    im.SetOrigin(origin);
    double dc[6] = {rowDir[0], rowDir[1], rowDir[2], colDir[0], colDir[1], colDir[2]};
    im.SetDirectionCosines(dc);
    im.SetSpacing(0, s.spacing[0]);
    im.SetSpacing(1, s.spacing[1]);
    im.SetSlope(s.slope);
    im.SetIntercept(s.intercept);
    std::vector<int16_t> px(size_t(cols) * rows);
    for (uint32_t y = 0; y < rows; ++y)
        for (uint32_t x = 0; x < cols; ++x) px[size_t(y) * cols + x] = rawValue(x, y, z);
    gdcm::DataElement pd(gdcm::Tag(0x7fe0, 0x0010));
    pd.SetByteValue(reinterpret_cast<const char*>(px.data()), uint32_t(px.size() * 2));
    im.SetDataElement(pd);
    gdcm::DataSet& ds = w.GetFile().GetDataSet();
    auto put = [&](uint16_t g, uint16_t e, const std::string& v, gdcm::VR vr) {
        std::string val = v;
        if (val.size() % 2) val += vr == gdcm::VR::UI ? '\0' : ' ';
        gdcm::DataElement de(gdcm::Tag(g, e));
        de.SetVR(vr);
        de.SetByteValue(val.data(), uint32_t(val.size()));
        ds.Replace(de);
    };
    // CT or MR Image Storage.
    put(0x0008, 0x0016, s.mr ? "1.2.840.10008.5.1.4.1.1.4" : "1.2.840.10008.5.1.4.1.1.2",
        gdcm::VR::UI);
    put(0x0020, 0x000e, s.uid, gdcm::VR::UI);
    put(0x0008, 0x0060, s.mr ? "MR" : "CT", gdcm::VR::CS);
    put(0x0008, 0x103e, "synthetic", gdcm::VR::LO);
    gdcm::UIDGenerator gen;
    put(0x0008, 0x0018, gen.Generate(), gdcm::VR::UI);
    w.SetFileName(path.c_str());
    ASSERT_TRUE(w.Write()) << path;
    // GDCM keeps only two origin components for a 2D image; write the full position.
    gdcm::Reader r;
    r.SetFileName(path.c_str());
    ASSERT_TRUE(r.Read());
    std::string ipp = fmt::format("{}\\{}\\{}", origin[0], origin[1], origin[2]);
    if (ipp.size() % 2) ipp += ' ';
    gdcm::DataElement de(gdcm::Tag(0x0020, 0x0032));
    de.SetVR(gdcm::VR::DS);
    de.SetByteValue(ipp.data(), uint32_t(ipp.size()));
    r.GetFile().GetDataSet().Replace(de);
    if (s.mr) {
        // GDCM's image writer turns a rescaled MR slice into Enhanced MR; keep classic MR.
        gdcm::DataElement sop(gdcm::Tag(0x0008, 0x0016));
        sop.SetVR(gdcm::VR::UI);
        const std::string mrUid("1.2.840.10008.5.1.4.1.1.4", 26);  // even length, NUL padded
        sop.SetByteValue(mrUid.data(), uint32_t(mrUid.size()));
        r.GetFile().GetDataSet().Replace(sop);
        r.GetFile().GetDataSet().Remove(gdcm::Tag(0x5200, 0x9229));  // Enhanced MR groups
        for (auto [e, v] : {std::pair<uint16_t, double>{0x1052, s.intercept}, {0x1053, s.slope}}) {
            std::string ds = fmt::format("{}", v);
            if (ds.size() % 2) ds += ' ';
            gdcm::DataElement el(gdcm::Tag(0x0028, e));
            el.SetVR(gdcm::VR::DS);
            el.SetByteValue(ds.data(), uint32_t(ds.size()));
            r.GetFile().GetDataSet().Replace(el);
        }
        r.GetFile().GetHeader().Clear();
    }
    if (s.noPhotometric) r.GetFile().GetDataSet().Remove(gdcm::Tag(0x0028, 0x0004));
    gdcm::Writer pw;
    pw.SetFile(r.GetFile());
    pw.SetFileName(path.c_str());
    ASSERT_TRUE(pw.Write()) << path;
}

inline void writeSeries(const std::string& dir, const SeriesSpec& s, int skip = -1, int tilt = -1,
                        int resize = -1) {
    std::filesystem::create_directories(dir);
    double n[3] = {s.rowDir[1] * s.colDir[2] - s.rowDir[2] * s.colDir[1],
                   s.rowDir[2] * s.colDir[0] - s.rowDir[0] * s.colDir[2],
                   s.rowDir[0] * s.colDir[1] - s.rowDir[1] * s.colDir[0]};
    for (uint32_t z = 0; z < s.slices; ++z) {
        if (int(z) == skip) continue;
        double o[3];
        for (int a = 0; a < 3; ++a) o[a] = s.origin[a] + z * s.sliceGap * n[a];
        double rd[3] = {s.rowDir[0], s.rowDir[1], s.rowDir[2]};
        if (int(z) == tilt) rd[0] = 0.6, rd[1] = 0.8;  // another orientation
        // File names out of order on purpose: sorting must use the positions.
        std::string name =
            fmt::format("{}/img{:03}.dcm", dir, (z * 7) % s.slices + 100 * (s.uid.back() - '0'));
        writeSlice(name, s, z, o, rd, s.colDir, int(z) == resize ? s.cols + 2 : s.cols, s.rows);
    }
}

}  // namespace dicom_test
}  // namespace brickray
