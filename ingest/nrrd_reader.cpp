// NRRD (.nrrd attached, .nhdr detached) input. Teem parses the header (type, sizes, space
// directions and origin, encoding, endianness, data file, skips); voxels are then streamed by
// RasterSource from the located data start, since Teem itself reads whole arrays into memory.
#include <teem/nrrd.h>

#include <cstdio>
#include <filesystem>
#include <memory>
#include <vector>

#include "raster_source.h"
#include "readers.h"

namespace brickray {

namespace {

std::string biffText() {
    char* err = biffGetDone(NRRD);
    std::string s = err ? err : "";
    free(err);
    while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
    for (auto& c : s)
        if (c == '\n') c = ' ';
    return s;
}

/// Byte offset just past the blank line that ends an attached NRRD header.
uint64_t attachedDataOffset(const std::string& path) {
    File f = File::openRead(path);
    const size_t kMax = 1 << 20;
    std::vector<char> buf(std::min<uint64_t>(kMax, f.size()));
    size_t n = f.readSomeAt(buf.data(), buf.size(), 0);
    for (size_t i = 0; i + 1 < n; ++i) {
        if (buf[i] == '\n' && buf[i + 1] == '\n') return i + 2;
        if (buf[i] == '\n' && buf[i + 1] == '\r' && i + 2 < n && buf[i + 2] == '\n') return i + 3;
    }
    throw FormatError(fmt::format("'{}': NRRD header has no blank line before the data", path));
}

uint64_t skipLines(const std::string& path, uint64_t offset, unsigned lines) {
    if (lines == 0) return offset;
    File f = File::openRead(path);
    std::vector<char> buf(64 << 10);
    unsigned seen = 0;
    while (true) {
        size_t n = f.readSomeAt(buf.data(), buf.size(), offset);
        if (n == 0) throw FormatError(fmt::format("'{}': line skip runs past the end", path));
        for (size_t i = 0; i < n; ++i)
            if (buf[i] == '\n' && ++seen == lines) return offset + i + 1;
        offset += n;
    }
}

}  // namespace

std::unique_ptr<VolumeSource> openNrrd(const std::string& path, const SourceOptions& opts) {
    if (!fileExists(path)) throw IoError(fmt::format("open '{}': No such file or directory", path));
    std::unique_ptr<Nrrd, Nrrd* (*)(Nrrd*)> nrrd(nrrdNew(), nrrdNuke);
    std::unique_ptr<NrrdIoState, NrrdIoState* (*)(NrrdIoState*)> nio(nrrdIoStateNew(),
                                                                     nrrdIoStateNix);
    nio->skipData = AIR_TRUE;
    if (nrrdLoad(nrrd.get(), path.c_str(), nio.get()))
        throw FormatError(fmt::format("'{}': not a readable NRRD header: {}", path, biffText()));

    // Axes: 3 spatial axes, optionally with leading or trailing axes of size 1.
    std::vector<int> spatial;
    for (unsigned a = 0; a < nrrd->dim; ++a)
        if (nrrd->axis[a].size > 1 || nrrd->dim <= 3) spatial.push_back(int(a));
    if (spatial.size() > 3)
        throw FormatError(
            fmt::format("'{}': NRRD has {} non-singleton axes; only scalar 3D "
                        "volumes are supported",
                        path, spatial.size()));
    FileElem elem;
    switch (nrrd->type) {
        case nrrdTypeUChar:
            elem = FileElem::U8;
            break;
        case nrrdTypeChar:
            elem = FileElem::I8;
            break;
        case nrrdTypeUShort:
            elem = FileElem::U16;
            break;
        case nrrdTypeShort:
            elem = FileElem::I16;
            break;
        case nrrdTypeUInt:
            elem = FileElem::U32;
            break;
        case nrrdTypeInt:
            elem = FileElem::I32;
            break;
        case nrrdTypeFloat:
            elem = FileElem::F32;
            break;
        case nrrdTypeDouble:
            elem = FileElem::F64;
            break;
        default:
            throw FormatError(fmt::format("'{}': unsupported NRRD type {}", path,
                                          airEnumStr(nrrdType, nrrd->type)));
    }
    VolumeInfo info;
    info.dims = {1, 1, 1};
    for (size_t s = 0; s < spatial.size(); ++s) info.dims[s] = int64_t(nrrd->axis[spatial[s]].size);
    info.sourcePath = path;
    info.sourceFormat = "nrrd";

    // Affine: space directions + origin; LPS spaces are flipped into RAS (NIfTI's convention).
    Mat4 m;
    if (nrrd->spaceDim >= 3) {
        double flip[3] = {1, 1, 1};
        if (nrrd->space == nrrdSpaceLeftPosteriorSuperior ||
            nrrd->space == nrrdSpaceLeftPosteriorSuperiorTime ||
            nrrd->space == nrrdSpaceScannerXYZ) {
            flip[0] = flip[1] = -1;
        } else if (nrrd->space == nrrdSpaceLeftAnteriorSuperior) {
            flip[0] = -1;
        }
        for (size_t s = 0; s < 3; ++s) {
            for (int r = 0; r < 3; ++r) {
                double v = s < spatial.size() ? nrrd->axis[spatial[s]].spaceDirection[r] : 0;
                m(r, int(s)) = std::isfinite(v) ? v * flip[r] : (r == int(s) ? 1 : 0);
            }
        }
        for (int r = 0; r < 3; ++r)
            m(r, 3) = std::isfinite(nrrd->spaceOrigin[r]) ? nrrd->spaceOrigin[r] * flip[r] : 0;
    } else {
        for (size_t s = 0; s < spatial.size(); ++s) {
            double sp = nrrd->axis[spatial[s]].spacing;
            m(int(s), int(s)) = std::isfinite(sp) && sp > 0 ? sp : 1;
        }
    }
    info.affine = m;

    // Encoding and data location.
    std::string enc = nio->encoding ? nio->encoding->name : "?";
    bool gz = false;
    if (enc == "gzip")
        gz = true;
    else if (enc != "raw")
        throw FormatError(
            fmt::format("'{}': unsupported NRRD encoding '{}' (raw and gzip are)", path, enc));
    std::string dataPath = path;
    uint64_t offset = 0;
    unsigned nFiles = nio->dataFNArr ? nio->dataFNArr->len : 0;
    if (nFiles > 1)
        throw FormatError(
            fmt::format("'{}': NRRD with {} data files is not supported", path, nFiles));
    if (nFiles == 1) {
        std::filesystem::path p(nio->dataFN[0]);
        if (p.is_relative()) p = std::filesystem::path(parentDirectory(path)) / p;
        dataPath = p.string();
    } else {
        offset = attachedDataOffset(path);
    }
    offset = skipLines(dataPath, offset, nio->lineSkip);
    const uint64_t bytes =
        uint64_t(info.dims[0]) * info.dims[1] * info.dims[2] * fileElemBytes(elem);
    if (nio->byteSkip == -1) {
        if (gz) throw FormatError(fmt::format("'{}': byte skip -1 is not allowed with gzip", path));
        uint64_t size = File::openRead(dataPath).size();
        if (size < bytes)
            throw FormatError(fmt::format("'{}': data file '{}' has {} bytes, header needs {}",
                                          path, dataPath, size, bytes));
        offset = size - bytes;
    } else if (!gz) {
        offset += uint64_t(nio->byteSkip);
    } else if (nio->byteSkip > 0) {
        throw FormatError(fmt::format("'{}': byte skip with gzip encoding is not supported", path));
    }
    info.sourceFile = dataPath;
    bool swap =
        fileElemBytes(elem) > 1 && nio->endian != airEndianUnknown && nio->endian != airMyEndian();
    return openRasterFile(info, elem, swap, dataPath, offset, gz, opts);
}

}  // namespace brickray
