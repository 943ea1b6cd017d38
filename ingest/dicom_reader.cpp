#include "dicom_reader.h"

#include <gdcmDirectory.h>
#include <gdcmImageHelper.h>
#include <gdcmImageReader.h>
#include <gdcmReader.h>
#include <gdcmStringFilter.h>
#include <gdcmTrace.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>

#include "core/log.h"
#include "raster_source.h"

namespace brickray {

namespace {

namespace fs = std::filesystem;

/// GDCM's diagnostics while a folder is read: GDCM prints each to stderr, once per slice
/// (hundreds for one series). In this scope they are captured instead, and on leaving it each
/// distinct message is logged once through our logging (info: -q silences them) with how
/// often it came. Scopes nest (openDicom lists the series first); the outermost one logs.
/// Outside every scope GDCM prints nothing.
class GdcmDiagnostics {
  public:
    explicit GdcmDiagnostics(std::string what) : mWhat(std::move(what)) {
        if (sDepth++ == 0) {
            sCaptured.str("");
            gdcm::Trace::SetStream(sCaptured);
        }
    }
    ~GdcmDiagnostics() {
        if (--sDepth > 0) return;
        gdcm::Trace::SetStream(sDiscard);
        report(mWhat, sCaptured.str());
    }
    GdcmDiagnostics(const GdcmDiagnostics&) = delete;
    GdcmDiagnostics& operator=(const GdcmDiagnostics&) = delete;

