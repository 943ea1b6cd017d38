#pragma once
/// Per-brick compression (none / LZ4 / zstd) and the checksum used by the index.
#include <cstdint>
#include <vector>

#include "store_format.h"

namespace brickray {

/// XXH3-64 of bytes.
uint64_t checksum64(const void* data, size_t n);

/// Encodes raw brick bytes (voxels of typeSize bytes) with the preferred codec; falls back to
/// Codec::None when compression does not make the brick smaller. Returns the codec actually
/// used. Codec::Blosc: a Blosc frame, the voxels' bytes shuffled (typeSize), LZ4 inside.
Codec encodeBrick(const void* raw, size_t rawBytes, Codec preferred, std::vector<char>& out,
                  size_t typeSize);

/// Decodes stored bytes into dst (exactly rawBytes). Throws FormatError with `what` (e.g.
/// "brick (level 2, morton 0x1f3) of 'x.brk'") in the message when the data does not decode.
void decodeBrick(const void* stored, size_t storedBytes, Codec codec, void* dst, size_t rawBytes,
                 const std::string& what);

}  // namespace brickray
