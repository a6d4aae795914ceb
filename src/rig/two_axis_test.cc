#include "rig/two_axis.h"

#include <gtest/gtest.h>

#include <cmath>

#include "rig/mesh.h"

namespace plumb::rig {
namespace {

TEST(TwoAxis, InverseKinematicsRoundTripsOverTheSphere) {
  for (const auto& d : fibonacci_sphere(500)) {
    const GearAngles a = gear_angles_for(d);
    EXPECT_LT((ideal_direction(a) - d).norm(), 1e-12);
  }
  // Level platform: both gears at zero.
  const GearAngles zero = gear_angles_for(Eigen::RowVector3d(0, 0, 1));
  EXPECT_NEAR(zero.gear1_rad, 0.0, 1e-15);
  EXPECT_NEAR(zero.gear2_rad, 0.0, 1e-15);
  // Turning both gears together tips the platform about the driven axis (θ); turning them
  // against each other spins the free gear about the arm (ψ).
  EXPECT_LT(
      (ideal_direction({0.3, 0.3}) - Eigen::RowVector3d(-std::sin(0.3), 0, std::cos(0.3))).norm(),
      1e-15);
  EXPECT_LT(
      (ideal_direction({0.3, -0.3}) - Eigen::RowVector3d(0, std::sin(0.3), std::cos(0.3))).norm(),
      1e-15);
}

TEST(TwoAxis, TiltAndRollAreTheHalfSumAndHalfDifference) {
  const TiltRoll d = tilt_roll({0.5, -0.1});
  EXPECT_DOUBLE_EQ(d.tilt_rad, 0.2);
  EXPECT_DOUBLE_EQ(d.roll_rad, 0.3);
}

}  // namespace
}  // namespace plumb::rig
