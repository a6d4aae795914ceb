#include "sim/telescope.h"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>
#include <numbers>

namespace plumb::sim {
namespace {

constexpr double kPi = std::numbers::pi;

TEST(Telescope, IdealMountMatchesSphericalTrigonometry) {
  // The optical axis of an ideal mount at (τ, δ) has sin h = sin φ sin δ + cos φ cos δ cos τ,
  // and the tube sensor's reading is the vertical turned by A: |f| = 1, f·Aᵀ's x = sin h.
  TelescopeConfig c;
  c.truth.latitude_rad = 0.7;
  Rng rng(3);
  c.truth.tube_attitude = random_attitude(rng);
  Telescope scope(c, 1);
  for (double tau : {-2.0, 0.0, 1.1})
    for (double delta : {-0.4, 0.5, 1.2}) {
      const Eigen::RowVector3d f = scope.true_tube_gravity(tau, delta);
      EXPECT_NEAR(f.norm(), 1.0, 1e-15);
      const double sin_h =
          std::sin(0.7) * std::sin(delta) + std::cos(0.7) * std::cos(delta) * std::cos(tau);
      EXPECT_NEAR((f * c.truth.tube_attitude.transpose())(0), sin_h, 1e-14);
      EXPECT_NEAR(scope.true_altitude(tau, delta), std::asin(sin_h), 1e-14);
    }
}

TEST(Telescope, NoiseHasTheConfiguredSigmaAndIsReproducible) {
  TelescopeConfig c = paper_telescope();
  c.tube_noise_g = 2e-4;
  Telescope a(c, 42), b(c, 42);
  double sum2 = 0;
  const int n = 20000;
  for (int k = 0; k < n; ++k) {
    const TelescopeReading r = a.read(0.3, 0.6);
    EXPECT_EQ(r.tube_g, b.read(0.3, 0.6).tube_g);
    sum2 += (r.tube_g - a.true_tube_gravity(0.3, 0.6)).squaredNorm();
  }
  EXPECT_NEAR(std::sqrt(sum2 / (3 * n)), 2e-4, 2e-4 * 0.02);
  // Means of 10 bins: σ/√10.
  double mean2 = 0;
  for (int k = 0; k < 2000; ++k)
    mean2 += (a.read_mean(0.3, 0.6, 10).tube_g - a.true_tube_gravity(0.3, 0.6)).squaredNorm();
  EXPECT_NEAR(std::sqrt(mean2 / 6000), 2e-4 / std::sqrt(10.0), 2e-4 / std::sqrt(10.0) * 0.05);
}

TEST(Telescope, HourSensorSeesNoDeclination) {
  const TelescopeConfig c = paper_telescope();
  Telescope scope(c, 1);
  EXPECT_EQ(scope.true_hour_gravity(0.4), scope.true_hour_gravity(0.4));
  const TelescopeReading r1 = scope.read(0.4, 0.1), r2 = scope.read(0.4, 1.3);
  EXPECT_LT((r1.hour_g - r2.hour_g).norm(), 2e-3);
  EXPECT_GT((r1.tube_g - r2.tube_g).norm(), 0.5);
}

TEST(Telescope, RandomPositionsAreAboveTheLimitOnBothSides) {
  Telescope scope(paper_telescope(), 5);
  Rng rng(9);
  int flipped = 0;
  for (int k = 0; k < 1000; ++k) {
    double tau, delta;
    random_position(scope, rng, 0.2, &tau, &delta);
    EXPECT_GE(scope.true_altitude(tau, delta), 0.2 - 1e-2);  // misalignment moves it a little
    if (std::abs(delta) > kPi / 2) ++flipped;
  }
  EXPECT_GT(flipped, 400);
  EXPECT_LT(flipped, 600);
}

TEST(Telescope, RandomAttitudeIsARotation) {
  Rng rng(11);
  for (int k = 0; k < 10; ++k) {
    const Eigen::Matrix3d R = random_attitude(rng);
    EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-14);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-14);
  }
}

}  // namespace
}  // namespace plumb::sim
