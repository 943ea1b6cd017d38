#include "core/morton.h"

#include <gtest/gtest.h>

#include <random>

#include "core/math.h"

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

}  // namespace brickray
