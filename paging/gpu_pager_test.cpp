// GPU paging end to end on whatever Vulkan device exists (lavapipe in CI). Skips only when
// there is no Vulkan device at all.
#include "paging/gpu_pager.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <set>
#include <tuple>

#include "core/morton.h"
#include "ingest/pyramid_builder.h"
#include "ingest/synthetic_source.h"
#include "ingest/test_support.h"
#include "shaders/page_traverse.spv.h"
#include "vk/pipeline.h"

namespace brickray {
namespace {

/// A perspective look-at view turned into the rays paging takes (in the product render's camera
/// does this, render/camera.h; paging's tests stay below render).
struct LookAtView {
    Vec3d eye{0, 0, 0}, lookAt{0, 0, 1}, up{0, 1, 0};
    double fovYDeg = 40, lodBias = 1, stepVoxels = 0.5;
    uint32_t width = 128, height = 128;
    FrameRays rays() const {
        const Vec3d f = scale(sub(lookAt, eye), 1 / norm(sub(lookAt, eye)));
        const Vec3d r = scale(cross(f, up), 1 / norm(cross(f, up)));
        const double pixel = 2 * std::tan(fovYDeg * M_PI / 360) / height;
        FrameRays fr;
        fr.origin = fr.eye = eye;
        fr.forward = f;
        fr.rightPixel = scale(r, pixel);
        fr.upPixel = scale(cross(r, f), pixel);
        fr.pixelSize = pixel;
        fr.perspective = true;
        fr.width = width;
        fr.height = height;
        fr.lodBias = lodBias;
        fr.stepVoxels = stepVoxels;
        return fr;
    }
};

std::string makeStore(const std::string& name, const std::string& spec, int B) {
    auto src = makeSynthetic(spec);
    return testing_support::buildTestStore(*src, name, B);
}

TEST(CellRanges, CoverEachCellAndTheVoxelAroundItOnly) {
    // One brick of edge 16 (+ apron): cells of 8, 2 per axis. A spike just outside cell
    // (0,0,0) (stored index 9 = the first voxel of the next cell) belongs to both cells'
    // ranges; one two voxels away (index 10) to the next cell only.
    const uint32_t B = 16, E = B + 2;
    ASSERT_EQ(GpuPager::cellEdge(int(B)), 8u);
    ASSERT_EQ(GpuPager::cellEdge(12), 12u);  // no 8 divides it: one cell per brick
    std::vector<int16_t> v(size_t(E) * E * E, -5);
    auto at = [&](uint32_t x, uint32_t y, uint32_t z) -> int16_t& {
        return v[(size_t(z) * E + y) * E + x];
    };
    at(9, 3, 3) = 700;
    at(3, 10, 3) = 900;
    at(17, 17, 17) = -300;  // the far apron corner: the last cell only
    std::vector<gpu::CellRange> c(8);
    computeCellRanges(DType::Int16, v.data(), B, c.data());
    EXPECT_EQ(c[0].lo, -5);
    EXPECT_EQ(c[0].hi, 700);  // (9,3,3) is one voxel past cell 0's last
    EXPECT_EQ(c[1].hi, 700);  // and inside cell (1,0,0)
    EXPECT_EQ(c[2].hi, 900);  // (3,10,3) only in cell (0,1,0)
    EXPECT_EQ(c[7].lo, -300);
    for (int i = 3; i < 7; ++i) {
        EXPECT_EQ(c[size_t(i)].lo, -5) << i;
        EXPECT_EQ(c[size_t(i)].hi, -5) << i;
    }
}

class GpuPaging : public testing::Test {
  protected:
    void SetUp() override {
        std::string why;
        if (!vk::Context::available(&why)) GTEST_SKIP() << "no Vulkan device: " << why;
        mCtx = std::make_unique<vk::Context>();
    }
    std::unique_ptr<vk::Context> mCtx;
};

/// The shader's ray for pixel (px, py) in double precision: origin o and direction d (per world
/// mm) in level-0 corner coordinates (voxel + 0.5), and the parametric range inside the box.
struct CpuRay {
    Vec3d o, d;
    double tn = 0, tf = 0;
    bool hit() const { return tf > tn; }
};

CpuRay cpuRay(const gpu::FrameParams& p, uint32_t px, uint32_t py) {
    const bool persp = p.perspective != 0;
    double cx = px + 0.5 - 0.5 * p.width, cy = py + 0.5 - 0.5 * p.height;
    const float f[3] = {p.forwardWorld.x, p.forwardWorld.y, p.forwardWorld.z};
    const float r[3] = {p.rightWorld.x, p.rightWorld.y, p.rightWorld.z};
    const float u[3] = {p.upWorld.x, p.upWorld.y, p.upWorld.z};
    Vec3d origin{p.eyeWorld.x, p.eyeWorld.y, p.eyeWorld.z}, dir;
    for (int a = 0; a < 3; ++a) {
        if (persp) {
            dir[a] = f[a] + cx * r[a] - cy * u[a];
        } else {
            origin[a] += cx * r[a] - cy * u[a];
            dir[a] = f[a];
        }
    }
    double dl = std::sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
    for (auto& x : dir) x /= dl;
    auto toVoxel = [&](const Vec3d& w) {
        const gpu::vec4* m[3] = {&p.worldToVoxel0, &p.worldToVoxel1, &p.worldToVoxel2};
        Vec3d v;
        for (int a = 0; a < 3; ++a)
            v[a] = m[a]->x * w[0] + m[a]->y * w[1] + m[a]->z * w[2] + m[a]->w;
        return v;
    };
    CpuRay ray;
    Vec3d o1 = toVoxel({origin[0] + dir[0], origin[1] + dir[1], origin[2] + dir[2]});
    ray.o = toVoxel(origin);
    for (int a = 0; a < 3; ++a) {
        ray.o[a] += 0.5;
        ray.d[a] = o1[a] + 0.5 - ray.o[a];
    }
    const double dims[3] = {p.dims0.x, p.dims0.y, p.dims0.z};
    ray.tn = 0;
    ray.tf = 1e300;
    for (int a = 0; a < 3; ++a) {
        double t0 = (0 - ray.o[a]) / ray.d[a], t1 = (dims[a] - ray.o[a]) / ray.d[a];
        ray.tn = std::max(ray.tn, std::min(t0, t1));
        ray.tf = std::min(ray.tf, std::max(t0, t1));
    }
    return ray;
}

/// The LOD rule on the CPU in double precision, for the same rays and samples as the shader:
/// the bricks it must want ("certain": every perturbation of the sample position by 0.01 voxel
/// and of the footprint by 0.1% agrees) and the bricks it may want (any perturbation).
void cpuLodSets(const Store& store, const gpu::FrameParams& p, std::set<BrickKey>& certain,
                std::set<BrickKey>& possible) {
    const int L = store.meta().levelCount();
    const double B = store.meta().brickEdge;
    auto wanted = [&](const Vec3d& u, int level, std::set<BrickKey>* out) -> bool {
        // Descend to `level`; false if an absent child shows the sample is background.
        uint64_t morton = 0;
        for (int l = L - 1; l > level; --l) {
            Vec3i bc;
            for (int a = 0; a < 3; ++a)
                bc[a] = int64_t(std::floor(u[a] / (std::ldexp(1.0, l - 1) * B)));
            uint64_t child = mortonEncode(uint64_t(bc[0]), uint64_t(bc[1]), uint64_t(bc[2]));
            if (!store.find(l - 1, bc)) return false;
            morton = child;
        }
        if (L - 1 == level) morton = 0;
        const BrickRecord* r = store.find(level, mortonDecode(morton));
        if (r && r->flags == kBrickStored && out) out->insert({uint32_t(level), morton});
        return true;
    };
    const bool persp = p.perspective != 0;
    for (uint32_t py = 0; py < p.height; ++py)
        for (uint32_t px = 0; px < p.width; ++px) {
            CpuRay ray = cpuRay(p, px, py);
            if (!ray.hit()) continue;
            const Vec3d& o = ray.o;
            const Vec3d& d = ray.d;
            const double tn = ray.tn, tf = ray.tf;
            double step = p.stepVoxels / std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            int count = int(std::ceil((tf - tn - 0.5 * step) / step));
            for (int i = 0; i < count; ++i) {
                double t = tn + 0.5 * step + i * step;
                bool edge = i < 1 || i + 2 > count;
                double fp = persp ? t * p.pixelSize * p.lodBias : p.pixelSize * p.lodBias;
                std::set<BrickKey> variants;
                int nVariants = 0;
                for (double fs : {0.999, 1.0, 1.001})
                    for (int axis = -1; axis < 3; ++axis)
                        for (double du : {-0.01, 0.01}) {
                            Vec3d u{o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]};
                            if (axis >= 0) u[axis] += du;
                            int want = int(std::clamp(
                                std::floor(std::log2(std::max(fp * fs / p.finestVoxelMm, 1e-30))),
                                0.0, double(L - 1)));
                            std::set<BrickKey> one;
                            wanted(u, want, &one);
                            variants.insert(one.begin(), one.end());
                            nVariants += one.empty() ? 0 : 1;
                            possible.insert(one.begin(), one.end());
                        }
                if (!edge && variants.size() == 1 && nVariants == 24)
                    certain.insert(*variants.begin());
            }
        }
}

/// CPU MIP in double precision with the same rays, samples and LOD rule, trilinear on the level
/// chosen per sample (all levels resident). Pixels where any sample's level or brick is
/// ambiguous within 0.1% of the footprint are marked NaN (not compared).
std::vector<double> cpuMip(const Store& store, const gpu::FrameParams& p) {
    const int L = store.meta().levelCount();
    std::vector<std::vector<float>> levels(static_cast<size_t>(L));
    std::vector<Vec3i> ldims(static_cast<size_t>(L));
    for (int l = 0; l < L; ++l) {
        ldims[size_t(l)] = store.meta().levels[size_t(l)].dims;
        Box3 all{{0, 0, 0}, ldims[size_t(l)]};
        dispatchDType(store.meta().dtype, [&](auto tag) {
            using T = decltype(tag);
            std::vector<T> raw(all.count());
            store.readRegion(l, all, raw.data());
            levels[size_t(l)].assign(raw.begin(), raw.end());
        });
    }
    auto at = [&](int l, int64_t x, int64_t y, int64_t z) {
        const Vec3i& d = ldims[size_t(l)];
        x = std::clamp<int64_t>(x, 0, d[0] - 1);
        y = std::clamp<int64_t>(y, 0, d[1] - 1);
        z = std::clamp<int64_t>(z, 0, d[2] - 1);
        return double(levels[size_t(l)][size_t((z * d[1] + y) * d[0] + x)]);
    };
    auto trilinear = [&](int l, const Vec3d& u) {
        double s = std::ldexp(1.0, l);
        Vec3d q{u[0] / s - 0.5, u[1] / s - 0.5, u[2] / s - 0.5};
        int64_t x0 = int64_t(std::floor(q[0])), y0 = int64_t(std::floor(q[1])),
                z0 = int64_t(std::floor(q[2]));
        double fx = q[0] - x0, fy = q[1] - y0, fz = q[2] - z0, v = 0;
        for (int c = 0; c < 8; ++c) {
            int a = c & 1, b = (c >> 1) & 1, e = c >> 2;
            v += (a ? fx : 1 - fx) * (b ? fy : 1 - fy) * (e ? fz : 1 - fz) *
                 at(l, x0 + a, y0 + b, z0 + e);
        }
        return v;
    };
    const double B = store.meta().brickEdge;
    std::vector<double> out(size_t(p.width) * p.height, std::nan(""));
    for (uint32_t py = 0; py < p.height; ++py)
        for (uint32_t px = 0; px < p.width; ++px) {
            CpuRay ray = cpuRay(p, px, py);
            const Vec3d& o = ray.o;
            const Vec3d& d = ray.d;
            const double tn = ray.tn, tf = ray.tf;
            double best = store.meta().background;
            size_t pix = size_t(py) * p.width + px;
            if (!(tf > tn)) {
                out[pix] = best;
                continue;
            }
            double step = p.stepVoxels / std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
            bool ambiguous = false;
            for (double t = tn + 0.5 * step; t < tf; t += step) {
                Vec3d u{o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]};
                double fp = t * p.pixelSize * p.lodBias / p.finestVoxelMm;
                double lf = std::log2(std::max(fp, 1e-30));
                if (std::abs(lf - std::round(lf)) < 2e-3 && lf > 0 && lf < L - 1) ambiguous = true;
                for (int a = 0; a < 3; ++a)
                    for (int l = 0; l < L; ++l) {
                        double bf = u[a] / (std::ldexp(1.0, l) * B);
                        if (std::abs(bf - std::round(bf)) < 1e-3) ambiguous = true;
                    }
                int want = int(std::clamp(std::floor(lf), 0.0, double(L - 1)));
                best = std::max(best, trilinear(want, u));
            }
            out[pix] = ambiguous ? std::nan("") : best;
        }
    return out;
}

