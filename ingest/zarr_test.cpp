// OME-Zarr / Zarr v2 input: stores written here from known voxels (every codec, both
// dimension separators, a shape that is not a multiple of the chunk shape, absent chunks)
// must read back exactly, with the affine from the coordinate transformations.
#include <blosc.h>
#include <gtest/gtest.h>
#include <unistd.h>
#include <zlib.h>
#include <zstd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "ingest/pyramid_builder.h"
#include "ingest/store_reader.h"
#include "ingest/test_support.h"
#include "ingest/volume_source.h"

namespace brickray {
namespace {

namespace fs = std::filesystem;

std::string compress(const std::string& codec, const std::vector<char>& raw) {
    std::string out;
    if (codec == "zstd") {
        out.resize(ZSTD_compressBound(raw.size()));
        out.resize(ZSTD_compress(out.data(), out.size(), raw.data(), raw.size(), 3));
    } else if (codec == "blosc") {
        out.resize(raw.size() + 64);
        int n = blosc_compress_ctx(5, 1, 2, raw.size(), raw.data(), out.data(), out.size(), "lz4",
                                   0, 1);
        out.resize(size_t(n));
    } else if (codec == "zlib" || codec == "gzip") {
        z_stream zs{};
        deflateInit2(&zs, 6, Z_DEFLATED, codec == "gzip" ? 16 + MAX_WBITS : MAX_WBITS, 8,
                     Z_DEFAULT_STRATEGY);
        out.resize(deflateBound(&zs, uLong(raw.size())) + 32);
        zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(raw.data()));
        zs.avail_in = uInt(raw.size());
        zs.next_out = reinterpret_cast<Bytef*>(out.data());
        zs.avail_out = uInt(out.size());
        deflate(&zs, Z_FINISH);
        out.resize(zs.total_out);
        deflateEnd(&zs);
    } else {
        out.assign(raw.begin(), raw.end());
    }
    return out;
}

/// Writes an OME-Zarr group with axes (c, z, y, x), uint16, channel c holding v(c, x, y, z);
/// chunks whose voxels are all fill_value are left out.
void writeOmeZarr(const std::string& dir, const std::string& codec, const std::string& sep,
                  const Vec3i& dims, int channels, const std::vector<int64_t>& chunks,
                  const std::function<uint16_t(int, int64_t, int64_t, int64_t)>& v) {
    fs::create_directories(dir + "/0");
    std::ofstream(dir + "/.zgroup") << R"({"zarr_format": 2})";
    const char* attrs = R"({"multiscales": [{"version": "0.4",
        "axes": [{"name": "c", "type": "channel"},
                 {"name": "z", "type": "space", "unit": "micrometer"},
                 {"name": "y", "type": "space", "unit": "micrometer"},
                 {"name": "x", "type": "space", "unit": "micrometer"}],
        "datasets": [{"path": "0", "coordinateTransformations": [
            {"type": "scale", "scale": [1.0, 2.0, 0.5, 0.25]},
            {"type": "translation", "translation": [0.0, 100.0, -20.0, 8.0]}]}]}]})";
    std::ofstream(dir + "/.zattrs") << attrs;
    nlohmann::json za = {
        {"zarr_format", 2},
        {"shape", {channels, dims[2], dims[1], dims[0]}},
        {"chunks", chunks},
        {"dtype", "<u2"},
        {"compressor", codec == "raw" ? nlohmann::json(nullptr) : nlohmann::json({{"id", codec}})},
        {"fill_value", 0},
        {"order", "C"},
        {"filters", nullptr},
        {"dimension_separator", sep}};
    std::ofstream(dir + "/0/.zarray") << za.dump();
    const int64_t cc = chunks[0], cz = chunks[1], cy = chunks[2], cx = chunks[3];
    for (int64_t c0 = 0; c0 < channels; c0 += cc)
        for (int64_t z0 = 0; z0 < dims[2]; z0 += cz)
            for (int64_t y0 = 0; y0 < dims[1]; y0 += cy)
                for (int64_t x0 = 0; x0 < dims[0]; x0 += cx) {
                    std::vector<char> raw(size_t(cc * cz * cy * cx) * 2, 0);
                    uint16_t* p = reinterpret_cast<uint16_t*>(raw.data());
                    bool any = false;
                    for (int64_t c = 0; c < cc; ++c)
                        for (int64_t z = 0; z < cz; ++z)
                            for (int64_t y = 0; y < cy; ++y)
                                for (int64_t x = 0; x < cx; ++x) {
                                    int64_t gc = c0 + c, gz = z0 + z, gy = y0 + y, gx = x0 + x;
                                    uint16_t val = (gc < channels && gz < dims[2] && gy < dims[1] &&
                                                    gx < dims[0])
                                                       ? v(int(gc), gx, gy, gz)
                                                       : 0;
                                    p[((c * cz + z) * cy + y) * cx + x] = val;
                                    any |= val != 0;
                                }
                    if (!any) continue;
                    std::string key = std::to_string(c0 / cc) + sep + std::to_string(z0 / cz) +
                                      sep + std::to_string(y0 / cy) + sep + std::to_string(x0 / cx);
                    fs::create_directories(fs::path(dir + "/0/" + key).parent_path());
                    std::string comp = compress(codec, raw);
                    std::ofstream(dir + "/0/" + key, std::ios::binary)
                        .write(comp.data(), std::streamsize(comp.size()));
                }
}

