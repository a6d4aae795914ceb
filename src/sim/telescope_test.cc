#include "sim/telescope.h"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>

#include "core/units.h"
#include "mount/model.h"

namespace plumb::sim {
namespace {

using plumb::units::kPi;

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

// A mount with large random misalignment (every term of Eqs. 29-31 a few degrees, the tube
// flexure too), random sensor attitudes, at a random latitude.
mount::MountModel random_mount(Rng& rng) {
  mount::MountModel m;
  m.latitude_rad = rng.uniform(-1.5, 1.5);
  for (int t = mount::kTermA; t <= mount::kTermI; ++t) m.terms[t] = 0.05 * rng.normal();
  m.terms[mount::kTermTF] = 0.02 * rng.normal();
  m.tube_attitude = random_attitude(rng);
  m.has_hour_sensor = true;
  m.hour_attitude = random_attitude(rng);
  return m;
}

struct Disagreement {
  double tube_g = 0, hour_g = 0, sin_alt = 0;
};

// The largest difference between the simulator's kinematic truth and the pointing model's
// equations over `poses` random (τ, δ), both over (−π, π].
Disagreement disagreement(const mount::MountModel& truth, const mount::MountModel& model, Rng& rng,
                          int poses) {
  TelescopeConfig c;
  c.truth = truth;
  const Telescope scope(c, 1);
  Disagreement d;
  for (int k = 0; k < poses; ++k) {
    const double tau = rng.uniform(-kPi, kPi), delta = rng.uniform(-kPi, kPi);
    d.tube_g = std::max(
        d.tube_g, (scope.true_tube_gravity(tau, delta) - mount::tube_reading(model, tau, delta))
                      .cwiseAbs()
                      .maxCoeff());
    d.hour_g = std::max(
        d.hour_g,
        (scope.true_hour_gravity(tau) - mount::hour_reading(model, tau)).cwiseAbs().maxCoeff());
    // sin h, not h: asin loses digits near the zenith.
    d.sin_alt = std::max(d.sin_alt, std::abs(std::sin(scope.true_altitude(tau, delta)) -
                                             std::sin(mount::altitude(model, tau, delta))));
  }
  return d;
}

TEST(Telescope, KinematicTruthAgreesWithThePointingModelsEquations) {
  // The second method: the simulator turns the mount's physical axes about one another in the
  // world frame (telescope_frames); the pointing model multiplies the paper's matrices
  // G·H·Pt·X·Pd·T·F·A (mount/model.h). Written apart, they agree to rounding if both are right.
  Rng rng(20140716);
  Disagreement worst;
  for (int n = 0; n < 100; ++n) {
    const mount::MountModel m = random_mount(rng);
    const Disagreement d = disagreement(m, m, rng, 100);
    worst.tube_g = std::max(worst.tube_g, d.tube_g);
    worst.hour_g = std::max(worst.hour_g, d.hour_g);
    worst.sin_alt = std::max(worst.sin_alt, d.sin_alt);
  }
  EXPECT_LT(worst.tube_g, 1e-12);
  EXPECT_LT(worst.hour_g, 1e-12);
  EXPECT_LT(worst.sin_alt, 1e-12);
}

TEST(Telescope, TheSecondMethodSeesAnErrorOfOneNanoradianInAnyTerm) {
  // The agreement above is not slack: a model whose term is off by 1e-9 rad (0.2 mas), or whose
  // latitude is, disagrees with the truth by far more than the tolerance of 1e-12.
  Rng rng(7);
  const mount::MountModel m = random_mount(rng);
  for (int t = -1; t < mount::kTermCount; ++t) {
    mount::MountModel off = m;
    (t < 0 ? off.latitude_rad : off.terms[t]) += 1e-9;
    const Disagreement d = disagreement(m, off, rng, 200);
    EXPECT_GT(d.tube_g, 1e-10) << (t < 0 ? "latitude" : mount::term_info(t).letter);
  }
}

TEST(Telescope, FramesAreRotationsAndTheAxesTurnAboutThemselves) {
  // Physical checks of the chain: every frame is a rotation; the hour axis turns about the
  // polar housing's z (it stays put), the declination frame about its own y.
  Rng rng(12);
  const mount::MountModel m = random_mount(rng);
  const TelescopeFrames a = telescope_frames(m, 0.3, 0.5), b = telescope_frames(m, 1.4, -2.0);
  for (const Eigen::Matrix3d* r :
       {&a.polar, &a.hour, &a.declination, &a.optical, &a.tube_sensor, &a.hour_sensor}) {
    EXPECT_LT((r->transpose() * *r - Eigen::Matrix3d::Identity()).norm(), 1e-14);
    EXPECT_NEAR(r->determinant(), 1.0, 1e-14);
  }
  EXPECT_LT((a.polar - b.polar).norm(), 1e-15);
  EXPECT_LT((a.hour.col(2) - a.polar.col(2)).norm(), 1e-15);
  EXPECT_LT((b.hour.col(2) - a.polar.col(2)).norm(), 1e-15);
  const TelescopeFrames c = telescope_frames(m, 0.3, -1.0);
  EXPECT_LT((c.hour - a.hour).norm(), 1e-15);
  EXPECT_LT((c.declination.col(1) - a.declination.col(1)).norm(), 1e-15);
  // The hour angle turns the hour frame by exactly Δτ about the polar axis, west positive:
  // the frame's x moves from the meridian towards the west (−y0 at τ = 0).
  const double cos_turn = a.hour.col(0).dot(b.hour.col(0));
  EXPECT_NEAR(cos_turn, std::cos(1.4 - 0.3), 1e-14);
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