class GpuPagingTypes : public GpuPaging, public testing::WithParamInterface<const char*> {};

TEST_P(GpuPagingTypes, ConvergedRequestsMatchTheCpuLodRule) {
    const std::string dtype = GetParam();
    std::string path = makeStore("lod-" + dtype + ".brk",
                                 "synthetic:marschner-lobb?dims=96x80x72&dtype=" + dtype, 16);
    auto store = Store::open(path);
    const double full = dtype == "uint8" ? 255 : dtype == "float32" ? 1.0 : 4095;
    PagerOptions o;
    o.hostBudgetBytes = 256 << 20;
    o.gpuBudgetBytes = 128 << 20;
    GpuPager pager(*mCtx, *store, o);
    for (double bias : {1.0, 4.0}) {
        LookAtView v;
        v.eye = {-20, 110, -30};
        v.lookAt = {48, 40, 36};
        v.up = {0, 0, 1};
        v.fovYDeg = 50;
        v.width = 64;
        v.height = 48;
        v.lodBias = bias;
        int frames = pager.runUntilConverged(v.rays(), 200);
        EXPECT_TRUE(pager.converged()) << frames << " frames";
        std::set<BrickKey> certain, possible;
        cpuLodSets(*store, pager.frameParams(v.rays()), certain, possible);
        ASSERT_FALSE(certain.empty());
        std::set<BrickKey> requested(pager.everRequested().begin(), pager.everRequested().end());
        std::vector<BrickKey> resident = pager.residentKeys();
        std::set<BrickKey> residentSet(resident.begin(), resident.end());
        for (const BrickKey& k : certain) {
            EXPECT_TRUE(residentSet.count(k))
                << "bias " << bias << ": wanted brick (level " << k.level << ", morton " << k.morton
                << ") not resident";
        }
        size_t outside = 0;
        for (const BrickKey& k : requested) outside += !possible.count(k);
        std::printf(
            "bias %.0f: %zu certain, %zu possible, %zu requested, %zu resident, %d frames\n", bias,
            certain.size(), possible.size(), requested.size(), resident.size(), frames);
        if (const char* dump = std::getenv("BRICKRAY_DUMP")) {
            std::vector<float> mip, lv;
            pager.frame(v.rays(), &mip, &lv);
            FILE* f = std::fopen(
                fmt::format("{}/mip_{}_bias{}.pgm", dump, dtype, int(bias)).c_str(), "wb");
            std::fprintf(f, "P5 %u %u 255\n", v.width, v.height);
            float mx = std::max(*std::max_element(mip.begin(), mip.end()), 1e-30f);
            for (float x : mip) std::fputc(int(std::clamp(x / mx * 255.f, 0.f, 255.f)), f);
            std::fclose(f);
        }
        if (bias == 1.0) {
            EXPECT_EQ(outside, 0u) << "requested bricks the LOD rule never selects";
            // Fresh pager, first view: what is resident beyond the pinned coarse top is exactly
            // what the shader asked for.
            std::set<BrickKey> extra;
            for (const BrickKey& k : residentSet)
                if (k.level + 2 < uint32_t(store->meta().levelCount())) extra.insert(k);
            std::set<BrickKey> requestedFine;
            for (const BrickKey& k : requested)
                if (k.level + 2 < uint32_t(store->meta().levelCount())) requestedFine.insert(k);
            EXPECT_EQ(extra, requestedFine);
        }
        PagerStats s = pager.stats();
        EXPECT_LE(s.gpuBytes, o.gpuBudgetBytes);
        EXPECT_LE(s.host.peakResidentBytes, o.hostBudgetBytes);
        // The converged image equals the CPU MIP of the levels the rule picks (within the
        // sampler's 8-bit sub-texel precision: 0.5% of the range).
        std::vector<float> mip;
        pager.frame(v.rays(), &mip);
        std::vector<double> ref = cpuMip(*store, pager.frameParams(v.rays()));
        size_t compared = 0, bad = 0;
        double worst = 0;
        for (size_t i = 0; i < ref.size(); ++i) {
            if (std::isnan(ref[i])) continue;
            ++compared;
            double e = std::abs(double(mip[i]) - ref[i]);
            worst = std::max(worst, e);
            bad += e > 0.005 * full;
        }
        std::printf("%s bias %.0f: MIP compared on %zu of %zu pixels, max error %.4g (of %g)\n",
                    dtype.c_str(), bias, compared, ref.size(), worst, full);
        EXPECT_GT(compared, ref.size() / 4);
        EXPECT_EQ(bad, 0u) << "max error " << worst;
    }
    std::remove(path.c_str());
}

