#include "indi/live_solver.h"

#include <cmath>
#include <utility>

#include "mount/optical_axis.h"

namespace plumb::indi {
namespace {

mount::BinSpread bin_spread(const SensorSample& s) {
  return {Eigen::RowVector3d::Constant(s.spread_g), s.samples};
}

}  // namespace

SolutionFlag to_solution_flag(mount::Flag flag) {
  switch (flag) {
    case mount::Flag::kOk:
      return SolutionFlag::kOk;
    case mount::Flag::kAmbiguous:
      return SolutionFlag::kAmbiguous;
    case mount::Flag::kOffStripe:
      return SolutionFlag::kOffStripe;
    case mount::Flag::kInconsistent:
      return SolutionFlag::kInconsistent;
    case mount::Flag::kNearPole:
      return SolutionFlag::kNearPole;
  }
  return SolutionFlag::kNoData;
}

LiveSolver::LiveSolver(const mount::MountModel& model, sensor::Calibration tube_cal,
                       std::optional<sensor::Calibration> hour_cal)
    : solver_(model), tube_cal_(std::move(tube_cal)), hour_cal_(std::move(hour_cal)) {}

void LiveSolver::calibrate(SensorSample& s, const sensor::Calibration& cal) const {
  const Eigen::RowVector3d raw(s.raw_g[0], s.raw_g[1], s.raw_g[2]);
  // The chip's temperature is between the two thermometers (Sec. 3.3.2); a missing one (NaN)
  // leaves the other, and with neither the calibration's own reference temperature is used.
  double temp_c = cal.t0_c();
  if (std::isfinite(s.temp_lo_c) && std::isfinite(s.temp_hi_c))
    temp_c = 0.5 * (s.temp_lo_c + s.temp_hi_c);
  else if (std::isfinite(s.temp_lo_c))
    temp_c = s.temp_lo_c;
  else if (std::isfinite(s.temp_hi_c))
    temp_c = s.temp_hi_c;
  const Eigen::RowVector3d a = cal.apply(raw, temp_c);
  for (int k = 0; k < 3; ++k) s.calibrated_g[k] = a[k];
  s.norm_error = a.norm() - 1;
  s.cal_fit_rms_g = cal.stats.residual_rms_g;
}

LiveSample LiveSolver::solve(SensorSample tube, const SensorSample* hour) const {
  LiveSample out;
  calibrate(tube, tube_cal_);
  const Eigen::RowVector3d tube_g(tube.calibrated_g[0], tube.calibrated_g[1], tube.calibrated_g[2]);
  out.time_unix_s = tube.time_unix_s;
  out.sensors.push_back(tube);

  Eigen::RowVector3d hour_g;
  const Eigen::RowVector3d* hour_used = nullptr;
  if (hour != nullptr) {
    SensorSample h = *hour;
    calibrate(h, hour_cal_ ? *hour_cal_ : sensor::Calibration());
    hour_g = Eigen::RowVector3d(h.calibrated_g[0], h.calibrated_g[1], h.calibrated_g[2]);
    if (solver_.model().has_hour_sensor) hour_used = &hour_g;
    out.sensors.push_back(h);
  }

  // The noise this reading carries: its bins' own (spread / sqrt(n)) and the model's residual
  // in quadrature (mount::reading_noise_g); the model's alone when the bin size is unknown.
  double noise_g = 0;
  const SensorSample* h = hour_used != nullptr ? &out.sensors.back() : nullptr;
  if (tube.samples > 0 && (h == nullptr || h->samples > 0)) {
    noise_g = h == nullptr
                  ? mount::reading_noise_g(solver_.model(), {bin_spread(tube)})
                  : mount::reading_noise_g(solver_.model(), {bin_spread(tube), bin_spread(*h)});
  }
  fill(solver_.solve(tube_g, hour_used, nullptr, noise_g), out);
  out.alt_rad = solver_.altitude_from_tube(tube_g);
  return out;
}

void LiveSolver::fill(const mount::Solution& s, LiveSample& out) const {
  out.mech = {s.ha_rad, s.dec_rad};
  out.pointing = mount::pointing_of(solver_.model(), out.mech);
  out.sigma_rad = s.sigma_rad;
  out.residual_g = s.residual_g;
  out.model_fit_rms_g = solver_.model().fit.rms_g;
  out.flag = to_solution_flag(s.flag);
}

mount::LiveReading LiveSolver::reading(const LiveSample& sample,
                                       Eigen::RowVector3d* hour_storage) const {
  PLUMB_CHECK(!sample.sensors.empty() && hour_storage != nullptr);
  const SensorSample& tube = sample.sensors.front();
  mount::LiveReading r;
  r.t_s = sample.time_unix_s;
  r.tube_g = Eigen::RowVector3d(tube.calibrated_g[0], tube.calibrated_g[1], tube.calibrated_g[2]);
  // As in solve(): the hour sensor counts only when the model has one.
  const SensorSample* hour =
      sample.sensors.size() > 1 && solver_.model().has_hour_sensor ? &sample.sensors[1] : nullptr;
  if (hour != nullptr) {
    *hour_storage =
        Eigen::RowVector3d(hour->calibrated_g[0], hour->calibrated_g[1], hour->calibrated_g[2]);
    r.hour_g = hour_storage;
  }
  if (tube.samples > 0 && (hour == nullptr || hour->samples > 0)) {
    // Each sensor's own noise: the averager weighs each one's channels by it.
    r.white_g = mount::bins_white_g({bin_spread(tube)});
    if (hour != nullptr) r.hour_white_g = mount::bins_white_g({bin_spread(*hour)});
  }
  return r;
}

LiveSample LiveSolver::solve_mean(const mount::ReadingAverage& mean) const {
  LiveSample out;
  const double noise_g = std::hypot(mean.white_g, solver_.model().noise_g);
  fill(solver_.solve(mean.tube_g, mean.has_hour ? &mean.hour_g : nullptr, nullptr, noise_g), out);
  out.time_unix_s = mean.t_mid_s;
  return out;
}

}  // namespace plumb::indi
