// The figures against truth: the split of a pointing error into its fast (noise) and slow
// (systematic) parts, windowed solving, and the held-out calibration score net of the held-out
// readings' own noise — each against synthetic data whose noise and bias are known.
#include "campaign/evaluate.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "core/units.h"
#include "mount/model.h"
#include "mount/rotation.h"
#include "sim/random.h"

namespace plumb::campaign {
namespace {

using plumb::units::kArcsec;
using plumb::units::kDeg;

mount::MountModel scope() {
  mount::MountModel m;
  m.latitude_rad = 47.5 * kDeg;
  m.has_hour_sensor = true;
  m.tube_attitude = mount::exp_so3(Eigen::Vector3d(0.3, -0.2, 0.1));
  m.hour_attitude = mount::exp_so3(Eigen::Vector3d(-0.1, 0.4, 0.2));
  return m;
}

struct Track {
  std::vector<Eigen::RowVector3d> tube, hour;
  std::vector<double> ha, dec;
};

// Two tracks of n readings at the sidereal rate (0.1 s apart), 30° apart: readings are the
// ideal ones of `truth_model` plus white noise sigma_g per axis.
Track track(const mount::MountModel& truth_model, size_t n, double sigma_g, uint64_t seed) {
  sim::Rng rng(seed);
  Track t;
  for (int leg = 0; leg < 2; ++leg) {
    for (size_t k = 0; k < n; ++k) {
      const double ha = (-0.3 + 0.5 * leg) + 7.29e-5 * 0.1 * static_cast<double>(k);
      const double dec = 0.5 - 0.4 * leg;
      auto noisy = [&](Eigen::RowVector3d v) {
        for (int a = 0; a < 3; ++a) v[a] += sigma_g * rng.normal();
        return v;
      };
      t.tube.push_back(noisy(mount::tube_reading(truth_model, ha, dec)));
      t.hour.push_back(noisy(mount::hour_reading(truth_model, ha)));
      t.ha.push_back(ha);
      t.dec.push_back(dec);
    }
  }
  return t;
}

TEST(ScorePointing, NoiseOnlyIsAllFastAndAveragesDownAsRootN) {
  mount::MountModel m = scope();
  const double sigma = 4.5e-4;
  m.noise_g = sigma;
  const Track t = track(m, 1500, sigma, 3);
  const PointingScore one = score_pointing(m, t.tube, t.hour, t.ha, t.dec);
  ASSERT_EQ(one.readings, 3000u);
  EXPECT_LT(one.flagged, 10u);
  // The fast part is the whole error (no systematic), and the solver's 1σ predicts it.
  EXPECT_NEAR(one.noise_rms_rad / one.error_rms_rad, 1.0, 0.05);
  EXPECT_LT(one.systematic_rms_rad, 0.3 * one.error_rms_rad);
  EXPECT_NEAR(one.error_rms_rad / one.predicted_rms_rad, 1.0, 0.08);
  // 25 bins averaged: the error drops by 5 (the poses move 2″ within a window).
  const PointingScore w = score_pointing(m, t.tube, t.hour, t.ha, t.dec, 25, sigma);
  EXPECT_EQ(w.readings, 120u);  // never across the jump between the two tracks
  EXPECT_EQ(w.window, 25u);
  EXPECT_NEAR(w.error_rms_rad / one.error_rms_rad, 0.2, 0.04);
  EXPECT_NEAR(w.error_rms_rad / w.predicted_rms_rad, 1.0, 0.2);
}

TEST(ScorePointing, AWrongModelIsSlowAndSurvivesAveraging) {
  mount::MountModel truth = scope();
  const double sigma = 4.5e-4;
  const Track t = track(truth, 1500, sigma, 5);
  // The solver's model is off by a 60″ rotation of the tube sensor about its y axis: the
  // error it makes changes only with the pose, slowly along each track.
  mount::MountModel wrong = truth;
  wrong.tube_attitude = mount::exp_so3(Eigen::Vector3d(0, 60 * kArcsec, 0)) * truth.tube_attitude;
  const double floor = 60 * kArcsec;  // the model error, in g per channel (|a| = 1)
  const PointingScore one = score_pointing(wrong, t.tube, t.hour, t.ha, t.dec, 1, sigma, floor);
  const PointingScore w = score_pointing(wrong, t.tube, t.hour, t.ha, t.dec, 50, sigma, floor);
  const PointingScore exact = score_pointing(truth, t.tube, t.hour, t.ha, t.dec, 50, sigma);
  // Averaging removes the noise but not the model error: the windowed error stays well above
  // the one with the true model, and its slow part is most of it.
  EXPECT_GT(w.error_rms_rad, 2.5 * exact.error_rms_rad);
  EXPECT_GT(w.systematic_rms_rad, 0.8 * w.error_rms_rad);
  EXPECT_GT(w.systematic_rms_rad, 15 * kArcsec);
  // Per bin the same slow part hides under the noise but is still found in quadrature.
  EXPECT_NEAR(one.systematic_rms_rad / w.systematic_rms_rad, 1.0, 0.35);
  EXPECT_LT(one.flagged, 10u);
}

TEST(ScoreCalibration, HeldOutNoiseIsRemovedInQuadrature) {
  // The identity calibration on noisy readings of exact unit vectors: all the direction
  // error is the held-out readings' own noise, √2·σ.
  sim::Rng rng(9);
  const double sigma = 2e-4;
  std::vector<Eigen::RowVector3d> raw, truth;
  std::vector<double> temp, sem;
  for (int k = 0; k < 4000; ++k) {
    const Eigen::RowVector3d d =
        Eigen::RowVector3d(rng.normal(), rng.normal(), rng.normal()).normalized();
    truth.push_back(d);
    raw.push_back(d + sigma * Eigen::RowVector3d(rng.normal(), rng.normal(), rng.normal()));
    temp.push_back(20);
    sem.push_back(sigma);
  }
  const sensor::Calibration identity;
  const CalibrationScore s = score_calibration(identity, raw, temp, truth, sem);
  EXPECT_NEAR(s.noise_angle_rms_rad, std::sqrt(2.0) * sigma, 1e-12);
  EXPECT_NEAR(s.angle_rms_rad / (std::sqrt(2.0) * sigma), 1.0, 0.05);
  EXPECT_LT(s.angle_rms_net_rad, 0.35 * s.angle_rms_rad);
  EXPECT_NEAR(s.norm_rms_g / sigma, 1.0, 0.05);
  EXPECT_LT(s.norm_rms_net_g, 0.35 * sigma);
  // Without the standard errors nothing is removed.
  const CalibrationScore plain = score_calibration(identity, raw, temp, truth);
  EXPECT_EQ(plain.noise_angle_rms_rad, 0);
  EXPECT_EQ(plain.angle_rms_rad, s.angle_rms_rad);
}

// Exact readings along a dive below the limit and back: the switch, with its 3σ margin and
// hysteresis, stays tripped a little above the limit on the way up; that is the design, not a
// false alarm. A reading that claims a low altitude while the mount is truly high is one.
TEST(ScoreHorizon, HysteresisAndMarginAreNotFalseAlarmsAWrongReadingIs) {
  mount::MountModel m = scope();
  m.noise_g = 1e-3;  // 3σ = 0.17°
  const double limit = 10 * kDeg, hyst = 0.5 * kDeg;
  const double tau = 0.0;
  // On the meridian the altitude is 90° − φ + δ: declinations for the wanted altitudes.
  auto reading = [&](double alt_rad) {
    const double delta = alt_rad - (std::numbers::pi / 2 - m.latitude_rad);
    return mount::tube_reading(m, tau, delta);
  };
  std::vector<double> alts;
  for (double a = 20; a >= 5; a -= 0.25) alts.push_back(a * kDeg);
  for (double a = 5; a <= 20; a += 0.25) alts.push_back(a * kDeg);
  std::vector<Eigen::RowVector3d> tube;
  for (double a : alts) tube.push_back(reading(a));
  for (size_t k = 0; k < alts.size(); ++k)
    ASSERT_NEAR(mount::altitude(m, tau, alts[k] - (std::numbers::pi / 2 - m.latitude_rad)), alts[k],
                1e-9);
  // On the way up, the reading at a true 10.75° errs by −0.15° (< 3σ): the switch, whose trip
  // altitude + hysteresis is 10.67°, is still tripped, which is within what the band allows.
  for (size_t k = alts.size() / 2; k < alts.size(); ++k) {
    if (std::abs(alts[k] - 10.75 * kDeg) < 1e-9) tube[k] = reading(10.6 * kDeg);
  }
  const double band = 3 * m.noise_g;
  HorizonScore h = score_horizon(m, tube, alts, limit, hyst, 0, band);
  EXPECT_EQ(h.missed, 0u);
  EXPECT_EQ(h.false_alarm, 0u);
  EXPECT_GT(h.in_band, 0u);  // tripped on the way up between 10° and 10.5° + 3σ
  EXPECT_GT(h.true_below, 0u);
  // The mount is truly at 20° but the last reading says 5°: the switch trips wrongly.
  tube.push_back(reading(5 * kDeg));
  alts.push_back(20 * kDeg);
  h = score_horizon(m, tube, alts, limit, hyst, 0, band);
  EXPECT_EQ(h.false_alarm, 1u);
}

}  // namespace
}  // namespace plumb::campaign
