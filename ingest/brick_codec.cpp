#include "brick_codec.h"

#include <lz4.h>
#include <xxhash.h>
#include <zstd.h>

#include <cstring>

namespace brickray {

uint64_t checksum64(const void* data, size_t n) { return XXH3_64bits(data, n); }

Codec encodeBrick(const void* raw, size_t rawBytes, Codec preferred, std::vector<char>& out) {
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
    }
    throw FormatError(fmt::format("decode {}: unknown codec {}", what, int(codec)));
}

}  // namespace brickray
