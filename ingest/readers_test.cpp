// Readers against files written here with the formats' own libraries (niftilib, Teem,
// OpenImageIO, OpenVDB): voxels, affines and conversions must come back exactly.
#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>
#include <nifti/nifti1_io.h>
#include <openvdb/openvdb.h>
#include <teem/nrrd.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <random>

#include "ingest/synthetic_source.h"
#include "ingest/test_support.h"
#include "ingest/volume_source.h"

namespace brickray {
namespace {

using testing_support::tempPath;

template <typename T>
std::vector<T> pattern(const Vec3i& d, int seed) {
    std::mt19937 rng{uint32_t(seed)};
    std::vector<T> v(size_t(d[0] * d[1] * d[2]));
    for (auto& x : v) {
        if constexpr (std::is_floating_point_v<T>)
            x = T(std::uniform_real_distribution<double>(-1e3, 1e3)(rng));
        else
            x = T(std::uniform_int_distribution<int64_t>(std::numeric_limits<T>::lowest(),
                                                         std::numeric_limits<T>::max())(rng));
    }
    return v;
}

template <typename T>
std::vector<T> readBox(VolumeSource& s, const Box3& b) {
    std::vector<T> out(b.count());
    s.read(b, out.data());
    return out;
}

template <typename T>
void expectBoxEquals(VolumeSource& s, const std::vector<T>& all, const Vec3i& d, const Box3& b) {
    std::vector<T> got = readBox<T>(s, b);
    size_t n = 0, bad = 0;
    for (int64_t z = b.lo[2]; z < b.hi[2]; ++z)
        for (int64_t y = b.lo[1]; y < b.hi[1]; ++y)
            for (int64_t x = b.lo[0]; x < b.hi[0]; ++x)
                bad += !(got[n++] == all[size_t((z * d[1] + y) * d[0] + x)]);
    EXPECT_EQ(bad, 0u);
}

void writeNifti(const std::string& path, const Vec3i& d, int dt, const void* data, bool sform) {
    int dims[8] = {3, int(d[0]), int(d[1]), int(d[2]), 1, 1, 1, 1};
    nifti_image* nim = nifti_make_new_nim(dims, dt, 0);
    nim->data = const_cast<void*>(data);
    nim->dx = nim->pixdim[1] = 0.5f;
    nim->dy = nim->pixdim[2] = 0.75f;
    nim->dz = nim->pixdim[3] = 2.0f;
    if (sform) {
        nim->sform_code = NIFTI_XFORM_MNI_152;
        mat44 m{};
        m.m[0][0] = 0.5f;
        m.m[0][1] = 0.1f;
        m.m[0][3] = -10;
        m.m[1][1] = 0.75f;
        m.m[1][3] = 20;
        m.m[2][2] = 2.0f;
        m.m[2][3] = -30;
        m.m[3][3] = 1;
        nim->sto_xyz = m;
    }
    nim->scl_slope = 2.0f;
    nim->scl_inter = -1024.0f;
    nifti_set_filenames(nim, path.c_str(), 0, 1);
    nifti_image_write(nim);
    nim->data = nullptr;
    nifti_image_free(nim);
}

TEST(Readers, NiftiPlainAndGzipInt16WithSform) {
    const Vec3i d{19, 23, 11};
    auto v = pattern<int16_t>(d, 1);
    for (const char* ext : {".nii", ".nii.gz"}) {
        std::string path = tempPath(std::string("a") + ext);
        writeNifti(path, d, DT_INT16, v.data(), true);
        auto s = openSource(path, SourceOptions{});
        const VolumeInfo& vi = s->info();
        EXPECT_EQ(vi.dims, d);
        EXPECT_EQ(vi.dtype, DType::Int16);
        EXPECT_DOUBLE_EQ(vi.affine(0, 1), double(0.1f));
        EXPECT_DOUBLE_EQ(vi.affine(1, 3), 20.0);
        EXPECT_DOUBLE_EQ(vi.affine(2, 2), 2.0);
        EXPECT_DOUBLE_EQ(vi.valueScale, 2.0);
        EXPECT_DOUBLE_EQ(vi.valueOffset, -1024.0);
        expectBoxEquals(*s, v, d, {{0, 0, 0}, d});
        expectBoxEquals(*s, v, d, {{3, 5, 2}, {17, 6, 9}});
        std::remove(path.c_str());
    }
}

TEST(Readers, NiftiWithoutSformUsesQformOrPixdim) {
    const Vec3i d{8, 9, 10};
    auto v = pattern<uint8_t>(d, 2);
    std::string path = tempPath("q.nii");
    writeNifti(path, d, DT_UINT8, v.data(), false);
    auto s = openSource(path, SourceOptions{});
    EXPECT_NEAR(s->info().affine(0, 0), 0.5, 1e-6);
    EXPECT_NEAR(s->info().affine(1, 1), 0.75, 1e-6);
    EXPECT_NEAR(s->info().affine(2, 2), 2.0, 1e-6);
    expectBoxEquals(*s, v, d, {{0, 0, 0}, d});
    std::remove(path.c_str());
}

TEST(Readers, NiftiConvertsInt8AndFloat64) {
    const Vec3i d{5, 6, 7};
    auto i8 = pattern<int8_t>(d, 3);
    std::string p1 = tempPath("i8.nii");
    writeNifti(p1, d, DT_INT8, i8.data(), true);
    auto s1 = openSource(p1, SourceOptions{});
    EXPECT_EQ(s1->info().dtype, DType::Int16);
    auto got = readBox<int16_t>(*s1, {{0, 0, 0}, d});
    for (size_t i = 0; i < got.size(); ++i) {
        ASSERT_EQ(got[i], int16_t(i8[i]));
    }
    auto f64 = pattern<double>(d, 4);
    std::string p2 = tempPath("f64.nii.gz");
    writeNifti(p2, d, DT_FLOAT64, f64.data(), true);
    auto s2 = openSource(p2, SourceOptions{});
    EXPECT_EQ(s2->info().dtype, DType::Float32);
    auto g2 = readBox<float>(*s2, {{0, 0, 0}, d});
    for (size_t i = 0; i < g2.size(); ++i) {
        ASSERT_EQ(g2[i], float(f64[i]));
    }
    EXPECT_FALSE(s2->info().notes.empty());
    std::remove(p1.c_str());
    std::remove(p2.c_str());
}

void writeNrrd(const std::string& path, const Vec3i& d, int type, void* data, const char* enc,
               bool lps) {
    Nrrd* n = nrrdNew();
    size_t sz[3] = {size_t(d[0]), size_t(d[1]), size_t(d[2])};
    ASSERT_EQ(nrrdWrap_nva(n, data, type, 3, sz), 0);
    nrrdSpaceSet(n, lps ? nrrdSpaceLeftPosteriorSuperior : nrrdSpaceRightAnteriorSuperior);
    double origin[3] = {1, 2, 3};
    nrrdSpaceOriginSet(n, origin);
    double dirs[3][NRRD_SPACE_DIM_MAX] = {{0.5, 0, 0}, {0, 0.6, 0.1}, {0, 0, 1.5}};
    nrrdAxisInfoSet_nva(n, nrrdAxisInfoSpaceDirection, dirs);
    NrrdIoState* nio = nrrdIoStateNew();
    nio->encoding = std::string(enc) == "gzip" ? nrrdEncodingGzip : nrrdEncodingRaw;
    ASSERT_EQ(nrrdSave(path.c_str(), n, nio), 0);
    nrrdIoStateNix(nio);
    nrrdNix(n);
}

TEST(Readers, NrrdRawGzipDetachedAndLps) {
    const Vec3i d{13, 17, 9};
    auto v = pattern<uint16_t>(d, 5);
    struct Case {
        const char* name;
        const char* enc;
        bool lps;
    } cases[] = {{"a.nrrd", "raw", false},
                 {"b.nrrd", "gzip", true},
                 {"c.nhdr", "raw", true},
                 {"d.nhdr", "gzip", false}};
    for (const Case& c : cases) {
        SCOPED_TRACE(c.name);
        std::string path = tempPath(c.name);
        writeNrrd(path, d, nrrdTypeUShort, v.data(), c.enc, c.lps);
        auto s = openSource(path, SourceOptions{});
        EXPECT_EQ(s->info().dims, d);
        EXPECT_EQ(s->info().dtype, DType::UInt16);
        double f = c.lps ? -1 : 1;
        const Mat4& a = s->info().affine;
        EXPECT_DOUBLE_EQ(a(0, 0), 0.5 * f);
        EXPECT_DOUBLE_EQ(a(1, 1), 0.6 * f);
        EXPECT_DOUBLE_EQ(a(2, 1), 0.1);
        EXPECT_DOUBLE_EQ(a(0, 3), 1 * f);
        EXPECT_DOUBLE_EQ(a(1, 3), 2 * f);
        EXPECT_DOUBLE_EQ(a(2, 3), 3);
        expectBoxEquals(*s, v, d, {{0, 0, 0}, d});
        expectBoxEquals(*s, v, d, {{1, 2, 3}, {12, 15, 8}});
    }
}

TEST(Readers, RawBigEndianWithOffset) {
    const Vec3i d{10, 11, 12};
    auto v = pattern<uint16_t>(d, 6);
    std::string path = tempPath("be.raw");
    {
        std::ofstream f(path, std::ios::binary);
        f.write("HEADER!!", 8);
        for (uint16_t x : v) {
            char b[2] = {char(x >> 8), char(x & 0xff)};
            f.write(b, 2);
        }
    }
    SourceOptions o;
    o.rawDims = d;
    o.rawDType = "uint16";
    o.bigEndian = true;
    o.rawOffset = 8;
    o.spacing = {0.25, 0.5, 3};
    auto s = openSource(path, o);
    EXPECT_DOUBLE_EQ(s->info().affine(2, 2), 3);
    expectBoxEquals(*s, v, d, {{0, 0, 0}, d});
    expectBoxEquals(*s, v, d, {{2, 3, 4}, {9, 4, 12}});
    std::remove(path.c_str());
}

TEST(Readers, TiffFolderAndMultiPage) {
    const Vec3i d{21, 14, 6};
    auto v = pattern<uint16_t>(d, 7);
    std::string dir = tempPath("stack");
    std::filesystem::create_directories(dir);
    std::string multi = tempPath("multi.tif");
    OIIO::ImageSpec spec{int(d[0]), int(d[1]), 1, OIIO::TypeDesc::UINT16};
    for (int64_t z = 0; z < d[2]; ++z) {
        auto out = OIIO::ImageOutput::create("tiff");
        ASSERT_TRUE(out->open(fmt::format("{}/slice_{:03}.tif", dir, z), spec));
        out->write_image(OIIO::TypeDesc::UINT16, v.data() + z * d[0] * d[1]);
        out->close();
    }
    {
        auto out = OIIO::ImageOutput::create("tiff");
        std::vector<OIIO::ImageSpec> specs(size_t(d[2]), spec);
        ASSERT_TRUE(out->open(multi, int(specs.size()), specs.data()));
        for (int64_t z = 0; z < d[2]; ++z) {
            if (z > 0) {
                ASSERT_TRUE(out->open(multi, spec, OIIO::ImageOutput::AppendSubimage));
            }
            out->write_image(OIIO::TypeDesc::UINT16, v.data() + z * d[0] * d[1]);
        }
        out->close();
    }
    for (const std::string& p : {dir, multi}) {
        SCOPED_TRACE(p);
        auto s = openSource(p, SourceOptions{});
        EXPECT_EQ(s->info().dims, d);
        EXPECT_EQ(s->info().dtype, DType::UInt16);
        expectBoxEquals(*s, v, d, {{0, 0, 0}, d});
        expectBoxEquals(*s, v, d, {{4, 1, 2}, {20, 13, 5}});
    }
    std::filesystem::remove_all(dir);
    std::remove(multi.c_str());
}

TEST(Readers, RgbTiffAndNiftiRgb24ReadOneChannelEach) {
    // Interleaved samples: channel c of every voxel, named by its colour; a bad index is refused
    // naming the count.
    const Vec3i d{13, 9, 5};
    auto rgba = pattern<uint8_t>({d[0] * 4, d[1], d[2]}, 3);  // 4 samples per voxel
    auto channelOf = [&](int c) {
        std::vector<uint8_t> v(size_t(d[0] * d[1] * d[2]));
        for (size_t i = 0; i < v.size(); ++i) v[i] = rgba[i * 4 + size_t(c)];
        return v;
    };
    auto interleaved = [&](int samples) {
        std::vector<uint8_t> v(size_t(d[0] * d[1] * d[2] * samples));
        for (size_t i = 0; i < v.size() / size_t(samples); ++i)
            for (int c = 0; c < samples; ++c)
                v[i * size_t(samples) + size_t(c)] = rgba[i * 4 + size_t(c)];
        return v;
    };
    const std::string tif = tempPath("rgb.tif");
    {
        OIIO::ImageSpec spec{int(d[0]), int(d[1]), 3, OIIO::TypeDesc::UINT8};
        auto data = interleaved(3);
        auto out = OIIO::ImageOutput::create("tiff");
        std::vector<OIIO::ImageSpec> specs(size_t(d[2]), spec);
        ASSERT_TRUE(out->open(tif, int(specs.size()), specs.data()));
        for (int64_t z = 0; z < d[2]; ++z) {
            if (z > 0) {
                ASSERT_TRUE(out->open(tif, spec, OIIO::ImageOutput::AppendSubimage));
            }
            out->write_image(OIIO::TypeDesc::UINT8, data.data() + z * d[0] * d[1] * 3);
        }
        out->close();
    }
    std::vector<std::string> niis;
    for (int samples : {3, 4}) {
        const std::string nii = tempPath(fmt::format("rgb{}.nii.gz", samples));
        auto data = interleaved(samples);
        writeNifti(nii, d, samples == 3 ? DT_RGB24 : DT_RGBA32, data.data(), true);
        niis.push_back(nii);
    }
    const char* names[] = {"red", "green", "blue", "alpha"};
    for (const std::string& p : {tif, niis[0], niis[1]}) {
        const int samples = p == niis[1] ? 4 : 3;
        for (int c = 0; c < samples; ++c) {
            SCOPED_TRACE(fmt::format("{} channel {}", p, c));
            SourceOptions o;
            o.channelIndex = c;
            auto s = openSource(p, o);
            EXPECT_EQ(s->info().dims, d);
            EXPECT_EQ(s->info().dtype, DType::UInt8);
            EXPECT_EQ(s->info().channels, samples);
            EXPECT_EQ(s->info().channel, c);
            EXPECT_EQ(s->info().channelName, names[c]);
            const auto v = channelOf(c);
            expectBoxEquals(*s, v, d, {{0, 0, 0}, d});
            expectBoxEquals(*s, v, d, {{3, 2, 1}, {12, 8, 4}});
        }
        SourceOptions bad;
        bad.channelIndex = samples;
        try {
            openSource(p, bad);
            ADD_FAILURE() << "channel " << samples << " of " << p << " was accepted";
        } catch (const UsageError& e) {
            EXPECT_NE(std::string(e.what()).find(fmt::format("{} channels", samples)),
                      std::string::npos)
                << e.what();
        }
    }
    std::remove(tif.c_str());
    for (const auto& n : niis) std::remove(n.c_str());
}

TEST(Readers, VdbSparseFloatGrid) {
    openvdb::initialize();
    auto grid = openvdb::FloatGrid::create(0.0f);
    grid->setName("density");
    grid->setTransform(openvdb::math::Transform::createLinearTransform(0.5));
    grid->transform().postTranslate(openvdb::Vec3d(10, 20, 30));
    auto acc = grid->getAccessor();
    acc.setValue(openvdb::Coord(-5, 3, 100), 1.5f);
    acc.setValue(openvdb::Coord(60, 40, 170), 2.5f);
    acc.setValue(openvdb::Coord(0, 0, 120), 3.5f);
    std::string path = tempPath("g.vdb");
    openvdb::io::File(path).write({grid});
    auto s = openSource(path, SourceOptions{});
    const VolumeInfo& vi = s->info();
    EXPECT_EQ(vi.dims, (Vec3i{66, 41, 71}));  // active bbox (-5,0,100)..(60,40,170)
    EXPECT_EQ(vi.dtype, DType::Float32);
    // voxel (0,0,0) is VDB index (-5, 0, 100): world = 0.5 * index + (10, 20, 30)
    Vec3d w = vi.affine.transformPoint({0, 0, 0});
    EXPECT_DOUBLE_EQ(w[0], 0.5 * -5 + 10);
    EXPECT_DOUBLE_EQ(w[1], 0.5 * 0 + 20);
    EXPECT_DOUBLE_EQ(w[2], 0.5 * 100 + 30);
    float v = 0;
    s->read({{0, 3, 0}, {1, 4, 1}}, &v);
    EXPECT_EQ(v, 1.5f);
    s->read({{65, 40, 70}, {66, 41, 71}}, &v);
    EXPECT_EQ(v, 2.5f);
    s->read({{5, 0, 20}, {6, 1, 21}}, &v);
    EXPECT_EQ(v, 3.5f);
    EXPECT_TRUE(s->isBackground({{20, 10, 30}, {40, 30, 50}}));
    EXPECT_FALSE(s->isBackground({{0, 2, 0}, {2, 4, 2}}));
    std::remove(path.c_str());
}

/// A box inside dims with a random corner and edges of 1..maxEdge voxels (clipped to dims).
Box3 randomBox(const Vec3i& dims, int64_t maxEdge, std::mt19937& rng) {
    Box3 b;
    for (int a = 0; a < 3; ++a) {
        b.lo[a] = std::uniform_int_distribution<int64_t>(0, dims[a] - 1)(rng);
        b.hi[a] = std::min<int64_t>(
            dims[a], b.lo[a] + 1 + std::uniform_int_distribution<int64_t>(0, maxEdge - 1)(rng));
    }
    return b;
}

TEST(Readers, VdbReadsMatchTheTreeVoxelForVoxel) {
    // Leaves, tiles of another value (a level set's inside) and background, at negative
    // coordinates and across leaf boundaries: every box read equals per-voxel lookups.
    openvdb::initialize();
    auto grid = openvdb::FloatGrid::create(3.0f);
    grid->fill(openvdb::CoordBBox({-64, -32, 0}, {-1, 31, 127}), -3.0f, false);  // tiles
    auto acc = grid->getAccessor();
    std::mt19937 rng(4);
    std::uniform_int_distribution<int> cx(-90, 40), cy(-50, 50), cz(-10, 140);
    for (int n = 0; n < 2000; ++n)
        acc.setValue(openvdb::Coord(cx(rng), cy(rng), cz(rng)), float(n % 7) - 2.5f);
    acc.setValue(openvdb::Coord(-90, -50, -10), 1.0f);  // the active box's corners
    acc.setValue(openvdb::Coord(40, 50, 140), 2.0f);
    const std::string path = tempPath("tiles.vdb");
    openvdb::io::File(path).write({grid});
    auto s = openSource(path, SourceOptions{});
    const Vec3i d = s->info().dims;
    ASSERT_EQ(d, (Vec3i{131, 101, 151}));
    for (int n = 0; n < 40; ++n) {
        const Box3 b = randomBox(d, 41, rng);
        std::vector<float> got(size_t(b.count()));
        s->read(b, got.data());
        size_t i = 0, wrong = 0;
        for (int64_t z = b.lo[2]; z < b.hi[2]; ++z)
            for (int64_t y = b.lo[1]; y < b.hi[1]; ++y)
                for (int64_t x = b.lo[0]; x < b.hi[0]; ++x)
                    wrong += got[i++] !=
                             acc.getValue(openvdb::Coord(int(x) - 90, int(y) - 50, int(z) - 10));
        EXPECT_EQ(wrong, 0u) << "box " << n;
    }
    std::remove(path.c_str());
}

TEST(Synthetic, BackgroundHintIsConservative) {
    for (std::string spec :
         {"synthetic:sphere?dims=70x60x50", "synthetic:blobs?dims=90x80x70&count=6&dtype=uint16"}) {
        SCOPED_TRACE(spec);
        auto s = makeSynthetic(spec);
        std::mt19937 rng(9);
        const Vec3i d = s->info().dims;
        for (int n = 0; n < 300; ++n) {
            const Box3 b = randomBox(d, 21, rng);
            if (!s->isBackground(b)) continue;
            std::vector<uint16_t> buf(b.count());
            s->read(b, buf.data());
            for (size_t i = 0; i < b.count() * dtypeBytes(s->info().dtype) / 2; ++i)
                ASSERT_EQ(buf[i], 0);
        }
    }
    EXPECT_NEAR(marschnerLobb(0, 0, -1), (2 + 0.25 * (1 + std::cos(2 * M_PI * 6))) / 2.5, 1e-12);
    for (double x = -1; x <= 1; x += 0.1) {
        double v = marschnerLobb(x, 0.3 * x, -x);
        EXPECT_GE(v, 0);
        EXPECT_LE(v, 1);
    }
}

}  // namespace
}  // namespace brickray