uint16_t pattern(int c, int64_t x, int64_t y, int64_t z) {
    if (z > 25) return 0;  // empty far end: absent chunks
    return uint16_t((c * 1000 + x * 7 + y * 13 + z * 29) % 4096 + 1);
}

TEST(Zarr, EveryCodecAndSeparatorRoundTripsWithItsAffine) {
    const Vec3i dims{45, 50, 37};
    for (std::string codec : {"raw", "zlib", "gzip", "zstd", "blosc"})
        for (std::string sep : {".", "/"}) {
            SCOPED_TRACE(codec + " '" + sep + "'");
            std::string dir =
                testing_support::tempPath("z-" + codec + (sep == "." ? "dot" : "slash") + ".zarr");
            fs::remove_all(dir);
            writeOmeZarr(dir, codec, sep, dims, 2, {1, 16, 16, 16}, pattern);
            SourceOptions o;
            o.channelIndex = 1;
            auto src = openSource(dir, o);
            const VolumeInfo& vi = src->info();
            EXPECT_EQ(vi.dims, dims);
            EXPECT_EQ(vi.dtype, DType::UInt16);
            EXPECT_EQ(vi.sourceFormat, "zarr");
            EXPECT_EQ(vi.channels, 2);  // the c axis: channel 1 of 2 (a store records it)
            EXPECT_EQ(vi.channel, 1);
            EXPECT_EQ(vi.timePoints, 1);
            // micrometres to mm: x scale 0.25 um, translation 8 um.
            EXPECT_NEAR(vi.affine(0, 0), 0.25e-3, 1e-12);
            EXPECT_NEAR(vi.affine(1, 1), 0.5e-3, 1e-12);
            EXPECT_NEAR(vi.affine(2, 2), 2.0e-3, 1e-12);
            EXPECT_NEAR(vi.affine(0, 3), 8e-3, 1e-12);
            EXPECT_NEAR(vi.affine(2, 3), 100e-3, 1e-12);
            std::vector<uint16_t> got(size_t(dims[0] * dims[1] * dims[2]));
            src->read({{0, 0, 0}, dims}, got.data());
            size_t bad = 0;
            for (int64_t z = 0; z < dims[2]; ++z)
                for (int64_t y = 0; y < dims[1]; ++y)
                    for (int64_t x = 0; x < dims[0]; ++x)
                        bad += got[size_t((z * dims[1] + y) * dims[0] + x)] != pattern(1, x, y, z);
            EXPECT_EQ(bad, 0u);
            EXPECT_TRUE(src->isBackground({{0, 0, 33}, {45, 50, 37}}));
            EXPECT_FALSE(src->isBackground({{0, 0, 20}, {45, 50, 30}}));
            // Through the builder: level 0 of the store equals the array exactly.
            std::string store = dir + ".brk";
            BuildOptions bo;
            bo.brickEdge = 16;
            bo.progress = false;
            buildStore(*src, store, bo);
            auto s = Store::open(store);
            std::vector<uint16_t> l0(got.size());
            s->readRegion(0, {{0, 0, 0}, dims}, l0.data());
            EXPECT_TRUE(l0 == got);
            fs::remove_all(dir);
            fs::remove(store);
        }
}

TEST(Zarr, BadInputsAreNamed) {
    std::string dir = testing_support::tempPath("bad.zarr");
    fs::remove_all(dir);
    writeOmeZarr(dir, "zlib", ".", {20, 20, 20}, 1, {1, 8, 8, 8}, pattern);
    SourceOptions o;
    o.channelIndex = 3;
    EXPECT_THROW(openSource(dir, o), UsageError);
    // A corrupt chunk fails when read, naming the chunk file.
    std::ofstream(dir + "/0/0.0.0.0", std::ios::binary) << "not zlib at all";
    auto src = openSource(dir, SourceOptions{});
    std::vector<uint16_t> buf(20 * 20 * 20);
    try {
        src->read({{0, 0, 0}, {20, 20, 20}}, buf.data());
        ADD_FAILURE() << "corrupt chunk not detected";
    } catch (const FormatError& e) {
        EXPECT_NE(std::string(e.what()).find("0.0.0.0"), std::string::npos) << e.what();
    }
    // Unsupported compressor.
    std::ofstream(dir + "/0/.zarray")
        << R"({"zarr_format":2,"shape":[1,20,20,20],"chunks":[1,8,8,8],"dtype":"<u2","compressor":{"id":"lzma"},"fill_value":0,"order":"C","filters":null})";
    EXPECT_THROW(openSource(dir, SourceOptions{}), FormatError);
    fs::remove_all(dir);
}

}  // namespace
}  // namespace brickray
