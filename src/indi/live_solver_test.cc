#include "indi/live_solver.h"

#include <gtest/gtest.h>

#include <cmath>

#include "mount/optical_axis.h"
#include "sim/telescope.h"

namespace plumb::indi {
namespace {

// A calibration that adds a known offset: v = u + d (A = 0, no tables).
sensor::Calibration offset_calibration(const Eigen::RowVector3d& d) {
  sensor::Calibration cal;
  Eigen::VectorXd p = cal.parameters();
  for (int k = 0; k < 3; ++k) p(6 + k) = d[k];
  cal.set_parameters(p);
  cal.stats.residual_rms_g = 2.3e-4;
  return cal;
}

TEST(LiveSolver, CalibratesBeforeSolvingAndReportsFitQuality) {
  mount::MountModel truth = sim::paper_telescope().truth;
  truth.fit.rms_g = 2.6e-4;
  const Eigen::RowVector3d d(0.02, -0.01, 0.015);
  const LiveSolver solver(truth, offset_calibration(d), std::nullopt);
  const double tau = 0.8, delta = 0.3;
  const Eigen::RowVector3d ideal = mount::tube_reading(truth, tau, delta);
  const Eigen::RowVector3d hour = mount::hour_reading(truth, tau);
  SensorSample tube_s, hour_s;
  for (int k = 0; k < 3; ++k) {
    tube_s.raw_g[k] = ideal[k] - d[k];  // what the uncalibrated sensor reads
    hour_s.raw_g[k] = hour[k];          // identity calibration for the hour sensor
  }
  tube_s.temp_lo_c = 12;
  tube_s.temp_hi_c = std::nan("");
  const LiveSample s = solver.solve(tube_s, &hour_s);
  ASSERT_EQ(s.sensors.size(), 2u);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(s.sensors[0].calibrated_g[k], ideal[k], 1e-12);
  EXPECT_NEAR(s.sensors[0].norm_error, 0, 1e-12);
  EXPECT_EQ(s.sensors[0].cal_fit_rms_g, 2.3e-4);
  EXPECT_EQ(s.model_fit_rms_g, 2.6e-4);
  EXPECT_EQ(s.flag, SolutionFlag::kOk);
  EXPECT_NEAR(s.mech.ha_rad, tau, 1e-9);
  EXPECT_NEAR(s.mech.dec_rad, delta, 1e-9);
  const HaDec want = mount::pointing_of(truth, {tau, delta});
  EXPECT_NEAR(s.pointing.ha_rad, want.ha_rad, 1e-9);
  EXPECT_NEAR(s.pointing.dec_rad, want.dec_rad, 1e-9);
  EXPECT_NEAR(s.alt_rad, mount::altitude(truth, tau, delta), 1e-9);
}

TEST(LiveSolver, AnUncalibratedOffsetShowsInTheNormError) {
  const mount::MountModel truth = sim::paper_telescope().truth;
  const LiveSolver solver(truth, sensor::Calibration(), std::nullopt);
  const Eigen::RowVector3d ideal = mount::tube_reading(truth, 0.4, 0.2);
  SensorSample tube_s;
  for (int k = 0; k < 3; ++k) tube_s.raw_g[k] = 1.01 * ideal[k];
  const LiveSample s = solver.solve(tube_s, nullptr);
  EXPECT_NEAR(s.sensors[0].norm_error, 0.01, 1e-12);
}

// A short bin's own noise widens σ: with the spreads and n of both bins, σ is the model-noise σ
// scaled by reading_noise_g / noise_g (the solver's σ is linear in the noise); without n, the
// model's noise alone.
TEST(LiveSolver, SigmaIncludesTheBinsOwnNoise) {
  mount::MountModel truth = sim::paper_telescope().truth;
  truth.has_hour_sensor = true;
  truth.noise_g = 2e-4;
  const LiveSolver solver(truth, sensor::Calibration(), sensor::Calibration());
  const Eigen::RowVector3d tube = mount::tube_reading(truth, 0.5, 0.4);
  const Eigen::RowVector3d hour = mount::hour_reading(truth, 0.5);
  SensorSample t, h;
  for (int k = 0; k < 3; ++k) {
    t.raw_g[k] = tube[k];
    h.raw_g[k] = hour[k];
  }
  const double model_sigma = solver.solve(t, &h).sigma_rad;
  t.spread_g = 4e-3;
  t.samples = 80;
  h.spread_g = 3e-3;
  h.samples = 80;
  const LiveSample s = solver.solve(t, &h);
  const double noise = std::sqrt((16e-6 + 9e-6) / 2 / 80 + 4e-8);
  EXPECT_NEAR(s.sigma_rad / model_sigma, noise / 2e-4, 1e-9);
  EXPECT_EQ(s.flag, SolutionFlag::kOk);
  h.samples = 0;  // unknown bin size on one sensor: the model's noise
  EXPECT_NEAR(solver.solve(t, &h).sigma_rad, model_sigma, 1e-15);
}

}  // namespace
}  // namespace plumb::indi
