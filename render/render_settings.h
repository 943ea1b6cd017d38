#pragma once
/// What to render: compositing mode, classification, transfer function, camera, shading,
/// clipping. Values are data units unless a name says stored; lengths are world millimetres.
#include <array>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "ingest/store_format.h"
#include "render/camera.h"
#include "render/transfer_function.h"

namespace brickray {

enum class Mode { Dvr, Mip, MinIp, Average, Drr, Iso, Cvp, Mida, MipDvr, Depth };
enum class Classify { None, Post, PreIntegrated, TwoD, Pre };

Mode parseMode(const std::string& s);
const char* modeName(Mode m);
Classify parseClassify(const std::string& s);
const char* classifyName(Classify c);
/// All mode names, for help texts and errors.
std::string modeList();
/// Every mode, in the order of modeList (menus, the viewer's mode key).
const std::vector<Mode>& allModes();

/// A clip plane in world space: points with normal . x + offset >= 0 are kept.
struct ClipPlane {
    Vec3d normal{0, 0, 1};
    double offset = 0;
    bool operator==(const ClipPlane&) const = default;
};

/// The part of a volume one process of a distributed render draws: the box [lo, hi) in level-0
/// corner coordinates (voxel index + 0.5; the volume is [0, dims]). Rays take the samples of
/// their whole-volume lattice that lie in it, and leave what the sort-last composite needs
/// (shaders/include/render_layout.h, RenderPixel).
struct RenderRegion {
    Vec3d lo{0, 0, 0}, hi{0, 0, 0};
    bool operator==(const RenderRegion&) const = default;
};

struct Mesh;  // render/mesh.h

/// A triangle mesh drawn with the volume (hybrid rendering, README "Meshes in the volume"):
/// positions in world mm, a colour and an opacity (1: opaque, rays stop at it).
struct SceneMesh {
    std::shared_ptr<const Mesh> mesh;
    std::array<double, 4> color{0.9, 0.9, 0.9, 1};
    bool operator==(const SceneMesh&) const = default;
};

struct RenderSettings {
    Mode mode = Mode::Dvr;
    /// Post (default), PreIntegrated, TwoD or Pre; None = raw values through the grey window
    /// (the default of MIP, MinIP, average, CVP, DRR, iso and depth unless a TF is given).
    std::optional<Classify> classify;
    std::optional<TransferFunction> tf;  ///< default: the "mri" preset
    Camera camera;                       ///< also image size, LOD bias and step (level-0 voxels)
    std::optional<std::array<double, 2>> window;  ///< grey window; default: data range
    std::optional<double> iso;                    ///< iso / depth value; default window middle
    std::optional<double> threshold;              ///< CVP threshold; default window middle
    double midaGamma = 0;                         ///< [-1, 1]: DVR -> MIDA -> MIP
    double mipWeight = 0.5;                       ///< mip-dvr: weight of the MIP image
    std::optional<double> drrScale;  ///< mu per mm at the window's top; default 4 / diagonal
    bool shade = false;
    bool nearest = false;  ///< nearest-neighbour sampling instead of trilinear (comparison)
    /// Skip the min/max cells inside bricks that cannot change the image (off: comparison).
    bool skipCells = true;
    /// MIP and MinIP: march every ray to its end, so the depth (aux x, EXR Z) and scalar (aux
    /// z) are the true extremum's. Off (default): a ray stops once its extremum reaches the
    /// value past which the TF (or grey window) gives the same colour; the colour is the same.
    bool exactExtremum = false;
    /// Development only (bench render --ab): the raycaster's EXPERIMENT specialization
    /// constant, a shader path under evaluation; 0 in the product.
    uint32_t experiment = 0;
    double ambient = 0.3, diffuse = 0.7, specular = 0.25, shininess = 24;
    double depthCue = 0;             ///< p of T0 * exp(-p d), 1/mm; 0 = off
    double terminateOpacity = 0.99;  ///< early ray termination (DVR, depth)
    double depthOpacity = 0.5;       ///< accumulated opacity that defines the depth of a pixel
    std::array<double, 3> background{0, 0, 0};
    std::array<double, 3> isoColor{0.9, 0.85, 0.8};
    std::vector<ClipPlane> clips;        ///< at most 6 (boxes and slabs are expanded to planes)
    int capPlane = -1;                   ///< index in clips drawn as a cut face of original values
    std::optional<RenderRegion> region;  ///< distributed renders: this process's part
    /// Volumetric lighting of DVR samples (README "Shadows and ambient occlusion"): shadows
    /// from a directional light, and ambient occlusion by the TF's opacity within a radius.
    /// The raycaster takes both from a light grid it builds each frame from the resident
    /// bricks of one coarse level (see lightGridLevel); the reference marches exact rays.
    bool shadows = false;
    /// World direction towards the light; default above and behind the eye (up - forward).
    std::optional<Vec3d> light;
    /// AO: the unoccluded fraction of the directions, min(1, 2 mean transmittance) (relative
    /// to a half space: an open flat surface is unoccluded), the transmittance taken from one
    /// finest voxel (a surface's own boundary layer does not occlude it) out to the radius.
    bool ao = false;
    std::optional<double> aoRadiusMm;  ///< default: 3 cells of the light grid
    double aoStrength = 1;             ///< [0, 1]: how far occlusion darkens the ambient term
    uint32_t aoDirections = 14;        ///< 6 (axes), 14 (+ cube diagonals) or 26 (+ edges)
    /// The light grid's longest axis has at most this many nodes (8 ... 256).
    uint32_t lightResolution = 96;
    /// Meshes composited in depth order with the samples (dvr and iso): the first meshLayers
    /// surfaces along each ray (1 ... BRICKRAY_MAX_MESH_LAYERS, depth peeling), shaded (and
    /// lit, with shadows or ao) like the volume's samples.
    std::vector<SceneMesh> meshes;
    uint32_t meshLayers = 4;
    bool operator==(const RenderSettings&) const = default;
};

/// Settings with every default resolved against a store (window, iso, TF, DRR scale...).
struct ResolvedSettings {
    RenderSettings s;
    Classify classify = Classify::Post;
    TransferFunction tf;
    double windowLo = 0, windowHi = 1, iso = 0, threshold = 0, drrScale = 1;
    double cueOrigin = 0;  ///< distance (mm) from the eye where depth cueing starts
    /// Lighting (shadows or ao): the unit world direction towards the light (shadows), the AO
    /// radius (mm), and the light grid's level (lightGridLevel).
    Vec3d lightDir{0, 0, 0};
    double aoRadiusMm = 0;
    int lightLevel = 0;
    bool lit() const { return s.shadows || s.ao; }
};
ResolvedSettings resolveSettings(const RenderSettings& s, const StoreMeta& meta);
/// Whether --shade and --depth-cue act in a mode (dvr, mida, mip-dvr; iso is always shaded).
/// The GPU variants and the reference both follow this.
bool shadingApplies(Mode m);
/// Whether --shadows and --ao act in a mode (DVR through the light grid; iso by exact rays from
/// the hit).
bool lightingApplies(Mode m);
/// Whether meshes can be drawn in a mode (dvr and iso: the modes with a depth order).
bool meshesApply(Mode m);
/// The light grid's level: the finest whose longest axis has at most `resolution` voxels (the
/// coarsest level when none has).
int lightGridLevel(const StoreMeta& meta, uint32_t resolution);
/// Finest level-0 voxel edge (mm) of an affine: the shortest column of its 3x3 part.
double finestVoxelMm(const Mat4& worldFromVoxel);
/// The world directions of AO (unit): 6 axes, then the 8 cube diagonals, then the 12 edge
/// diagonals; AO over n directions takes the first n.
const std::array<Vec3d, 26>& aoDirectionTable();

/// World bounding box of a store's level-0 voxel corners.
std::array<Vec3d, 2> worldBounds(const StoreMeta& meta);
/// A camera that frames the whole volume from a named side (anterior, posterior, left,
/// right, superior, inferior; world axes as RAS) at the given size and field of view.
Camera defaultCamera(const StoreMeta& meta, const std::string& side, uint32_t width,
                     uint32_t height, double fovYDeg = 30);

/// At most 6 planes, none with a zero normal; throws SettingError("clips", ...).
void checkClipPlanes(const std::vector<ClipPlane>& clips);
/// Six planes keeping an axis-aligned world box [lo, hi].
std::vector<ClipPlane> boxPlanes(const Vec3d& lo, const Vec3d& hi);
/// Two planes keeping the slab |n . x - centre| <= thickness / 2 (n normalised).
std::vector<ClipPlane> slabPlanes(const Vec3d& normal, double centre, double thickness);

}  // namespace brickray
