#include "indi/driver_core.h"

#include <cmath>
#include <numbers>
#include <utility>

#include "indi/live_solver.h"

namespace plumb::indi {
namespace {

constexpr double kArcsecPerRad = 206264.80624709636;

bool finite(double v) { return std::isfinite(v); }

}  // namespace

const char* solution_flag_name(SolutionFlag flag) {
  switch (flag) {
    case SolutionFlag::kOk:
      return "ok";
    case SolutionFlag::kAmbiguous:
      return "ambiguous";
    case SolutionFlag::kOffStripe:
      return "off-stripe";
    case SolutionFlag::kInconsistent:
      return "inconsistent";
    case SolutionFlag::kNearPole:
      return "near-pole";
    case SolutionFlag::kNoData:
      break;
  }
  return "no-data";
}

const char* horizon_state_name(HorizonState state) {
  switch (state) {
    case HorizonState::kAbove:
      return "above";
    case HorizonState::kBelow:
      return "below";
    case HorizonState::kUnknown:
      break;
  }
  return "unknown";
}

DriverCore::DriverCore(std::unique_ptr<PositionSource> source)
    : source_(std::move(source)),
      horizon_limit_(config_.horizon_limit_rad, config_.horizon_hysteresis_rad) {
  PLUMB_CHECK(source_ != nullptr);
  reset_average();
}

Status DriverCore::set_config(const DriverConfig& c) {
  const double half_pi = std::numbers::pi / 2;
  if (!finite(c.site.latitude_rad) || std::abs(c.site.latitude_rad) > half_pi)
    return {StatusCode::kInvalidInput, "site latitude must be within ±90°"};
  if (!finite(c.site.longitude_rad) || !finite(c.site.height_m))
    return {StatusCode::kInvalidInput, "site longitude and height must be finite numbers"};
  if (!finite(c.horizon_limit_rad) || std::abs(c.horizon_limit_rad) > half_pi)
    return {StatusCode::kInvalidInput, "horizon limit must be an altitude within ±90°"};
  if (!finite(c.horizon_hysteresis_rad) || c.horizon_hysteresis_rad < 0)
    return {StatusCode::kInvalidInput, "horizon hysteresis must be ≥ 0"};
  if (!finite(c.atmosphere.pressure_hpa) || c.atmosphere.pressure_hpa < 0 ||
      !finite(c.atmosphere.temperature_c))
    return {StatusCode::kInvalidInput, "pressure must be ≥ 0 hPa (0: no refraction)"};
  if (!finite(c.clock_offset_s) || !finite(c.pier_unknown_band_rad))
    return {StatusCode::kInvalidInput, "clock offset must be a finite number of seconds"};
  if (!finite(c.slew_rate_rad_s) || !finite(c.slew_accel_rad_s2) || !finite(c.lever_arm_m) ||
      c.lever_arm_m < 0)
    return {StatusCode::kInvalidInput,
            "slew rate, acceleration and lever arm (≥ 0) must be finite"};
  // Longer windows mistake tracking for motion (mount/average.h; plumb daq --average).
  if (!(c.average_window_s >= 0 && c.average_window_s <= 10))
    return {StatusCode::kInvalidInput, "averaging window must be 0 (off) to 10 seconds"};
  const bool window_changed = c.average_window_s != config_.average_window_s || !averager_;
  const bool limit_moved = c.horizon_limit_rad != config_.horizon_limit_rad ||
                           c.horizon_hysteresis_rad != config_.horizon_hysteresis_rad ||
                           c.slew_rate_rad_s != config_.slew_rate_rad_s ||
                           c.slew_accel_rad_s2 != config_.slew_accel_rad_s2 ||
                           c.lever_arm_m != config_.lever_arm_m;
  config_ = c;
  if (limit_moved) {
    const double margin =
        mount::slew_error_rad({c.slew_rate_rad_s, c.slew_accel_rad_s2, c.lever_arm_m});
    horizon_limit_ = mount::HorizonLimit(c.horizon_limit_rad, c.horizon_hysteresis_rad, margin);
    horizon_ = HorizonState::kUnknown;  // re-decided on the next reading
  }
  if (window_changed) reset_average();
  return Status::Ok();
}

void DriverCore::reset_average() {
  averager_.reset();
  if (config_.average_window_s > 0 && source_->live_solver() != nullptr)
    averager_.emplace(mount::AverageOptions{.window_s = config_.average_window_s});
  mean_.reset();
  last_tube_seq_ = -1;
  last_hour_seq_ = -1;
}

void DriverCore::add_to_average(const LiveSample& sample) {
  if (!averager_ || sample.flag == SolutionFlag::kNoData || sample.sensors.empty()) return;
  // ReadLatest answers with the same bin until the node closes the next one. The tube's bin
  // decides (the sample's time is its): an hour-axis bin that is newer waits for the next one.
  const int tube_seq = sample.sensors[0].seq;
  if (tube_seq >= 0 && mean_ && tube_seq == last_tube_seq_) return;
  last_tube_seq_ = tube_seq;
  Eigen::RowVector3d hour_g;
  mount::LiveReading reading = source_->live_solver()->reading(sample, &hour_g);
  // An hour-axis bin that an earlier tube bin already brought in is averaged once.
  const int hour_seq = sample.sensors.size() > 1 ? sample.sensors[1].seq : -1;
  reading.hour_new = hour_seq < 0 || hour_seq != last_hour_seq_;
  last_hour_seq_ = hour_seq;
  mean_ = averager_->add(reading);
}

void DriverCore::sample(double system_now_unix_s) {
  if (!averager_ || !sampling_ok_) return;
  Result<LiveSample> r = source_->read(system_now_unix_s);
  sampling_ok_ = r.ok() && r->flag != SolutionFlag::kNoData;
  if (sampling_ok_) add_to_average(r.value());
}

void DriverCore::set_mount_position(double ra_rad, double dec_rad) {
  mount_radec_ = HaDec{ra_rad, dec_rad};
}

void DriverCore::clear_mount_position() { mount_radec_.reset(); }

Snapshot DriverCore::update(double system_now_unix_s) {
  Snapshot s;
  s.utc_unix_s = system_now_unix_s + config_.clock_offset_s;
  Result<LiveSample> r = source_->read(system_now_unix_s);
  const HorizonState before = horizon_;
  sampling_ok_ = r.ok() && r->flag != SolutionFlag::kNoData;
  if (!sampling_ok_) reset_average();  // the bins after an outage start a new window
  if (!r.ok()) {
    s.error = r.status().message();
    horizon_ = HorizonState::kUnknown;
    s.horizon = horizon_;
    s.horizon_changed = before != horizon_;
    return s;
  }
  s.sample = std::move(r).value();
  if (s.sample.flag == SolutionFlag::kNoData) {
    s.error = "the source has no solution yet";
    horizon_ = HorizonState::kUnknown;
    s.horizon = horizon_;
    s.horizon_changed = before != horizon_;
    return s;
  }
  s.ok = true;
  // The bin was read now: its position is the mount's at the poll instant (as the horizon's).
  s.bin_sky = to_sky(s.sample.pointing, pier_side(s.sample.mech, config_.pier_unknown_band_rad),
                     config_.site, s.utc_unix_s, config_.atmosphere);
  s.sky = s.bin_sky;

  const double alt = s.sample.alt_rad;
  const bool tripped = horizon_limit_.update(alt, s.sample.sigma_rad);
  horizon_ = tripped ? HorizonState::kBelow : HorizonState::kAbove;
  s.horizon_trip_rad = horizon_limit_.trip_altitude_rad(s.sample.sigma_rad);
  s.horizon_margin_rad = alt - s.horizon_trip_rad;
  s.horizon = horizon_;
  s.horizon_changed = before != horizon_;

  add_to_average(s.sample);
  if (mean_) {
    AveragedPosition a;
    a.solution = source_->live_solver()->solve_mean(*mean_);
    a.bins = mean_->count;
    // The mean of the bins' read times (system clock) is the instant the mean reading
    // describes; the client's offset makes it UTC, as for the poll instant.
    a.utc_unix_s = mean_->t_mid_s + config_.clock_offset_s;
    a.sky = to_sky(a.solution.pointing, pier_side(a.solution.mech, config_.pier_unknown_band_rad),
                   config_.site, a.utc_unix_s, config_.atmosphere);
    a.used = a.solution.flag == SolutionFlag::kOk || s.sample.flag != SolutionFlag::kOk;
    if (a.used) s.sky = a.sky;
    s.average = std::move(a);
  }

  if (mount_radec_) {
    MountDifference d;
    d.mount_ra_rad = mount_radec_->ha_rad;
    d.mount_dec_rad = mount_radec_->dec_rad;
    d.dra_arcsec = wrap_pi(s.sky.ra_rad - d.mount_ra_rad) * std::cos(s.sky.dec_rad) * kArcsecPerRad;
    d.ddec_arcsec = (s.sky.dec_rad - d.mount_dec_rad) * kArcsecPerRad;
    d.separation_arcsec =
        separation_rad(s.sky.ra_rad, s.sky.dec_rad, d.mount_ra_rad, d.mount_dec_rad) *
        kArcsecPerRad;
    s.mount = d;
  }
  return s;
}

}  // namespace plumb::indi
