// The joint self-calibration fit of one mount campaign (issue 14; docs/calibration.md,
// "Self-calibration on the mount"): the tube sensor's calibration, the hour-axis sensor's model
// of τ and the pointing model, from the poses of `plumb campaign mount` alone (no rigs).
//
//   Result<MountCampaign> c = join_campaign(tube_file, hour_file);      // selfcal/campaign.h
//   Result<SelfCalibration> s = fit_self_calibration(c.value(), SelfCalOptions{});
//   SelfCalSolver solver(s->tube, s->pointing.model, s->hour, s->systematic_g);
//   SelfCalSolution x = solver.solve(tube_raw, tube_temp_c, tube_sem, hour_raw, hour_sem);
//
// Method, in order (each step uses the previous one's result):
//   1. Tube sensor (selfcal/tube_fit.h): every dwell and transit bin is a spherical
//      constraint (Eq. 7); each τ sweep and each δ sweep is a circle run, a plane with a free
//      offset (Eqs. 13–16), its stops also spherical constraints.
//   2. Pointing (mount::fit_pointing, tube sensor only): the plate-solved poses (each dwell
//      pose's solve stands for all its bins, which share the pose) against the calibrated tube
//      readings: the terms, the tube attitude A, the gauge freedoms reported as `plumb pointing
//      fit` reports them. Then `joint_rounds` times: each plate-solved reading's direction
//      through the model is a constraint on the tube calibration (three rows a − â, at the
//      reading's noise), which is refitted with them (its grid and smoothness kept), and the
//      model refitted on it. Then the covered region (Calibration::set_covered): the interval of
//      each table input that the bins span (the tables are held at its edges), and the bands
//      of the reading along the declination axis and along the optical axis, each widened by
//      three times a bin's white noise; readings outside are flagged, not extrapolated.
//   3. Hour-axis sensor (selfcal/hour_model.h): its reading's angle around its circle against
//      τ: τ of every bin solved from the tube sensor with step 2's model (the branch picked by
//      the commanded τ), the plate-solved τ where there is one.
//   4. The predicted error: per pose, the solution's σ from the reading's own noise, the
//      calibration's own error at the reading (its covariance and model error), the
//      systematic part (the first pointing fit's residual, before its references enter the
//      calibration, beyond what their white noise and calibration error explain) and the pointing
//      parameters' uncertainty (at their mean leverage p/n), with the hour model's σ(τ).
// Angles in radians; raw readings in the sensors' own units (any: the fit is scale-free).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "core/status.h"
#include "mount/fit.h"
#include "mount/model.h"
#include "mount/solve.h"
#include "selfcal/campaign.h"
#include "selfcal/hour_model.h"
#include "selfcal/tube_fit.h"
#include "sensor/calibration.h"
#include "sensor/fit.h"

namespace plumb::selfcal {

struct SelfCalOptions {
  TubeFitOptions tube;  // the tube sensor's fit (N_inter, smoothness by validation)
  // The pointing fit; its latitude is the campaign's. Default: the paper's nine letters.
  mount::FitOptions pointing;
  HourFitOptions hour;
  // Rounds of the tube calibration refitted with the plate-solved directions through the
  // pointing model, and the model refitted on it (0: the sequential fit alone).
  int joint_rounds = 2;
};

struct SelfCalibration {
  sensor::Calibration tube;  // with its covered region
  TubeFitReport tube_report;
  mount::FitResult pointing;  // pointing.model: has_hour_sensor = false (the hour model is apart)
  HourModel hour;
  // Per-axis systematic error of a calibrated tube reading beyond its white noise and the
  // calibration's own error, g: the pointing fit's noise less the references' mean of those
  // two, and the parameters' uncertainty at the mean leverage p/n, in quadrature.
  double systematic_g = 0;
  int references = 0;  // plate-solved observations in the pointing fit
  int hour_samples = 0;
  double predicted_sky_rms_rad = 0;   // RMS over the campaign's poses of the solution's σ
  std::vector<std::string> messages;  // what was used, left out, and why; one sentence each
};

// kInvalidInput / kInsufficientData with the reason (no plate solve, no sweeps, a fit that
// failed: its message).
Result<SelfCalibration> fit_self_calibration(const MountCampaign& campaign,
                                             const SelfCalOptions& options);

struct SelfCalSolution {
  mount::Solution solution;   // (τ, δ) from both sensors, with σ and the verdict
  bool covered = true;        // the tube reading lies inside the calibration's covered region
  HourEstimate hour;          // the hour sensor's τ
  mount::Solution tube_only;  // the tube sensor's own solution (branch picked by the hour τ)
};

// The solve path on new readings: the tube reading calibrated and inverted (mount::Solver) with
// the hour model's τ as the hint that picks the branch, then the two fused: the tube solution's
// (τ, δ) covariance and the hour τ with its σ(τ) combined by weighted least squares (the
// tube's solution is the maximum-likelihood one and near-Gaussian at its σ).
class SelfCalSolver {
 public:
  SelfCalSolver(sensor::Calibration tube, const mount::MountModel& model, HourModel hour,
                double systematic_g);
  // tube_sem, hour_sem: the bins' standard error of the mean per axis, raw units (spread/√n).
  SelfCalSolution solve(const Eigen::RowVector3d& tube_raw, double tube_temp_c, double tube_sem,
                        const Eigen::RowVector3d& hour_raw, double hour_sem) const;
  const sensor::Calibration& tube() const { return tube_; }
  const mount::Solver& solver() const { return solver_; }

 private:
  sensor::Calibration tube_;
  mount::Solver solver_;
  HourModel hour_;
  double systematic_g_;
};

// The on-sky angle between two mechanical poses, radians: √((Δτ·cos δ)² + Δδ²) (Solution's σ
// has the same form).
double sky_error_rad(double tau_a, double delta_a, double tau_b, double delta_b);

}  // namespace plumb::selfcal