INSTANTIATE_TEST_SUITE_P(AllTypes, GpuPagingTypes,
                         testing::Values("uint8", "uint16", "int16", "float32"));

TEST_F(GpuPaging, ASmallStoreTakesOnlyThePoolItCanFill) {
    // A 48^3 volume under the default 512 MiB budget: the brick pool holds one slot per brick
    // with voxels, not the whole budget; everything becomes resident and nothing is evicted.
    std::string path = makeStore("small.brk", "synthetic:marschner-lobb?dims=48x48x48", 16);
    auto store = Store::open(path);
    PagerOptions o;
    ASSERT_EQ(o.gpuBudgetBytes, kDefaultGpuBudgetBytes);
    GpuPager pager(*mCtx, *store, o);
    const uint64_t need = GpuPager::fixedBytes(*store, o) + GpuPager::fullPoolBytes(*store);
    EXPECT_LE(pager.stats().gpuBytes, need);
    EXPECT_LT(need, o.gpuBudgetBytes / 16);
    LookAtView v;
    v.eye = {24, 24, -60};
    v.lookAt = {24, 24, 24};
    v.width = v.height = 32;
    v.lodBias = 0;  // every level-0 brick
    pager.runUntilConverged(v.rays(), 50);
    EXPECT_TRUE(pager.converged());
    EXPECT_EQ(pager.stats().evictions, 0u);
}

