#include "indi/sim_source.h"

#include <erfa.h>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace plumb::indi {
namespace {

constexpr double kPi = std::numbers::pi;

// Moves `from` towards `to` by at most `step` (both wrapped angles, the short way round).
double approach(double from, double to, double step, bool wraps) {
  const double d = wraps ? wrap_pi(to - from) : to - from;
  if (std::abs(d) <= step) return to;
  const double next = from + std::copysign(step, d);
  return wraps ? wrap_pi(next) : next;
}

}  // namespace

SimulatedSource::SimulatedSource(const Options& options)
    : options_(options), position_(options.start), target_(options.start) {
  PLUMB_CHECK(options.slew_rate_rad_s > 0);
}

void SimulatedSource::advance(double now_unix_s) {
  if (last_time_s_ < 0 || now_unix_s <= last_time_s_) {
    last_time_s_ = std::max(last_time_s_, now_unix_s);
    return;
  }
  const double step = options_.slew_rate_rad_s * (now_unix_s - last_time_s_);
  position_.ha_rad = approach(position_.ha_rad, target_.ha_rad, step, /*wraps=*/true);
  position_.dec_rad = approach(position_.dec_rad, target_.dec_rad, step, /*wraps=*/false);
  last_time_s_ = now_unix_s;
}

MechanicalAngles SimulatedSource::set_target(const HaDec& sky, bool flipped, double now_unix_s) {
  advance(now_unix_s);
  if (flipped)
    target_ = {wrap_pi(sky.ha_rad + kPi), wrap_pi(kPi - sky.dec_rad)};
  else
    target_ = {wrap_pi(sky.ha_rad), sky.dec_rad};
  return target_;
}

void SimulatedSource::stop(double now_unix_s) {
  advance(now_unix_s);
  target_ = position_;
}

void SimulatedSource::set_slew_rate(double rate_rad_s) {
  PLUMB_CHECK(rate_rad_s > 0);
  options_.slew_rate_rad_s = rate_rad_s;
}

MechanicalAngles SimulatedSource::truth(double now_unix_s) {
  advance(now_unix_s);
  return position_;
}

bool SimulatedSource::moving(double now_unix_s) {
  advance(now_unix_s);
  return position_.ha_rad != target_.ha_rad || position_.dec_rad != target_.dec_rad;
}

Result<LiveSample> SimulatedSource::read(double now_unix_s) {
  advance(now_unix_s);
  // Interim until src/sim/telescope and src/mount land: the true angles, no sensor model.
  LiveSample s;
  s.mech = position_;
  const SkyAxes sky = to_sky_axes(position_);
  double az = 0, alt = 0;
  eraHd2ae(sky.ha_rad, sky.dec_rad, options_.latitude_rad, &az, &alt);
  s.alt_rad = alt;
  s.flag = SolutionFlag::kOk;
  s.time_unix_s = now_unix_s;
  return s;
}

std::string SimulatedSource::describe() const {
  return "simulated telescope (in-process, no bus), seed " + std::to_string(options_.seed);
}

}  // namespace plumb::indi
