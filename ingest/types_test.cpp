#include "ingest/types.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace brickray {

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

TEST(DTypes, CastRoundsAndClampsToTheStoredType) {
    EXPECT_EQ(castToDType(DType::UInt8, 300.0), 255.0);
    EXPECT_EQ(castToDType(DType::UInt8, -4.0), 0.0);
    EXPECT_EQ(castToDType(DType::Int16, -40000.0), -32768.0);
    EXPECT_EQ(castToDType(DType::UInt16, 2.5), 3.0);
    EXPECT_EQ(castToDType(DType::Float32, 0.1), double(0.1f));
    EXPECT_EQ(parseDType("float"), DType::Float32);
    EXPECT_THROW(parseDType("int64"), UsageError);
}

}  // namespace brickray
