#include <gtest/gtest.h>

#include <random>

#include "core/bytes.h"
#include "core/error.h"
#include "core/math.h"

namespace brickray {

TEST(Mat4, InverseAffineUndoesRandomAffines) {
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> u(-3, 3);
    for (int n = 0; n < 200; ++n) {
        Mat4 m;
        for (int r = 0; r < 3; ++r)
            for (int c = 0; c < 4; ++c) m(r, c) = u(rng) + (r == c ? 4 : 0);
        const Mat4 id = m * m.inverseAffine();
        for (int r = 0; r < 4; ++r)
            for (int c = 0; c < 4; ++c) EXPECT_NEAR(id(r, c), r == c ? 1 : 0, 1e-12);
        const Vec3d p{u(rng), u(rng), u(rng)};
        const Vec3d q = m.inverseAffine().transformPoint(m.transformPoint(p));
        for (int a = 0; a < 3; ++a) EXPECT_NEAR(q[a], p[a], 1e-12);
    }
}

TEST(Mat4, SingularAffineThrows) {
    Mat4 m = Mat4::scale(1, 0, 1);
    EXPECT_THROW(m.inverseAffine(), Error);
}

TEST(Box3, IntersectAndCount) {
    const Box3 a{{0, 0, 0}, {4, 5, 6}}, b{{2, -1, 3}, {9, 2, 4}};
    const Box3 c = a.intersect(b);
    EXPECT_EQ(c, (Box3{{2, 0, 3}, {4, 2, 4}}));
    EXPECT_EQ(c.count(), 4u);
    EXPECT_TRUE(a.contains(c));
    EXPECT_FALSE(c.contains(a));
    EXPECT_EQ(a.intersect(Box3{{5, 0, 0}, {6, 1, 1}}).count(), 0u);
}

TEST(Bytes, ParsesSuffixesAndRefusesNonsense) {
    EXPECT_EQ(parseByteSize("4096"), 4096u);
    EXPECT_EQ(parseByteSize("256M"), uint64_t(256) << 20);
    EXPECT_EQ(parseByteSize("1.5GiB"), uint64_t(3) << 29);
    EXPECT_EQ(parseByteSize("2g"), uint64_t(2) << 30);
    for (const char* bad : {"", "M", "12Q", "-1G", "1e30"})
        EXPECT_THROW(parseByteSize(bad), UsageError) << bad;
    EXPECT_EQ(formatBytes(512), "512 B");
    EXPECT_EQ(formatBytes(double(uint64_t(3) << 29)), "1.5 GiB");
}

TEST(Error, HintsNameSettingsByFieldForFrontEndsToRename) {
    const FormatError e("'a': uneven slice spacing", {"allowUneven"}, "to accept");
    EXPECT_STREQ(e.what(), "'a': uneven slice spacing (allowUneven to accept)");
    EXPECT_EQ(e.message(), "'a': uneven slice spacing");
    EXPECT_EQ(e.hintFields(), std::vector<std::string>{"allowUneven"});
    EXPECT_EQ(Error::withHint(e.message(), {"--dims", "--dtype"}, "give them"),
              "'a': uneven slice spacing (--dims and --dtype give them)");
    const UsageError plain("no hint");
    EXPECT_STREQ(plain.what(), "no hint");
    EXPECT_TRUE(plain.hintFields().empty());
    EXPECT_EQ(plain.message(), "no hint");
}

}  // namespace brickray
