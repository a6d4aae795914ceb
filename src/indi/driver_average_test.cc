// DriverCore's averaged coordinates (average_window_s): against the simulator's truth, against
// a mean time computed here, and against the per-bin path, which must not change.
#include <gtest/gtest.h>

#include <cmath>
#include <deque>
#include <numbers>
#include <vector>

#include "core/units.h"
#include "indi/driver_core.h"
#include "indi/sim_source.h"
#include "mount/model.h"
#include "sim/telescope.h"

namespace plumb::indi {
namespace {

using plumb::units::kArcsec;
using plumb::units::kDeg;
using plumb::units::kPi;
constexpr double kT0 = 1797109200.0;  // 2026-12-12T21:00:00Z
constexpr double kBin = 0.1;          // s: one bin per update, as a node's 0.1 s bins

DriverConfig site_config(double window_s) {
  DriverConfig c;
  c.site = {47.9 * kDeg, 19.0 * kDeg, 100};
  c.average_window_s = window_s;
  return c;
}

std::unique_ptr<SimulatedSource> simulator(uint64_t seed, SimulatedSource** raw) {
  SimulatedSource::Options o;
  o.seed = seed;
  auto sim = std::make_unique<SimulatedSource>(o);
  *raw = sim.get();
  return sim;
}

// The simulator's true pointing at `utc` (no clock offset in these tests) in JNow.
SkyPosition true_sky(SimulatedSource& sim, const DriverConfig& c, double utc) {
  return to_sky(sim.true_pointing(utc), PierSide::kUnknown, c.site, utc, c.atmosphere);
}

double sky_error_rad(const SkyPosition& a, const SkyPosition& b) {
  return separation_rad(a.ra_rad, a.dec_rad, b.ra_rad, b.dec_rad);
}

// At rest, the mean of ten 0.1 s bins scatters about the truth by 1/√10 of one bin's scatter,
// and its σ says so. The truth for the average is taken at the mean time of its ten bins,
// computed here from the update times.
TEST(DriverAverage, AtRestTheAverageScattersByOneOverRootTen) {
  SimulatedSource* sim = nullptr;
  DriverCore core(simulator(21, &sim));
  const DriverConfig c = site_config(1.0);
  ASSERT_TRUE(core.set_config(c).ok());
  ASSERT_TRUE(sim->set_target({0.6, 0.4}, false, kT0).ok());
  const double t_start = kT0 + 60;  // there (5°/s)
  ASSERT_FALSE(sim->moving(t_start));
  const int n = 3000;
  double bin2 = 0, avg2 = 0, bin_sigma2 = 0, avg_sigma2 = 0;
  int counted = 0, short_windows = 0;
  std::deque<double> last_times;
  for (int i = 0; i < n; ++i) {
    const double t = t_start + kBin * i;
    const Snapshot s = core.update(t);
    ASSERT_TRUE(s.ok) << s.error;
    ASSERT_TRUE(s.average.has_value());
    last_times.push_back(t);
    if (last_times.size() > 10) last_times.pop_front();
    if (i < 10) continue;
    // A window is restarted by a false motion alarm once in 1e4 bins (mount::AverageOptions);
    // the mean time is then that of its fewer, newest bins.
    const size_t bins = s.average->bins;
    ASSERT_GE(bins, 1u);
    ASSERT_LE(bins, 10u);
    if (bins < 10) ++short_windows;
    double mean_t = 0;
    for (size_t k = last_times.size() - bins; k < last_times.size(); ++k) mean_t += last_times[k];
    mean_t /= double(bins);
    ASSERT_NEAR(s.average->utc_unix_s, mean_t, 1e-6);
    if (bins < 10) continue;
    ASSERT_TRUE(s.average->used);
    EXPECT_EQ(s.sky.ra_rad, s.average->sky.ra_rad);
    const double eb = sky_error_rad(s.bin_sky, true_sky(*sim, c, t));
    const double ea = sky_error_rad(s.sky, true_sky(*sim, c, mean_t));
    bin2 += eb * eb;
    avg2 += ea * ea;
    bin_sigma2 += s.sample.sigma_rad * s.sample.sigma_rad;
    avg_sigma2 += s.average->solution.sigma_rad * s.average->solution.sigma_rad;
    ++counted;
  }
  EXPECT_LE(short_windows, 45) << "more than 5 restarts at rest";
  const double bin_rms = std::sqrt(bin2 / counted), avg_rms = std::sqrt(avg2 / counted);
  const double ratio = avg_rms / bin_rms;
  std::printf(
      "[ measured ] at rest: per bin %.1f\" RMS, mean of 10 bins %.1f\" RMS (ratio %.3f, "
      "1/sqrt(10) = 0.316); reported 1 sigma %.1f\" / %.1f\"\n",
      bin_rms / kArcsec, avg_rms / kArcsec, ratio, std::sqrt(bin_sigma2 / counted) / kArcsec,
      std::sqrt(avg_sigma2 / counted) / kArcsec);
  // Overlapping windows: ~300 independent averages, a few per cent of sampling error.
  EXPECT_GT(ratio, 0.85 / std::sqrt(10.0));
  EXPECT_LT(ratio, 1.15 / std::sqrt(10.0));
  // The reported σ of the average is one bin's / √10 (the simulator's noise is all white).
  EXPECT_NEAR(std::sqrt(avg_sigma2 / bin_sigma2), 1 / std::sqrt(10.0), 0.01);
  // And it is honest: the averages scatter as their σ says.
  EXPECT_NEAR(avg_rms / std::sqrt(avg_sigma2 / counted), 1.0, 0.15);
}

// Window 0: no average, and the published place is exactly the poll's bin converted at the
// poll instant, as before averaging existed. The per-bin path is the same with averaging on.
TEST(DriverAverage, WindowZeroIsExactlyThePerBinAnswer) {
  SimulatedSource *off_sim = nullptr, *on_sim = nullptr;
  DriverCore off(simulator(5, &off_sim)), on(simulator(5, &on_sim));
  DriverConfig c = site_config(0);
  c.clock_offset_s = 12.5;
  ASSERT_TRUE(off.set_config(c).ok());
  c.average_window_s = 1.0;
  ASSERT_TRUE(on.set_config(c).ok());
  int differing = 0;
  for (int i = 0; i < 30; ++i) {
    const double t = kT0 + kBin * i;
    const Snapshot a = off.update(t), b = on.update(t);
    ASSERT_TRUE(a.ok && b.ok);
    EXPECT_FALSE(a.average.has_value());
    ASSERT_TRUE(b.average.has_value());
    const SkyPosition expected =
        to_sky(a.sample.pointing, pier_side(a.sample.mech, c.pier_unknown_band_rad), c.site,
               t + 12.5, c.atmosphere);
    EXPECT_EQ(a.utc_unix_s, t + 12.5);
    EXPECT_EQ(a.sky.ra_rad, expected.ra_rad);
    EXPECT_EQ(a.sky.dec_rad, expected.dec_rad);
    EXPECT_EQ(a.sky.az_rad, expected.az_rad);
    EXPECT_EQ(a.bin_sky.ra_rad, expected.ra_rad);
    // Averaging on: the same bin, the same per-bin place; the published one is the mean's.
    EXPECT_EQ(b.sample.pointing.ha_rad, a.sample.pointing.ha_rad);
    EXPECT_EQ(b.bin_sky.ra_rad, a.bin_sky.ra_rad);
    EXPECT_EQ(b.bin_sky.dec_rad, a.bin_sky.dec_rad);
    EXPECT_EQ(b.sample.alt_rad, a.sample.alt_rad);
    if (i > 0 && b.sky.ra_rad != a.sky.ra_rad) ++differing;
  }
  EXPECT_EQ(differing, 29);
  // Switched off at run time: the per-bin answer again.
  c.average_window_s = 0;
  ASSERT_TRUE(on.set_config(c).ok());
  const Snapshot a = off.update(kT0 + 3), b = on.update(kT0 + 3);
  EXPECT_FALSE(b.average.has_value());
  EXPECT_EQ(b.sky.ra_rad, a.sky.ra_rad);
  EXPECT_EQ(b.sky.dec_rad, a.sky.dec_rad);
}

// A slew starts a new window at once (no mixing of two positions), it stays short while the
// mount moves, and it fills up again to ten bins a second after the mount stopped.
TEST(DriverAverage, ASlewRestartsTheWindow) {
  SimulatedSource* sim = nullptr;
  DriverCore core(simulator(8, &sim));
  const DriverConfig c = site_config(1.0);
  ASSERT_TRUE(core.set_config(c).ok());
  double t = kT0;
  for (int i = 0; i < 20; ++i, t += kBin) ASSERT_TRUE(core.update(t).ok);
  ASSERT_EQ(core.update(t).average->bins, 10u);
  t += kBin;
  ASSERT_TRUE(sim->set_target({-0.3, 0.2}, false, t).ok());  // ≈ 20° at 5°/s
  t += kBin;
  Snapshot s = core.update(t);
  ASSERT_TRUE(s.ok);
  EXPECT_EQ(s.average->bins, 1u);  // the first bin of the slew restarts the window
  // One bin: the average is that bin, at its own time.
  EXPECT_LT(sky_error_rad(s.sky, s.bin_sky), 1e-9);
  EXPECT_EQ(s.average->utc_unix_s, s.utc_unix_s);
  size_t most = 0;
  while (sim->moving(t)) {
    t += kBin;
    s = core.update(t);
    ASSERT_TRUE(s.ok);
    if (sim->moving(t)) most = std::max(most, s.average->bins);
  }
  EXPECT_LE(most, 2u);  // 0.5° a bin: every bin of the slew (nearly) starts afresh
  // Stopped: the window fills up with bins of the new place only.
  for (int i = 0; i < 10; ++i) {
    t += kBin;
    s = core.update(t);
  }
  ASSERT_EQ(s.average->bins, 10u);
  const double error = sky_error_rad(s.sky, true_sky(*sim, c, s.average->utc_unix_s));
  EXPECT_LT(error, 4 * s.average->solution.sigma_rad)
      << error / kArcsec << "″ vs σ " << s.average->solution.sigma_rad / kArcsec << "″";
}

// The horizon alarm takes each poll's bin as before: with and without averaging it trips on
// the same update, the first whose own altitude is below the trip altitude.
TEST(DriverAverage, HorizonAlarmTripsOnTheSameBinAsWithoutAveraging) {
  SimulatedSource *off_sim = nullptr, *on_sim = nullptr;
  DriverCore off(simulator(3, &off_sim)), on(simulator(3, &on_sim));
  DriverConfig c = site_config(0);
  c.horizon_limit_rad = 10 * kDeg;
  ASSERT_TRUE(off.set_config(c).ok());
  c.average_window_s = 1.0;
  ASSERT_TRUE(on.set_config(c).ok());
  // From 42° altitude (meridian, equator) down to ≈ 2° (declination −40°) at 1°/s.
  for (SimulatedSource* sim : {off_sim, on_sim}) {
    sim->set_slew_rate(1 * kDeg);
    sim->truth(kT0);
    ASSERT_TRUE(sim->set_target({0, -40 * kDeg}, false, kT0).ok());
  }
  int tripped_at = -1, first_below = -1;
  for (int i = 0; i < 450; ++i) {
    const double t = kT0 + kBin * i;
    const Snapshot a = off.update(t), b = on.update(t);
    ASSERT_TRUE(a.ok && b.ok);
    EXPECT_EQ(b.horizon, a.horizon) << "update " << i;
    EXPECT_EQ(b.horizon_changed, a.horizon_changed) << "update " << i;
    EXPECT_EQ(b.sample.alt_rad, a.sample.alt_rad);
    EXPECT_EQ(b.horizon_margin_rad, a.horizon_margin_rad);
    if (first_below < 0 && b.sample.alt_rad < b.horizon_trip_rad) first_below = i;
    if (tripped_at < 0 && b.horizon == HorizonState::kBelow) tripped_at = i;
  }
  ASSERT_GT(first_below, 0);
  EXPECT_EQ(tripped_at, first_below);
}

// A source whose bins are scripted sensor readings, solved by the live pipeline: the paper's
// mount with both sensors, noise-free readings at one position.
class BinSource : public PositionSource {
 public:
  struct Bin {
    int seq;
    double time_s;
  };
  explicit BinSource(const mount::MountModel& model)
      : setup_{.model = model,
               .tube_node = 1,
               .hour_node = 2,
               .tube_cal = sensor::Calibration(),
               .hour_cal = sensor::Calibration()} {}

