#include "indi/sim_source.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/units.h"
#include "mount/optical_axis.h"

namespace plumb::indi {
namespace {

using plumb::units::kPi;

// Moves `from` towards `to` by at most `step` (both wrapped angles, the short way round).
double approach(double from, double to, double step, bool wraps) {
  const double d = wraps ? wrap_pi(to - from) : to - from;
  if (std::abs(d) <= step) return to;
  const double next = from + std::copysign(step, d);
  return wraps ? wrap_pi(next) : next;
}

sim::TelescopeConfig telescope_config(const SimulatedSource::Options& o) {
  sim::TelescopeConfig c = sim::paper_telescope();
  if (o.model) {
    c.truth = *o.model;
  } else {
    c.truth.latitude_rad = o.latitude_rad;
  }
  c.tube_noise_g = o.noise_g;
  c.hour_noise_g = o.noise_g;
  c.truth.noise_g = o.noise_g;
  return c;
}

// The model the bins are solved with: the true one, whose only noise is the sensors' white noise,
// reported with each reading (as one sample of spread noise_g), so that next to nothing is left
// for the model's own residual, which does not average down: a floor of 1e-3 of the white noise
// (0.04″ at 2e-4 g), since mount::Solver wants one > 0.
mount::MountModel solver_model(const mount::MountModel& truth) {
  mount::MountModel m = truth;
  m.noise_g = 1e-3 * truth.noise_g;
  return m;
}

}  // namespace

SimulatedSource::SimulatedSource(const Options& options)
    : options_(options),
      telescope_(telescope_config(options), options.seed),
      setup_{.model = solver_model(telescope_.config().truth),
             .tube_node = options.tube_node,
             .hour_node = telescope_.config().truth.has_hour_sensor ? options.hour_node : 0,
             .tube_cal = sensor::Calibration(),
             .hour_cal = sensor::Calibration()},
      position_(options.start),
      target_(options.start) {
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

Result<MechanicalAngles> SimulatedSource::set_target(const HaDec& sky, bool flipped,
                                                     double now_unix_s) {
  advance(now_unix_s);
  Result<MechanicalAngles> m = mount::mechanical_for(true_model(), sky, flipped);
  if (m.ok()) target_ = m.value();
  return m;
}

Result<MechanicalAngles> SimulatedSource::place(const HaDec& sky, bool flipped, double now_unix_s) {
  advance(now_unix_s);
  Result<MechanicalAngles> m = mount::mechanical_for(true_model(), sky, flipped);
  if (m.ok()) position_ = target_ = m.value();
  return m;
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

HaDec SimulatedSource::true_pointing(double now_unix_s) {
  return mount::pointing_of(true_model(), truth(now_unix_s));
}

bool SimulatedSource::moving(double now_unix_s) {
  advance(now_unix_s);
  return position_.ha_rad != target_.ha_rad || position_.dec_rad != target_.dec_rad;
}

Result<SourceBins> SimulatedSource::read(double now_unix_s) {
  advance(now_unix_s);
  int seq = -1;
  if (options_.bin_period_s > 0) {
    const auto number = static_cast<int64_t>(std::floor(now_unix_s / options_.bin_period_s));
    if (bin_ && number == bin_number_) return *bin_;
    bin_number_ = number;
    seq = static_cast<int>(number % 65536);
  }
  const sim::TelescopeReading r = telescope_.read(position_.ha_rad, position_.dec_rad);
  auto bin = [&](int node, const Eigen::RowVector3d& g) {
    live::Bin b;
    b.node = node;
    b.raw_g = g;  // calibrated already: identity calibration
    b.temp_lo_c = options_.ambient_c;
    b.temp_hi_c = options_.ambient_c;
    // Each reading is one sample of the white noise: its σ is the bin's, and independent of
    // every other reading's (the averager relies on both).
    b.spread_g = Eigen::RowVector3d::Constant(options_.noise_g);
    b.samples = 1;
    b.t_s = now_unix_s;  // made now, exactly: both sensors' bins pair
    b.received_s = now_unix_s;
    b.period_s = options_.bin_period_s;
    b.seq = seq;
    return b;
  };
  SourceBins out{.tube = bin(options_.tube_node, r.tube_g), .hour = std::nullopt};
  if (setup_.hour_node != 0) out.hour.emplace(bin(options_.hour_node, r.hour_g));
  if (options_.bin_period_s > 0) bin_.emplace(out);
  return out;
}

std::string SimulatedSource::describe() const {
  return "simulated telescope (in-process, no bus), seed " + std::to_string(options_.seed);
}

}  // namespace plumb::indi
