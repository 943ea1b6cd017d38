#include "brick_codec.h"

#include <blosc.h>
#include <lz4.h>
#include <xxhash.h>
#include <zstd.h>

#include <cstring>

namespace brickray {

uint64_t checksum64(const void* data, size_t n) { return XXH3_64bits(data, n); }

Codec encodeBrick(const void* raw, size_t rawBytes, Codec preferred, std::vector<char>& out,
                  size_t typeSize) {
    if (preferred == Codec::Lz4) {
        out.resize(size_t(LZ4_compressBound(int(rawBytes))));
        int n = LZ4_compress_default(static_cast<const char*>(raw), out.data(), int(rawBytes),
                                     int(out.size()));
        if (n > 0 && size_t(n) < rawBytes) {
            out.resize(size_t(n));
            return Codec::Lz4;
        }
    } else if (preferred == Codec::Zstd) {
        out.resize(ZSTD_compressBound(rawBytes));
        size_t n = ZSTD_compress(out.data(), out.size(), raw, rawBytes, 3);
        if (!ZSTD_isError(n) && n < rawBytes) {
            out.resize(n);
            return Codec::Zstd;
        }
    } else if (preferred == Codec::Blosc && rawBytes <= size_t(BLOSC_MAX_BUFFERSIZE)) {
        // Byte shuffle (the voxels' first bytes, then their second bytes, ...) before LZ4:
        // the high bytes of 16-bit and float data form long runs, so it is both smaller and
        // faster than plain LZ4 there (README "Measured figures"). Blosc level 5 (Zarr's
        // default; LZ4 acceleration 5): on the 1024^3 uint16 volume 5% smaller than plain LZ4
        // at 2.1x its speed, where level 9 is 16% smaller at 1.3x. One thread per call: the
        // builder's threads call it.
        out.resize(rawBytes + BLOSC_MAX_OVERHEAD);
        int n = blosc_compress_ctx(5, BLOSC_SHUFFLE, typeSize, rawBytes, raw, out.data(),
                                   out.size(), BLOSC_LZ4_COMPNAME, 0, 1);
        if (n > 0 && size_t(n) < rawBytes) {
            out.resize(size_t(n));
            return Codec::Blosc;
        }
    }
    out.resize(rawBytes);
    std::memcpy(out.data(), raw, rawBytes);
    return Codec::None;
}

void decodeBrick(const void* stored, size_t storedBytes, Codec codec, void* dst, size_t rawBytes,
                 const std::string& what) {
    switch (codec) {
        case Codec::None:
            if (storedBytes != rawBytes)
                throw FormatError(fmt::format("decode {}: {} stored bytes, expected {}", what,
                                              storedBytes, rawBytes));
            std::memcpy(dst, stored, rawBytes);
            return;
        case Codec::Lz4: {
            int n = LZ4_decompress_safe(static_cast<const char*>(stored), static_cast<char*>(dst),
                                        int(storedBytes), int(rawBytes));
            if (n != int(rawBytes))
                throw FormatError(fmt::format("decode {}: LZ4 data is corrupt ({} of {} bytes)",
                                              what, n, rawBytes));
            return;
        }
        case Codec::Zstd: {
            size_t n = ZSTD_decompress(dst, rawBytes, stored, storedBytes);
            if (ZSTD_isError(n) || n != rawBytes)
                throw FormatError(fmt::format("decode {}: zstd data is corrupt ({})", what,
                                              ZSTD_isError(n) ? ZSTD_getErrorName(n) : "short"));
            return;
        }
        case Codec::Blosc: {
            // The frame's own sizes must be this brick's before Blosc reads past its header:
            // blosc_cbuffer_validate refuses a buffer shorter than a header or of another
            // size than the header's frame size; the decoded size is checked here.
            size_t nbytes = 0;
            if (blosc_cbuffer_validate(stored, storedBytes, &nbytes) != 0 || nbytes != rawBytes)
                throw FormatError(
                    fmt::format("decode {}: Blosc frame is corrupt (bad header)", what));
            int n = blosc_decompress_ctx(stored, dst, rawBytes, 1);
            if (n != int(rawBytes))
                throw FormatError(fmt::format("decode {}: Blosc data is corrupt", what));
            return;
        }
    }
    throw FormatError(fmt::format("decode {}: unknown codec {}", what, int(codec)));
}

}  // namespace brickray