  std::deque<Bin> script;
  MechanicalAngles at{0.5, 0.3};
  double spread_g = 1e-3;
  int samples = 100;

  Result<SourceBins> read(double /*now_unix_s*/) override {
    PLUMB_CHECK(!script.empty());
    const Bin b = script.front();
    script.pop_front();
    auto bin = [&](int node, const Eigen::RowVector3d& g) {
      live::Bin out;
      out.node = node;
      out.raw_g = g;
      out.spread_g = Eigen::RowVector3d::Constant(spread_g);
      out.samples = samples;
      out.seq = b.seq;
      out.t_s = out.received_s = b.time_s;
      out.period_s = kBin;
      return out;
    };
    SourceBins out;
    out.tube = bin(1, mount::tube_reading(setup_.model, at.ha_rad, at.dec_rad));
    out.hour = bin(2, mount::hour_reading(setup_.model, at.ha_rad));
    return out;
  }
  std::string describe() const override { return "scripted bins"; }
  const live::Setup& setup() const override { return setup_; }

 private:
  live::Setup setup_;
};

mount::MountModel paper_model(double noise_g) {
  mount::MountModel m = sim::paper_telescope().truth;
  m.has_hour_sensor = true;
  m.noise_g = noise_g;
  return m;
}

// The averaged place is the mount's at the mean time of its bins, made UTC with the client's
// clock offset: for a mount at rest it is the per-bin place 0.45 s of sidereal rotation
// (6.77″ of RA) earlier. Its σ is that of the mean's noise, sqrt(white²/n + floor²).
TEST(DriverAverage, TheAverageIsForTheMeanTimeOfItsBins) {
  const double floor_g = 5e-5;
  auto owned = std::make_unique<BinSource>(paper_model(floor_g));
  BinSource* source = owned.get();
  DriverCore core(std::move(owned));
  DriverConfig c = site_config(1.0);
  c.clock_offset_s = 1000;
  ASSERT_TRUE(core.set_config(c).ok());
  Snapshot s;
  for (int i = 0; i < 10; ++i) {
    source->script.push_back({i, kT0 + kBin * i});
    s = core.update(kT0 + kBin * i);
    ASSERT_TRUE(s.ok) << s.error;
  }
  ASSERT_EQ(s.average->bins, 10u);
  const double mean_utc = kT0 + 0.45 + 1000;
  EXPECT_NEAR(s.average->utc_unix_s, mean_utc, 1e-6);
  EXPECT_EQ(s.utc_unix_s, kT0 + 0.9 + 1000);
  const SkyPosition expected =
      to_sky(s.sample.pointing, s.bin_sky.pier, c.site, mean_utc, c.atmosphere);
  EXPECT_LT(sky_error_rad(s.sky, expected), 1e-3 * kArcsec);
  // 0.45 s of UT1 is 0.45 × 1.0027379 s of sidereal time, 15″ each.
  const double dra = wrap_pi(s.bin_sky.ra_rad - s.sky.ra_rad) / kArcsec;
  EXPECT_NEAR(dra, 0.45 * 1.00273791 * 15, 0.01);
  EXPECT_NEAR(s.sky.dec_rad, s.bin_sky.dec_rad, 1e-4 * kArcsec);
  // σ: white per bin is spread/√n = 1e-4 g; of the mean, 1e-4/√10; the floor stays.
  const double bin_noise = std::hypot(1e-4, floor_g);
  const double mean_noise = std::hypot(1e-4 / std::sqrt(10.0), floor_g);
  EXPECT_NEAR(s.average->solution.sigma_rad / s.sample.sigma_rad, mean_noise / bin_noise, 1e-6);
}

// A bin read twice (ReadLatest between two bins of the node) counts once; sample() adds the
// bins between polls; a source error starts afresh.
TEST(DriverAverage, EachBinCountsOnceAndSamplesFillTheWindow) {
  auto owned = std::make_unique<BinSource>(paper_model(1e-4));
  BinSource* source = owned.get();
  DriverCore core(std::move(owned));
  ASSERT_TRUE(core.set_config(site_config(1.0)).ok());
  source->script = {{7, kT0}, {7, kT0 + 0.05}, {8, kT0 + 0.1}, {8, kT0 + 0.15}, {9, kT0 + 0.2}};
  EXPECT_EQ(core.update(kT0).average->bins, 1u);
  core.sample(kT0 + 0.05);  // seq 7 again
  core.sample(kT0 + 0.1);   // seq 8
  core.sample(kT0 + 0.15);  // seq 8 again
  Snapshot s = core.update(kT0 + 0.2);
  ASSERT_TRUE(s.ok);
  EXPECT_EQ(s.average->bins, 3u);
  EXPECT_NEAR(s.average->utc_unix_s, kT0 + 0.1, 1e-6);  // first reads of 7, 8, 9
  // A poll that reads a bin already added keeps the window as it is.
  source->script = {{9, kT0 + 0.25}};
  EXPECT_EQ(core.update(kT0 + 0.25).average->bins, 3u);
}

// sample() does nothing before the first good update or after a failed one (so a bridge that
// is down is not retried ten times a second), and an outage starts a new window.
class FailingThenBins : public BinSource {
 public:
  using BinSource::BinSource;
  bool failing = false;
  int reads = 0;
  Result<SourceBins> read(double now_unix_s) override {
    ++reads;
    if (failing) return Status(StatusCode::kUnavailable, "bridge: connection refused");
    return BinSource::read(now_unix_s);
  }
};

TEST(DriverAverage, NoSamplingWhileTheSourceFailsAndAnOutageRestarts) {
  auto owned = std::make_unique<FailingThenBins>(paper_model(1e-4));
  FailingThenBins* source = owned.get();
  DriverCore core(std::move(owned));
  ASSERT_TRUE(core.set_config(site_config(1.0)).ok());
  core.sample(kT0);  // no update yet
  EXPECT_EQ(source->reads, 0);
  source->script = {{1, kT0}, {2, kT0 + 0.1}};
  ASSERT_TRUE(core.update(kT0).ok);
  core.sample(kT0 + 0.1);
  EXPECT_EQ(source->reads, 2);
  source->failing = true;
  EXPECT_FALSE(core.update(kT0 + 0.2).ok);
  core.sample(kT0 + 0.3);
  core.sample(kT0 + 0.4);
  EXPECT_EQ(source->reads, 3);
  source->failing = false;
  source->script = {{3, kT0 + 0.5}};
  const Snapshot s = core.update(kT0 + 0.5);
  ASSERT_TRUE(s.ok);
  EXPECT_EQ(s.average->bins, 1u);
}

// indi_plumb's simulation mode: 0.1 s bins that a read within the same bin gets again. Polled
// every 0.5 s alone, a 1 s window holds 2 bins; with sample() every 0.05 s in between (each bin
// read twice) it holds all 10.
TEST(DriverAverage, SamplingBetweenPollsAveragesEveryBin) {
  for (const bool sampling : {false, true}) {
    SCOPED_TRACE(sampling ? "with sample()" : "polls alone");
    SimulatedSource::Options o;
    o.bin_period_s = 0.1;
    o.seed = 4;
    DriverCore core(std::make_unique<SimulatedSource>(o));
    ASSERT_TRUE(core.set_config(site_config(1.0)).ok());
    Snapshot s;
    for (int i = 0; i <= 60; ++i) {
      const double t = kT0 + 0.025 + 0.05 * i;  // clear of the bin edges
      if (i % 10 == 0) {
        s = core.update(t);
        ASSERT_TRUE(s.ok);
      } else if (sampling) {
        core.sample(t);
      }
    }
    ASSERT_TRUE(s.average.has_value());
    EXPECT_EQ(s.average->bins, sampling ? 10u : 2u);
    // The mean time of bins first read at t − 0.9 ... t (or t − 0.5, t).
    EXPECT_NEAR(s.utc_unix_s - s.average->utc_unix_s, sampling ? 0.45 : 0.25, 1e-6);
  }
  // The same bin twice is the same reading, with the bin's number as seq.
  SimulatedSource::Options o;
  o.bin_period_s = 0.1;
  SimulatedSource sim(o);
  const Result<SourceBins> a = sim.read(kT0 + 0.01), b = sim.read(kT0 + 0.09),
                           c = sim.read(kT0 + 0.11);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  EXPECT_EQ(a->tube.raw_g, b->tube.raw_g);
  EXPECT_EQ(a->tube.t_s, b->tube.t_s);
  EXPECT_NE(a->tube.raw_g, c->tube.raw_g);
  EXPECT_EQ(a->tube.seq, static_cast<int>(int64_t(std::floor((kT0 + 0.01) / 0.1)) % 65536));
  EXPECT_EQ(c->tube.seq, (a->tube.seq + 1) % 65536);
  ASSERT_TRUE(a->hour.has_value());
  EXPECT_EQ(a->hour->seq, a->tube.seq);
}

TEST(DriverAverage, RejectsAWindowOutOfRange) {
  auto core = DriverCore(std::make_unique<BinSource>(paper_model(1e-4)));
  DriverConfig c = site_config(-1);
  EXPECT_EQ(core.set_config(c).code(), StatusCode::kInvalidInput);
  c.average_window_s = NAN;
  EXPECT_FALSE(core.set_config(c).ok());
  c.average_window_s = 10.5;
  EXPECT_FALSE(core.set_config(c).ok());
  EXPECT_EQ(core.config().average_window_s, 1.0);
  c.average_window_s = 10;
  EXPECT_TRUE(core.set_config(c).ok());
}

}  // namespace
}  // namespace plumb::indi
