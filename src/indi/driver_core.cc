#include "indi/driver_core.h"

#include <cmath>
#include <cstdio>
#include <numbers>
#include <utility>

#include "core/units.h"
#include "mount/horizon.h"
#include "mount/optical_axis.h"

namespace plumb::indi {
namespace {

using units::kArcsec;

bool finite(double v) { return std::isfinite(v); }

const live::Setup& setup_of(const std::unique_ptr<PositionSource>& source) {
  PLUMB_CHECK(source != nullptr);
  return source->setup();
}

live::HorizonOptions horizon_options(const DriverConfig& c) {
  return {
      .limit_rad = c.horizon_limit_rad,
      .hysteresis_rad = c.horizon_hysteresis_rad,
      .margin_rad = mount::slew_error_rad({c.slew_rate_rad_s, c.slew_accel_rad_s2, c.lever_arm_m})};
}

SensorSample sensor_sample(const live::Reading& r, const char* role) {
  SensorSample s;
  s.role = role;
  s.node = r.bin.node;
  for (int k = 0; k < 3; ++k) {
    s.raw_g[k] = r.bin.raw_g[k];
    s.calibrated_g[k] = r.calibrated_g[k];
  }
  s.spread_g = std::sqrt(r.bin.spread_g.squaredNorm() / 3);
  s.samples = r.bin.samples;
  s.temp_lo_c = r.bin.temp_lo_c;
  s.temp_hi_c = r.bin.temp_hi_c;
  s.norm_error = r.norm_error;
  s.cal_fit_rms_g = r.cal_fit_rms_g;
  s.time_unix_s = r.bin.t_s;
  s.seq = static_cast<int>(r.bin.seq);
  return s;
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

const char* solution_flag_advice(SolutionFlag flag) {
  switch (flag) {
    case SolutionFlag::kOk:
      return "";
    case SolutionFlag::kAmbiguous:
      return "the tube sensor alone fits two positions of the mount (the two branches of Eq. 46): "
             "add the hour-axis sensor (PLUMB_NODES.HOUR_NODE) and a mount model fitted with it";
    case SolutionFlag::kOffStripe:
      return "the tube reading is off the band of directions the mount model allows: check the "
             "calibration and the model (PLUMB_FILES)";
    case SolutionFlag::kInconsistent:
      return "the readings do not fit the mount model (chi-square too high): a sensor fault, a "
             "knock, or a wrong calibration or model";
    case SolutionFlag::kNearPole:
      return "the tube points next to the pole, where the hour angle is undefined";
    case SolutionFlag::kNoData:
      break;
  }
  return "no reading";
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
      pipeline_(setup_of(source_), {.average_window_s = config_.average_window_s,
                                    .horizon = horizon_options(config_)}) {}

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
  // Longer windows mistake tracking for motion (live::kMaxAverageWindowS).
  if (!(c.average_window_s >= 0 && c.average_window_s <= live::kMaxAverageWindowS))
    return {StatusCode::kInvalidInput, "averaging window must be 0 (off) to 10 seconds"};
  const bool window_changed = c.average_window_s != config_.average_window_s;
  const bool limit_moved = c.horizon_limit_rad != config_.horizon_limit_rad ||
                           c.horizon_hysteresis_rad != config_.horizon_hysteresis_rad ||
                           c.slew_rate_rad_s != config_.slew_rate_rad_s ||
                           c.slew_accel_rad_s2 != config_.slew_accel_rad_s2 ||
                           c.lever_arm_m != config_.lever_arm_m;
  config_ = c;
  if (limit_moved) {
    pipeline_.set_horizon(horizon_options(c));
    horizon_ = reported_horizon_ = HorizonState::kUnknown;  // re-decided on the next reading
  }
  if (window_changed) pipeline_.set_average_window(c.average_window_s);
  return Status::Ok();
}

bool DriverCore::read(double system_now_unix_s, std::string* error) {
  Result<SourceBins> r = source_->read(system_now_unix_s);
  if (!r.ok()) {
    *error = r.status().message();
    return false;
  }
  // The hour bin first, so that the tube bin finds it there; flush() decides the tube bin now
  // in any case (the driver wants an answer at each poll).
  if (r->hour) pipeline_.add(*r->hour);
  pipeline_.add(r->tube);
  pipeline_.flush();
  if (!pipeline_.latest()) {
    *error = "the source has no solution yet";
    return false;
  }
  return true;
}

LiveSample DriverCore::to_sample(const live::Output& out) const {
  LiveSample l;
  l.mech = {out.solution.ha_rad, out.solution.dec_rad};
  l.pointing = mount::pointing_of(pipeline_.model(), l.mech);
  l.alt_rad = out.alt_rad;
  l.sigma_rad = out.solution.sigma_rad;
  l.residual_g = out.solution.residual_g;
  l.model_fit_rms_g = pipeline_.model().fit.rms_g;
  l.flag = to_solution_flag(out.solution.flag);
  l.sensors.push_back(sensor_sample(out.tube, "tube"));
  if (out.hour) l.sensors.push_back(sensor_sample(*out.hour, "hour"));
  l.time_unix_s = out.tube.bin.t_s;
  return l;
}

HorizonState DriverCore::horizon_state(const live::Output& out) const {
  // An inconsistent reading may be a sensor that fails: its altitude is not trusted.
  if (out.solution.flag == mount::Flag::kInconsistent) return HorizonState::kUnknown;
  return out.below ? HorizonState::kBelow : HorizonState::kAbove;
}

DriverCore::HorizonReading DriverCore::sample(double system_now_unix_s) {
  HorizonReading r;
  if (sampling_ok_) {
    std::string error;
    sampling_ok_ = read(system_now_unix_s, &error);
    horizon_ = sampling_ok_ ? horizon_state(*pipeline_.latest()) : HorizonState::kUnknown;
    r.read = true;
  }
  r.state = horizon_;
  if (sampling_ok_) {
    r.alt_rad = pipeline_.latest()->alt_rad;
    r.trip_alt_rad = pipeline_.latest()->trip_alt_rad;
  }
  return r;
}

void DriverCore::set_mount_position(double ra_rad, double dec_rad) {
  mount_radec_ = HaDec{ra_rad, dec_rad};
}

void DriverCore::clear_mount_position() { mount_radec_.reset(); }

std::string DriverCore::site_alert() const {
  const double model_lat = pipeline_.model().latitude_rad;
  const double d = config_.site.latitude_rad - model_lat;
  if (!(std::abs(d) > kSiteLatitudeToleranceRad)) return "";
  char text[300];
  std::snprintf(text, sizeof text,
                "the site latitude (GEOGRAPHIC_COORD.LAT %.4f°) is %.2f° from the mount model's "
                "(%.4f°): set the site where the model was fitted, or refit the model here",
                config_.site.latitude_rad / units::kDeg, std::abs(d) / units::kDeg,
                model_lat / units::kDeg);
  return text;
}

Snapshot DriverCore::update(double system_now_unix_s) {
  Snapshot s;
  s.utc_unix_s = system_now_unix_s + config_.clock_offset_s;
  const HorizonState before = reported_horizon_;
  sampling_ok_ = read(system_now_unix_s, &s.error);
  if (!sampling_ok_) {
    pipeline_.reset();  // the bins after an outage start afresh (a new average window)
    horizon_ = reported_horizon_ = HorizonState::kUnknown;
    s.horizon = horizon_;
    s.horizon_changed = before != horizon_;
    s.sky_alert = s.bin_alert = "no solution: " + s.error;
    motion_refs_.clear();
    moving_ = false;
    return s;
  }
  const live::Output& out = *pipeline_.latest();
  s.ok = true;
  s.sample = to_sample(out);
  // The bin was read now: its position is the mount's at the poll instant (as the horizon's).
  s.bin_sky = to_sky(s.sample.pointing, pier_side(s.sample.mech, config_.pier_unknown_band_rad),
                     config_.site, s.utc_unix_s, config_.atmosphere);
  s.sky = s.bin_sky;

  horizon_ = reported_horizon_ = horizon_state(out);
  s.horizon_trip_rad = out.trip_alt_rad;
  s.horizon_margin_rad = out.alt_rad - out.trip_alt_rad;
  s.horizon = horizon_;
  s.horizon_changed = before != horizon_;

  if (out.average) {
    const live::Average& mean = *out.average;
    AveragedPosition a;
    a.solution.mech = {mean.solution.ha_rad, mean.solution.dec_rad};
    a.solution.pointing = mount::pointing_of(pipeline_.model(), a.solution.mech);
    a.solution.sigma_rad = mean.solution.sigma_rad;
    a.solution.residual_g = mean.solution.residual_g;
    a.solution.model_fit_rms_g = pipeline_.model().fit.rms_g;
    a.solution.flag = to_solution_flag(mean.solution.flag);
    a.solution.time_unix_s = mean.mean.t_mid_s;
    a.bins = mean.mean.count;
    // The mean of the bins' read times (system clock) is the instant the mean reading
    // describes; the client's offset makes it UTC, as for the poll instant.
    a.utc_unix_s = mean.mean.t_mid_s + config_.clock_offset_s;
    a.sky = to_sky(a.solution.pointing, pier_side(a.solution.mech, config_.pier_unknown_band_rad),
                   config_.site, a.utc_unix_s, config_.atmosphere);
    a.used = a.solution.flag == SolutionFlag::kOk || s.sample.flag != SolutionFlag::kOk;
    if (a.used) s.sky = a.sky;
    s.average = std::move(a);
  }

  // Motion, decided once per new bin (a poll that finds the same bin keeps the last verdict).
  if (motion_refs_.empty() || s.sample.time_unix_s != motion_refs_.back().t_s) {
    const MotionRef now{s.sample.time_unix_s, s.sample.pointing, s.sample.sigma_rad};
    if (!motion_refs_.empty()) {
      const MotionRef* ref = &motion_refs_.front();
      for (const MotionRef& r : motion_refs_)
        if (now.t_s - r.t_s >= kMotionBaselineS) ref = &r;
      const double sep = separation_rad(ref->pointing.ha_rad, ref->pointing.dec_rad,
                                        now.pointing.ha_rad, now.pointing.dec_rad);
      moving_ = sep > kMotionSigmas * std::hypot(ref->sigma_rad, now.sigma_rad);
    }
    motion_refs_.push_back(now);
    while (motion_refs_.size() > 1 && now.t_s - motion_refs_[1].t_s >= kMotionBaselineS)
      motion_refs_.pop_front();
  }
  s.moving = moving_;

  const std::string site = site_alert();
  auto flag_alert = [&](SolutionFlag flag) -> std::string {
    std::string why;
    if (flag != SolutionFlag::kOk)
      why = std::string("the solution is ") + solution_flag_name(flag) + ": " +
            solution_flag_advice(flag);
    if (!site.empty()) why += (why.empty() ? "" : "; ") + site;
    return why;
  };
  s.bin_alert = flag_alert(s.sample.flag);
  s.sky_alert = flag_alert(s.average && s.average->used ? s.average->solution.flag : s.sample.flag);

  if (mount_radec_) {
    MountDifference d;
    d.mount_ra_rad = mount_radec_->ha_rad;
    d.mount_dec_rad = mount_radec_->dec_rad;
    d.dra_arcsec = wrap_pi(s.sky.ra_rad - d.mount_ra_rad) * std::cos(s.sky.dec_rad) / kArcsec;
    d.ddec_arcsec = (s.sky.dec_rad - d.mount_dec_rad) / kArcsec;
    d.separation_arcsec =
        separation_rad(s.sky.ra_rad, s.sky.dec_rad, d.mount_ra_rad, d.mount_dec_rad) / kArcsec;
    s.mount = d;
  }
  return s;
}

}  // namespace plumb::indi