  private:
    /// GDCM's messages are blocks "Warning: In FILE, line N, function F\nTEXT\n\n".
    static void report(const std::string& what, const std::string& text) {
        std::vector<std::pair<std::string, int>> messages;  // in order of first appearance
        std::istringstream in(text);
        std::string line, kind, body;
        auto flush = [&] {
            if (!body.empty()) {
                const std::string m = kind + body;
                auto it = std::find_if(messages.begin(), messages.end(),
                                       [&](const auto& e) { return e.first == m; });
                if (it == messages.end())
                    messages.emplace_back(m, 1);
                else
                    ++it->second;
            }
            kind.clear();
            body.clear();
        };
        while (std::getline(in, line)) {
            if (line.empty()) {
                flush();
                continue;
            }
            const size_t at = line.find(": In ");
            if (kind.empty() && body.empty() && at != std::string::npos && at < 8) {
                kind = line.substr(0, at) + ": ";  // "Warning: ", "Error: "
                continue;
            }
            body += (body.empty() ? "" : " ") + line;
        }
        flush();
        for (const auto& [m, n] : messages)
            logInfo("'{}': GDCM {}{}", what, m, n > 1 ? fmt::format(" ({} times)", n) : "");
    }
    std::string mWhat;
    static inline int sDepth = 0;
    static inline std::ostringstream sCaptured, sDiscard;
};

bool hasDicomPreamble(const std::string& path) {
    std::ifstream f(path, std::ios::binary);
    char buf[132] = {};
    f.read(buf, 132);
    return f.gcount() == 132 && std::memcmp(buf + 128, "DICM", 4) == 0;
}

std::vector<std::string> candidateFiles(const std::string& dir) {
    std::vector<std::string> out;
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(dir, ec))
        if (e.is_regular_file() && hasDicomPreamble(e.path().string()))
            out.push_back(e.path().string());
    std::sort(out.begin(), out.end());
    return out;
}

struct SliceHeader {
    std::string file, uid, description, modality;
    std::vector<unsigned int> dims;
    std::vector<double> origin, cosines, spacing, rescale;
    gdcm::PixelFormat pixel;
};

SliceHeader readHeader(const std::string& file) {
    // GDCM versions differ on a classic MR image's RescaleSlope/Intercept (older ones return
    // 1/0, leaving the values silently wrong; 3.0.21 applies them with a warning per slice):
    // always read them.
    gdcm::ImageHelper::SetForceRescaleInterceptSlope(true);
    gdcm::Reader r;
    r.SetFileName(file.c_str());
    if (!r.ReadUpToTag(gdcm::Tag(0x7fe0, 0x0010)))
        throw FormatError(fmt::format("'{}': not a readable DICOM file", file));
    const gdcm::File& f = r.GetFile();
    SliceHeader h;
    h.file = file;
    gdcm::StringFilter sf;
    sf.SetFile(f);
    auto str = [&](uint16_t g, uint16_t e) {
        std::string s = sf.ToString(gdcm::Tag(g, e));
        while (!s.empty() && (s.back() == ' ' || s.back() == '\0')) s.pop_back();
        return s;
    };
    h.uid = str(0x0020, 0x000e);
    h.description = str(0x0008, 0x103e);
    h.modality = str(0x0008, 0x0060);
    h.dims = gdcm::ImageHelper::GetDimensionsValue(f);
    h.origin = gdcm::ImageHelper::GetOriginValue(f);
    h.cosines = gdcm::ImageHelper::GetDirectionCosinesValue(f);
    h.spacing = gdcm::ImageHelper::GetSpacingValue(f);
    h.rescale = gdcm::ImageHelper::GetRescaleInterceptSlopeValue(f);
    h.pixel = gdcm::ImageHelper::GetPixelFormatValue(f);
    if (h.dims.size() < 2 || h.origin.size() < 3 || h.cosines.size() < 6 || h.spacing.size() < 2)
        throw FormatError(fmt::format("'{}': incomplete image geometry", file));
    return h;
}

/// Rescaled voxels (raw * slope + intercept) from the decoded raw stream.
class RescaledSource : public VolumeSource {
  public:
    RescaledSource(VolumeInfo info, FileElem elem, double slope, double intercept,
                   std::shared_ptr<SpilledStream> stream)
        : mInfo(std::move(info)),
          mElem(elem),
          mSlope(slope),
          mIntercept(intercept),
          mStream(std::move(stream)) {}
    const VolumeInfo& info() const override { return mInfo; }
    bool threadSafe() const override { return true; }
    void read(const Box3& box, void* dst) override {
        const size_t fe = fileElemBytes(mElem);
        std::vector<char> raw(box.count() * fe);
        readBoxFromRaster(mInfo.dims, fe, box, raw.data(),
                          [&](uint64_t off, size_t n, void* d) { mStream->readAt(d, n, off); });
        auto convert = [&](auto srcTag) {
            using S = decltype(srcTag);
            const S* s = reinterpret_cast<const S*>(raw.data());
            dispatchDType(mInfo.dtype, [&](auto dstTag) {
                using D = decltype(dstTag);
                D* d = static_cast<D*>(dst);
                for (size_t i = 0; i < box.count(); ++i) {
                    double v = double(s[i]) * mSlope + mIntercept;
                    if constexpr (std::is_floating_point_v<D>)
                        d[i] = D(v);
                    else
                        d[i] = D(std::lround(v));
                }
            });
        };
        switch (mElem) {
            case FileElem::U8:
                convert(uint8_t{});
                break;
            case FileElem::I8:
                convert(int8_t{});
                break;
            case FileElem::U16:
                convert(uint16_t{});
                break;
            case FileElem::I16:
                convert(int16_t{});
                break;
            case FileElem::U32:
                convert(uint32_t{});
                break;
            default:
                convert(int32_t{});
                break;
        }
    }

  private:
    VolumeInfo mInfo;
    FileElem mElem;
    double mSlope, mIntercept;
    std::shared_ptr<SpilledStream> mStream;
};

}  // namespace

bool looksLikeDicomFolder(const std::string& dir) {
    std::error_code ec;
    if (!fs::is_directory(dir, ec)) return false;
    for (const auto& e : fs::directory_iterator(dir, ec))
        if (e.is_regular_file() && hasDicomPreamble(e.path().string())) return true;
    return false;
}