TEST_F(GpuPaging, ASwitchToTheNextTimePointKeepsOnlyTheIdenticalBricks) {
    // The same noise twice and with another seed: switching to the identical store keeps every
    // resident brick and reads nothing; to the other seed it keeps none (the root and coarse
    // top are re-pinned from it) and converges to what a fresh pager over it holds.
    const std::string spec = "synthetic:noise?dims=64x64x64&dtype=uint8";
    auto a = Store::open(makeStore("a.brk", spec, 16));
    auto same = Store::open(makeStore("same.brk", spec, 16));
    auto other = Store::open(makeStore("other.brk", spec + "&seed=7", 16));
    auto sparse = Store::open(makeStore("sparse.brk", "synthetic:blobs?dims=64x64x64&count=3", 16));
    LookAtView v;
    v.eye = {32, 32, -100};
    v.lookAt = {32, 32, 32};
    v.width = v.height = 48;
    v.lodBias = 0;
    PagerOptions o;
    GpuPager pager(*mCtx, *a, o);
    pager.runUntilConverged(v.rays(), 50);
    ASSERT_TRUE(pager.converged());
    const std::vector<BrickKey> resident = pager.residentKeys();
    ASSERT_GT(resident.size(), 8u);
    EXPECT_FALSE(pager.cannotSwitchTo(*sparse).empty());
    EXPECT_THROW(pager.switchStore(*sparse), Error);
    const uint64_t readBefore = pager.stats().bytesRead;
    GpuPager::SwitchStats st = pager.switchStore(*same);
    EXPECT_EQ(st.keptSlots, resident.size());
    EXPECT_EQ(st.droppedSlots, 0u);
    EXPECT_FALSE(pager.converged());
    pager.runUntilConverged(v.rays(), 50);
    EXPECT_TRUE(pager.converged());
    EXPECT_EQ(&pager.store(), same.get());
    // Nothing but the coarse top is read again for the identical store.
    uint64_t coarse = 0;
    for (int l = a->meta().levelCount() - 1; l >= 0 && l >= a->meta().levelCount() - o.coarseLevels;
         --l)
        for (const BrickRecord& r : same->records(l)) coarse += r.size;
    EXPECT_LE(pager.stats().bytesRead - readBefore, coarse);
    st = pager.switchStore(*other);
    EXPECT_EQ(st.keptSlots, 0u);
    EXPECT_EQ(st.droppedSlots, resident.size());
    pager.runUntilConverged(v.rays(), 50);
    EXPECT_TRUE(pager.converged());
    GpuPager fresh(*mCtx, *other, o);
    fresh.runUntilConverged(v.rays(), 50);
    std::vector<BrickKey> x = pager.residentKeys(), y = fresh.residentKeys();
    std::sort(x.begin(), x.end());
    std::sort(y.begin(), y.end());
    EXPECT_EQ(x, y);
}

