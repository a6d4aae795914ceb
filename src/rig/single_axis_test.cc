#include "rig/single_axis.h"

#include <gtest/gtest.h>

#include <cmath>

namespace plumb::rig {
namespace {

TEST(Holder, FourUnitNormalsOnTheCubeDiagonalsOneOfEachOddParity) {
  const auto n = holder_normals();
  for (int k = 0; k < 4; ++k) {
    EXPECT_NEAR(n[k].norm(), 1.0, 1e-15);
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(std::abs(n[k][i]), 1 / std::sqrt(3.0), 1e-15);
    // (1,1,1), (1,−1,−1), (−1,1,−1), (−1,−1,1): the product of the signs is +1.
    EXPECT_GT(n[k][0] * n[k][1] * n[k][2], 0);
    for (int j = 0; j < k; ++j) EXPECT_NEAR(n[k].dot(n[j]), -1.0 / 3, 1e-15);
  }
}

}  // namespace
}  // namespace plumb::rig
