// From the two sensors' latest bins to a live pointing solution: calibration, then the mount
// model's inversion. Shared by every PositionSource, so the simulator mode and the bridge mode
// answer through exactly the same code.
//
//   LiveSolver solver(model, tube_cal, hour_cal);       // hour_cal: nullopt without a sensor
//   LiveSample s = solver.solve(tube_bin, &hour_bin);   // hour: nullptr without a sensor
//   // s.mech, s.alt_rad, s.sigma_rad, s.flag; s.sensors with raw and calibrated readings
//
// Each SensorSample passed in carries the raw bin mean (raw_g, at the node's nominal scale)
// and its thermometers; solve() fills in calibrated_g (sensor::Calibration::apply at the mean
// of the two thermometers, Eq. 17) and norm_error = |calibrated| − 1, then solves with
// mount::Solver (Sec. 4.4). The altitude is the horizon switch's, from the tube sensor alone
// (Eq. 50 generalised), so it is valid off the stripe too.
//
// Averaging (DriverCore): reading() gives a solved sample's calibrated readings as
// mount::ReadingAverager takes them, and solve_mean() solves the averager's mean reading with
// the noise of the mean (its white part and the model's, which does not average down, in
// quadrature), exactly as `plumb daq --average` does.
#pragma once

#include <optional>

#include "indi/source.h"
#include "mount/average.h"
#include "mount/model.h"
#include "mount/solve.h"
#include "sensor/calibration.h"

namespace plumb::indi {

class LiveSolver {
 public:
  LiveSolver(const mount::MountModel& model, sensor::Calibration tube_cal,
             std::optional<sensor::Calibration> hour_cal);

  // `hour` is used only when the model has an hour-axis sensor; otherwise it is reported but
  // not solved with. The time of the sample is the tube bin's.
  LiveSample solve(SensorSample tube, const SensorSample* hour) const;

  // The calibrated readings of a sample returned by solve(), for mount::ReadingAverager: the
  // tube's, the hour sensor's when it was solved with (copied into `hour_storage`, which must
  // outlive the reading), the bins' white noise (mount::bins_white_g; 0 when a bin's size is
  // unknown), and t_s = sample.time_unix_s.
  mount::LiveReading reading(const LiveSample& sample, Eigen::RowVector3d* hour_storage) const;
  // Solves the mean reading `mean`, with noise sqrt(mean.white_g² + model noise_g²): mech,
  // pointing, sigma, residual, flag and time_unix_s = mean.t_mid_s; sensors and alt_rad are
  // left empty (they stay per-bin).
  LiveSample solve_mean(const mount::ReadingAverage& mean) const;

  const mount::MountModel& model() const { return solver_.model(); }

 private:
  void calibrate(SensorSample& s, const sensor::Calibration& cal) const;
  // The LiveSample fields that come from a solution (mech, pointing, σ, residual, flag).
  void fill(const mount::Solution& s, LiveSample& out) const;

  mount::Solver solver_;
  sensor::Calibration tube_cal_;
  std::optional<sensor::Calibration> hour_cal_;
};

SolutionFlag to_solution_flag(mount::Flag flag);

}  // namespace plumb::indi