TEST_F(GpuPaging, LodBiasAndDistanceShiftRequestsToCoarserLevels) {
    std::string path = makeStore("bias.brk", "synthetic:marschner-lobb?dims=128x128x128", 16);
    auto store = Store::open(path);
    auto meanLevel = [&](double distance, double bias) {
        PagerOptions o;
        o.hostBudgetBytes = 256 << 20;
        o.gpuBudgetBytes = 128 << 20;
        GpuPager pager(*mCtx, *store, o);
        LookAtView v;
        v.eye = {64, 64, 64 - distance};
        v.lookAt = {64, 64, 64};
        v.width = v.height = 32;
        v.lodBias = bias;
        pager.frame(v.rays());
        // What the shader asked for in its first frame (the pinned coarse top is resident, so
        // a view wanting only those levels asks for nothing), each brick one the CPU rule may
        // select.
        std::set<BrickKey> req(pager.everRequested().begin(), pager.everRequested().end());
        std::set<BrickKey> certain, possible;
        cpuLodSets(*store, pager.frameParams(v.rays()), certain, possible);
        double sum = 0;
        for (const auto& k : req) {
            EXPECT_TRUE(possible.count(k))
                << "distance " << distance << ", bias " << bias << ": requested level " << k.level;
            sum += k.level;
        }
        const double mean =
            req.empty() ? double(store->meta().levelCount() - 2) : sum / double(req.size());
        std::printf("distance %.0f bias %.0f: %zu requested, mean level %.2f\n", distance, bias,
                    req.size(), mean);
        return mean;
    };
    double near = meanLevel(80, 1), far = meanLevel(1200, 1), biased = meanLevel(80, 2);
    EXPECT_LT(near, far);
    EXPECT_LT(near, biased);
    std::remove(path.c_str());
}

