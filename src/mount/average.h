// A moving average of live readings for a steadier pointing solution: the mean of the last
// `window_s` seconds of calibrated readings (tube and, if present, hour-axis sensor), started
// afresh whenever the mount is seen to move.
//
//   ReadingAverager avg({.window_s = 1.0});
//   for each tube bin:
//     ReadingAverage m = avg.add({t, tube_g, &hour_g, white_g});   // hour: nullptr if none
//     Solution s = solver.solve(m.tube_g, m.has_hour ? &m.hour_g : nullptr, nullptr,
//                               std::hypot(m.white_g, model.noise_g));
//     // s describes the mount at m.t_mid_s, the mean time of the m.count readings
//
// Why. A 0.1 s bin of the MMA8453Q carries ≈ 4.5e-4 g of white noise per axis (≈ 130″ on the
// sky); the mean of n bins carries 1/√n of it, while the calibration and model errors (the
// model's noise_g) do not average down. Solving the mean reading rather than averaging
// solutions keeps the solver's verdicts (stripe, χ²) meaningful.
//
// Motion. A reading that differs from the window's mean by more than the noise allows
// (χ² over its 3 or 6 channels above `restart_chi2`, a false alarm of 1e-4 at rest) starts a new
// window: after a slew the average restarts at once instead of mixing two positions (a step is
// seen when it exceeds ≈ 4.6 σ of one bin: 0.13° at 4.5e-4 g; a smaller one is averaged in for
// up to window_s, its weight growing as the old readings leave). Tracking
// at the sidereal rate (15″/s) is not "motion" at this noise: the mean then lags the newest
// reading by half the window (7.5″ at 1 s), which is why the average is stamped with the mean
// time of its readings, t_mid_s, and not with the newest one.
#pragma once

#include <Eigen/Core>

#include <cstddef>
#include <deque>

namespace plumb::mount {

struct AverageOptions {
  double window_s = 1.0;  // readings older than this (before the newest) leave the window
  // χ² of (new reading − window mean) that starts a new window: 1e-4 false alarm for 3
  // channels (tube alone) and for 6 (tube and hour sensor).
  double restart_chi2_3 = 21.11;
  double restart_chi2_6 = 27.86;
};

struct LiveReading {
  double t_s = 0;                                          // time of the reading, s (any origin)
  Eigen::RowVector3d tube_g = Eigen::RowVector3d::Zero();  // calibrated, units of local g
  const Eigen::RowVector3d* hour_g = nullptr;              // the hour-axis sensor's, or nullptr
  double white_g = 0;  // per-axis 1σ of the tube reading's own white noise, g (≥ 0)
  // The same for the hour-axis reading; < 0: as white_g. Each sensor's channels are weighed
  // by its own noise in the motion test.
  double hour_white_g = -1;
  // False when hour_g is the same bin as in an earlier reading (the tube sensor's bins came
  // faster than the hour sensor's, e.g. a backlog read in one download): it is then not
  // averaged again, so that its noise is not counted twice.
  bool hour_new = true;
};

struct ReadingAverage {
  Eigen::RowVector3d tube_g = Eigen::RowVector3d::Zero();  // mean of the window's readings
  Eigen::RowVector3d hour_g = Eigen::RowVector3d::Zero();
  bool has_hour = false;
  size_t count = 0;       // tube readings averaged
  size_t hour_count = 0;  // distinct hour-axis readings averaged
  double t_mid_s = 0;     // the tube readings' mean time
  // Per-axis 1σ of the mean's white noise, g: sqrt(Σ white²) / count for each sensor; white_g
  // is the mean square over the sensors (as mount::bins_white_g), for the solver.
  double white_g = 0;
  double tube_white_g = 0;
  double hour_white_g = 0;
  bool restarted = false;  // this reading started a new window (motion, or a change of sensors)
};

class ReadingAverager {
 public:
  explicit ReadingAverager(const AverageOptions& options = {});

  // Adds one reading and returns the average of the window that now ends with it.
  ReadingAverage add(const LiveReading& reading);
  void reset() {
    tube_.entries.clear();
    hour_.entries.clear();
  }
  size_t size() const { return tube_.entries.size(); }

 private:
  struct Entry {
    double t_s;
    Eigen::RowVector3d g;
    double white2;
  };
  // Each sensor's readings of the window: the tube's one per reading, the hour sensor's one
  // per distinct bin.
  struct Window {
    std::deque<Entry> entries;
    Eigen::RowVector3d mean() const;
    double white() const;  // sqrt(Σ white²) / n
    void trim(double t_now_s, double window_s);
  };
  ReadingAverage mean() const;

  AverageOptions options_;
  bool has_hour_ = false;
  Window tube_;
  Window hour_;
};

}  // namespace plumb::mount
