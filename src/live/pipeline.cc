#include "live/pipeline.h"

#include <cmath>
#include <utility>

namespace plumb::live {
namespace {

// Hour bins kept for pairing: far more than a tube bin can wait for (hour_wait_periods), and
// than a backlog read in one download.
constexpr size_t kHourBinsKept = 32;

mount::BinSpread spread(const Reading& r) { return {r.bin.spread_g, r.bin.samples}; }

bool usable(const Bin& b) { return b.raw_g.allFinite() && b.raw_g.squaredNorm() > 0; }

}  // namespace

Pipeline::Pipeline(Setup setup, const Options& options)
    : setup_(std::move(setup)),
      options_(options),
      solver_(setup_.model),
      horizon_(options.horizon.limit_rad, options.horizon.hysteresis_rad,
               options.horizon.margin_rad) {
  PLUMB_CHECK(setup_.tube_node > 0 && setup_.hour_node >= 0 &&
              setup_.hour_node != setup_.tube_node);
  PLUMB_CHECK(options.hour_wait_periods >= 0);
  set_average_window(options.average_window_s);
}

void Pipeline::set_horizon(const HorizonOptions& h) {
  PLUMB_CHECK(h.hysteresis_rad >= 0 && h.margin_rad >= 0);
  options_.horizon = h;
  horizon_ = mount::HorizonLimit(h.limit_rad, h.hysteresis_rad, h.margin_rad);
}

void Pipeline::set_average_window(double window_s) {
  PLUMB_CHECK(window_s >= 0 && window_s <= kMaxAverageWindowS);
  options_.average_window_s = window_s;
  averager_.reset();
  if (window_s > 0) averager_.emplace(mount::AverageOptions{.window_s = window_s});
  averaged_hour_seq_.reset();
}

void Pipeline::reset() {
  waiting_.clear();
  hours_.clear();
  last_tube_seq_.reset();
  latest_.reset();
  set_average_window(options_.average_window_s);
}

bool Pipeline::takes(const Bin& b) const {
  if (!usable(b)) return false;
  if (b.node == setup_.tube_node) return b.seq < 0 || b.seq != last_tube_seq_;
  if (setup_.hour_node == 0 || b.node != setup_.hour_node) return false;
  if (b.seq < 0) return true;
  for (const Reading& h : hours_) {
    if (h.bin.seq == b.seq) return false;
  }
  return true;
}

std::vector<Output> Pipeline::add(const Bin& b) {
  if (!takes(b)) return {};
  if (b.node == setup_.tube_node) {
    last_tube_seq_ = b.seq;
    waiting_.push_back(calibrate(b, setup_.tube_cal));
  } else {
    hours_.push_back(calibrate(b, setup_.hour_cal ? *setup_.hour_cal : sensor::Calibration()));
    if (hours_.size() > kHourBinsKept) hours_.pop_front();
  }
  return decide(b.received_s, false);
}

std::vector<Output> Pipeline::flush() { return decide(0, true); }

std::vector<Output> Pipeline::decide(double now_s, bool all) {
  std::vector<Output> out;
  while (!waiting_.empty()) {
    const Reading& t = waiting_.front();
    bool decided = all || setup_.hour_node == 0;
    if (!decided && !hours_.empty()) {
      const Bin& newest = hours_.back().bin;
      decided = newest.t_s >= t.bin.t_s - 0.5 * newest.period_s;
    }
    if (!decided) decided = now_s - t.bin.received_s >= options_.hour_wait_periods * t.bin.period_s;
    if (!decided) break;  // later tube bins wait behind it: outputs stay in order
    out.push_back(solve(t));
    waiting_.pop_front();
  }
  return out;
}

const Reading* Pipeline::partner(const Reading& tube) const {
  const Reading* best = nullptr;
  double best_dt = 0;
  for (const Reading& h : hours_) {
    const double dt = std::abs(h.bin.t_s - tube.bin.t_s);
    const double tolerance = 0.5 * tube.bin.period_s + tube.bin.t_err_s + h.bin.t_err_s;
    if (dt <= tolerance && (best == nullptr || dt < best_dt)) {
      best = &h;
      best_dt = dt;
    }
  }
  return best;
}

Output Pipeline::solve(const Reading& tube) {
  Output o;
  o.tube = tube;
  if (const Reading* h = partner(tube)) o.hour = *h;
  o.hour_used = o.hour.has_value() && solver_.model().has_hour_sensor;
  const Reading* hour = o.hour_used ? &*o.hour : nullptr;

  // The reading's noise: its bins' own and the model's in quadrature; the model's alone (0
  // asks the solver for it) when a bin's size is unknown.
  const bool sizes_known = tube.bin.samples > 0 && (hour == nullptr || hour->bin.samples > 0);
  if (sizes_known) {
    o.noise_g = hour == nullptr
                    ? mount::reading_noise_g(solver_.model(), {spread(tube)})
                    : mount::reading_noise_g(solver_.model(), {spread(tube), spread(*hour)});
  }
  o.solution =
      solver_.solve(tube.calibrated_g, hour ? &hour->calibrated_g : nullptr, nullptr, o.noise_g);

  // The switch takes every bin as it comes: no averaging delays a stop.
  o.alt_rad = solver_.altitude_from_tube(tube.calibrated_g);
  o.below = horizon_.update(o.alt_rad, o.solution.sigma_rad);
  o.trip_alt_rad = horizon_.trip_altitude_rad(o.solution.sigma_rad);

  if (averager_) {
    mount::LiveReading r;
    r.t_s = tube.bin.t_s;
    r.tube_g = tube.calibrated_g;
    if (hour != nullptr) {
      r.hour_g = &hour->calibrated_g;
      // Each sensor's channels are weighed by its own bin noise (0: unknown).
      r.white_g = sizes_known ? tube.white_g : 0;
      r.hour_white_g = sizes_known ? hour->white_g : 0;
      // An hour bin goes into the average once, however many tube bins pair with it.
      r.hour_new = hour->bin.seq < 0 || hour->bin.seq != averaged_hour_seq_;
      averaged_hour_seq_ = hour->bin.seq;
    } else {
      r.white_g = tube.white_g;
    }
    Average a;
    a.mean = averager_->add(r);
    a.solution = solver_.solve(a.mean.tube_g, a.mean.has_hour ? &a.mean.hour_g : nullptr, nullptr,
                               std::hypot(a.mean.white_g, solver_.model().noise_g));
    o.average = std::move(a);
  }
  latest_ = o;
  return o;
}

}  // namespace plumb::live
