// indi_bench: what an INDI client receives from indi_plumb, against the simulator's truth.
//
// Held-out positions of the paper's telescope (random, above 5° true altitude, both sides of
// the pier), one binned reading each (2e-4 g per axis), through the driver's whole path:
// SimulatedSource → DriverCore (the live pipeline, src/live) → JNow RA/Dec and Az/Alt. The truth is
// where the true mount points, through the same JNow conversion, so the figures are those of the
// sensors and the solver as the driver uses them. Also: the horizon alarm against the true
// altitude, the cost of one driver update, and the averaged coordinates (PLUMB_AVERAGING,
// 1 s): ten 0.1 s bins at rest per position, against the truth at the window's mean time.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <numbers>
#include <vector>

#include "core/units.h"
#include "indi/driver_core.h"
#include "indi/sim_source.h"
#include "mount/optical_axis.h"
#include "sim/telescope.h"

using namespace plumb;
using namespace plumb::indi;

int main() {
  using plumb::units::kArcsec;
  using plumb::units::kDeg;
  const double t0 = 1797109200.0;  // 2026-12-12T21:00:00Z
  const int n = 3000;

  SimulatedSource::Options o;
  o.slew_rate_rad_s = 1e6;  // instant moves
  o.seed = 2026;
  auto owned = std::make_unique<SimulatedSource>(o);
  SimulatedSource* sim = owned.get();
  DriverCore core(std::move(owned));
  DriverConfig c;
  c.site = {o.latitude_rad, 19.0 * kDeg, 300};
  c.horizon_limit_rad = 15 * kDeg;
  c.horizon_hysteresis_rad = 0;
  c.average_window_s = 0;  // one reading per position: the per-bin figures
  if (!core.set_config(c).ok()) return 1;

  sim::Telescope layout(sim::paper_telescope(), 99);  // only for drawing positions
  sim::Rng rng(7);
  std::vector<double> err_ra, err_dec, err_sep, err_alt, z;
  int alarm_agree = 0, alarm_false = 0, alarm_missed = 0, flagged = 0;
  double t = t0;
  for (int i = 0; i < n; ++i) {
    double tau = 0, delta = 0;
    sim::random_position(layout, rng, 5 * kDeg, &tau, &delta);
    const HaDec target = mount::pointing_of(sim->true_model(), {tau, delta});
    if (!sim->set_target(target, std::abs(delta) > std::numbers::pi / 2, t).ok()) continue;
    t += 1;
    const HaDec truth = sim->true_pointing(t);
    const SkyPosition want =
        to_sky(truth, PierSide::kUnknown, c.site, t + c.clock_offset_s, c.atmosphere);
    const double true_alt =
        mount::altitude(sim->true_model(), sim->truth(t).ha_rad, sim->truth(t).dec_rad);
    const Snapshot s = core.update(t);
    if (!s.ok || s.sample.flag != SolutionFlag::kOk) {
      ++flagged;
      continue;
    }
    err_ra.push_back(wrap_pi(s.sky.ra_rad - want.ra_rad) * std::cos(want.dec_rad));
    err_dec.push_back(s.sky.dec_rad - want.dec_rad);
    const double sep = separation_rad(s.sky.ra_rad, s.sky.dec_rad, want.ra_rad, want.dec_rad);
    err_sep.push_back(sep);
    z.push_back(sep / s.sample.sigma_rad);
    err_alt.push_back(s.sample.alt_rad - true_alt);
    const bool below_truth = true_alt < c.horizon_limit_rad;
    const bool alarm = s.horizon == HorizonState::kBelow;
    if (alarm == below_truth) ++alarm_agree;
    if (alarm && !below_truth) ++alarm_false;
    if (!alarm && below_truth) ++alarm_missed;
  }
  auto rms = [](const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x * x;
    return std::sqrt(s / double(v.size()));
  };
  auto quantile = [](std::vector<double> v, double q) {
    std::sort(v.begin(), v.end());
    return v[static_cast<size_t>(q * double(v.size() - 1))];
  };
  const size_t m = err_ra.size();
  std::printf(
      "indi_plumb end to end, simulated paper telescope, %zu held-out positions (%d "
      "flagged and not counted), one 2e-4 g reading each\n",
      m, flagged);
  std::printf("  RA x cos(dec) error RMS   %.1f arcsec\n", rms(err_ra) / kArcsec);
  std::printf("  Dec error RMS             %.1f arcsec\n", rms(err_dec) / kArcsec);
  std::printf("  separation median / 95%%   %.1f / %.1f arcsec\n", quantile(err_sep, 0.5) / kArcsec,
              quantile(err_sep, 0.95) / kArcsec);
  std::printf("  separation / reported 1 sigma: RMS %.2f (1 = sigma honest)\n", rms(z));
  std::printf("  sensor altitude error RMS %.1f arcsec\n", rms(err_alt) / kArcsec);
  std::printf(
      "  horizon alarm (15 deg, 3 sigma margin) agrees with truth %d/%zu; false alarms "
      "%d, missed %d\n",
      alarm_agree, m, alarm_false, alarm_missed);

  const int reps = 20000;
  const auto start = std::chrono::steady_clock::now();
  double sink = 0;
  for (int i = 0; i < reps; ++i) sink += core.update(t + 1e-3 * i).sky.ra_rad;
  const double us =
      std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start).count() /
      reps;
  std::printf("  one driver update (simulated reading, solve, JNow): %.1f us (%.0f per second)%s\n",
              us, 1e6 / us, sink == 12345.678 ? " " : "");

  // Averaged: ten bins 0.1 s apart at each of 500 further positions, the mount at rest.
  c.average_window_s = 1.0;
  if (!core.set_config(c).ok()) return 1;
  const int positions = 500, bins = 10;
  std::vector<double> avg_sep, bin_sep, avg_z;
  int full = 0, avg_flagged = 0;
  t += 10;
  for (int i = 0; i < positions; ++i) {
    double tau = 0, delta = 0;
    sim::random_position(layout, rng, 5 * kDeg, &tau, &delta);
    const HaDec target = mount::pointing_of(sim->true_model(), {tau, delta});
    if (!sim->set_target(target, std::abs(delta) > std::numbers::pi / 2, t).ok()) continue;
    t += 2;
    Snapshot s;
    for (int k = 0; k < bins; ++k) s = core.update(t + 0.1 * k);
    t += 0.1 * bins;
    if (!s.ok || !s.average || s.average->solution.flag != SolutionFlag::kOk ||
        s.sample.flag != SolutionFlag::kOk) {
      ++avg_flagged;
      continue;
    }
    if (s.average->bins == size_t(bins)) ++full;
    const HaDec truth = sim->true_pointing(t);
    const SkyPosition at_mean =
        to_sky(truth, PierSide::kUnknown, c.site, s.average->utc_unix_s, c.atmosphere);
    const SkyPosition at_poll =
        to_sky(truth, PierSide::kUnknown, c.site, s.utc_unix_s, c.atmosphere);
    const double e = separation_rad(s.sky.ra_rad, s.sky.dec_rad, at_mean.ra_rad, at_mean.dec_rad);
    avg_sep.push_back(e);
    avg_z.push_back(e / s.average->solution.sigma_rad);
    bin_sep.push_back(
        separation_rad(s.bin_sky.ra_rad, s.bin_sky.dec_rad, at_poll.ra_rad, at_poll.dec_rad));
  }
  std::printf(
      "averaged coordinates (PLUMB_AVERAGING 1 s), %zu positions at rest (%d flagged), ten 0.1 s "
      "bins each (%d windows of all 10)\n",
      avg_sep.size(), avg_flagged, full);
  std::printf(
      "  separation RMS: one bin %.1f arcsec, mean of the window %.1f arcsec (ratio %.3f, "
      "1/sqrt(10) = 0.316)\n",
      rms(bin_sep) / kArcsec, rms(avg_sep) / kArcsec, rms(avg_sep) / rms(bin_sep));
  std::printf("  separation / reported 1 sigma of the average: RMS %.2f\n", rms(avg_z));
  const int avg_reps = 5000;
  const auto avg_start = std::chrono::steady_clock::now();
  for (int i = 0; i < avg_reps; ++i) sink += core.update(t + 0.1 * i).sky.ra_rad;
  const double avg_us =
      std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - avg_start)
          .count() /
      avg_reps;
  std::printf("  one driver update with a 10-bin average: %.1f us%s\n", avg_us,
              sink == 12345.678 ? " " : "");
  return 0;
}
