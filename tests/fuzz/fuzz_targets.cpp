#include "tests/fuzz/fuzz_targets.h"

#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <vector>

#include "core/error.h"
#include "core/log.h"
#include "ingest/brick_codec.h"
#include "ingest/store_reader.h"
#include "ingest/volume_source.h"

namespace brickray::fuzz {

namespace {

/// This process's scratch folder, removed with its files when the process exits normally.
std::string scratchDir() {
    struct Dir {
        std::string path = std::filesystem::temp_directory_path().string() + "/brickray-fuzz-" +
                           std::to_string(::getpid());
        Dir() { std::filesystem::create_directories(path); }
        ~Dir() {
            std::error_code ec;
            std::filesystem::remove_all(path, ec);
        }
    };
    static Dir dir;
    return dir.path;
}

void writeFile(const std::string& path, const uint8_t* data, size_t size) {
    std::ofstream f(path, std::ios::binary | std::ios::trunc);
    f.write(reinterpret_cast<const char*>(data), std::streamsize(size));
}

/// Reads every voxel of a source whose volume is small (bigger claims are only opened).
void drain(VolumeSource& src) {
    const Vec3i d = src.info().dims;
    const uint64_t n = uint64_t(d[0]) * uint64_t(d[1]) * uint64_t(d[2]);
    if (n > (1u << 22)) return;
    std::vector<char> buf(n * dtypeBytes(src.info().dtype));
    src.read({{0, 0, 0}, d}, buf.data());
}

}  // namespace

Target targetFromName(const std::string& name) {
    if (name == "store") return Target::Store;
    if (name == "nifti") return Target::Nifti;
    if (name == "nrrd") return Target::Nrrd;
    if (name == "raw") return Target::Raw;
    if (name == "zarray") return Target::Zarray;
    if (name == "brick") return Target::Brick;
    throw UsageError("unknown fuzz target '" + name + "'");
}

void run(Target t, const uint8_t* data, size_t size) {
    setLogLevel(LogLevel::Silent);
    const std::string dir = scratchDir();
    try {
        SourceOptions o;
        o.memoryBudgetBytes = 64 << 20;
        o.tempDir = dir;
        switch (t) {
            case Target::Store: {
                std::string p = dir + "/in.brk";
                writeFile(p, data, size);
                auto s = Store::open(p);
                std::vector<char> brick(s->meta().brickBytes());
                for (int l = 0; l < s->meta().levelCount(); ++l)
                    for (const BrickRecord& r : s->records(l)) {
                        try {
                            s->readBrick(l, r, brick.data());
                        } catch (const Error&) {
                        }
                    }
                break;
            }
            case Target::Nifti: {
                std::string p = dir + "/in.nii";
                writeFile(p, data, size);
                auto src = openSource(p, o);
                drain(*src);
                break;
            }
            case Target::Nrrd: {
                std::string p = dir + "/in.nrrd";
                writeFile(p, data, size);
                auto src = openSource(p, o);
                drain(*src);
                break;
            }
            case Target::Raw: {
                // First 8 bytes choose dims and type; the rest is the file.
                if (size < 8) return;
                std::string p = dir + "/in.raw";
                writeFile(p, data + 8, size - 8);
                o.rawDims = {1 + data[0] % 64, 1 + data[1] % 64, 1 + data[2] % 64};
                const char* types[] = {"uint8",  "int8",  "uint16",  "int16",
                                       "uint32", "int32", "float32", "float64"};
                o.rawDType = types[data[3] % 8];
                o.bigEndian = data[4] & 1;
                o.rawOffset = data[5] % 16;
                auto src = openSource(p, o);
                drain(*src);
                break;
            }
            case Target::Brick: {
                // First byte: the codec (low 2 bits) and the voxel size of a 34^3 brick (bits
                // 2-3: 1, 2 or 4 bytes); the rest are the stored bytes.
                if (size < 1) return;
                const size_t rawBytes = size_t(34 * 34 * 34) << std::min((data[0] >> 2) & 3, 2);
                std::vector<char> dst(rawBytes);
                decodeBrick(data + 1, size - 1, Codec(data[0] & 3), dst.data(), rawBytes,
                            "fuzzed brick");
                break;
            }
            case Target::Zarray: {
                // The input is the .zarray JSON; one chunk file "0.0.0" holds a fixed pattern.
                std::string zd = dir + "/in.zarr";
                std::filesystem::remove_all(zd);
                std::filesystem::create_directories(zd);
                writeFile(zd + "/.zarray", data, size);
                const uint8_t chunk[64] = {1, 2, 3, 4, 5, 6, 7, 8};
                writeFile(zd + "/0.0.0", chunk, sizeof chunk);
                auto src = openSource(zd, o);
                drain(*src);
                break;
            }
        }
    } catch (const Error&) {
        // Rejected with a clear error: fine.
    }
}

}  // namespace brickray::fuzz
