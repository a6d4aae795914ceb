#include "mount/average.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/units.h"
#include "mount/solve.h"
#include "sim/telescope.h"

namespace plumb::mount {
namespace {

using plumb::units::kArcsec;
using plumb::units::kDeg;
using plumb::units::kPi;
constexpr double kSidereal = 2 * kPi / 86164.0905;  // rad/s

double wrap_pi(double a) { return std::remainder(a, 2 * kPi); }

// Noise-free readings of the paper's telescope with both sensors.
MountModel scope_model() {
  MountModel m = sim::paper_telescope().truth;
  m.has_hour_sensor = true;
  m.noise_g = 0;
  return m;
}

Eigen::RowVector3d noisy(const Eigen::RowVector3d& a, double sigma, std::mt19937_64& rng) {
  std::normal_distribution<double> n(0, sigma);
  return a + Eigen::RowVector3d(n(rng), n(rng), n(rng));
}

TEST(ReadingAverage, TenBinsOfASecondAndTheirStandardError) {
  ReadingAverager avg({.window_s = 1.0});
  const Eigen::RowVector3d a(0.1, 0.2, 0.97);
  ReadingAverage m;
  for (int k = 0; k < 25; ++k) {
    m = avg.add({.t_s = 100 + 0.1 * k, .tube_g = a, .white_g = 4e-4});
    EXPECT_EQ(m.count, static_cast<size_t>(std::min(k + 1, 10)));
  }
  EXPECT_NEAR(m.t_mid_s, 100 + 0.1 * 19.5, 1e-9);  // bins 15..24
  EXPECT_NEAR(m.white_g, 4e-4 / std::sqrt(10.0), 1e-12);
  EXPECT_FALSE(m.restarted);
  EXPECT_FALSE(m.has_hour);
}

TEST(ReadingAverage, ScatterOfTheMeanIsItsStandardErrorAndRestartsAreRare) {
  std::mt19937_64 rng(5);
  const MountModel model = scope_model();
  const Eigen::RowVector3d a = tube_reading(model, 0.3, 0.2);
  const Eigen::RowVector3d h = hour_reading(model, 0.3);
  const double sigma = 4.5e-4;
  ReadingAverager avg({.window_s = 1.0});
  double err2 = 0, pred2 = 0;
  int restarts = 0, full = 0;
  const int n = 20000;
  for (int k = 0; k < n; ++k) {
    const Eigen::RowVector3d hk = noisy(h, sigma, rng);
    const ReadingAverage m =
        avg.add({.t_s = 0.1 * k, .tube_g = noisy(a, sigma, rng), .hour_g = &hk, .white_g = sigma});
    restarts += m.restarted && k > 0;
    if (m.count == 10) {
      ++full;
      err2 += (m.tube_g - a).squaredNorm() / 3;
      pred2 += m.white_g * m.white_g;
    }
  }
  // χ² of 6 channels above 27.86 has a probability of 1e-4 per reading at rest (a little
  // more against a mean of fewer readings): a few in 20000.
  EXPECT_LE(restarts, 12);
  ASSERT_GT(full, n / 2);
  EXPECT_NEAR(std::sqrt(err2 / full), std::sqrt(pred2 / full), 0.05 * std::sqrt(pred2 / full));
}

// Sensors of different noise: each one's channels are weighed by its own σ, so the motion test
// keeps its 1e-4 false-alarm rate. (One RMS σ for all six channels would put the quiet sensor's
// χ² contribution near 0 and the noisy one's near 2 × χ²₃: about 3e-3 restarts per reading.)
TEST(ReadingAverage, EachSensorIsWeighedByItsOwnNoise) {
  std::mt19937_64 rng(8);
  const MountModel model = scope_model();
  const Eigen::RowVector3d a = tube_reading(model, 0.3, 0.2);
  const Eigen::RowVector3d h = hour_reading(model, 0.3);
  ReadingAverager avg({.window_s = 1.0});
  int restarts = 0;
  ReadingAverage m;
  for (int k = 0; k < 20000; ++k) {
    const Eigen::RowVector3d hk = noisy(h, 4.5e-5, rng);
    m = avg.add({.t_s = 0.1 * k,
                 .tube_g = noisy(a, 4.5e-4, rng),
                 .hour_g = &hk,
                 .white_g = 4.5e-4,
                 .hour_white_g = 4.5e-5});
    restarts += m.restarted && k > 0;
  }
  EXPECT_LE(restarts, 12);
  EXPECT_NEAR(m.tube_white_g, 4.5e-4 / std::sqrt(10.0), 1e-12);
  EXPECT_NEAR(m.hour_white_g, 4.5e-5 / std::sqrt(10.0), 1e-12);
  EXPECT_NEAR(m.white_g, std::sqrt((4.5e-4 * 4.5e-4 + 4.5e-5 * 4.5e-5) / 2 / 10), 1e-12);
}

// Two tube bins per hour-axis bin (a backlog read in one download): the hour bin is averaged
// once, so the hour mean's stated noise is that of the 5 distinct bins, and it is what the
// mean actually scatters by.
TEST(ReadingAverage, AnHourBinSeenTwiceIsAveragedOnce) {
  std::mt19937_64 rng(9);
  const MountModel model = scope_model();
  const Eigen::RowVector3d a = tube_reading(model, 0.3, 0.2);
  const Eigen::RowVector3d h = hour_reading(model, 0.3);
  const double sigma = 4.5e-4;
  ReadingAverager avg({.window_s = 1.0});
  Eigen::RowVector3d hk = h;
  double err2 = 0, pred2 = 0;
  int full = 0;
  for (int k = 0; k < 20000; ++k) {
    const bool fresh = k % 2 == 0;
    if (fresh) hk = noisy(h, sigma, rng);
    const ReadingAverage m = avg.add({.t_s = 0.1 * k,
                                      .tube_g = noisy(a, sigma, rng),
                                      .hour_g = &hk,
                                      .white_g = sigma,
                                      .hour_new = fresh});
    if (m.count < 10) continue;
    EXPECT_EQ(m.hour_count, 5u);
    ++full;
    err2 += (m.hour_g - h).squaredNorm() / 3;
    pred2 += m.hour_white_g * m.hour_white_g;
  }
  ASSERT_GT(full, 10000);
  EXPECT_NEAR(std::sqrt(pred2 / full), sigma / std::sqrt(5.0), 1e-9);
  EXPECT_NEAR(std::sqrt(err2 / full), std::sqrt(pred2 / full), 0.05 * std::sqrt(pred2 / full));
}

TEST(ReadingAverage, ASlewStartsANewWindowAtOnce) {
  std::mt19937_64 rng(6);
  const MountModel model = scope_model();
  const double sigma = 4.5e-4;
  ReadingAverager avg;
  for (int k = 0; k < 20; ++k) {
    avg.add({.t_s = 0.1 * k,
             .tube_g = noisy(tube_reading(model, 0.3, 0.2), sigma, rng),
             .white_g = sigma});
  }
  // 0.3° in declination is 5.2e-3 g: χ² = 5.2e-3² / (1.1 σ²) = 122 against 21.1, a new window.
  // (A step below ≈ 0.13°, χ² ≈ 21 at one bin's noise, is averaged in until it leaves.)
  const ReadingAverage m =
      avg.add({.t_s = 2.0, .tube_g = tube_reading(model, 0.3, 0.2 + 0.3 * kDeg), .white_g = sigma});
  EXPECT_TRUE(m.restarted);
  EXPECT_EQ(m.count, 1u);
  // A change of sensors (the hour sensor's reading missing) also starts afresh.
  const Eigen::RowVector3d hk = hour_reading(model, 0.3);
  const ReadingAverage m2 =
      avg.add({.t_s = 2.1, .tube_g = m.tube_g, .hour_g = &hk, .white_g = sigma});
  EXPECT_TRUE(m2.restarted);
  EXPECT_TRUE(m2.has_hour);
}

// Tracking: the mount turns at the sidereal rate. The averaged solution must describe the
// mount at the window's mean time (error against that truth at the noise of the mean, √10
// below one bin's), and the averager must not mistake tracking for a slew. At a tenth of the
// MMA8453Q's noise the mean's error (4″) is below the 6.8″ that the mean lags the newest
// reading, so stamping the average with the newest time would fail.
TEST(ReadingAverage, TrackingSolvesToTheMeanTimeAtTheNoiseOfTheMean) {
  for (const double sigma : {4.5e-4, 4.5e-5}) {
    SCOPED_TRACE(sigma);
    std::mt19937_64 rng(7);
    MountModel model = scope_model();
    model.noise_g = sigma;  // the solver's σ of one bin
    const Solver solver(model);
    ReadingAverager avg({.window_s = 1.0});
    double err_avg2 = 0, err_bin2 = 0, sigma_avg2 = 0;
    int n_avg = 0, restarts = 0;
    const double dec = 0.35;
    for (int k = 0; k < 3000; ++k) {
      const double t = 0.1 * k;
      const double tau = -0.5 + kSidereal * t;
      const Eigen::RowVector3d hk = noisy(hour_reading(model, tau), sigma, rng);
      const Eigen::RowVector3d ak = noisy(tube_reading(model, tau, dec), sigma, rng);
      const ReadingAverage m = avg.add({.t_s = t, .tube_g = ak, .hour_g = &hk, .white_g = sigma});
      restarts += m.restarted && k > 0;
      const Solution one = solver.solve(ak, &hk);
      err_bin2 +=
          std::pow(wrap_pi(one.ha_rad - tau) * std::cos(dec), 2) + std::pow(one.dec_rad - dec, 2);
      if (m.count < 10) continue;
      const Solution s = solver.solve(m.tube_g, &m.hour_g, nullptr, m.white_g);
      ASSERT_EQ(s.flag, Flag::kOk);
      const double tau_mid = -0.5 + kSidereal * m.t_mid_s;
      err_avg2 +=
          std::pow(wrap_pi(s.ha_rad - tau_mid) * std::cos(dec), 2) + std::pow(s.dec_rad - dec, 2);
      sigma_avg2 += s.sigma_rad * s.sigma_rad;
      ++n_avg;
    }
    EXPECT_LE(restarts, 3);
    ASSERT_GT(n_avg, 2500);
    const double rms_avg = std::sqrt(err_avg2 / n_avg), rms_bin = std::sqrt(err_bin2 / 3000);
    EXPECT_NEAR(rms_avg, std::sqrt(sigma_avg2 / n_avg), 0.1 * rms_avg)
        << rms_avg / kArcsec << "″ against σ " << std::sqrt(sigma_avg2 / n_avg) / kArcsec << "″";
    EXPECT_NEAR(rms_bin / rms_avg, std::sqrt(10.0), 0.4);
  }
}

}  // namespace
}  // namespace plumb::mount
