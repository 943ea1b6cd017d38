#pragma once
/// Intensity-based registration of a moving store onto a fixed one (Collignon, Viola-Wells,
/// Maes; Mattes' sampled mutual information): a world -> world matrix R such that the moving
/// volume's world R * affine * voxel lies on the fixed volume's. Coarse to fine over the
/// stores' own pyramids: each stage extracts one level of both stores (the finest level used is
/// the finest whose voxel count fits a budget, never the whole volume because it is large) and
/// maximises the metric over the transform's parameters by a compass (pattern) search whose
/// steps halve until they are below their tolerances. Metrics: Mattes mutual information (a
/// joint histogram of the fixed voxel's bin and the moving sample's partial-volume bins), its
/// normalised form (Studholme: (H(F) + H(M)) / H(F, M)) and normalised cross-correlation.
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "core/math.h"
#include "ingest/store_reader.h"

namespace brickray {

enum class RegMetric { MutualInformation, NormalisedMI, NormalisedCC };
RegMetric parseRegMetric(const std::string& name);  ///< mi, nmi, ncc; SettingError("metric")
const char* regMetricName(RegMetric m);

struct RegistrationOptions {
    int dof = 6;  ///< 6 rigid, 9 rigid + scales, 12 affine
    RegMetric metric = RegMetric::MutualInformation;
    int levels = 3;                 ///< pyramid stages, coarsest first, ending at the finest
    uint64_t maxVoxels = 8u << 20;  ///< the finest level used has at most this many voxels
    int bins = 32;                  ///< histogram bins per volume (MI, NMI)
    uint64_t maxSamples = 60000;    ///< fixed voxels sampled per stage (a regular subset)
    std::optional<Mat4> init;       ///< starting matrix; default: centres of mass aligned
    const Store* mask = nullptr;    ///< fixed voxels count only where this store is non-zero
};

/// One iteration of the search (for --json and progress).
struct RegistrationStep {
    int stage = 0, level = 0, iteration = 0;
    double metric = 0;           ///< the maximised value (MI in nats, NMI, NCC)
    std::vector<double> params;  ///< rotations (degrees), translations (mm), scales, shears
};

struct RegistrationResult {
    Mat4 matrix;  ///< world -> world, for render --transform MOVING=FILE
    std::vector<RegistrationStep> steps;
    double metric = 0;  ///< at the end, at the finest stage
};

/// Registers `moving` onto `fixed`. onStep (optional) sees every accepted iteration. Errors:
/// SettingError for bad options, Error when the volumes do not overlap.
RegistrationResult registerStores(const Store& fixed, const Store& moving,
                                  const RegistrationOptions& opts,
                                  const std::function<void(const RegistrationStep&)>& onStep = {});

/// A rigid motion about centre c: rotations (degrees, about x, then y, then z) and then a
/// translation t (mm), as the registration's parameters compose them.
Mat4 rigidAbout(const Vec3d& rotationDeg, const Vec3d& t, const Vec3d& c);

/// The rotation angle (degrees) of an affine's linear part and its translation at point c: how
/// far a matrix is from the identity (tests and reports).
double rotationDegrees(const Mat4& m);
double displacementMm(const Mat4& m, const Vec3d& c);

}  // namespace brickray
