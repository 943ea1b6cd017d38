// DICOM series written here with GDCM from known voxels: an oblique CT series in int16 HU via
// RescaleSlope/Intercept with non-unit spacing, shuffled file order, a second series in the
// same folder; and the failures: missing slice, mixed orientation, mixed size.
#include <gdcmImageChangeTransferSyntax.h>
#include <gdcmImageReader.h>
#include <gdcmImageWriter.h>
#include <gdcmReader.h>
#include <gdcmTrace.h>
#include <gdcmUIDGenerator.h>
#include <gdcmWriter.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "ingest/dicom_reader.h"
#include "ingest/dicom_test_support.h"
#include "ingest/pyramid_builder.h"
#include "ingest/store_reader.h"
#include "ingest/test_support.h"

namespace brickray {
namespace {

namespace fs = std::filesystem;
using namespace dicom_test;

/// Voxels of v (x fastest, cols x rows x slices) that differ from expect(x, y, z).
template <typename T, typename F>
size_t mismatches(const std::vector<T>& v, uint32_t cols, uint32_t rows, uint32_t slices,
                  F expect) {
    size_t bad = 0;
    for (uint32_t z = 0; z < slices; ++z)
        for (uint32_t y = 0; y < rows; ++y)
            for (uint32_t x = 0; x < cols; ++x)
                bad += v[(size_t(z) * rows + y) * cols + x] != expect(x, y, z);
    return bad;
}

std::string tempDir(const std::string& name) {
    std::string d = testing_support::tempPath("dicom-" + name);
    fs::remove_all(d);
    return d;
}

TEST(Dicom, ObliqueCtSeriesRoundTripsInHounsfieldUnits) {
    std::string dir = tempDir("ct");
    SeriesSpec a;
    a.uid = "1.2.826.0.1.3680043.2.1125.1";
    writeSeries(dir, a);
    SeriesSpec b = a;
    b.uid = "1.2.826.0.1.3680043.2.1125.2";
    b.slices = 3;
    writeSeries(dir, b);
    auto series = listDicomSeries(dir);
    ASSERT_EQ(series.size(), 2u);
    EXPECT_EQ(series[0].uid, a.uid);  // largest first
    SourceOptions o;
    EXPECT_THROW(openSource(dir, o), UsageError);  // two series: must choose
    o.dicomSeries = a.uid;
    auto src = openSource(dir, o);
    const VolumeInfo& vi = src->info();
    EXPECT_EQ(vi.dims, (Vec3i{24, 20, 9}));
    EXPECT_EQ(vi.dtype, DType::Int16);
    EXPECT_EQ(vi.sourceFormat, "dicom");
    // Affine (RAS = LPS with x, y negated): column index along rowDir * 0.7, row index along
    // colDir * 0.9, slice index along the normal (0,0,1) * 2.5, origin at the first slice.
    const Mat4& m = vi.affine;
    EXPECT_NEAR(m(0, 0), -0.8 * 0.7, 1e-6);
    EXPECT_NEAR(m(1, 0), -0.6 * 0.7, 1e-6);
    EXPECT_NEAR(m(0, 1), 0.6 * 0.9, 1e-6);
    EXPECT_NEAR(m(1, 1), -0.8 * 0.9, 1e-6);
    EXPECT_NEAR(m(2, 2), 2.5, 1e-6);
    EXPECT_NEAR(m(0, 3), 40, 1e-6);
    EXPECT_NEAR(m(1, 3), -12.5, 1e-6);
    EXPECT_NEAR(m(2, 3), 300, 1e-6);
    std::vector<int16_t> v(24 * 20 * 9);
    src->read({{0, 0, 0}, {24, 20, 9}}, v.data());
    size_t bad = mismatches(v, 24, 20, 9, [](uint32_t x, uint32_t y, uint32_t z) {
        return int16_t(rawValue(x, y, z) - 1024);
    });
    EXPECT_EQ(bad, 0u);
    fs::remove_all(dir);
}

TEST(Dicom, UnsignedPixelsWithInterceptBecomeInt16AndIngestExactly) {
    std::string dir = tempDir("u16");
    SeriesSpec a;
    a.uid = "1.2.826.0.1.3680043.2.1125.5";
    a.unsignedPixels = true;
    writeSeries(dir, a);
    auto src = openSource(dir, SourceOptions{});
    EXPECT_EQ(src->info().dtype, DType::Int16);
    std::string store = dir + ".brk";
    BuildOptions bo;
    bo.brickEdge = 8;
    bo.progress = false;
    buildStore(*src, store, bo);
    auto s = Store::open(store);
    std::vector<int16_t> v(24 * 20 * 9);
    s->readRegion(0, {{0, 0, 0}, {24, 20, 9}}, v.data());
    size_t bad = mismatches(v, 24, 20, 9, [](uint32_t x, uint32_t y, uint32_t z) {
        return int16_t(rawValue(x, y, z) - 1024);
    });
    EXPECT_EQ(bad, 0u);
    EXPECT_EQ(s->meta().sourceFormat, "dicom");
    EXPECT_NEAR(s->meta().affine(2, 2), 2.5, 1e-6);
    fs::remove_all(dir);
    fs::remove(store);
}

TEST(Dicom, MissingSliceMixedOrientationAndMixedSizeAreRefused) {
    SeriesSpec s;
    s.uid = "1.2.826.0.1.3680043.2.1125.9";
    std::string d1 = tempDir("gap");
    writeSeries(d1, s, /*skip=*/4);
    try {
        openSource(d1, SourceOptions{});
        ADD_FAILURE() << "gap not detected";
    } catch (const FormatError& e) {
        std::string msg = e.what();
        EXPECT_NE(msg.find("uneven slice spacing"), std::string::npos) << msg;
        EXPECT_NE(msg.find("1 slice(s) missing"), std::string::npos) << msg;
    }
    SourceOptions uneven;
    uneven.allowUneven = true;
    EXPECT_NO_THROW(openSource(d1, uneven));
    std::string d2 = tempDir("tilt");
    writeSeries(d2, s, -1, /*tilt=*/3);
    EXPECT_THROW(openSource(d2, SourceOptions{}), FormatError);
    std::string d3 = tempDir("size");
    writeSeries(d3, s, -1, -1, /*resize=*/2);
    EXPECT_THROW(openSource(d3, SourceOptions{}), FormatError);
    fs::remove_all(d1);
    fs::remove_all(d2);
    fs::remove_all(d3);
}

TEST(Dicom, MultiFrameFileAndCompressedTransferSyntaxes) {
    SeriesSpec s;
    s.uid = "1.2.826.0.1.3680043.2.1125.7";
    s.slope = 2;
    s.intercept = -1000;
    // One multi-frame file: GDCM writes a 3D image as an Enhanced CT object.
    std::string d1 = tempDir("multiframe");
    fs::create_directories(d1);
    {
        gdcm::ImageWriter w;
        gdcm::Image& im = w.GetImage();
        im.SetNumberOfDimensions(3);
        im.SetDimension(0, s.cols);
        im.SetDimension(1, s.rows);
        im.SetDimension(2, s.slices);
        im.SetPixelFormat(gdcm::PixelFormat(gdcm::PixelFormat::INT16));
        im.SetPhotometricInterpretation(gdcm::PhotometricInterpretation::MONOCHROME2);
        double dc[6] = {1, 0, 0, 0, 1, 0};
        im.SetDirectionCosines(dc);
        im.SetOrigin(s.origin);
        im.SetSpacing(0, s.spacing[0]);
        im.SetSpacing(1, s.spacing[1]);
        im.SetSpacing(2, s.sliceGap);
        im.SetSlope(s.slope);
        im.SetIntercept(s.intercept);
        std::vector<int16_t> px(size_t(s.cols) * s.rows * s.slices);
        for (uint32_t z = 0; z < s.slices; ++z)
            for (uint32_t y = 0; y < s.rows; ++y)
                for (uint32_t x = 0; x < s.cols; ++x)
                    px[(size_t(z) * s.rows + y) * s.cols + x] = rawValue(x, y, z);
        gdcm::DataElement pd(gdcm::Tag(0x7fe0, 0x0010));
        pd.SetByteValue(reinterpret_cast<const char*>(px.data()), uint32_t(px.size() * 2));
        im.SetDataElement(pd);
        gdcm::DataSet& ds = w.GetFile().GetDataSet();
        auto put = [&](uint16_t g, uint16_t e, std::string val, gdcm::VR vr) {
            if (val.size() % 2) val += vr == gdcm::VR::UI ? '\0' : ' ';
            gdcm::DataElement de(gdcm::Tag(g, e));
            de.SetVR(vr);
            de.SetByteValue(val.data(), uint32_t(val.size()));
            ds.Replace(de);
        };
        // Enhanced CT: one file, many frames, geometry in the functional groups.
        put(0x0008, 0x0016, "1.2.840.10008.5.1.4.1.1.2.1", gdcm::VR::UI);
        put(0x0020, 0x000e, s.uid, gdcm::VR::UI);
        w.SetFileName((d1 + "/volume.dcm").c_str());
        ASSERT_TRUE(w.Write());
    }
    auto src = openSource(d1, SourceOptions{});
    EXPECT_EQ(src->info().dims, (Vec3i{24, 20, 9}));
    EXPECT_EQ(src->info().dtype, DType::Int16);
    EXPECT_NEAR(src->info().affine(2, 2), s.sliceGap, 1e-6);
    std::vector<int16_t> v(24 * 20 * 9);
    src->read({{0, 0, 0}, {24, 20, 9}}, v.data());
    size_t bad = mismatches(v, 24, 20, 9, [](uint32_t x, uint32_t y, uint32_t z) {
        return int16_t(rawValue(x, y, z) * 2 - 1000);
    });
    EXPECT_EQ(bad, 0u);
    fs::remove_all(d1);

    // A series stored with a lossless compressed transfer syntax (RLE and JPEG-LS).
    for (auto ts : {gdcm::TransferSyntax::RLELossless, gdcm::TransferSyntax::JPEGLSLossless}) {
        std::string d2 = tempDir(std::string("ts-") + gdcm::TransferSyntax::GetTSString(ts));
        SeriesSpec c = s;
        c.slices = 4;
        writeSeries(d2, c);
        for (const auto& e : fs::directory_iterator(d2)) {
            gdcm::ImageReader r;
            r.SetFileName(e.path().c_str());
            ASSERT_TRUE(r.Read());
            gdcm::ImageChangeTransferSyntax change;
            change.SetTransferSyntax(ts);
            change.SetInput(r.GetImage());
            ASSERT_TRUE(change.Change());
            gdcm::ImageWriter w;
            w.SetFile(r.GetFile());
            w.SetImage(change.GetOutput());
            w.SetFileName(e.path().c_str());
            ASSERT_TRUE(w.Write());
        }
        auto cs = openSource(d2, SourceOptions{});
        std::vector<int16_t> cv(24 * 20 * 4);
        cs->read({{0, 0, 0}, {24, 20, 4}}, cv.data());
        size_t cbad = mismatches(cv, 24, 20, 4, [](uint32_t x, uint32_t y, uint32_t z) {
            return int16_t(rawValue(x, y, z) * 2 - 1000);
        });
        EXPECT_EQ(cbad, 0u) << gdcm::TransferSyntax::GetTSString(ts);
        fs::remove_all(d2);
    }
}

}  // namespace
}  // namespace brickray
