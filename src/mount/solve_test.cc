#include "mount/solve.h"

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <cmath>

#include "core/units.h"
#include "mount/horizon.h"
#include "mount/rotation.h"
#include "sim/telescope.h"

namespace plumb::mount {
namespace {

using plumb::units::kDeg;
using plumb::units::kPi;

MountModel misaligned_model(bool hour, double tf = 0) {
  MountModel m = sim::paper_telescope().truth;
  m.terms[kTermC] = 4e-4;
  m.terms[kTermE] = -3e-4;
  m.terms[kTermF] = 6e-4;
  m.terms[kTermTF] = tf;
  m.has_hour_sensor = hour;
  m.noise_g = 2e-4;
  return m;
}

TEST(Solve, ClosedFormIsEq46To49ForTheIdealMount) {
  MountModel m;
  m.latitude_rad = 47.5 * kDeg;
  const double cp = std::cos(m.latitude_rad), sp = std::sin(m.latitude_rad);
  for (double tau : {-1.2, -0.3, 0.4, 1.0})
    for (double delta : {-0.5, 0.3, 1.1}) {
      const Eigen::RowVector3d a = tube_reading(m, tau, delta);
      const double hint = tau;
      const Solution s = solve(m, a, nullptr, &hint);
      // Eq. 46: τ = 90° ± arccos(a_y / cos φ), here on the branch of the hint.
      const double t46a = kPi / 2 - std::acos(a(1) / cp), t46b = kPi / 2 + std::acos(a(1) / cp);
      const double t46 =
          std::abs(wrap_pi(t46a - tau)) < std::abs(wrap_pi(t46b - tau)) ? t46a : t46b;
      // Eqs. 47-49.
      const double dx = a(0) * cp * std::cos(t46) + a(2) * sp;
      const double dy = a(0) * sp - a(2) * cp * std::cos(t46);
      EXPECT_NEAR(wrap_pi(s.ha_rad - t46), 0, 1e-12);
      EXPECT_NEAR(s.dec_rad, std::atan2(dy, dx), 1e-12);
      EXPECT_NEAR(s.ha_rad, tau, 1e-12);
      EXPECT_NEAR(s.dec_rad, delta, 1e-12);
    }
}

// Round trips over the whole sky, both sides of the pier, with the full misaligned model.
TEST(Solve, RoundTripWholeSkyBothSidesNoiseFree) {
  for (double tf : {0.0, 1.5e-3}) {
    const MountModel m = misaligned_model(true, tf);
    const Solver solver(m);
    int checked = 0;
    for (double tau = -kPi + 0.05; tau < kPi; tau += 0.21)
      for (double delta = -kPi + 0.03; delta < kPi; delta += 0.17) {
        const Eigen::RowVector3d a = tube_reading(m, tau, delta), h = hour_reading(m, tau);
        const Solution s = solver.solve(a, &h);
        if (std::abs(std::cos(delta)) < std::sin(0.5 * kDeg)) continue;
        ASSERT_EQ(s.flag, Flag::kOk) << tau << " " << delta << " " << flag_name(s.flag);
        EXPECT_NEAR(wrap_pi(s.ha_rad - tau), 0, 1e-9) << tau << " " << delta;
        EXPECT_NEAR(wrap_pi(s.dec_rad - delta), 0, 1e-9) << tau << " " << delta;
        EXPECT_NEAR(s.alt_rad, altitude(m, tau, delta), 1e-9);
        ++checked;
      }
    EXPECT_GT(checked, 900);
  }
}

// A per-reading noise must give what a Solver built with that noise gives (second method),
// and change only the uncertainty: the position is a property of the reading alone.
TEST(Solve, PerReadingNoiseEqualsASolverBuiltWithIt) {
  const MountModel m = misaligned_model(true);
  const Solver by_model(m);
  SolveOptions o;
  o.noise_g = 7e-4;
  const Solver by_options(m, o);
  const Eigen::RowVector3d noise(3e-4, -2e-4, 1e-4), hnoise(-1e-4, 2e-4, 2e-4);
  for (double tau : {-1.0, 0.2, 1.3})
    for (double delta : {-0.4, 0.5, 2.5}) {
      const Eigen::RowVector3d a = tube_reading(m, tau, delta) + noise;
      const Eigen::RowVector3d h = hour_reading(m, tau) + hnoise;
      const Solution want = by_options.solve(a, &h);
      const Solution got = by_model.solve(a, &h, nullptr, 7e-4);
      const Solution plain = by_model.solve(a, &h);
      EXPECT_EQ(got.flag, want.flag);
      EXPECT_DOUBLE_EQ(got.ha_rad, want.ha_rad);
      EXPECT_DOUBLE_EQ(got.dec_rad, want.dec_rad);
      EXPECT_DOUBLE_EQ(got.sigma_rad, want.sigma_rad);
      EXPECT_DOUBLE_EQ(got.chi2, want.chi2);
      EXPECT_NEAR(got.sigma_rad / plain.sigma_rad, 7e-4 / m.noise_g, 1e-12);
      EXPECT_DOUBLE_EQ(got.ha_rad, plain.ha_rad);
    }
}

TEST(Solve, ReadingNoiseAddsTheBinsStandardErrorToTheModelsInQuadrature) {
  MountModel m = misaligned_model(true);
  m.noise_g = 3e-4;
  // Two sensors with per-axis spreads of 4e-3 g, 80 samples: 4e-3/sqrt(80) = 4.472e-4 g.
  const Eigen::RowVector3d s(4e-3, 4e-3, 4e-3);
  const double want = std::sqrt(4e-3 * 4e-3 / 80 + 3e-4 * 3e-4);
  EXPECT_NEAR(reading_noise_g(m, {{s, 80}, {s, 80}}), want, 1e-15);
  // Unequal axes, sensors and bin sizes: the mean square over all six channels.
  const Eigen::RowVector3d t(1e-3, 2e-3, 3e-3), u(2e-3, 2e-3, 2e-3);
  EXPECT_NEAR(reading_noise_g(m, {{t, 10}, {u, 40}}),
              std::sqrt(((1 + 4 + 9) * 1e-6 / 10 + 12e-6 / 40) / 6 + 9e-8), 1e-15);
}

TEST(Solve, TubeAloneIsAmbiguousUnlessHintedAndGivesBothBranches) {
  const MountModel m = misaligned_model(false);
  const Solver solver(m);
  const double tau = 0.6, delta = 0.5;
  const Eigen::RowVector3d a = tube_reading(m, tau, delta);
  const Solution s = solver.solve(a);
  EXPECT_EQ(s.flag, Flag::kAmbiguous);
  ASSERT_TRUE(s.has_alternative);
  // One of the two branches is the truth; the other reads the same.
  const bool first = std::abs(wrap_pi(s.ha_rad - tau)) < 1e-9;
  const double ot = first ? s.alt_ha_rad : s.ha_rad, od = first ? s.alt_dec_rad : s.dec_rad;
  EXPECT_TRUE(first || std::abs(wrap_pi(s.alt_ha_rad - tau)) < 1e-9);
  EXPECT_LT((tube_reading(m, ot, od) - a).norm(), 1e-12);
  EXPECT_GT(std::abs(wrap_pi(ot - tau)), 0.1);
  // A rough hint (10° off) resolves it.
  const double hint = tau + 10 * kDeg;
  const Solution hinted = solver.solve(a, nullptr, &hint);
  EXPECT_EQ(hinted.flag, Flag::kOk);
  EXPECT_NEAR(hinted.ha_rad, tau, 1e-9);
  EXPECT_NEAR(hinted.dec_rad, delta, 1e-9);
}

TEST(Solve, OffStripeReadingIsReported) {
  const MountModel m = misaligned_model(false);
  // A reading whose y in the axes frame is beyond the stripe |z_y| ≤ cos φ: tilt the
  // sensor's y axis to nearly vertical.
  const Eigen::RowVector3d z(0.05, 0.995, 0.0);
  const Eigen::RowVector3d a = z.normalized() * m.T().transpose().inverse() * m.tube_attitude;
  const double hint = 0.0;
  EXPECT_EQ(solve(m, a, nullptr, &hint).flag, Flag::kOffStripe);
}

TEST(Solve, LooseOrTamperedSensorIsInconsistent) {
  const MountModel m = misaligned_model(true);
  const Solver solver(m);
  const double tau = -0.8, delta = 0.7;
  const Eigen::RowVector3d a = tube_reading(m, tau, delta);
  // The hour-axis sensor turned by 1° on its mount: the six channels disagree.
  const Eigen::RowVector3d h = hour_reading(m, tau) * exp_so3(Eigen::Vector3d(1 * kDeg, 0, 0));
  EXPECT_EQ(solver.solve(a, &h).flag, Flag::kInconsistent);
  // A tube reading of the wrong magnitude (a slew's acceleration, a broken calibration).
  const Eigen::RowVector3d a_long = a * 1.01;
  const Eigen::RowVector3d h_ok = hour_reading(m, tau);
  EXPECT_EQ(solver.solve(a_long, &h_ok).flag, Flag::kInconsistent);
  const double hint = tau;
  EXPECT_EQ(solver.solve(a_long, nullptr, &hint).flag, Flag::kInconsistent);
}

TEST(Solve, PoleAndStripeEdgeCases) {
  const MountModel m = misaligned_model(true);
  const Solver solver(m);
  // At the celestial pole the mechanical angles are still found; the flag says near-pole.
  for (double delta : {kPi / 2, kPi / 2 - 0.1 * kDeg, -kPi / 2}) {
    const double tau = 0.9;
    const Eigen::RowVector3d a = tube_reading(m, tau, delta), h = hour_reading(m, tau);
    const Solution s = solver.solve(a, &h);
    EXPECT_EQ(s.flag, Flag::kNearPole);
    EXPECT_NEAR(wrap_pi(s.ha_rad - tau), 0, 1e-9);
    EXPECT_NEAR(wrap_pi(s.dec_rad - delta), 0, 1e-9);
  }
  // The stripe edge: the two branches of Eq. 46 merge; with the hour sensor the answer holds.
  MountModel ideal;
  ideal.latitude_rad = 0.8;
  ideal.has_hour_sensor = true;
  const Solver edge(ideal);
  for (double tau : {kPi / 2, -kPi / 2, kPi / 2 - 1e-3}) {
    const Eigen::RowVector3d a = tube_reading(ideal, tau, 0.3), h = hour_reading(ideal, tau);
    const Solution s = edge.solve(a, &h);
    EXPECT_EQ(s.flag, Flag::kOk) << tau;
    EXPECT_NEAR(wrap_pi(s.ha_rad - tau), 0, 1e-7) << tau;
    EXPECT_NEAR(s.dec_rad, 0.3, 1e-7) << tau;
    // The tube alone, at the edge itself, is not ambiguous: both branches coincide.
    if (std::abs(tau) == kPi / 2) {
      EXPECT_NE(edge.solve(a).flag, Flag::kAmbiguous);
    }
  }
}

TEST(Solve, HorizonEdgeAndAltitudeFromTheTubeAlone) {
  const MountModel m = misaligned_model(false, 1e-3);
  const Solver solver(m);
  for (double tau : {-2.5, -1.2, 0.0, 1.3})
    for (double delta : {-1.0, -0.5, 0.2, 2.8}) {
      const double h = altitude(m, tau, delta);
      EXPECT_NEAR(solver.altitude_from_tube(tube_reading(m, tau, delta)), h, 1e-9);
    }
  // Right at the horizon.
  MountModel ideal;
  ideal.latitude_rad = 0.8;
  const double tau = std::acos(-std::tan(0.8) * std::tan(0.1));  // h = 0 at δ = 0.1
  EXPECT_NEAR(Solver(ideal).altitude_from_tube(tube_reading(ideal, tau, 0.1)), 0, 1e-12);
}

TEST(Solve, UncertaintyMatchesTheScatter) {
  // The reported σ is the Cramér-Rao bound of the readings' noise; check it against the
  // scatter of solutions of noisy readings.
  sim::TelescopeConfig cfg;
  cfg.truth = misaligned_model(true);
  cfg.tube_noise_g = cfg.hour_noise_g = 2e-4;
  sim::Telescope scope(cfg, 77);
  const Solver solver(cfg.truth);
  double sum2 = 0, sigma2 = 0;
  const int n = 4000;
  for (int k = 0; k < n; ++k) {
    const sim::TelescopeReading r = scope.read(0.5, 0.4);
    const Solution s = solver.solve(r.tube_g, &r.hour_g);
    const double dt = wrap_pi(s.ha_rad - 0.5) * std::cos(0.4), dd = s.dec_rad - 0.4;
    sum2 += dt * dt + dd * dd;
    sigma2 += s.sigma_rad * s.sigma_rad;
  }
  EXPECT_NEAR(std::sqrt(sum2 / n), std::sqrt(sigma2 / n), 0.05 * std::sqrt(sigma2 / n));
}

TEST(Solve, CovarianceUsesTheJacobianOfTheModel) {
  // The solver's analytic Jacobian (through its covariance σ²(JᵀJ)⁻¹) against central
  // differences of the model, over the sky and both sensor configurations.
  for (bool hour : {false, true}) {
    const MountModel m = misaligned_model(hour);
    const Solver solver(m);
    for (double tau : {-2.6, -0.9, 0.3, 1.2})
      for (double delta : {-0.7, 0.4, 2.2}) {
        const double h = 1e-6;
        const Eigen::RowVector3d dt =
            (tube_reading(m, tau + h, delta) - tube_reading(m, tau - h, delta)) / (2 * h);
        const Eigen::RowVector3d dd =
            (tube_reading(m, tau, delta + h) - tube_reading(m, tau, delta - h)) / (2 * h);
        Eigen::Matrix2d F;
        F << dt.squaredNorm(), dt.dot(dd), dt.dot(dd), dd.squaredNorm();
        if (hour) {
          const Eigen::RowVector3d dh =
              (hour_reading(m, tau + h) - hour_reading(m, tau - h)) / (2 * h);
          F(0, 0) += dh.squaredNorm();
        }
        const Eigen::Matrix2d expected = m.noise_g * m.noise_g * F.inverse();
        const Eigen::RowVector3d a = tube_reading(m, tau, delta);
        Eigen::RowVector3d hr;
        if (hour) hr = hour_reading(m, tau);
        const double hint = tau;
        const Solution s = hour ? solver.solve(a, &hr) : solver.solve(a, nullptr, &hint);
        EXPECT_LT((s.covariance - expected).norm(), 1e-6 * expected.norm()) << tau << " " << delta;
      }
  }
}

TEST(Horizon, HysteresisAndSlewMargin) {
  // Paper, Sec. 4.4: 0.03 rad/s at a few metres gives ≲ 1e-3 g.
  const double e = slew_error_rad({0.03, 0.0, 3.0});
  EXPECT_NEAR(e, 0.03 * 0.03 * 3.0 / 9.80665, 1e-15);
  EXPECT_LT(e, 1e-3);
  HorizonLimit guard(10 * kDeg, 1 * kDeg, 0.5 * kDeg);
  EXPECT_FALSE(guard.update(20 * kDeg));
  EXPECT_FALSE(guard.update(10.6 * kDeg));
  EXPECT_TRUE(guard.update(10.4 * kDeg));  // below limit + margin
  EXPECT_TRUE(guard.update(11.0 * kDeg));  // not yet above limit + margin + hysteresis
  EXPECT_FALSE(guard.update(11.6 * kDeg));
  // Uncertainty counts 3σ against the limit.
  HorizonLimit strict(10 * kDeg, 0);
  EXPECT_TRUE(strict.update(10.5 * kDeg, 0.2 * kDeg));
}

}  // namespace
}  // namespace plumb::mount
