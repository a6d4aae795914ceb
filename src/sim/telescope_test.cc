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

TEST(Telescope, TubeAtTheZenithReadsTheVerticalAlongTheOpticalAxis) {
  // An ideal mount at τ = 0, δ = φ points the optical axis (x of the tube's optical frame) at
  // the zenith, on either side of the pier; the specific force is then (1, 0, 0) in that frame.
  TelescopeConfig c;
  c.truth.latitude_rad = 0.7;
  Rng rng(4);
  c.truth.tube_attitude = random_attitude(rng);
  Telescope scope(c, 1);
  const Eigen::Matrix3d At = c.truth.tube_attitude.transpose();
  const Eigen::RowVector3d x(1, 0, 0);
  EXPECT_LT((scope.true_tube_gravity(0, 0.7) * At - x).norm(), 1e-14);
  EXPECT_LT((scope.true_tube_gravity(kPi, kPi - 0.7) * At - x).norm(), 1e-14);
  EXPECT_NEAR(scope.true_altitude(0, 0.7), kPi / 2, 1e-7);
}

TEST(Telescope, IdealHourSensorSeesTheVerticalTurnAboutThePolarAxis) {
  // Worked out by hand from the geometry, not from src/mount: at τ = 0 the hour-axis frame has
  // z on the polar axis (north, elevation φ), x on the meridian's equator point (south,
  // elevation 90° − φ) and y east, so the vertical (0, 0, 1) of x0 south / z0 zenith reads
  // (cos φ, 0, sin φ) in it. Turning the axis west by τ turns the frame by −τ about z, so the
  // vertical reads (cos φ cos τ, cos φ sin τ, sin φ); the sensor reads that times A1.
  const double phi = 0.7;
  TelescopeConfig c;
  c.truth.latitude_rad = phi;
  c.truth.has_hour_sensor = true;
  Rng rng(5);
  c.truth.hour_attitude = random_attitude(rng);
  Telescope scope(c, 1);
  for (double tau : {-3.0, -1.2, 0.0, 0.4, 2.5}) {
    const Eigen::RowVector3d expected =
        Eigen::RowVector3d(std::cos(phi) * std::cos(tau), std::cos(phi) * std::sin(tau),
                           std::sin(phi)) *
        c.truth.hour_attitude;
    EXPECT_LT((scope.true_hour_gravity(tau) - expected).norm(), 1e-14) << tau;
  }
}

TEST(Telescope, HourSensorTurnsWithTheHourAngleAndSeesNoDeclination) {
  // With the paper's misalignment the polar axis is off the meridian, but the hour-axis frame
  // still turns about it: the vertical's component along the axis (z) stays fixed and its
  // projection on the xy plane turns by exactly τ.
  TelescopeConfig c = paper_telescope();
  c.tube_noise_g = 0;
  c.hour_noise_g = 0;
  Telescope scope(c, 1);
  const Eigen::Matrix3d A1t = c.truth.hour_attitude.transpose();
  const Eigen::RowVector3d u0 = scope.true_hour_gravity(0) * A1t;
  for (double tau : {-2.9, -0.7, 0.4, 1.6, 3.1}) {
    const Eigen::RowVector3d u = scope.true_hour_gravity(tau) * A1t;
    EXPECT_NEAR(u.norm(), 1, 1e-15);
    EXPECT_NEAR(u(2), u0(2), 1e-15) << tau;
    const double turned = std::atan2(u(1), u(0)) - std::atan2(u0(1), u0(0));
    EXPECT_NEAR(std::remainder(turned - tau, 2 * kPi), 0, 1e-13) << tau;
  }
  const TelescopeReading r1 = scope.read(0.4, 0.1), r2 = scope.read(0.4, 1.3);
  EXPECT_EQ(r1.hour_g, r2.hour_g);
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
