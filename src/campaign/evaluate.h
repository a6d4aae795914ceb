// Figures against the simulator's truth, for the demo's report and the end-to-end test.
//
// Pure computation on arrays: the caller reads the files (calibrations, models, campaign CSVs)
// and passes readings and truths in.
//
//   CalibrationScore c = score_calibration(cal, raw, temp, truth);   // held-out points
//   PointingScore p = score_pointing(model, tube, hour, true_ha, true_dec);
//   HorizonScore h = score_horizon(model, tube, true_alt, limit, hysteresis, margin, band);
#pragma once

#include <Eigen/Core>
#include <vector>

#include "mount/model.h"
#include "sensor/calibration.h"

namespace plumb::campaign {

struct CalibrationScore {
  size_t points = 0;
  double raw_norm_rms_g = 0;  // RMS of |raw| − 1 (raw in g at the nominal scale)
  double norm_rms_g = 0;      // RMS of |a| − 1, a the calibrated reading, units of local g
  // Direction error of a/|a| against the true direction, after the best rotation between the
  // two frames (the sensor's own axes are defined by the calibration only up to a rotation,
  // which the pointing fit's attitude absorbs): RMS and max, radians.
  double angle_rms_rad = 0;
  double angle_max_rad = 0;
  double frame_rotation_rad = 0;  // angle of that best rotation
};

// raw: bin means (g, nominal scale); temp_c: their temperatures; truth: the true specific
// force in the sensor frame (standard g; |truth| = local gravity).
CalibrationScore score_calibration(const sensor::Calibration& cal,
                                   const std::vector<Eigen::RowVector3d>& raw,
                                   const std::vector<double>& temp_c,
                                   const std::vector<Eigen::RowVector3d>& truth);

struct PointingScore {
  size_t readings = 0;
  size_t flagged = 0;        // solutions not flagged ok (excluded from the errors)
  double error_rms_rad = 0;  // on the sky: sqrt((Δτ cos δ)² + Δδ²)
  double error_max_rad = 0;
  double predicted_rms_rad = 0;           // RMS of the solver's own 1σ
  std::vector<double> dha_rad, ddec_rad;  // per reading (Δτ·cos δ, Δδ), ok ones only
};

// tube, hour: calibrated readings (units of local g); true_*: the truth, radians.
PointingScore score_pointing(const mount::MountModel& model,
                             const std::vector<Eigen::RowVector3d>& tube,
                             const std::vector<Eigen::RowVector3d>& hour,
                             const std::vector<double>& true_ha_rad,
                             const std::vector<double>& true_dec_rad);

struct HorizonScore {
  size_t readings = 0;
  size_t true_below = 0;  // readings truly below the limit
  size_t tripped = 0;     // readings where the switch said "below"
  size_t agree = 0;
  size_t missed = 0;             // truly below by more than `band`, switch said fine
  size_t false_alarm = 0;        // truly above by more than `band` (+ hysteresis), switch tripped
  size_t in_band = 0;            // disagreements within the band around the limit (allowed)
  double alt_error_rms_rad = 0;  // altitude from the tube sensor vs true altitude
  std::vector<bool> decisions;
};

// HorizonLimit (mount/horizon.h) fed with Solver::altitude_from_tube of every tube reading in
// order; a disagreement with the truth counts as missed / false alarm only outside `band_rad`
// of the limit (the bin's motion smear plus the switch's 3σ) — on the side of hysteresis the
// band also includes the hysteresis.
HorizonScore score_horizon(const mount::MountModel& model,
                           const std::vector<Eigen::RowVector3d>& tube,
                           const std::vector<double>& true_alt_rad, double limit_rad,
                           double hysteresis_rad, double margin_rad, double band_rad);

}  // namespace plumb::campaign