TEST_F(GpuPaging, SmallBudgetsCompleteEveryFrameAndSettle) {
    std::string path = makeStore("small.brk", "synthetic:noise?dims=160x160x160&dtype=uint8", 16);
    auto store = Store::open(path);
    PagerOptions o;
    const uint64_t bb = store->meta().brickBytes();
    o.hostBudgetBytes = 60 * bb;
    o.gpuBudgetBytes = (1 << 20) + 40 * bb;  // room for ~40 bricks beside the fixed buffers
    o.uploadBricksPerFrame = 8;
    o.requestCapacity = 4096;
    GpuPager pager(*mCtx, *store, o);
    LookAtView v;
    v.eye = {80, 80, -40};
    v.lookAt = {80, 80, 80};
    v.width = v.height = 40;
    std::vector<float> a, b, levelA, levelB;
    int frames = 0;
    for (; frames < 150; ++frames) {
        FrameStats fs = pager.frame(v.rays(), &a, &levelA);
        PagerStats s = pager.stats();
        ASSERT_LE(s.gpuBytes, o.gpuBudgetBytes);
        ASSERT_LE(s.host.residentBytes, o.hostBudgetBytes);
        if (fs.saturated && fs.uploads == 0) break;
        if (pager.converged()) break;
    }
    EXPECT_LT(frames, 150) << "no livelock: the pool must fill or the view converge";
    // Settled: the image no longer changes and no uploads happen (no thrashing).
    for (int i = 0; i < 3; ++i) pager.frame(v.rays(), &a, &levelA);
    FrameStats fs = pager.frame(v.rays(), &b, &levelB);
    EXPECT_EQ(fs.uploads, 0u);
    EXPECT_EQ(a, b);
    // Every pixel that sees the volume was drawn from some resident level.
    size_t drawn = 0;
    for (float l : levelB) drawn += l >= 0;
    EXPECT_GT(drawn, levelB.size() / 2);
    PagerStats s = pager.stats();
    EXPECT_LE(s.host.peakResidentBytes, o.hostBudgetBytes);
    EXPECT_LE(s.residentSlots, s.slots);
    std::remove(path.c_str());
}

