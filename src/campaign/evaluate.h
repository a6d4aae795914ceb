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
  // With the held-out bins' standard errors: the part of the figures above that is the
  // held-out readings' own white noise (RMS angle √2·σ), and what remains of the angle and
  // of |a| − 1 after removing it in quadrature — the calibration's own error. A held-out bin
  // of 400 samples (σ ≈ 2e-4 g) alone scatters by ≈ 57″.
  double noise_angle_rms_rad = 0;
  double angle_rms_net_rad = 0;
  double norm_rms_net_g = 0;
};

// raw: bin means (g, nominal scale); temp_c: their temperatures; truth: the true specific
// force in the sensor frame (standard g; |truth| = local gravity); sem_g: per point the
// per-axis standard error of the bin mean (sx,sy,sz RMS / √n), g, or empty.
CalibrationScore score_calibration(const sensor::Calibration& cal,
                                   const std::vector<Eigen::RowVector3d>& raw,
                                   const std::vector<double>& temp_c,
                                   const std::vector<Eigen::RowVector3d>& truth,
                                   const std::vector<double>& sem_g = {});

struct PointingScore {
  size_t readings = 0;       // solutions made (windows, with window > 1)
  size_t flagged = 0;        // solutions not flagged ok (excluded from the errors)
  size_t window = 1;         // bins averaged per solution
  double error_rms_rad = 0;  // on the sky: sqrt((Δτ cos δ)² + Δδ²)
  double error_max_rad = 0;
  double predicted_rms_rad = 0;  // RMS of the solver's own 1σ
  // The error split by how fast it changes (no truth of the parts needed): `noise` is what
  // differs from one solution to the next, RMS over consecutive pairs of |e_k − e_{k−1}|/√2
  // (pairs across a jump of the true position by > 1° left out); `systematic` the rest,
  // sqrt(error² − noise²): calibration and pointing-model error, which change slowly along a
  // track.
  double noise_rms_rad = 0;
  double systematic_rms_rad = 0;
  std::vector<double> dha_rad, ddec_rad;  // per solution (Δτ·cos δ, Δδ), ok ones only
};

// tube, hour: calibrated readings (units of local g); true_*: the truth, radians.
// window > 1: the readings are averaged over `window` consecutive bins (never across a jump
// of the true position by more than 1°, e.g. a slew between two tracks) and solved once per
// window. The solver's per-axis noise is sqrt(noise_g² / window + floor_g²), g: noise_g the
// white noise of one bin (0: the model's noise_g, the pointing fit's residual), floor_g the
// part that averaging does not remove (calibration and model error; e.g. the fit's residual),
// so that the χ² test does not flag every long window.
PointingScore score_pointing(const mount::MountModel& model,
                             const std::vector<Eigen::RowVector3d>& tube,
                             const std::vector<Eigen::RowVector3d>& hour,
                             const std::vector<double>& true_ha_rad,
                             const std::vector<double>& true_dec_rad, size_t window = 1,
                             double noise_g = 0, double floor_g = 0);

struct HorizonScore {
  size_t readings = 0;
  size_t true_below = 0;  // readings truly below the limit
  size_t tripped = 0;     // readings where the switch said "below"
  size_t agree = 0;
  size_t missed = 0;       // truly below by more than `band`, switch said fine
  size_t false_alarm = 0;  // truly above by more than `band` + trip margin + hysteresis, tripped
  size_t in_band = 0;      // disagreements within the band around the limit (allowed)
  double alt_error_rms_rad = 0;  // altitude from the tube sensor vs true altitude
  std::vector<bool> decisions;
};

// HorizonLimit (mount/horizon.h) fed with Solver::altitude_from_tube of every tube reading in
// order; a disagreement with the truth counts as missed / false alarm only outside `band_rad`
// of the limit (the bin's motion smear plus 3σ of error); a false alarm (truly above, switch
// tripped) also only beyond the switch's own trip margin (margin_rad + its 3σ) and the
// hysteresis, since the switch clears only above trip altitude + hysteresis.
HorizonScore score_horizon(const mount::MountModel& model,
                           const std::vector<Eigen::RowVector3d>& tube,
                           const std::vector<double>& true_alt_rad, double limit_rad,
                           double hysteresis_rad, double margin_rad, double band_rad);

}  // namespace plumb::campaign
