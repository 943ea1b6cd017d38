// brickray slice STORE... --plane axial|coronal|sagittal|A,B,C,D [--at MM] -o slice.png: a
// slice through the fused scene (render/slice.h), sampled from the bricks at the level its
// pixel size needs.
#include "commands.h"
#include "core/log.h"
#include "ingest/file_io.h"
#include "render/annotations.h"
#include "render/image_io.h"
#include "render/slice.h"
#include "tools/scene.h"

namespace brickray::cli {

void addSliceOptions(CLI::App& app, SliceOptions& opts) {
    SliceOptions* o = &opts;
    addSceneOptions(app, o->scene);
    o->scene.modeFixed = false;  // --window applies (the first volume's grey window)
    app.add_option("--plane", o->plane,
                   "axial, coronal, sagittal (seen as --view inferior, anterior, left show "
                   "them), or A,B,C,D: the plane A x + B y + C z = D in world mm")
        ->capture_default_str();
    app.add_option("--at", o->at,
                   "axial/coronal/sagittal: world z/y/x of the plane in mm (default: the first "
                   "volume's centre)");
    app.add_option("--pixel", o->pixel,
                   "pixel size in mm (default: the first volume's finest voxel; --size instead "
                   "fits the slice into WxH)");
}

RenderImage sliceImage(const SliceOptions& opts, const CLI::App& app) {
    const SliceOptions* o = &opts;
    // The scene's 3D options have no meaning for a slice.
    for (const char* f :
         {"--view",          "--eye",        "--look-at",       "--up",          "--fov",
          "--ortho",         "--mode",       "--overlay",       "--overlay-iso", "--classify",
          "--step",          "--iso",        "--threshold",     "--gamma",       "--blend",
          "--drr-scale",     "--shade",      "--no-skip-cells", "--depth-cue",   "--ert",
          "--depth-opacity", "--iso-color",  "--clip",          "--clip-box",    "--slab",
          "--cut-plane",     "--gpu-budget", "--interp"})
        refuseUnless(app, f, false, "to a slice (a 3D render option)");
    if (given(app, "--pixel") && given(app, "--size"))
        throw UsageError("--pixel and --size: give one (the size follows from the pixel)");
    if (given(app, "--pixel") && !(o->pixel > 0))
        throw UsageError("--pixel must be a positive size in mm");
    Scene sc = buildScene(o->scene);
    uint32_t w = 0, h = 0;
    if (given(app, "--size")) {
        auto sz = parseTriple(o->scene.camera.size + "x1", "--size");
        w = uint32_t(sz[0]), h = uint32_t(sz[1]);
    }
    SlicePlane sp = slicePlane(sc.fusion, o->plane, o->at, w, h);
    if (o->pixel > 0) {
        // The same framing at the asked pixel size.
        const double f = sp.pixelMm / o->pixel;
        sp.camera.width = std::max(1u, uint32_t(std::lround(sp.camera.width * f)));
        sp.camera.height = std::max(1u, uint32_t(std::lround(sp.camera.height * f)));
        if (uint64_t(sp.camera.width) * sp.camera.height > 16384ull * 16384)
            throw UsageError(fmt::format("--pixel {}: the slice would be {}x{} pixels", o->pixel,
                                         sp.camera.width, sp.camera.height));
        sp.pixelMm = o->pixel;
        sp.camera.orthoHalfHeight = o->pixel * sp.camera.height / 2;
    }
    const PagerOptions po = pagerOptions(o->scene.budgets);
    RenderImage img = renderSlice(sc.fusion, sp, po.hostBudgetBytes / 4);
    // The colour bar of a slice is the first volume's grey window.
    TransferFunction grey;
    grey.points = {{sc.resolved.windowLo, 0, 0, 0, 1}, {sc.resolved.windowHi, 1, 1, 1, 1}};
    drawAnnotations(img, sp.camera, sc.annotations, grey);
    logInfo("{} slice {}x{} at {:.3g} mm per pixel", o->plane, img.width, img.height, sp.pixelMm);
    return img;
}

Run addSlice(CLI::App& app) {
    struct Opts {
        SliceOptions slice;
        std::string output;
    };
    auto o = std::make_shared<Opts>();
    addSliceOptions(app, o->slice);
    app.add_option("-o,--output", o->output, "output image (.png or .exr)")->required();
    return [o, &app]() -> int {
        if (!endsWith(o->output, ".png") && !endsWith(o->output, ".exr"))
            throw UsageError(fmt::format("'{}': output must be .png or .exr", o->output));
        RenderImage img = sliceImage(o->slice, app);
        writeImage(o->output, img);
        return 0;
    };
}

}  // namespace brickray::cli