TEST_F(GpuPaging, Flythrough1024SparseWithSmallBudgetsSettlesWhenTheCameraStops) {
    std::string path = makeStore("fly.brk", "synthetic:blobs?dims=1024x1024x1024&count=40", 32);
    auto store = Store::open(path);
    PagerOptions o;
    o.hostBudgetBytes = 64 << 20;
    o.gpuBudgetBytes = 32 << 20;
    GpuPager pager(*mCtx, *store, o);
    LookAtView v;
    v.width = v.height = 48;
    v.lookAt = {512, 512, 512};
    v.up = {0, 0, 1};
    for (int f = 0; f < 24; ++f) {  // an orbit while the camera moves
        double a = f * 0.15;
        v.eye = {512 + 1400 * std::cos(a), 512 + 1400 * std::sin(a), 700};
        pager.frame(v.rays());
        ASSERT_LE(pager.stats().host.peakResidentBytes, o.hostBudgetBytes);
    }
    int settle = 0;
    for (; settle < 200; ++settle) {
        FrameStats fs = pager.frame(v.rays());
        if (fs.requests == 0 && pager.converged()) break;
    }
    EXPECT_LT(settle, 200) << "misses must fall to zero once the camera stops";
    PagerStats s = pager.stats();
    EXPECT_LE(s.gpuBytes, o.gpuBudgetBytes);
    EXPECT_LE(s.host.peakResidentBytes, o.hostBudgetBytes);
    RecordProperty("settle_frames", settle);
    std::remove(path.c_str());
}

TEST_F(GpuPaging, DenseFlyInUnderATightBudgetSettlesWithoutThrashing) {
    // A dense volume whose fly-in working set exceeds the pool: after the camera stops, uploads
    // must stop (converged, or saturated at the budget), not cycle through the pool.
    std::string path =
        makeStore("dense.brk", "synthetic:marschner-lobb?dims=256x256x256&dtype=uint16", 16);
    auto store = Store::open(path);
    PagerOptions o;
    const uint64_t bb = store->meta().brickBytes();
    o.hostBudgetBytes = 400 * bb;
    o.uploadBricksPerFrame = 16;
    o.requestCapacity = 8192;
    o.gpuBudgetBytes = 16 * bb + 4096 * 36 + 8192 * 4 + 64 * 1024 + 150 * bb;
    GpuPager pager(*mCtx, *store, o);
    LookAtView v;
    v.width = v.height = 40;
    v.lookAt = {128, 128, 128};
    v.up = {0, 0, 1};
    for (int f = 0; f < 12; ++f) {
        double k = 1.0 - (f + 1) / 12.0;
        v.eye = {128, 128 - 40 - 500 * k, 128 + 150 * k};
        pager.frame(v.rays());
    }
    uint64_t uploadsBefore = pager.stats().uploads;
    int settle = 0;
    bool settled = false;
    for (; settle < 120 && !settled; ++settle) {
        FrameStats fs = pager.frame(v.rays());
        settled = pager.converged() || (fs.saturated && fs.uploads == 0);
    }
    uint64_t uploadsAfter = pager.stats().uploads - uploadsBefore;
    EXPECT_TRUE(settled) << "after " << settle << " frames";
    EXPECT_LE(uploadsAfter, 2 * pager.slotCount()) << "the pool churned after the camera stopped";
    PagerStats s = pager.stats();
    EXPECT_LE(s.gpuBytes, o.gpuBudgetBytes);
    EXPECT_LE(s.host.peakResidentBytes, o.hostBudgetBytes);
    std::printf("dense fly-in: %llu slots, settled after %d frames, %llu uploads after stop\n",
                (unsigned long long)pager.slotCount(), settle, (unsigned long long)uploadsAfter);
    std::remove(path.c_str());
}

