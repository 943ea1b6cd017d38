// Fusion: registration (a marker lands on its predicted
// pixel), fused renders of real data (Colin27 + AAL, + a PET-like volume) against the CPU
// double-precision reference, label ids never blended, the shared budget never exceeded, and
// one fused volume costing nothing extra.
#include "render/fusion.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "core/morton.h"
#include "ingest/pyramid_builder.h"
#include "ingest/synthetic_source.h"
#include "ingest/test_support.h"
#include "render/fusion_reference.h"

namespace brickray {
namespace {

using testing_support::buildTestStore;
using testing_support::FunctionSource;

const char* kTemplates = "/usr/share/mricron/templates/";

class Fusion : public testing::Test {
  protected:
    static void SetUpTestSuite() {
        if (!vk::Context::available()) return;
        sCtx = new vk::Context();
    }
    static void TearDownTestSuite() {
        delete sCtx;
        sCtx = nullptr;
    }
    void SetUp() override {
        if (!sCtx) GTEST_SKIP() << "no Vulkan device";
    }
    static std::unique_ptr<Store> build(VolumeSource& src, const std::string& name, int B) {
        return Store::open(buildTestStore(src, name, B));
    }
    static std::unique_ptr<Store> ingest(const std::string& spec, const std::string& name,
                                         int B = 32) {
        auto src = openSource(spec, SourceOptions{});
        return build(*src, name, B);
    }
    static vk::Context* sCtx;
};
vk::Context* Fusion::sCtx = nullptr;

/// An orthographic camera looking down -z at centre, `half` mm half height.
Camera topCamera(const Vec3d& centre, double half, uint32_t size) {
    Camera v;
    v.eye = {centre[0], centre[1], centre[2] + 500};
    v.lookAt = centre;
    v.up = {0, 1, 0};
    v.orthoHalfHeight = half;
    v.width = v.height = size;
    v.lodBias = 0;
    v.stepVoxels = 0.25;
    return v;
}

/// The pixel a world point projects to under an orthographic view (column, row).
std::array<double, 2> project(const Camera& v, const Vec3d& p) {
    Vec3d fwd = sub(v.lookAt, v.eye);
    fwd = scale(fwd, 1 / norm(fwd));
    Vec3d right = cross(fwd, v.up);
    right = scale(right, 1 / norm(right));
    const Vec3d up = cross(right, fwd);
    const double pixel = 2 * v.orthoHalfHeight / v.height;
    const Vec3d d = sub(p, v.eye);
    return {dot(d, right) / pixel + v.width / 2.0 - 0.5,
            -dot(d, up) / pixel + v.height / 2.0 - 0.5};
}

std::array<uint32_t, 2> brightest(const RenderImage& img) {
    std::array<uint32_t, 2> at{0, 0};
    float best = -1;
    for (uint32_t y = 0; y < img.height; ++y)
        for (uint32_t x = 0; x < img.width; ++x)
            if (img.at(x, y, 0) > best) best = img.at(x, y, 0), at = {x, y};
    return at;
}

TEST_F(Fusion, MarkerPlacedByATransformProjectsToThePredictedPixel) {
    const Vec3i marker{5, 11, 7};
    const Mat4 affine = Mat4::translate(-10, 4, 2) * Mat4::scale(1.5, 1.0, 2.0);
    FunctionSource src(
        {20, 18, 16}, DType::UInt8,
        [&](int64_t x, int64_t y, int64_t z) {
            return x == marker[0] && y == marker[1] && z == marker[2] ? 255 : 0;
        },
        "marker", affine);
    auto store = build(src, "marker.brk", 8);
    // Registration: 30 degrees about z, then a shift.
    const double a = 30 * M_PI / 180;
    Mat4 rot;
    rot(0, 0) = std::cos(a), rot(0, 1) = -std::sin(a);
    rot(1, 0) = std::sin(a), rot(1, 1) = std::cos(a);
    const Mat4 reg = Mat4::translate(12, -7, 4) * rot;
    const Vec3d world = (reg * affine).transformPoint({5, 11, 7});

    // A second, empty-looking volume of another spacing makes it a fused (two-volume) pass.
    FunctionSource other(
        {9, 9, 9}, DType::UInt8, [](int64_t, int64_t, int64_t) { return 10; }, "other",
        Mat4::scale(3, 3, 3));
    auto otherStore = build(other, "other.brk", 8);

    for (int volumes = 1; volumes <= 2; ++volumes) {
        FusionSettings fs;
        fs.base.mode = Mode::Mip;
        fs.base.camera = topCamera({0, 0, 0}, 40, 96);
        FusionLayer l;
        l.store = store.get();
        l.name = "marker";
        l.registration = reg;
        fs.layers.push_back(l);
        if (volumes == 2) {
            FusionLayer o;
            o.store = otherStore.get();
            o.name = "other";
            o.weight = 0;  // present, drawn transparent
            fs.layers.push_back(o);
        }
        FusionRenderer fr(*sCtx, fs.layers, PagerOptions{});
        FusionStats st;
        RenderImage img = fr.render(fs, 50, &st);
        const auto want = project(fs.base.camera, world);
        const auto got = brightest(img);
        SCOPED_TRACE(st.variant);
        EXPECT_EQ(volumes == 1 ? "mip/none" : "fuse2/mip", st.variant);
        EXPECT_GT(img.at(got[0], got[1], 0), 0.1f) << "the marker must be visible";
        EXPECT_LE(std::abs(double(got[0]) - want[0]), 1.0) << want[0] << " vs " << got[0];
        EXPECT_LE(std::abs(double(got[1]) - want[1]), 1.0) << want[1] << " vs " << got[1];
    }
}

/// Ids 1 (red) and 200 (blue) meet at x = 12 of a 24x20x20 volume, every id between drawn
/// green; viewed from above under a coarse LOD (bias 8: a 4.7 mm footprint, level 2). Renders
/// the first frame and the converged image, and checks that no frame blends ids, that both
/// labels show, and that the level-0 reference agrees within maxRef.
void checkTwoLabelsUnblended(vk::Context& ctx, const Store& store, double maxRef) {
    FusionLayer l;
    l.store = &store;
    l.name = "labels";
    l.role = LayerRole::Label;
    for (uint32_t id = 1; id <= 200; ++id) l.labels.labels[id] = {std::to_string(id), {0, 1, 0}};
    l.labels.labels[1].rgb = {1, 0, 0};
    l.labels.labels[200].rgb = {0, 0, 1};
    l.labelOpacity = 0.3;
    FusionSettings fs;
    fs.base.camera = topCamera({12, 10, 10}, 14, 48);
    fs.base.camera.eye = {12.3, 10.2, 510};  // rays between voxel centres
    fs.base.camera.lookAt = {12.3, 10.2, 10};
    fs.base.camera.lodBias = 8;
    fs.layers = {l};
    FusionRenderer fr(ctx, fs.layers, PagerOptions{});
    // Every frame, from the first (only the coarse levels resident) to the last.
    RenderImage first = fr.frame(fs);
    RenderImage img = fr.render(fs, 50);
    for (const RenderImage* im : {&first, &img})
        for (size_t i = 0; i < im->rgba.size(); i += 4)
            ASSERT_LT(im->rgba[i + 1], 1e-6f) << "a blended id (green) at pixel " << i / 4;
    int red = 0, blue = 0;
    for (size_t i = 0; i < img.rgba.size(); i += 4)
        red += img.rgba[i] > 0.5, blue += img.rgba[i + 2] > 0.5;
    EXPECT_GT(red, 200);
    EXPECT_GT(blue, 200);
    if (store.meta().downsample == "mode") {
        for (const BrickKey& k : fr.pager(0).everRequested())
            EXPECT_GT(k.level, 0u) << "a level-0 label brick was asked for under a coarse LOD";
    }
    DenseVolume vol = DenseVolume::load(store);
    RenderImage ref = renderFusionReference(fs, {&vol});
    ImageError e = imageError(img, ref);
    EXPECT_LT(e.maxAbs, maxRef) << e.psnr;
}

FunctionSource twoLabels() {
    return FunctionSource(
        {24, 20, 20}, DType::UInt8, [](int64_t x, int64_t, int64_t) { return x < 12 ? 1 : 200; },
        "labels");
}

TEST_F(Fusion, LabelIdsAreNeverBlended) {
    // A mean pyramid averages ids: the labels are drawn from level 0 only, whatever the LOD.
    FunctionSource src = twoLabels();
    auto store = build(src, "labels.brk", 8);
    checkTwoLabelsUnblended(*sCtx, *store, 2.0 / 255);
}

TEST_F(Fusion, AConstantCoarseNodeOfAMeanPyramidNeverStandsInForLabels) {
    // Ids 1 and 3 alternate voxel by voxel: every coarse level of a mean pyramid is the
    // constant 2, an id no voxel has (drawn green). Before the level-0 bricks arrive the label
    // draws nothing (as under a sampled coarse node), never that constant; outlined too.
    FunctionSource src(
        {24, 20, 20}, DType::UInt8,
        [](int64_t x, int64_t y, int64_t z) { return (x + y + z) % 2 ? 3 : 1; }, "checker");
    auto store = build(src, "checker.brk", 8);
    for (const BrickRecord& r : store->records(1))
        ASSERT_EQ(r.size, 0u) << "the scene needs level 1 constant";
    auto checker = [&](LayerRole role) {
        FusionLayer l;
        l.store = store.get();
        l.name = "checker";
        l.role = role;
        l.labels.labels[1] = {"one", {1, 0, 0}};
        l.labels.labels[2] = {"blend", {0, 1, 0}};
        l.labels.labels[3] = {"three", {0, 0, 1}};
        return l;
    };
    for (bool outline : {false, true}) {
        FusionLayer l = checker(LayerRole::Label);
        l.outline = outline;
        l.labelOpacity = 0.3;
        FusionSettings fs;
        fs.base.camera = topCamera({12, 10, 10}, 14, 32);
        fs.layers = {l};
        FusionRenderer fr(*sCtx, fs.layers, PagerOptions{});
        RenderImage first = fr.frame(fs);
        RenderImage img = fr.render(fs, 50);
        for (const RenderImage* im : {&first, &img})
            for (size_t i = 0; i < im->rgba.size(); i += 4)
                ASSERT_LT(im->rgba[i + 1], 1e-6f)
                    << (outline ? "outlined: " : "") << "the blended id (green) at pixel " << i / 4
                    << (im == &first ? " of the first frame" : "");
        DenseVolume vol = DenseVolume::load(*store);
        ImageError e = imageError(img, renderFusionReference(fs, {&vol}));
        EXPECT_LT(e.maxAbs, 2.0 / 255) << e.psnr;
    }
    // As a mask selecting only the blended id, which no voxel has, it hides everything.
    FunctionSource flat(
        {24, 20, 20}, DType::UInt8, [](int64_t, int64_t, int64_t) { return 200; }, "flat");
    auto flatStore = build(flat, "flat.brk", 8);
    FusionLayer f, m = checker(LayerRole::Mask);
    f.store = flatStore.get();
    f.name = "flat";
    TransferFunction tf;
    tf.points = {{0, 1, 1, 1, 0.5}, {255, 1, 1, 1, 0.5}};
    f.tf = tf;
    m.select = {"blend"};
    FusionSettings fs;
    fs.base.camera = topCamera({12, 10, 10}, 14, 32);
    fs.layers = {f, m};
    FusionRenderer fr(*sCtx, fs.layers, PagerOptions{});
    RenderImage first = fr.frame(fs);
    RenderImage img = fr.render(fs, 50);
    for (const RenderImage* im : {&first, &img})
        for (size_t i = 3; i < im->rgba.size(); i += 4)
            ASSERT_LT(im->rgba[i], 1e-6f)
                << "masked in at pixel " << i / 4 << (im == &first ? " of the first frame" : "");
}

TEST_F(Fusion, LabelsOfAModePyramidFollowTheLodRuleWithoutBlending) {
    // A mode pyramid holds level-0 ids at every level: under the coarse LOD the labels are
    // drawn from the coarse levels (no level-0 brick is asked for), still unblended, and, the
    // id boundary lying on a coarse voxel face, as the level-0 reference draws them.
    FunctionSource src = twoLabels();
    BuildOptions bo;
    bo.brickEdge = 8;
    bo.progress = false;
    bo.downsample = Downsample::Mode;
    const std::string path = testing_support::tempPath("labels_mode.brk");
    buildStore(src, path, bo);
    auto store = Store::open(path);
    checkTwoLabelsUnblended(*sCtx, *store, 4.0 / 255);
}

TEST_F(Fusion, FourIntensityVolumesAndALabelVolumeMatchTheReference) {
    // Different dims, dtypes, spacings, origins and a rotated registration, overlapping.
    auto ml = openSource("synthetic:marschner-lobb?dims=24x20x22&dtype=uint16&spacing=1x1x1.2",
                         SourceOptions{});
    auto ball = openSource(
        "synthetic:sphere?dims=16x16x16&dtype=float32&spacing=1.5x1.5x1.5"
        "&origin=-3,2,1",
        SourceOptions{});
    auto noise =
        openSource("synthetic:noise?dims=20x20x20&spacing=1.1x1.1x1.1&period=8", SourceOptions{});
    auto pet = openSource("synthetic:pet?dims=12x11x13&dtype=uint16&spacing=2x2x2&origin=-1,-1,0",
                          SourceOptions{});
    FunctionSource lab(
        {10, 9, 11}, DType::UInt16,
        [](int64_t x, int64_t y, int64_t z) {
            return x < 3 ? 0 : x < 6 ? 7 : (y + z) % 2 ? 300 : 0;
        },
        "lab", Mat4::translate(2, 1, 3) * Mat4::scale(2, 2, 2));
    std::vector<std::unique_ptr<Store>> stores;
    stores.push_back(build(*ml, "f-ml.brk", 8));
    stores.push_back(build(*ball, "f-ball.brk", 8));
    stores.push_back(build(*noise, "f-noise.brk", 8));
    stores.push_back(build(*pet, "f-pet.brk", 8));
    stores.push_back(build(lab, "f-lab.brk", 8));
    FusionSettings fs;
    fs.base.camera = topCamera({12, 10, 12}, 18, 48);
    fs.base.camera.eye = {40, -30, 50};
    fs.base.camera.up = {0, 0, 1};
    fs.base.camera.orthoHalfHeight = 0;
    fs.base.camera.fovYDeg = 40;
    fs.base.shade = true;
    const char* names[] = {"ml", "ball", "noise", "pet", "lab"};
    const char* tfs[] = {"mri", "hot", "grey", "hot", ""};
    const double weights[] = {0.6, 0.3, 0.15, 1.0, 1.0};
    for (size_t i = 0; i < stores.size(); ++i) {
        FusionLayer l;
        l.store = stores[i].get();
        l.name = names[i];
        l.weight = weights[i];
        if (i < 4) l.tf = loadTransferFunction(tfs[i], l.store->meta());
        fs.layers.push_back(l);
    }
    const double a = 20 * M_PI / 180;
    Mat4 rot;
    rot(0, 0) = std::cos(a), rot(0, 2) = std::sin(a);
    rot(2, 0) = -std::sin(a), rot(2, 2) = std::cos(a);
    fs.layers[2].registration = Mat4::translate(3, 0, -2) * rot;
    fs.layers[4].role = LayerRole::Label;
    fs.layers[4].labels = LabelTable::generated(300);
    fs.layers[4].select = {"7", "300"};
    std::vector<DenseVolume> vols;
    for (auto& s : stores) vols.push_back(DenseVolume::load(*s));
    std::vector<const DenseVolume*> ptrs;
    for (auto& v : vols) ptrs.push_back(&v);
    FusionRenderer fr(*sCtx, fs.layers, PagerOptions{});
    for (Mode mode : {Mode::Dvr, Mode::Mip}) {
        fs.base.mode = mode;
        FusionStats st;
        RenderImage gpu = fr.render(fs, 60, &st);
        RenderImage ref = renderFusionReference(fs, ptrs);
        const ImageError d = imageError(gpu, ref);
        int covered = 0;
        for (size_t i = 3; i < ref.rgba.size(); i += 4) covered += ref.rgba[i] > 0.05f;
        std::printf("[ fusion ] 4 intensity + labels %-14s max %.4f PSNR %.1f dB, %d px\n",
                    st.variant.c_str(), d.maxAbs, d.psnr, covered);
        EXPECT_EQ(st.variant,
                  std::string("fuse5/") + modeName(mode) + (mode == Mode::Dvr ? "/shade" : ""));
        EXPECT_TRUE(st.converged);
        EXPECT_GT(covered, 500);
        EXPECT_TRUE(d.maxAbs <= 2.0 / 255 || d.psnr >= 45) << d.psnr;
        if (mode != Mode::Mip) continue;
        // A volume whose maximum reached its TF's clamped top samples no more: the same
        // colour from fewer samples than marching every ray to its end (the Marschner-Lobb
        // volume's TF clear below 30% of its range and flat from 45%).
        FusionSettings sat = fs;
        const double top = stores[0]->meta().valueMax;
        sat.layers[0].tf->points = {{0.3 * top, 0.9, 0.6, 0.3, 0}, {0.45 * top, 1, 1, 1, 1}};
        FusionSettings exact = sat;
        exact.base.exactExtremum = true;
        FusionRenderer stopping(*sCtx, sat.layers, PagerOptions{});
        FusionRenderer full(*sCtx, sat.layers, PagerOptions{});
        gpu = stopping.render(sat, 60);
        RenderImage all = full.render(exact, 60);
        double rgba = 0, samples = 0, samplesAll = 0;
        for (size_t i = 0; i < gpu.rgba.size(); ++i)
            rgba = std::max(rgba, double(std::abs(gpu.rgba[i] - all.rgba[i])));
        for (size_t i = 3; i < gpu.aux.size(); i += 4)
            samples += gpu.aux[i], samplesAll += all.aux[i];
        std::printf("[ fusion ] MIP stopping at the TFs' tops: %.0f of %.0f samples, max %.2g\n",
                    samples, samplesAll, rgba);
        EXPECT_LE(rgba, 1e-4);  // (segments end elsewhere: texture coordinates round apart)
        EXPECT_LT(samples, 0.95 * samplesAll);
        // Its bricks wholly below the clear head are never requested.
        size_t requested = 0;
        for (const BrickKey& k : stopping.pager(0).everRequested()) {
            const BrickRecord* r = stores[0]->find(int(k.level), mortonDecode(k.morton));
            ASSERT_NE(r, nullptr);
            EXPECT_GT(r->subtreeMax, 0.3 * top - 1) << "a brick all transparent was requested";
            ++requested;
        }
        std::printf("[ fusion ] MIP: %zu of %zu bricks requested\n", requested,
                    full.pager(0).everRequested().size());
        EXPECT_LT(requested, full.pager(0).everRequested().size());
    }
}

TEST_F(Fusion, ALayerMovingBetweenPassesIsMarkedAfresh) {
    // Node marks ("cannot change the image") depend on the pass: fused with weight 0 every
    // node of A is invisible; alone (B hidden), A renders through the Raycaster and must not
    // inherit those marks.
    FunctionSource a(
        {24, 24, 24}, DType::UInt8,
        [](int64_t x, int64_t y, int64_t z) {
            const double r = std::sqrt((x - 11.5) * (x - 11.5) + (y - 11.5) * (y - 11.5) +
                                       (z - 11.5) * (z - 11.5));
            return std::clamp(250 - 18 * r, 0.0, 250.0);
        },
        "a");
    FunctionSource b(
        {12, 12, 12}, DType::UInt8, [](int64_t, int64_t, int64_t) { return 90; }, "b",
        Mat4::scale(2, 2, 2));
    auto sa = build(a, "move-a.brk", 8), sb = build(b, "move-b.brk", 8);
    FusionSettings fs;
    fs.base.camera = topCamera({12, 12, 12}, 14, 40);
    TransferFunction tf;
    tf.points = std::vector<TfPoint>{{20, 1, 0.7, 0.4, 0}, {250, 1, 1, 1, 0.5}};
    FusionLayer la, lb;
    la.store = sa.get();
    la.name = "a";
    la.tf = tf;
    la.weight = 0;
    lb.store = sb.get();
    lb.name = "b";
    lb.tf = tf;
    fs.layers = {la, lb};
    FusionRenderer fr(*sCtx, fs.layers, PagerOptions{});
    fs.base.tf = tf;
    fs.layers[1].visible = false;  // A alone: the single-volume pipeline marks A's nodes
    fr.render(fs, 50);
    fs.layers[1].visible = true;  // fused, A at weight 0: the fused pass marks them all
    fr.render(fs, 50);
    fs.layers[1].visible = false;  // alone again
    FusionStats st;
    RenderImage alone = fr.render(fs, 50, &st);
    EXPECT_EQ(st.variant, "dvr/post");
    Raycaster rc(*sCtx, *sa, PagerOptions{});
    RenderImage plain = rc.render(fs.base, 50);
    const ImageError e = imageError(alone, plain);
    float lit = 0;
    for (size_t i = 3; i < plain.rgba.size(); i += 4) lit = std::max(lit, plain.rgba[i]);
    EXPECT_GT(lit, 0.3f);
    EXPECT_LT(e.maxAbs, 2.0 / 255) << "stale node marks from the fused pass";
}

class RealData : public Fusion {
  protected:
    static void SetUpTestSuite() {
        Fusion::SetUpTestSuite();
        if (!sCtx || !std::filesystem::exists(std::string(kTemplates) + "ch2.nii.gz")) return;
        sCh2 = ingest(std::string(kTemplates) + "ch2.nii.gz", "ch2.brk").release();
        sAal = ingest(std::string(kTemplates) + "aal.nii.gz", "aal.brk").release();
        // PET-like: 2 mm, its grid offset from the MRI's by (3, -1, 1) mm.
        sPet = ingest("synthetic:pet?dims=91x109x91&spacing=2x2x2&origin=-87,-126,-70&dtype=uint16",
                      "pet.brk")
                   .release();
        for (const Store* s : {sCh2, sAal, sPet})
            sVols.push_back(new DenseVolume(DenseVolume::load(*s)));
    }
    static void TearDownTestSuite() {
        for (auto* v : sVols) delete v;
        sVols.clear();
        delete sCh2;
        delete sAal;
        delete sPet;
        sCh2 = sAal = sPet = nullptr;
        Fusion::TearDownTestSuite();
    }
    void SetUp() override {
        Fusion::SetUp();
        if (!sCh2) GTEST_SKIP() << "mricron-data is not installed";
    }
    static FusionLayer layer(const Store* s, const std::string& name) {
        FusionLayer l;
        l.store = s;
        l.name = name;
        return l;
    }
    static FusionSettings scene(uint32_t size) {
        FusionSettings fs;
        fs.base.camera = defaultCamera(sCh2->meta(), "anterior", size, size, 30);
        fs.base.camera.eye = {fs.base.camera.eye[0] + 120, fs.base.camera.eye[1],
                              fs.base.camera.eye[2] + 90};
        fs.base.camera.lodBias = 0;
        fs.base.camera.stepVoxels = 0.5;
        return fs;
    }
    static void expectMatchesReference(const FusionSettings& fs,
                                       const std::vector<const DenseVolume*>& vols,
                                       const char* what, int minCovered) {
        FusionRenderer fr(*sCtx, fs.layers, PagerOptions{});
        FusionStats st;
        RenderImage gpu = fr.render(fs, 100, &st);
        RenderImage ref = renderFusionReference(fs, vols);
        const ImageError d = imageError(gpu, ref);
        int covered = 0;
        for (size_t i = 3; i < ref.rgba.size(); i += 4) covered += ref.rgba[i] > 0.05f;
        std::printf("[ fusion ] %-28s %-22s frames %d max %.4f (%.1f/255) PSNR %.1f dB, %d px\n",
                    what, st.variant.c_str(), st.frames, d.maxAbs, d.maxAbs * 255, d.psnr, covered);
        EXPECT_TRUE(st.converged) << what;
        EXPECT_GT(covered, minCovered) << what << ": the scene must show something";
        // The raycaster's bound against the reference.
        EXPECT_TRUE(d.maxAbs <= 2.0 / 255 || d.psnr >= 45) << what << " PSNR " << d.psnr;
    }
    static const Store *sCh2, *sAal, *sPet;
    static std::vector<DenseVolume*> sVols;
};
const Store* RealData::sCh2 = nullptr;
const Store* RealData::sAal = nullptr;
const Store* RealData::sPet = nullptr;
std::vector<DenseVolume*> RealData::sVols;

TEST_F(RealData, Ch2WithAHighlightedAalRegionMatchesTheReference) {
    FusionSettings fs = scene(64);
    FusionLayer mri = layer(sCh2, "ch2"), aal = layer(sAal, "aal");
    mri.weight = 0.25;
    aal.role = LayerRole::Label;
    aal.labels = LabelTable::load(LabelTable::findBeside(std::string(kTemplates) + "aal.nii.gz"));
    aal.select = {"Precentral_L", "Hippocampus_R"};
    aal.labelOpacity = 0.8;
    fs.base.shade = true;
    fs.layers = {mri, aal};
    expectMatchesReference(fs, {sVols[0], sVols[1]}, "ch2 + aal (2 regions)", 600);
    fs.layers[1].outline = true;
    expectMatchesReference(fs, {sVols[0], sVols[1]}, "ch2 + aal outlines", 600);
    // Masked MIP: ch2 only inside the superior frontal gyri.
    fs.base.mode = Mode::Mip;
    fs.base.shade = false;
    fs.layers[1].role = LayerRole::Mask;
    fs.layers[1].outline = false;
    fs.layers[1].select = {"Frontal_Sup_L", "Frontal_Sup_R"};
    fs.layers[0].weight = 1;
    expectMatchesReference(fs, {sVols[0], sVols[1]}, "ch2 MIP masked by aal", 100);
}

TEST_F(RealData, Ch2WithThe2mmJhuAtlasLinesUpByTheAffines) {
    const std::string jhu = std::string(kTemplates) + "JHU-WhiteMatter-labels-2mm.nii.gz";
    if (!std::filesystem::exists(jhu)) GTEST_SKIP() << "no JHU atlas";
    auto store = ingest(jhu, "jhu.brk");
    DenseVolume vol = DenseVolume::load(*store);
    FusionSettings fs = scene(64);
    FusionLayer mri = layer(sCh2, "ch2"), lab = layer(store.get(), "jhu");
    mri.weight = 0.2;
    lab.role = LayerRole::Label;
    lab.labels = LabelTable::load(LabelTable::findBeside(jhu));
    lab.labelOpacity = 0.6;
    fs.layers = {mri, lab};
    expectMatchesReference(fs, {sVols[0], &vol}, "ch2 (1 mm) + JHU (2 mm)", 600);
}

TEST_F(RealData, Ch2WithThePetLikeVolumeMatchesTheReference) {
    FusionSettings fs = scene(64);
    FusionLayer mri = layer(sCh2, "ch2"), pet = layer(sPet, "pet");
    mri.weight = 0.4;
    pet.tf = loadTransferFunction("hot", sPet->meta());
    pet.registration = Mat4::translate(1.5, -2, 0.5);
    fs.layers = {mri, pet};
    expectMatchesReference(fs, {sVols[0], sVols[2]}, "ch2 + pet intermixed", 600);
    // Hot spots as a MIP overlay over the DVR of the anatomy.
    fs.layers[1].overlay = Mode::Mip;
    fs.layers[1].weight = 0.8;
    fs.layers[0].weight = 1;
    expectMatchesReference(fs, {sVols[0], sVols[2]}, "pet MIP over ch2 DVR", 600);
    fs.base.mode = Mode::Mip;
    fs.layers[1].overlay.reset();
    expectMatchesReference(fs, {sVols[0], sVols[2]}, "ch2 + pet fused MIP", 600);
}

TEST_F(RealData, AFusedRenderDrawsAgainOnlyTheTilesThatMissedABrick) {
    // After the probe and one full frame, render() draws only the 8x8 tiles whose rays met a
    // missing brick: the image must equal a render with everything resident (the same
    // renderer, so the same atlas slots), drawn whole in one frame. The probe finds nearly
    // every brick of this view, so a small request buffer makes frames miss some.
    FusionSettings fs;
    fs.base.camera = defaultCamera(sCh2->meta(), "anterior", 128, 128, 30);
    fs.layers = {layer(sCh2, "ch2"), layer(sPet, "pet")};
    PagerOptions po;
    po.requestCapacity = 12;
    for (const Mode m : {Mode::Dvr, Mode::Mip}) {
        fs.base.mode = m;
        FusionRenderer fr(*sCtx, fs.layers, po);
        FusionStats cold, warm;
        const RenderImage a = fr.render(fs, 100, &cold);
        const RenderImage b = fr.render(fs, 100, &warm);
        double diff = 0;
        for (size_t i = 0; i < a.rgba.size(); ++i)
            diff = std::max(diff, double(std::abs(a.rgba[i] - b.rgba[i])));
        std::printf(
            "[ fusion ] %s: cold %d frames, last drew %u of %u tiles; warm %d frames, "
            "%u tiles; max |cold - warm| %.2g\n",
            modeName(m), cold.frames, cold.lastFrameTiles, cold.tiles, warm.frames,
            warm.lastFrameTiles, diff);
        EXPECT_TRUE(cold.converged);
        EXPECT_GE(cold.frames, 3) << "probe, full frame, the missed tiles";
        EXPECT_GT(cold.lastFrameTiles, 0u);
        EXPECT_LT(cold.lastFrameTiles, cold.tiles / 2);
        EXPECT_EQ(warm.frames, 2) << "probe and one full frame";
        EXPECT_EQ(warm.lastFrameTiles, warm.tiles);
        EXPECT_LE(diff, 1e-6) << "a tile left undrawn is not final";
    }
}

TEST_F(RealData, TheSharedBudgetIsNeverExceeded) {
    FusionSettings fs = scene(64);
    fs.base.camera.lodBias = 0.5;
    FusionLayer mri = layer(sCh2, "ch2"), aal = layer(sAal, "aal"), pet = layer(sPet, "pet");
    aal.role = LayerRole::Label;
    aal.select = {"37", "38"};
    fs.layers = {mri, pet, aal};
    PagerOptions po;
    po.gpuBudgetBytes = 9 << 20;  // far less than the three need together
    po.hostBudgetBytes = 6 << 20;
    po.uploadBricksPerFrame = 16;
    FusionRenderer fr(*sCtx, fs.layers, po);
    for (int orbit = 0; orbit < 2; ++orbit) {
        fs.base.camera.eye = {400 * std::cos(orbit * 2.1), 400 * std::sin(orbit * 2.1), 50};
        FusionStats st;
        fr.render(fs, 20, &st);
        EXPECT_LE(st.gpuBytes, po.gpuBudgetBytes);
        EXPECT_LE(st.hostBytes, po.hostBudgetBytes) << "sum of the layers' peaks";
        uint64_t gpu = 0;
        for (const PagerStats& p : st.layers) {
            gpu += p.gpuBytes;
            EXPECT_LE(p.host.peakResidentBytes, p.host.budgetBytes);
        }
        EXPECT_EQ(gpu, st.gpuBytes);
        EXPECT_GT(st.layers[0].uploads, 0u);
        EXPECT_GT(st.layers[2].uploads, 0u);
    }
}

TEST_F(RealData, OneFusedVolumeIsTheSingleVolumePipeline) {
    FusionSettings fs = scene(64);
    fs.base.shade = true;
    fs.layers = {layer(sCh2, "ch2")};
    FusionRenderer fr(*sCtx, fs.layers, PagerOptions{});
    FusionStats st;
    RenderImage fused = fr.render(fs, 100, &st);
    // The same pool (the layer's share of the budget): the same atlas layout, the same texels.
    PagerOptions po;
    po.gpuBudgetBytes = st.layers[0].gpuBudgetBytes;
    po.hostBudgetBytes = st.layers[0].host.budgetBytes;
    Raycaster rc(*sCtx, *sCh2, po);
    RenderStats rs;
    RenderImage single = rc.render(fs.base, 100, &rs);
    EXPECT_EQ(st.variant, rs.variant);
    EXPECT_EQ(st.variant, "dvr/post/shade");
    EXPECT_TRUE(st.converged);
    EXPECT_TRUE(rs.converged);
    // Same pipeline and pool; only where each brick landed in the atlas differs (the loader's
    // completion order), which moves texture coordinates by float roundings that the 8-bit
    // subtexel weights of hardware trilinear filtering can turn into a grey level. Shading
    // normalises central differences, so where the gradient is weak that rounding turns the
    // normal visibly: seen up to 2.65/255 on a loaded host (CI), 1/255 when quiet.
    const ImageError e = imageError(fused, single);
    EXPECT_LT(e.maxAbs, 4.0 / 255) << "frames " << st.frames << " " << rs.frames;
    EXPECT_GT(e.psnr, 55);
}

}  // namespace
}  // namespace brickray
