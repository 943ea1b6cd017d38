// Brick codecs: every codec round-trips bricks of every voxel size, Blosc's byte shuffle makes
// smooth 16-bit data smaller than plain LZ4 does, and damaged Blosc frames are refused with a
// FormatError naming the brick (never read past their bytes).
#include "brick_codec.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "core/error.h"

namespace brickray {
namespace {

/// A 34^3 brick of smooth values with a little noise, as voxels of `bytes` bytes.
std::vector<char> smoothBrick(size_t bytes) {
    const int E = 34;
    std::vector<char> out(size_t(E) * E * E * bytes);
    uint32_t seed = 12345;
    for (int z = 0, n = 0; z < E; ++z)
        for (int y = 0; y < E; ++y)
            for (int x = 0; x < E; ++x, ++n) {
                seed = seed * 1664525u + 1013904223u;
                double v = 0.5 + 0.4 * std::sin(x * 0.11) * std::cos(y * 0.07 + z * 0.05) +
                           0.002 * double(seed >> 24) / 255.0;
                if (bytes == 1) {
                    out[size_t(n)] = char(uint8_t(v * 255));
                } else if (bytes == 2) {
                    uint16_t u = uint16_t(v * 65535);
                    std::memcpy(&out[size_t(n) * 2], &u, 2);
                } else {
                    float f = float(v * 1000.0 - 300.0);
                    std::memcpy(&out[size_t(n) * 4], &f, 4);
                }
            }
    return out;
}

TEST(BrickCodec, EveryCodecRoundTripsEveryVoxelSize) {
    for (size_t bytes : {size_t(1), size_t(2), size_t(4)}) {
        const std::vector<char> raw = smoothBrick(bytes);
        for (Codec c : {Codec::None, Codec::Lz4, Codec::Zstd, Codec::Blosc}) {
            std::vector<char> enc;
            const Codec used = encodeBrick(raw.data(), raw.size(), c, enc, bytes);
            // Kept only where smaller: plain LZ4 finds nothing to match in the noisy low
            // bytes of 2- and 4-byte voxels, Blosc's shuffle does.
            EXPECT_TRUE(used == c || used == Codec::None) << codecName(c) << " " << bytes;
            if (c == Codec::Blosc || c == Codec::Zstd) EXPECT_EQ(used, c) << bytes;
            if (used != Codec::None) EXPECT_LT(enc.size(), raw.size()) << codecName(c);
            std::vector<char> back(raw.size());
            decodeBrick(enc.data(), enc.size(), used, back.data(), back.size(), "test brick");
            EXPECT_EQ(back, raw) << codecName(c) << " " << bytes;
        }
    }
}

TEST(BrickCodec, BloscShufflesSixteenBitDataSmallerThanLz4) {
    const std::vector<char> raw = smoothBrick(2);
    std::vector<char> lz4, blosc;
    encodeBrick(raw.data(), raw.size(), Codec::Lz4, lz4, 2);
    encodeBrick(raw.data(), raw.size(), Codec::Blosc, blosc, 2);
    EXPECT_LT(double(blosc.size()), 0.95 * double(lz4.size()))
        << blosc.size() << " vs " << lz4.size();
    // The shuffle follows the voxel size: the same bytes taken as 1-byte voxels are not
    // shuffled and compress no better than plain LZ4 (plus Blosc's header).
    std::vector<char> asBytes;
    encodeBrick(raw.data(), raw.size(), Codec::Blosc, asBytes, 1);
    EXPECT_GT(asBytes.size(), blosc.size());
}

TEST(BrickCodec, IncompressibleBricksFallBackToRawBytes) {
    std::vector<char> raw(39304 * 2);
    uint32_t s = 7;
    for (char& b : raw) b = char((s = s * 1103515245u + 12345u) >> 23);
    std::vector<char> enc;
    EXPECT_EQ(encodeBrick(raw.data(), raw.size(), Codec::Blosc, enc, 2), Codec::None);
    EXPECT_EQ(enc, raw);
}

TEST(BrickCodec, DamagedBloscFramesAreRefusedNamingTheBrick) {
    const std::vector<char> raw = smoothBrick(2);
    std::vector<char> enc;
    ASSERT_EQ(encodeBrick(raw.data(), raw.size(), Codec::Blosc, enc, 2), Codec::Blosc);
    auto refused = [&](std::vector<char> bytes, size_t rawBytes) {
        try {
            std::vector<char> dst(rawBytes);
            decodeBrick(bytes.data(), bytes.size(), Codec::Blosc, dst.data(), dst.size(),
                        "brick (level 0, morton 0x7) of 'x.brk'");
        } catch (const FormatError& e) {
            return std::string(e.what()).find("morton 0x7") != std::string::npos;
        }
        return false;
    };
    // Cut short, shorter than a header, another brick size, a header claiming more bytes, and
    // the compressed bytes overwritten.
    EXPECT_TRUE(refused(std::vector<char>(enc.begin(), enc.end() - 100), raw.size()));
    EXPECT_TRUE(refused(std::vector<char>(enc.begin(), enc.begin() + 10), raw.size()));
    EXPECT_TRUE(refused(enc, raw.size() / 2));
    std::vector<char> big = enc;
    uint32_t n = uint32_t(raw.size() * 2);
    std::memcpy(&big[4], &n, 4);  // nbytes
    EXPECT_TRUE(refused(big, raw.size()));
    std::vector<char> garbage = enc;
    for (size_t i = 32; i < garbage.size(); ++i) garbage[i] = char(0xA5 ^ i);
    EXPECT_TRUE(refused(garbage, raw.size()));
}

}  // namespace
}  // namespace brickray