TEST_F(GpuPaging, OneConvergingLoopForSeveralPagers) {
    // Two pagers drawn by one pass: the loop runs until both converge; with one of them too
    // small for the view it stops once that one is stuck (saturated, nothing uploaded) two
    // frames running, and says so, instead of running out its frames.
    std::string path = makeStore("loop.brk", "synthetic:noise?dims=160x160x160&dtype=uint8", 16);
    auto store = Store::open(path);
    const uint64_t bb = store->meta().brickBytes();
    PagerOptions big, small;
    big.gpuBudgetBytes = 256ull << 20;
    small.gpuBudgetBytes = (1 << 20) + 40 * bb;
    small.hostBudgetBytes = 60 * bb;
    LookAtView v;
    v.eye = {80, 80, -40};
    v.lookAt = {80, 80, 80};
    v.width = v.height = 40;
    for (bool tight : {false, true}) {
        GpuPager a(*mCtx, *store, big), b(*mCtx, *store, tight ? small : big);
        std::vector<GpuPager*> pagers = {&a, &b};
        int calls = 0;
        const Convergence c = runUntilConverged(
            pagers,
            [&] {
                ++calls;
                return std::vector<FrameStats>{a.frame(v.rays()), b.frame(v.rays())};
            },
            100, true);
        std::printf("%s: %d frames, converged %d, saturated %d\n", tight ? "tight" : "roomy",
                    c.frames, int(c.converged), int(c.saturated));
        EXPECT_EQ(c.frames, calls);
        EXPECT_LT(c.frames, 100);
        EXPECT_TRUE(a.converged());
        EXPECT_EQ(c.converged, !tight);
        EXPECT_EQ(c.saturated, tight);
        EXPECT_EQ(b.converged(), !tight);
    }
    GpuPager lone(*mCtx, *store, big);
    EXPECT_THROW(runUntilConverged(
                     {&lone}, [] { return std::vector<FrameStats>{}; }, 3, true),
                 Error);
    std::remove(path.c_str());
}

// A pipeline whose descriptors exceed the device's per-stage limits is refused with an error
// that names it, the kind and both counts (the fused pass reads its nodes, tables and cells as
// texel buffers, which count as sampled images: the spec guarantees 16 per stage).
TEST_F(GpuPaging, APipelineBeyondTheDevicesPerStageLimitsIsRefusedByName) {
    const VkPhysicalDeviceLimits& lim = mCtx->properties().limits;
    auto make = [&](vk::BindingType type, uint32_t count) {
        vk::ComputePipelineDesc d{"too many",
                                  kPageTraverseSpv,
                                  sizeof(kPageTraverseSpv),
                                  {vk::BindingType::StorageBuffer, vk::BindingType::TexelBuffer,
                                   vk::BindingType::StorageBuffer, vk::BindingType::StorageBuffer,
                                   vk::BindingType::StorageBuffer, vk::BindingType::StorageBuffer,
                                   vk::BindingType::SampledImage, type},
                                  0,
                                  {},
                                  {1, 1, 1, 1, 1, 1, 1, count}};
        vk::ComputePipeline pipe(*mCtx, d);
    };
    // Within the limits: the page traversal's bindings plus one more array.
    EXPECT_NO_THROW(make(vk::BindingType::StorageBuffer, 1));
    // The page traversal already takes 5 storage buffers and 2 sampled descriptors.
    const uint32_t overBuffers = lim.maxPerStageDescriptorStorageBuffers - 5 + 1;
    const uint32_t overSampled = lim.maxPerStageDescriptorSampledImages - 2 + 1;
    for (auto [type, count, what] :
         {std::tuple{vk::BindingType::StorageBuffer, overBuffers, "storage buffers"},
          std::tuple{vk::BindingType::TexelBuffer, overSampled,
                     "sampled images and texel buffers"}}) {
        try {
            make(type, count);
            ADD_FAILURE() << "accepted " << count << " more " << what;
        } catch (const Error& e) {
            const std::string m = e.what();
            EXPECT_NE(m.find("'too many'"), std::string::npos) << m;
            EXPECT_NE(m.find(what), std::string::npos) << m;
            EXPECT_NE(m.find(mCtx->properties().deviceName), std::string::npos) << m;
        }
    }
}

}  // namespace
}  // namespace brickray