std::vector<DicomSeriesInfo> listDicomSeries(const std::string& dir) {
    GdcmDiagnostics diagnostics(dir);
    std::map<std::string, DicomSeriesInfo> bySeries;
    for (const std::string& file : candidateFiles(dir)) {
        SliceHeader h = readHeader(file);
        DicomSeriesInfo& s = bySeries[h.uid];
        s.uid = h.uid;
        s.description = h.description;
        s.modality = h.modality;
        s.rows = h.dims[1];
        s.columns = h.dims[0];
        s.frames += h.dims.size() > 2 ? h.dims[2] : 1;
        s.files.push_back(file);
    }
    std::vector<DicomSeriesInfo> out;
    for (auto& [uid, s] : bySeries) out.push_back(std::move(s));
    std::sort(out.begin(), out.end(), [](const DicomSeriesInfo& a, const DicomSeriesInfo& b) {
        return a.frames > b.frames;
    });
    return out;
}

std::unique_ptr<VolumeSource> openDicom(const std::string& dir, const SourceOptions& opts,
                                        const DicomOptions& dopts) {
    GdcmDiagnostics diagnostics(dir);
    std::vector<DicomSeriesInfo> series = listDicomSeries(dir);
    if (series.empty()) throw FormatError(fmt::format("'{}': no DICOM files", dir));
    const DicomSeriesInfo* chosen = nullptr;
    if (!dopts.seriesUid.empty()) {
        for (const auto& s : series)
            if (s.uid == dopts.seriesUid) chosen = &s;
        if (!chosen)
            throw UsageError(fmt::format("'{}': no series '{}' (see brickray info {})", dir,
                                         dopts.seriesUid, dir));
    } else if (series.size() > 1) {
        throw SettingError("seriesUid", fmt::format(": '{}' holds {} series; choose one by its "
                                                    "UID (list them with brickray info {})",
                                                    dir, series.size(), dir));
    } else {
        chosen = &series[0];
    }
    // Headers of every slice; geometry must agree.
    std::vector<SliceHeader> slices;
    for (const std::string& f : chosen->files) slices.push_back(readHeader(f));
    const SliceHeader& h0 = slices[0];
    for (const SliceHeader& h : slices) {
        if (h.dims[0] != h0.dims[0] || h.dims[1] != h0.dims[1])
            throw FormatError(fmt::format(
                "'{}': mixed image sizes in series {}: {}x{} in '{}', "
                "{}x{} in '{}'",
                dir, chosen->uid, h0.dims[0], h0.dims[1], h0.file, h.dims[0], h.dims[1], h.file));
        for (int i = 0; i < 6; ++i)
            if (std::abs(h.cosines[size_t(i)] - h0.cosines[size_t(i)]) > 1e-4)
                throw FormatError(
                    fmt::format("'{}': mixed orientations in series {} ('{}' vs "
                                "'{}')",
                                dir, chosen->uid, h0.file, h.file));
        if (!(h.pixel == h0.pixel) || h.pixel.GetSamplesPerPixel() != 1)
            throw FormatError(
                fmt::format("'{}': '{}' has another or a non-scalar pixel format", dir, h.file));
        if (h.rescale.size() < 2 || h.rescale[0] != h0.rescale[0] || h.rescale[1] != h0.rescale[1])
            throw FormatError(fmt::format("'{}': slices disagree on RescaleSlope/Intercept", dir));
    }
    Vec3d row{h0.cosines[0], h0.cosines[1], h0.cosines[2]};
    Vec3d col{h0.cosines[3], h0.cosines[4], h0.cosines[5]};
    Vec3d normal = cross(row, col);
    const bool multiFrame = slices.size() == 1 && h0.dims.size() > 2 && h0.dims[2] > 1;
    double sliceSpacing = 1;
    if (!multiFrame) {
        std::sort(slices.begin(), slices.end(), [&](const SliceHeader& a, const SliceHeader& b) {
            return dot({a.origin[0], a.origin[1], a.origin[2]}, normal) <
                   dot({b.origin[0], b.origin[1], b.origin[2]}, normal);
        });
        std::vector<double> pos;
        for (const auto& s : slices)
            pos.push_back(dot({s.origin[0], s.origin[1], s.origin[2]}, normal));
        if (slices.size() > 1) {
            std::vector<double> gaps;
            for (size_t i = 1; i < pos.size(); ++i) gaps.push_back(pos[i] - pos[i - 1]);
            std::vector<double> sorted = gaps;
            std::sort(sorted.begin(), sorted.end());
            double median = sorted[sorted.size() / 2];
            if (!(median > 1e-6))
                throw FormatError(
                    fmt::format("'{}': slices share a position (duplicate slices)", dir));
            for (size_t i = 0; i < gaps.size(); ++i) {
                if (std::abs(gaps[i] - median) > 0.01 * median + 1e-4 && !dopts.allowUneven)
                    throw FormatError(
                        fmt::format(
                            "'{}': uneven slice spacing: {:.4g} mm between '{}' (at {:.4g} mm) and "
                            "'{}' "
                            "(at {:.4g} mm), {:.4g} mm elsewhere{}",
                            dir, gaps[i], fs::path(slices[i].file).filename().string(), pos[i],
                            fs::path(slices[i + 1].file).filename().string(), pos[i + 1], median,
                            gaps[i] > 1.5 * median
                                ? fmt::format("; about {} slice(s) missing",
                                              int(std::round(gaps[i] / median)) - 1)
                                : std::string()),
                        {"allowUneven"}, "to accept");
            }
            sliceSpacing = (pos.back() - pos.front()) / double(pos.size() - 1);
        } else if (h0.spacing.size() > 2 && h0.spacing[2] > 0) {
            sliceSpacing = h0.spacing[2];
        }
    } else {
        sliceSpacing = h0.spacing.size() > 2 && h0.spacing[2] > 0 ? h0.spacing[2] : 1;
    }
    // Stored type: rescaled values (HU for CT) as int16 when exact, else float32.
    const double intercept = h0.rescale[0], slope = h0.rescale[1];
    FileElem fileElem;
    switch (h0.pixel.GetScalarType()) {
        case gdcm::PixelFormat::UINT8:
            fileElem = FileElem::U8;
            break;
        case gdcm::PixelFormat::INT8:
            fileElem = FileElem::I8;
            break;
        case gdcm::PixelFormat::UINT16:
            fileElem = FileElem::U16;
            break;
        case gdcm::PixelFormat::INT16:
            fileElem = FileElem::I16;
            break;
        case gdcm::PixelFormat::UINT32:
            fileElem = FileElem::U32;
            break;
        case gdcm::PixelFormat::INT32:
            fileElem = FileElem::I32;
            break;
        default:
            throw FormatError(fmt::format("'{}': unsupported DICOM pixel format {}", dir,
                                          h0.pixel.GetScalarTypeAsString()));
    }
    const bool identity = slope == 1 && intercept == 0;

    VolumeInfo info;
    info.dims = {int64_t(h0.dims[0]), int64_t(h0.dims[1]),
                 multiFrame ? int64_t(h0.dims[2]) : int64_t(slices.size())};
    validateDims(info.dims, dir);
    info.sourcePath = dir;
    info.sourceFormat = "dicom";
    // Affine in RAS: DICOM patient space is LPS. Column index i runs along the row direction
    // with the column spacing; row index j along the column direction.
    const double dx = h0.spacing[0], dy = h0.spacing[1];
    Mat4 m;
    for (int r = 0; r < 3; ++r) {
        double flip = r < 2 ? -1 : 1;
        m(r, 0) = flip * row[size_t(r)] * dx;
        m(r, 1) = flip * col[size_t(r)] * dy;
        m(r, 2) = flip * normal[size_t(r)] * sliceSpacing;
        m(r, 3) = flip * h0.origin[size_t(r)];
    }
    info.affine = m;

    // Decode every slice once, in order, into memory or a spill file within the budget, keeping
    // the raw values and their range (the stored type depends on the rescaled range).
    const uint64_t planeVoxels = uint64_t(info.dims[0]) * uint64_t(info.dims[1]);
    const size_t fe = fileElemBytes(fileElem);
    const uint64_t total = planeVoxels * uint64_t(info.dims[2]) * fe;
    size_t next = 0;
    std::vector<char> pending;
    size_t pendingUsed = 0;
    double rawMin = std::numeric_limits<double>::infinity(), rawMax = -rawMin;
    auto scan = [&](auto tag, const std::vector<char>& raw) {
        using S = decltype(tag);
        const S* p = reinterpret_cast<const S*>(raw.data());
        for (size_t i = 0; i < raw.size() / sizeof(S); ++i) {
            rawMin = std::min(rawMin, double(p[i]));
            rawMax = std::max(rawMax, double(p[i]));
        }
    };
    auto readFn = [&](void* dst, size_t n) -> size_t {
        size_t done = 0;
        while (done < n) {
            if (pendingUsed == pending.size()) {
                if (next >= slices.size()) break;
                gdcm::ImageReader ir;
                ir.SetFileName(slices[next].file.c_str());
                if (!ir.Read())
                    throw FormatError(
                        fmt::format("'{}': cannot decode pixel data", slices[next].file));
                const gdcm::Image& img = ir.GetImage();
                pending.resize(img.GetBufferLength());
                if (!img.GetBuffer(pending.data()))
                    throw FormatError(
                        fmt::format("'{}': cannot decode pixel data (transfer "
                                    "syntax not supported?)",
                                    slices[next].file));
                switch (fileElem) {
                    case FileElem::U8:
                        scan(uint8_t{}, pending);
                        break;
                    case FileElem::I8:
                        scan(int8_t{}, pending);
                        break;
                    case FileElem::U16:
                        scan(uint16_t{}, pending);
                        break;
                    case FileElem::I16:
                        scan(int16_t{}, pending);
                        break;
                    case FileElem::U32:
                        scan(uint32_t{}, pending);
                        break;
                    default:
                        scan(int32_t{}, pending);
                        break;
                }
                pendingUsed = 0;
                ++next;
            }
            size_t c = std::min(n - done, pending.size() - pendingUsed);
            std::memcpy(static_cast<char*>(dst) + done, pending.data() + pendingUsed, c);
            pendingUsed += c;
            done += c;
        }
        return done;
    };
    auto stream = std::make_shared<SpilledStream>(total, opts.memoryBudgetBytes / 4, opts.tempDir,
                                                  dir, readFn);
    // Stored type: the raw type when there is no rescale; int16 when the rescaled values are
    // integers that fit (CT in Hounsfield units); float32 otherwise.
    const bool integral = slope == std::round(slope) && intercept == std::round(intercept);
    const double r0 = rawMin * slope + intercept, r1 = rawMax * slope + intercept;
    DType stored;
    if (identity)
        stored = storedTypeFor(fileElem);
    else if (integral && std::min(r0, r1) >= -32768 && std::max(r0, r1) <= 32767)
        stored = DType::Int16;
    else
        stored = DType::Float32;
    info.dtype = stored;
    if (!identity)
        info.notes.push_back(
            fmt::format("RescaleSlope {} / RescaleIntercept {} applied ({} stored)", slope,
                        intercept, dtypeName(stored)));
    if (identity) {
        SpilledStream* sp = stream.get();
        return std::make_unique<RasterSource>(
            std::move(info), fileElem, false,
            [sp](uint64_t off, size_t n, void* d) { sp->readAt(d, n, off); }, stream);
    }
    return std::make_unique<RescaledSource>(std::move(info), fileElem, slope, intercept, stream);
}

}  // namespace brickray
