#pragma once
/// Transfer functions: piecewise-linear RGBA over data values, with the slab thickness (mm) the
/// alpha refers to, an optional gradient-magnitude ramp (making a 2D TF value x |gradient|),
/// presets for CT and MRI, and the GPU tables built from them (1D, pre-integrated, 2D).
///
/// File format (JSON):
///   {"distance_mm": 1.0,
///    "points": [[value, r, g, b, a], ...],          // data units, colours and alpha in [0, 1]
///    "gradient": [[magnitude, factor], ...]}        // optional: data units per mm -> alpha factor
#include <array>
#include <limits>
#include <string>
#include <vector>

#include "ingest/store_format.h"

namespace brickray {

struct TfPoint {
    double value, r, g, b, a;
    bool operator==(const TfPoint&) const = default;
};

using Rgba = std::array<double, 4>;

struct TransferFunction {
    std::vector<TfPoint> points;                  ///< sorted by value (data units); at least one
    double distanceMm = 1.0;                      ///< alpha is the opacity of a slab this thick
    std::vector<std::array<double, 2>> gradient;  ///< (|g| data/mm, factor), sorted; may be empty
    std::string name;

    /// Piecewise-linear colour and alpha at v (data units); constant beyond the end points.
    Rgba eval(double v) const;
    /// Alpha factor for a gradient magnitude (1 when there is no gradient ramp).
    double gradientFactor(double magnitude) const;
    /// The largest alpha over [lo, hi] (data units).
    double maxAlpha(double lo, double hi) const;
    double lo() const { return points.front().value; }
    double hi() const { return points.back().value; }
    bool operator==(const TransferFunction&) const = default;
};

/// Parses the JSON text; errors name `source` and the problem.
TransferFunction parseTransferFunction(const std::string& json, const std::string& source);
/// A preset name (ct-bone, ct-soft, ct-vessels, mri, mri-brain, grey, hot, cool-warm, the
/// perceptual maps viridis, magma, inferno, plasma (render/colormaps.h; opacity as grey's), and
/// the single colours green, magenta, cyan, yellow, red, blue) or a file (ours, a ParaView
/// preset, a Slicer .vp). All but the CT presets place their ramps by the store's histogram.
TransferFunction loadTransferFunction(const std::string& nameOrPath, const StoreMeta& meta);
std::vector<std::string> transferFunctionPresets();
/// The default preset of channel c of a multi-channel input: its own colour when the input
/// names it (red, green, blue; grey for alpha), else green, magenta, cyan, yellow, red, blue,
/// then again.
std::string channelPreset(int64_t channel, const std::string& name = "");
std::string transferFunctionToJson(const TransferFunction& tf);

/// The value below which `fraction` of the level-0 voxels lie (data units), from the store's
/// histogram; background voxels are left out when excludeBackground.
double histogramPercentile(const StoreMeta& meta, double fraction, bool excludeBackground);

/// GPU tables in stored units (see shaders/include/render_layout.h): `entries` RGBA samples of
/// the 1D TF over [storedLo, storedHi] (end points exact), optionally a pre-integrated square
/// table of preintEntries^2 (premultiplied colour, alpha for distanceMm) and a 2D table of
/// entries x gradEntries over |g| in [0, gradHi] (stored units per mm).
struct TfTables {
    double storedLo = 0, storedHi = 1;
    double preintLengthMm = 0;  ///< the segment length the pre-integrated table is for
    uint32_t entries = 0, preintEntries = 0, gradEntries = 0;
    double gradHi = 1;
    /// Stored values at or below / at or above which the 1D table gives exactly its first /
    /// last entry (with half an entry to spare): where a MIP or MinIP's colour stops changing.
    double flatBelow = -std::numeric_limits<double>::infinity();
    double flatAbove = std::numeric_limits<double>::infinity();
    bool clearBelow = false, clearAbove = false;  ///< the first / last entry has alpha 0
    std::vector<std::array<float, 4>> data;       ///< 1D, then pre-integrated, then 2D
};
/// With pre-integration the tables span the data range too (a segment's end values must not
/// be clamped to the TF's points: that would change how much of it lies in a narrow feature),
/// and the square table is integrated for segments of preintLengthMm (0: the TF's distance),
/// the renderer's finest step, so only coarser steps are opacity-corrected.
TfTables buildTfTables(const TransferFunction& tf, const StoreMeta& meta, bool preintegrated,
                       bool twoD, uint32_t entries = 4096, uint32_t preintEntries = 256,
                       uint32_t gradEntries = 64, double preintLengthMm = 0);

/// Appends to `tables` the running count of visible entries of the `entries` RGBA entries from
/// `first` on: entries + 1 rows whose x is the number of entries before i with alpha > 0 (the
/// shaders' cell test, tfRangeInvisible in shaders/include/classify.glsl). Returns the index of
/// the first row appended.
uint32_t appendVisibleCounts(std::vector<std::array<float, 4>>& tables, size_t first,
                             uint32_t entries);

/// Where a classified extremum (MIP, MinIP) stops changing colour, in stored units: at or
/// below flatBelow (at or above flatAbove) every value gives the first (last) colour, and
/// that colour is transparent at or below clearBelow (at or above clearAbove; +-infinity where
/// it is not). From the 1D table `t`, or with `grey` from the grey window [wlo, whi] (stored;
/// reversed when the value scale is negative), with a hair of margin for float rounding.
struct ExtremumClamp {
    double flatBelow, flatAbove, clearBelow, clearAbove;
};
ExtremumClamp extremumClamp(const TfTables& t, bool grey, double wlo, double whi);

/// Pre-integrated colour (premultiplied) and alpha of a segment of length lengthMm whose value
/// goes linearly from sf to sb (data units), integrated numerically in double (steps substeps).
Rgba preintegrate(const TransferFunction& tf, double sf, double sb, double lengthMm, int steps);

}  // namespace brickray
