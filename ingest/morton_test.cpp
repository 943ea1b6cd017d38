#include "ingest/morton.h"

#include <gtest/gtest.h>

#include <random>

#include "ingest/types.h"

namespace brickray {

TEST(Morton, RoundTripRandom) {
    std::mt19937_64 rng(7);
    std::uniform_int_distribution<int64_t> d(0, kMortonMaxCoord);
    for (int n = 0; n < 200000; ++n) {
        Vec3i c{d(rng), d(rng), d(rng)};
        EXPECT_EQ(mortonDecode(mortonEncode(c[0], c[1], c[2])), c);
    }
}

TEST(Morton, ChildrenAreConsecutive) {
    for (int64_t i = 0; i < 16; ++i)
        for (int64_t j = 0; j < 16; ++j)
            for (int64_t k = 0; k < 16; ++k) {
                uint64_t parent = mortonEncode(i, j, k);
                for (int c = 0; c < 8; ++c) {
                    uint64_t child =
                        mortonEncode(2 * i + (c & 1), 2 * j + ((c >> 1) & 1), 2 * k + (c >> 2));
                    EXPECT_EQ(child, parent * 8 + uint64_t(c));
                }
            }
}

TEST(Morton, BitLayout) {
    EXPECT_EQ(mortonEncode(1, 0, 0), 1u);
    EXPECT_EQ(mortonEncode(0, 1, 0), 2u);
    EXPECT_EQ(mortonEncode(0, 0, 1), 4u);
    EXPECT_EQ(mortonEncode(kMortonMaxCoord, kMortonMaxCoord, kMortonMaxCoord), (1ull << 63) - 1);
}

TEST(Levels, DimsAreCeilOfHalvings) {
    std::mt19937_64 rng(3);
    std::uniform_int_distribution<int64_t> d(1, 5000);
    for (int n = 0; n < 2000; ++n) {
        Vec3i d0{d(rng), d(rng), d(rng)};
        int64_t B = 8 << (n % 4);
        int L = levelCount(d0, B);
        for (int l = 0; l < L; ++l) {
            Vec3i dl = levelDims(d0, l);
            for (int a = 0; a < 3; ++a) {
                double expect = std::ceil(double(d0[a]) / std::pow(2.0, l));
                EXPECT_EQ(dl[a], int64_t(expect));
                if (l > 0) {
                    EXPECT_EQ(dl[a], (levelDims(d0, l - 1)[a] + 1) / 2);
                }
            }
            bool fits = dl[0] <= B && dl[1] <= B && dl[2] <= B;
            EXPECT_EQ(fits, l == L - 1) << "level " << l << " of " << L;
        }
    }
}

}  // namespace brickray
