#include "indi/driver_core.h"

#include <cmath>
#include <numbers>
#include <utility>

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
  return Status::Ok();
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
  s.sky = to_sky(s.sample.pointing, pier_side(s.sample.mech, config_.pier_unknown_band_rad),
                 config_.site, s.utc_unix_s, config_.atmosphere);

  const double alt = s.sample.alt_rad;
  const bool tripped = horizon_limit_.update(alt, s.sample.sigma_rad);
  horizon_ = tripped ? HorizonState::kBelow : HorizonState::kAbove;
  s.horizon_trip_rad = horizon_limit_.trip_altitude_rad(s.sample.sigma_rad);
  s.horizon_margin_rad = alt - s.horizon_trip_rad;
  s.horizon = horizon_;
  s.horizon_changed = before != horizon_;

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
