// Cutting a raw time series into static intervals, for hand-held calibration without a rig.
//
// A recording of a sensor held still in a series of poses, with moves in between, becomes one
// Reading per pose: the mean of the pose's samples, their standard error and spread, and the
// mean temperature. Such readings feed fit_calibration (sensor/fit.h) as sphere points.
//
//   Stream s{t_s, raw, temp_c};
//   Result<std::vector<StaticInterval>> iv = find_static_intervals(s, {});
//
// Method: the standard deviation of the samples in a sliding window (window_s long, centred
// on each sample, summed over the three axes) is compared with the recording's noise floor
// (a low percentile of that statistic, i.e. what the quietest windows show). Samples whose
// whole window is quiet (≤ threshold × floor) form static runs; runs at least min_duration_s
// long are the intervals. Because the window is centred, an interval ends half a window
// before any motion.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "core/status.h"
#include "sensor/fit.h"

namespace plumb::sensor {

struct Stream {
  std::vector<double> t_s;              // strictly increasing, seconds
  std::vector<Eigen::RowVector3d> raw;  // any units
  std::vector<double> temp_c;           // empty, or one per sample (°C)
};

struct StaticOptions {
  double window_s = 1.0;
  double min_duration_s = 1.0;
  double threshold = 2.5;         // × noise floor
  double floor_percentile = 0.1;  // which quantile of the window statistic is the floor
};

struct StaticInterval {
  int first = 0;  // sample indices, inclusive
  int last = 0;
  double t_start_s = 0;
  double t_end_s = 0;
  Reading reading;  // mean, standard error (σ/√n), spread, temperature
};

// kInvalidInput (with the sample index) if times do not increase or a value is not finite;
// kInsufficientData if the recording is shorter than a few windows.
Result<std::vector<StaticInterval>> find_static_intervals(const Stream& stream,
                                                          const StaticOptions& options);

}  // namespace plumb::sensor
