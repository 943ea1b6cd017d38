// Fault injection for the loader under the renderer: read errors (transient and permanent),
// a short read (the store file truncated under an open store) and a brick whose checksum fails
// (a byte flipped on disk). The renderer must finish, report the unreadable bricks, and draw
// them from their ancestors: no holes, no crash.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <map>
#include <mutex>

#include "core/morton.h"
#include "ingest/test_support.h"
#include "render/raycaster.h"
#include "render/reference.h"

namespace brickray {
namespace {

using testing_support::buildTestStore;
using testing_support::FunctionSource;

TEST(Faults, TheRendererDrawsAncestorsOfUnreadableBricksAndReportsThem) {
    std::string why;
    if (!vk::Context::available(&why)) GTEST_SKIP() << why;
    // A smooth dense ball, 64^3 in bricks of 16: 64 level-0 bricks, 8 at level 1.
    FunctionSource src(
        {64, 64, 64}, DType::UInt8,
        [](int64_t x, int64_t y, int64_t z) {
            const double r = std::sqrt((x - 31.5) * (x - 31.5) + (y - 31.5) * (y - 31.5) +
                                       (z - 31.5) * (z - 31.5));
            return std::clamp(250 - 6.0 * r, 0.0, 250.0);
        },
        "ball");
    const std::string path = buildTestStore(src, "faults.brk", 16);
    auto store = Store::open(path);
    const auto& l0 = store->records(0);
    ASSERT_GE(l0.size(), 40u);
    std::vector<BrickRecord> stored;
    for (const auto& r : l0)
        if (r.size > 0) stored.push_back(r);
    std::sort(stored.begin(), stored.end(),
              [](const BrickRecord& a, const BrickRecord& b) { return a.offset < b.offset; });
    ASSERT_GE(stored.size(), 8u);
    // 1. A checksum failure: flip a byte inside one brick's stored bytes.
    const BrickRecord corrupt = stored[stored.size() / 2];
    {
        int fd = ::open(path.c_str(), O_RDWR);
        ASSERT_GE(fd, 0);
        unsigned char b = 0;
        ASSERT_EQ(::pread(fd, &b, 1, off_t(corrupt.offset + corrupt.size / 2)), 1);
        b ^= 0x5a;
        ASSERT_EQ(::pwrite(fd, &b, 1, off_t(corrupt.offset + corrupt.size / 2)), 1);
        // 2. A short read: the file loses its last brick's tail while the store is open.
        const BrickRecord& last = stored.back();
        ASSERT_EQ(::ftruncate(fd, off_t(last.offset + last.size / 3)), 0);
        ::close(fd);
    }
    const BrickRecord last = stored.back();
    // 3. Read errors: one brick fails once (then reads), one fails every time.
    const BrickKey flaky{0, stored[1].morton}, dead{0, stored[2].morton};
    std::mutex m;
    std::map<uint64_t, int> attempts;
    PagerOptions po;
    po.faults = [&](const BrickKey& k) {
        std::lock_guard<std::mutex> lock(m);
        const int n = attempts[k.morton + (uint64_t(k.level) << 60)]++;
        if (k == dead) return ErrorCode::Io;
        if (k == flaky && n == 0) return ErrorCode::Io;
        return ErrorCode::Ok;
    };
    vk::Context ctx;
    Raycaster rc(ctx, *store, po);
    RenderSettings s;
    s.camera = defaultCamera(store->meta(), "anterior", 64, 64, 30);
    s.camera.lodBias = 0;
    TransferFunction tf;
    tf.points = {{20, 1, 0.8, 0.6, 0}, {120, 1, 0.9, 0.7, 0.08}, {250, 1, 1, 1, 0.3}};
    s.tf = tf;
    RenderStats st;
    RenderImage img = rc.render(s, 80, &st);
    EXPECT_TRUE(st.converged) << "unreadable bricks must not keep the view from completing";
    EXPECT_LT(st.frames, 80);
    std::set<uint64_t> unreadable;
    for (const BrickKey& k : st.pager.unreadable) {
        EXPECT_EQ(k.level, 0u);
        unreadable.insert(k.morton);
    }
    EXPECT_TRUE(unreadable.count(corrupt.morton)) << "the checksum failure is reported";
    EXPECT_TRUE(unreadable.count(last.morton)) << "the short read is reported";
    EXPECT_TRUE(unreadable.count(dead.morton)) << "the dead brick is reported";
    EXPECT_FALSE(unreadable.count(flaky.morton)) << "one read error is retried, then read";
    EXPECT_EQ(unreadable.size(), 3u);
    EXPECT_GE(st.pager.readErrors, 1u + 3u + 2u);  // flaky once, dead 3x, corrupt, short
    // No holes: drawn from level 1 there, the image stays close to the intact reference.
    auto intactPath = buildTestStore(src, "faults-intact.brk", 16);
    auto intact = Store::open(intactPath);
    DenseVolume vol = DenseVolume::load(*intact);
    RenderImage ref = renderReference(*intact, vol, s);
    double worstAlpha = 0;
    for (size_t i = 3; i < img.rgba.size(); i += 4)
        worstAlpha = std::max(worstAlpha, double(ref.rgba[i] - img.rgba[i]));
    const ImageError e = imageError(img, ref);
    std::printf(
        "faults: %zu unreadable, %llu read errors, %d frames; vs intact reference "
        "max %.3f, PSNR %.1f dB, worst coverage loss %.3f\n",
        unreadable.size(), (unsigned long long)st.pager.readErrors, st.frames, e.maxAbs, e.psnr,
        worstAlpha);
    EXPECT_LT(worstAlpha, 0.1) << "a hole where a brick is missing";
    EXPECT_GT(e.psnr, 30);
    // Rendering again (a new view) asks for nothing unreadable again and stays complete.
    s.camera = defaultCamera(store->meta(), "left", 48, 48, 30);
    s.camera.lodBias = 0;
    rc.render(s, 80, &st);
    EXPECT_TRUE(st.converged);
    EXPECT_EQ(st.pager.unreadable.size(), unreadable.size());
}

}  // namespace
}  // namespace brickray
