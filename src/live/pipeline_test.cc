// The live pipeline against the truth. The readings come from rotations of the mount's
// physical axes written here (not from src/mount's equations), or from the simulated
// telescope (src/sim); the bound on the error is the Cramér–Rao bound of the injected noise
// through that same independent geometry, not the solver's own σ.
#include "live/pipeline.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include <Eigen/Dense>

#include "core/units.h"
#include "protocol/bin_test_support.h"
#include "protocol/master.h"
#include "sim/telescope.h"

namespace plumb::live {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180;
constexpr double kArcsec = kDeg / 3600;
constexpr double kPhi = 47.9 * kDeg;
constexpr double kPeriod = 0.1;   // s: 80 samples at 800 Hz
constexpr int kSamples = 80;      // samples in a bin
constexpr double kSpread = 4e-3;  // g per axis, one sample's noise (the MMA8453Q's, roughly)
const double kWhite = kSpread / std::sqrt(double(kSamples));  // 4.47e-4 g: one bin's mean

double wrap(double a) { return std::remainder(a, 2 * kPi); }

// ---- An ideal German equatorial mount, from its physical axes (docs/conventions.md) ----
// World frame: x0 south, y0 east, z0 zenith; a sensor at rest reads the upward unit vector in
// its own axes. Columns of the matrices below are frame axes in world coordinates.

// The hour-axis frame at hour angle τ: z along the polar axis (north, elevation φ); at τ = 0, x
// at the meridian's equator point (south, elevation 90° − φ) and y east. The axis turns west
// with τ: x leaves the meridian towards the west (−y0).
Eigen::Matrix3d hour_frame(double tau) {
  const Eigen::Vector3d pole(-std::cos(kPhi), 0, std::sin(kPhi));
  const Eigen::Vector3d equator(std::sin(kPhi), 0, std::cos(kPhi));
  const Eigen::Vector3d east(0, 1, 0);
  Eigen::Matrix3d f;
  f.col(0) = std::cos(tau) * equator - std::sin(tau) * east;
  f.col(1) = std::sin(tau) * equator + std::cos(tau) * east;
  f.col(2) = pole;
  return f;
}

// The tube frame: x along the optical axis, turned from the hour frame's x towards the pole by
// δ about the declination axis (the hour frame's y).
Eigen::Matrix3d tube_frame(double tau, double delta) {
  const Eigen::Matrix3d h = hour_frame(tau);
  Eigen::Matrix3d f;
  f.col(0) = std::cos(delta) * h.col(0) + std::sin(delta) * h.col(2);
  f.col(1) = h.col(1);
  f.col(2) = -std::sin(delta) * h.col(0) + std::cos(delta) * h.col(2);
  return f;
}

// What an ideal sensor fixed in `frame` with attitude `attitude` reads: its axis j is column j
// of frame·attitude, so it reads up·(frame·attitude).
Eigen::RowVector3d at_rest(const Eigen::Matrix3d& frame, const Eigen::Matrix3d& attitude) {
  return Eigen::RowVector3d(0, 0, 1) * frame * attitude;
}

double true_altitude(double tau, double delta) { return std::asin(tube_frame(tau, delta)(2, 0)); }

Eigen::Matrix3d rotation(double ax, double ay, double az) {
  return (Eigen::AngleAxisd(az, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(ay, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(ax, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

// The sensors' attitudes on the ideal mount, and the matching model (no misalignment terms).
const Eigen::Matrix3d kTubeAttitude = rotation(0.3, -1.1, 2.0);
const Eigen::Matrix3d kHourAttitude = rotation(-0.2, 0.15, 0.7);

mount::MountModel ideal_model() {
  mount::MountModel m;
  m.latitude_rad = kPhi;
  m.tube_attitude = kTubeAttitude;
  m.has_hour_sensor = true;
  m.hour_attitude = kHourAttitude;
  m.noise_g = 1e-5;  // the model's residual: small beside the bins' white noise
  return m;
}

// A calibration that adds a known offset: v = u + d (A = 0, no tables).
sensor::Calibration offset_calibration(const Eigen::RowVector3d& d) {
  sensor::Calibration cal;
  Eigen::VectorXd p = cal.parameters();
  for (int k = 0; k < 3; ++k) p(6 + k) = d[k];
  cal.set_parameters(p);
  cal.stats.residual_rms_g = 2.3e-4;
  return cal;
}

const Eigen::RowVector3d kTubeOffset(0.02, -0.01, 0.015);

Setup ideal_setup() {
  return {.model = ideal_model(),
          .tube_node = 11,
          .hour_node = 12,
          .tube_cal = offset_calibration(kTubeOffset),
          .hour_cal = sensor::Calibration()};
}

// Noisy bins of both sensors at (τ, δ), ending at t_s: the raw tube mean is what the
// uncalibrated sensor reads (the calibration adds kTubeOffset back).
struct Bins {
  Bin tube, hour;
};

class Mount {
 public:
  explicit Mount(uint64_t seed) : rng_(seed) {}

  Bins bins(double tau, double delta, double t_s, int64_t seq) {
    Bins b;
    b.tube = bin(11, at_rest(tube_frame(tau, delta), kTubeAttitude) - kTubeOffset, t_s, seq);
    b.hour = bin(12, at_rest(hour_frame(tau), kHourAttitude), t_s, seq);
    return b;
  }
  Bin bin(int node, const Eigen::RowVector3d& mean_g, double t_s, int64_t seq) {
    Bin b;
    b.node = node;
    b.seq = seq;
    b.t_s = t_s;
    b.received_s = t_s + 0.005;
    b.period_s = kPeriod;
    for (int k = 0; k < 3; ++k) b.raw_g[k] = mean_g[k] + kWhite * normal_(rng_);
    b.spread_g = Eigen::RowVector3d::Constant(kSpread);
    b.samples = kSamples;
    b.temp_lo_c = 14;
    b.temp_hi_c = 14.5;
    return b;
  }

 private:
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_;
};

// The Cramér–Rao bound of (τ, δ) for per-axis white noise `sigma_g` on all six channels of
// `readings` (τ, δ) -> [tube | hour], by central differences; returned as the expected
// on-sky error sqrt(var τ · cos²δ + var δ), radians.
template <typename Readings>
double cramer_rao_rad(Readings readings, double tau, double delta, double sigma_g) {
  const double h = 1e-6;
  Eigen::Matrix<double, 6, 2> j;
  j.col(0) = (readings(tau + h, delta) - readings(tau - h, delta)) / (2 * h);
  j.col(1) = (readings(tau, delta + h) - readings(tau, delta - h)) / (2 * h);
  const Eigen::Matrix2d cov = sigma_g * sigma_g * (j.transpose() * j).inverse();
  return std::sqrt(cov(0, 0) * std::cos(delta) * std::cos(delta) + cov(1, 1));
}

Eigen::Matrix<double, 6, 1> ideal_readings(double tau, double delta) {
  Eigen::Matrix<double, 6, 1> v;
  v.head<3>() = at_rest(tube_frame(tau, delta), kTubeAttitude).transpose();
  v.tail<3>() = at_rest(hour_frame(tau), kHourAttitude).transpose();
  return v;
}

double sky_error_rad(const mount::Solution& s, double tau, double delta) {
  return std::hypot(wrap(s.ha_rad - tau) * std::cos(delta), wrap(s.dec_rad - delta));
}

// A position above 10° true altitude, both sides of the pier, not within 3° of the pole.
void random_position(std::mt19937_64& rng, double* tau, double* delta) {
  std::uniform_real_distribution<double> u(-1, 1);
  do {
    *tau = kPi * u(rng);
    *delta = std::asin(u(rng));
    if (u(rng) < 0) {  // the flipped side: the same pointing as (τ − π, π − δ)
      *tau = wrap(*tau + kPi);
      *delta = wrap(kPi - *delta);
    }
  } while (true_altitude(*tau, *delta) < 10 * kDeg ||
           std::abs(std::cos(*delta)) < std::sin(3 * kDeg));
}

// Each bin alone: the recovered hour angle and declination scatter about the truth as the
// injected white noise allows (Cramér–Rao through the geometry above), the flag is ok, the
// calibration was applied, and the tube is paired with the hour bin of its own time.
TEST(LivePipeline, EachBinIsAsAccurateAsItsNoiseAllows) {
  Pipeline p(ideal_setup(), {.average_window_s = 0});
  Mount mount(1);
  std::mt19937_64 rng(2);
  const int n = 600;
  double z2 = 0, err2 = 0, bound2 = 0, worst_z = 0;
  for (int i = 0; i < n; ++i) {
    double tau = 0, delta = 0;
    random_position(rng, &tau, &delta);
    const Bins b = mount.bins(tau, delta, 100 + kPeriod * i, i);
    ASSERT_TRUE(p.add(b.tube).empty()) << "waits for its hour bin";
    const std::vector<Output> out = p.add(b.hour);
    ASSERT_EQ(out.size(), 1u);
    const Output& o = out[0];
    ASSERT_EQ(o.solution.flag, mount::Flag::kOk) << tau << " " << delta;
    ASSERT_TRUE(o.hour.has_value());
    ASSERT_TRUE(o.hour_used);
    EXPECT_EQ(o.hour->bin.seq, i);
    EXPECT_NEAR(o.tube.norm_error, 0, 6 * kWhite);
    const double bound = cramer_rao_rad(ideal_readings, tau, delta, kWhite);
    const double e = sky_error_rad(o.solution, tau, delta);
    z2 += (e / bound) * (e / bound);
    worst_z = std::max(worst_z, e / bound);
    err2 += e * e;
    bound2 += bound * bound;
  }
  const double z_rms = std::sqrt(z2 / n);
  std::printf(
      "[ measured ] one bin (%.2g g white per axis): error RMS %.1f\" against the Cramer-Rao "
      "bound %.1f\" (ratio %.3f), worst %.2f bounds\n",
      kWhite, std::sqrt(err2 / n) / kArcsec, std::sqrt(bound2 / n) / kArcsec, z_rms, worst_z);
  // 600 two-dimensional errors: the RMS ratio is known to ±3% (1σ).
  EXPECT_GT(z_rms, 0.88);  // the noise is really there and is not underestimated...
  EXPECT_LT(z_rms, 1.12);  // ...and the solution is efficient
  EXPECT_LT(worst_z, 4.5);
  // In absolute terms: the error RMS against the bound's RMS (156" for 4.5e-4 g bins here).
  EXPECT_LT(std::sqrt(err2 / n), 1.12 * std::sqrt(bound2 / n));
}

// The moving average: ten bins at rest are √10 better than one, as the noise says; it
// restarts after a slew, and each hour bin counts once.
TEST(LivePipeline, TheAverageOfTenBinsIsRootTenBetter) {
  Pipeline p(ideal_setup(), {.average_window_s = 1.0});
  Mount mount(3);
  std::mt19937_64 rng(4);
  const int positions = 300;
  double z2 = 0, err2 = 0, bound2 = 0;
  int64_t seq = 0;
  double t = 1000;
  for (int i = 0; i < positions; ++i) {
    double tau = 0, delta = 0;
    random_position(rng, &tau, &delta);
    std::optional<Output> last;
    for (int k = 0; k < 10; ++k, ++seq, t += kPeriod) {
      const Bins b = mount.bins(tau, delta, t, seq);
      p.add(b.tube);
      const std::vector<Output> out = p.add(b.hour);
      ASSERT_EQ(out.size(), 1u);
      last = out[0];
      ASSERT_TRUE(last->average.has_value());
      // The first bin at a new place (a slew of many degrees) starts a new window.
      if (k == 0) {
        EXPECT_EQ(last->average->mean.count, 1u);
      }
    }
    const Average& a = *last->average;
    ASSERT_EQ(a.mean.count, 10u);
    EXPECT_EQ(a.mean.hour_count, 10u);
    ASSERT_EQ(a.solution.flag, mount::Flag::kOk);
    const double bound = cramer_rao_rad(ideal_readings, tau, delta, kWhite / std::sqrt(10.0));
    const double e = sky_error_rad(a.solution, tau, delta);
    z2 += (e / bound) * (e / bound);
    err2 += e * e;
    bound2 += bound * bound;
  }
  const double z_rms = std::sqrt(z2 / positions);
  std::printf(
      "[ measured ] mean of 10 bins: error RMS %.1f\" against the Cramer-Rao bound %.1f\" "
      "(ratio %.3f)\n",
      std::sqrt(err2 / positions) / kArcsec, std::sqrt(bound2 / positions) / kArcsec, z_rms);
  EXPECT_GT(z_rms, 0.85);
  EXPECT_LT(z_rms, 1.15);
  EXPECT_LT(std::sqrt(err2 / positions), 1.15 * std::sqrt(bound2 / positions));
}

// The horizon switch against the true altitude: the mount runs down in declination through a
// 20° limit to 3.6° and back up. It is tripped wherever the truth is below the limit, it trips
// 3σ early on the way down, and it clears only above limit + hysteresis on the way up. Away
// from those edges (by 12 bins' white noise, which covers the 3σ margin and the scatter of the
// altitude) its answer is fixed by the truth, on both sides.
TEST(LivePipeline, TheHorizonSwitchFollowsTheTrueAltitude) {
  const double limit = 20 * kDeg, hysteresis = 0.5 * kDeg;
  Pipeline p(ideal_setup(), {.average_window_s = 1.0,
                             .horizon = {.limit_rad = limit, .hysteresis_rad = hysteresis}});
  Mount mount(5);
  const double tau = 0.4;  // the altitude runs from 47.5° down to 3.6° and back
  const double edge = 12 * kWhite;
  int64_t seq = 0;
  int below_seen = 0, ok_seen_low = 0, cleared_above = 0;
  bool tripped_once = false;
  for (int leg = 0; leg < 2; ++leg) {
    for (int i = 0; i <= 4000; ++i, ++seq) {
      const double f = leg == 0 ? i / 4000.0 : 1 - i / 4000.0;
      const double delta = 10 * kDeg - f * 46 * kDeg;
      const double alt = true_altitude(tau, delta);
      const Bins b = mount.bins(tau, delta, 50 + kPeriod * double(seq), seq);
      p.add(b.tube);
      const std::vector<Output> out = p.add(b.hour);
      ASSERT_EQ(out.size(), 1u);
      const Output& o = out[0];
      // Never "ok" below the limit, on either leg.
      if (alt < limit) {
        ASSERT_TRUE(o.below) << "leg " << leg << " true altitude " << alt / kDeg;
        ++below_seen;
      }
      if (leg == 0 && alt > limit + edge && !tripped_once) {
        ASSERT_FALSE(o.below) << "false alarm at true altitude " << alt / kDeg;
      }
      if (o.below) tripped_once = true;
      if (leg == 1 && alt > limit && alt < limit + hysteresis - edge) {
        ASSERT_TRUE(o.below) << "cleared inside the hysteresis at " << alt / kDeg;
        ++ok_seen_low;
      }
      if (leg == 1 && alt > limit + hysteresis + edge) {
        ASSERT_FALSE(o.below) << "still tripped at true altitude " << alt / kDeg;
        ++cleared_above;
      }
      // The trip altitude is the limit plus 3σ of this bin.
      EXPECT_NEAR(o.trip_alt_rad, limit + 3 * o.solution.sigma_rad, 1e-12);
    }
  }
  EXPECT_GT(below_seen, 200);
  EXPECT_GT(ok_seen_low, 5);
  EXPECT_GT(cleared_above, 500);
}

// Pairing by bin time: the hour bin nearest the tube bin, within half a period (plus the
// uncertainty of the two bin times); one from another time is never paired, however recent its
// arrival; a tube bin waits for its hour bin until it must not.
TEST(LivePipeline, PairsTubeAndHourBinsByBinTime) {
  const double tau = 0.8, delta = 0.3;
  Mount mount(6);
  {  // An hour bin 0.3 s from the tube bin (a stale one: its node stopped) is not used.
    Pipeline p(ideal_setup(), {.average_window_s = 0});
    const Bins now = mount.bins(tau, delta, 10.0, 100);
    const Bins stale = mount.bins(tau, delta, 9.7, 97);
    EXPECT_TRUE(p.add(stale.hour).empty());
    EXPECT_TRUE(p.add(now.tube).empty());  // waits: its hour bin may still come
    const std::vector<Output> out = p.flush();
    ASSERT_EQ(out.size(), 1u);
    EXPECT_FALSE(out[0].hour.has_value());
    EXPECT_FALSE(out[0].hour_used);
    EXPECT_EQ(out[0].solution.flag, mount::Flag::kAmbiguous);  // the tube alone
    EXPECT_TRUE(out[0].solution.has_alternative);
  }
  {  // The nearest of three; 40 ms apart is within half a period.
    Pipeline p(ideal_setup(), {.average_window_s = 0});
    p.add(mount.bins(tau, delta, 9.9, 1).hour);
    p.add(mount.bins(tau, delta, 10.04, 2).hour);
    const Bins b = mount.bins(tau, delta, 10.0, 50);
    const std::vector<Output> out = p.add(b.tube);
    ASSERT_EQ(out.size(), 1u) << "decided at once: an hour bin after it is there";
    ASSERT_TRUE(out[0].hour.has_value());
    EXPECT_EQ(out[0].hour->bin.seq, 2);
    EXPECT_EQ(out[0].solution.flag, mount::Flag::kOk);
  }
  {  // Just beyond half a period is not paired; the bins' time uncertainty widens the window.
    Pipeline p(ideal_setup(), {.average_window_s = 0});
    Bin hour = mount.bins(tau, delta, 10.06, 2).hour;
    p.add(hour);
    const std::vector<Output> out = p.add(mount.bins(tau, delta, 10.0, 50).tube);
    ASSERT_EQ(out.size(), 1u);
    EXPECT_FALSE(out[0].hour.has_value());
    Pipeline q(ideal_setup(), {.average_window_s = 0});
    hour.t_err_s = 0.015;
    q.add(hour);
    const std::vector<Output> widened = q.add(mount.bins(tau, delta, 10.0, 50).tube);
    ASSERT_EQ(widened.size(), 1u);
    EXPECT_TRUE(widened[0].hour.has_value());
  }
  {  // Waiting: decided when its hour bin comes, or after 2 periods of arrival without one.
    Pipeline p(ideal_setup(), {.average_window_s = 0});
    Bins b = mount.bins(tau, delta, 10.0, 7);
    EXPECT_TRUE(p.add(b.tube).empty());
    std::vector<Output> out = p.add(b.hour);
    ASSERT_EQ(out.size(), 1u);
    EXPECT_EQ(out[0].hour->bin.seq, 7);
    // The hour node falls silent: tube bins 8, 9, 10 arrive 0.1 s apart.
    for (int k = 1; k <= 3; ++k) {
      Bin t = mount.bins(tau, delta, 10.0 + 0.1 * k, 7 + k).tube;
      t.received_s = 10.0 + 0.101 * k;  // with some jitter of the arrivals
      out = p.add(t);
      if (k < 3) {
        EXPECT_TRUE(out.empty()) << k;
      } else {
        ASSERT_EQ(out.size(), 1u);  // bin 8, after 0.2 s
        EXPECT_EQ(out[0].tube.bin.seq, 8);
        EXPECT_FALSE(out[0].hour.has_value());
      }
    }
    EXPECT_EQ(p.flush().size(), 2u);
  }
}

// A bin read again (same seq) is taken once: a tube bin solved once, an hour bin averaged once
// when two tube bins pair with it (an hour node with bins twice as long).
TEST(LivePipeline, EachBinCountsOnce) {
  Pipeline p(ideal_setup(), {.average_window_s = 1.0});
  Mount mount(7);
  const double tau = -0.5, delta = 0.6;
  Bins b = mount.bins(tau, delta, 20.0, 300);
  b.hour.t_s = 20.05;
  b.hour.t_err_s = 0.001;
  b.hour.period_s = 0.2;
  EXPECT_TRUE(p.takes(b.tube));
  p.add(b.hour);
  ASSERT_EQ(p.add(b.tube).size(), 1u);
  EXPECT_FALSE(p.takes(b.tube));
  EXPECT_TRUE(p.add(b.tube).empty());
  EXPECT_FALSE(p.takes(b.hour));
  const Bin next = mount.bins(tau, delta, 20.1, 301).tube;
  const std::vector<Output> out = p.add(next);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_EQ(out[0].hour->bin.seq, 300);
  EXPECT_EQ(out[0].average->mean.count, 2u);
  EXPECT_EQ(out[0].average->mean.hour_count, 1u);
  // Unknown seqs (-1) are always new bins.
  Bin unknown = next;
  unknown.seq = -1;
  EXPECT_TRUE(p.takes(unknown));
  EXPECT_TRUE(p.takes(unknown));
  // Another node's bins, and bins without a usable mean, are not taken.
  Bin other = next;
  other.node = 5;
  EXPECT_FALSE(p.takes(other));
  Bin empty = next;
  empty.seq = 999;
  empty.raw_g.setConstant(std::nan(""));
  EXPECT_FALSE(p.takes(empty));
  // reset() forgets them: the same bin is taken again.
  p.reset();
  EXPECT_TRUE(p.takes(b.tube));
  EXPECT_FALSE(p.latest().has_value());
}

// The noise a reading is weighed with: the bins' own white noise and the model's in quadrature;
// the model's alone when a bin's size is unknown. σ scales with it (the solver is linear).
TEST(LivePipeline, TheNoiseOfAReadingIsItsBinsAndTheModels) {
  Mount mount(8);
  Pipeline p(ideal_setup(), {.average_window_s = 0});
  Bins b = mount.bins(0.5, 0.4, 30.0, 1);
  b.tube.spread_g = Eigen::RowVector3d(4e-3, 3e-3, 5e-3);
  b.hour.spread_g = Eigen::RowVector3d::Constant(3e-3);
  p.add(b.hour);
  const Output o = p.add(b.tube).at(0);
  const double white = std::sqrt((50e-6 / (3 * 80) + 27e-6 / (3 * 80)) / 2);
  EXPECT_NEAR(o.noise_g, std::hypot(white, 1e-5), 1e-12);
  EXPECT_NEAR(o.tube.white_g, std::sqrt(50e-6 / (3 * 80)), 1e-12);
  Bins u = mount.bins(0.5, 0.4, 30.1, 2);
  u.hour.samples = 0;
  p.add(u.hour);
  const Output m = p.add(u.tube).at(0);
  EXPECT_EQ(m.noise_g, 0);  // the solver then takes the model's noise_g
  EXPECT_NEAR(m.solution.sigma_rad / o.solution.sigma_rad, 1e-5 / o.noise_g, 0.02);
}

// The paper's misaligned telescope (src/sim, Sec. 4.3), with its own noise: the pipeline, given
// the true model, is as accurate as that noise allows on every flag-ok bin.
TEST(LivePipeline, ThePapersTelescopeFromTheSimulator) {
  sim::TelescopeConfig config = sim::paper_telescope();
  config.truth.has_hour_sensor = true;
  sim::Telescope scope(config, 9);
  mount::MountModel model = config.truth;
  model.noise_g = 1e-3 * config.tube_noise_g;  // the simulator's noise is all white
  Pipeline p({.model = model, .tube_node = 1, .hour_node = 2}, {.average_window_s = 0});
  sim::Rng rng(10);
  auto readings = [&](double tau, double delta) {
    Eigen::Matrix<double, 6, 1> v;
    v.head<3>() = scope.true_tube_gravity(tau, delta).transpose();
    v.tail<3>() = scope.true_hour_gravity(tau).transpose();
    return v;
  };
  const int n = 400;
  double z2 = 0;
  int flagged = 0;
  for (int i = 0; i < n; ++i) {
    double tau = 0, delta = 0;
    sim::random_position(scope, rng, 10 * kDeg, &tau, &delta);
    const sim::TelescopeReading r = scope.read(tau, delta);
    Bin t, h;
    t.node = 1;
    h.node = 2;
    t.seq = h.seq = i;
    t.t_s = h.t_s = t.received_s = h.received_s = i;
    t.period_s = h.period_s = kPeriod;
    t.raw_g = r.tube_g;  // calibrated already: identity calibrations
    h.raw_g = r.hour_g;
    t.spread_g.setConstant(config.tube_noise_g);  // one sample of the noise
    h.spread_g.setConstant(config.hour_noise_g);
    t.samples = h.samples = 1;
    p.add(h);
    const Output o = p.add(t).at(0);
    if (o.solution.flag != mount::Flag::kOk) {
      ++flagged;
      continue;
    }
    const double bound = cramer_rao_rad(readings, tau, delta, config.tube_noise_g);
    const double e = sky_error_rad(o.solution, tau, delta);
    z2 += (e / bound) * (e / bound);
    EXPECT_LT(e, 5 * bound) << tau << " " << delta;
    EXPECT_NEAR(o.alt_rad, scope.true_altitude(tau, delta), 6 * config.tube_noise_g);
  }
  const double z_rms = std::sqrt(z2 / (n - flagged));
  std::printf("[ measured ] paper telescope: error / Cramer-Rao bound RMS %.3f, %d of %d flagged\n",
              z_rms, flagged, n);
  EXPECT_LE(flagged, n / 50);  // near the pole
  EXPECT_GT(z_rms, 0.85);
  EXPECT_LT(z_rms, 1.15);
}

// ---- the readings ----

TEST(LiveReading, CalibratesAtTheChipTemperature) {
  const sensor::Calibration cal = offset_calibration(kTubeOffset);
  Bin b;
  b.raw_g = Eigen::RowVector3d(0.1, 0.2, 0.9);
  b.temp_lo_c = 12;
  b.temp_hi_c = 13;
  Reading r = calibrate(b, cal);
  EXPECT_EQ(r.temp_c, 12.5);
  EXPECT_LT((r.calibrated_g - (b.raw_g + kTubeOffset)).norm(), 1e-12);
  EXPECT_NEAR(r.norm_error, (b.raw_g + kTubeOffset).norm() - 1, 1e-12);
  EXPECT_EQ(r.cal_fit_rms_g, 2.3e-4);
  EXPECT_EQ(r.white_g, 0);  // the bin's size is unknown
  b.temp_hi_c = std::nan("");
  EXPECT_EQ(calibrate(b, cal).temp_c, 12);
  b.temp_lo_c = std::nan("");
  EXPECT_EQ(calibrate(b, cal).temp_c, cal.t0_c());  // neither: the calibration's own
}

// A calibration's covered region marks each reading: a band about +z in the calibrated frame,
// the cosine to +z within [0.5, 1] (60° round +z), holds a reading 30° from +z and not one 70°
// away; a calibration without a region covers everything.
TEST(LiveReading, MarksReadingsOutsideTheCoveredRegion) {
  auto covered = [](const sensor::Calibration& cal, const Eigen::RowVector3d& raw) {
    Bin b;
    b.raw_g = raw;
    return calibrate(b, cal).covered;
  };
  sensor::Calibration cal;
  EXPECT_TRUE(covered(cal, Eigen::RowVector3d(1, 0, 0)));
  cal.set_covered(std::nullopt, {{Eigen::RowVector3d::UnitZ(), {0.5, 1}}});
  const double in = 30 * plumb::units::kDeg, out = 70 * plumb::units::kDeg;
  EXPECT_TRUE(covered(cal, Eigen::RowVector3d(std::sin(in), 0, std::cos(in))));
  EXPECT_FALSE(covered(cal, Eigen::RowVector3d(0, std::sin(out), std::cos(out))));
}

// A bin of `n` samples with mean `g`, the low thermometer at 12.25 °C, the high one absent.
protocol::Bin make_bin(const Eigen::RowVector3d& g, uint16_t seq, int n) {
  return protocol::make_dithered_bin(g, seq, n, 12.25, std::nullopt);
}

TEST(LiveReading, FromTheWireBin) {
  const Eigen::RowVector3d g(0.3, -0.5, 0.81);
  const Bin b = bin_from_protocol(make_bin(g, 7, 400), 3, 100.0, 0.01, 100.02);
  EXPECT_LT((b.raw_g - g).norm(), 3e-4);
  for (int k = 0; k < 3; ++k) {
    EXPECT_GT(b.spread_g[k], 0.1 / 256);  // the dither is there
    EXPECT_LT(b.spread_g[k], 1.0 / 256);
  }
  EXPECT_EQ(b.node, 3);
  EXPECT_EQ(b.seq, 7);
  EXPECT_EQ(b.samples, 400);
  EXPECT_DOUBLE_EQ(b.period_s, 0.5);  // 400 samples at 800 Hz
  EXPECT_EQ(b.t_s, 100.0);
  EXPECT_EQ(b.t_err_s, 0.01);
  EXPECT_EQ(b.received_s, 100.02);
  EXPECT_DOUBLE_EQ(b.temp_lo_c, 12.25);
  EXPECT_TRUE(std::isnan(b.temp_hi_c));
}

}  // namespace
}  // namespace plumb::live
