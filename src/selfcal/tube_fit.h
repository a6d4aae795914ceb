// The tube sensor's calibration from a mount campaign: spherical and planar constraints on the
// part of the sphere the mount shows it (Mészáros 2014, Eqs. 7, 13–16; docs/calibration.md,
// "Self-calibration on the mount").
//
// Why not sensor::fit_calibration: that fit refuses readings that leave any of the six axis
// directions without a reading within 60° ("coverage too poor"), and on an equatorial mount
// the tube sensor's readings fill only the band |a·d_s| ≤ cos φ, cut further by the lowest
// altitude (on the simulated scope at 47.5°, its z channel stays within −1…−0.13 g). This fit
// has the same model (sensor::Calibration: prescale, symmetric affine step, per-axis tables
// before the affine step) and the same constraints, and knows that the sphere is only partly
// covered:
//   - the start is the closed-form ellipsoid (sensor::fit_ellipsoid) split as the sensor fit
//     splits it (one common pre-scale; the symmetric I + A);
//   - Gauss–Newton (Levenberg–Marquardt damped) on |a|² − 1 per reading and n·a − C per sweep
//     reading, |n| = 1, weighted by each reading's declared standard error and a model error
//     σ_m estimated so that χ²/dof = 1 (0 when the declared noise explains the residuals), so
//     that the answer does not change when every declared σ is scaled;
//   - the tables' constant and linear parts fixed by gauge rows (they are the affine step's),
//     and a second-difference prior of σ = smoothness·σ̄·N^(−3/2) (σ̄ the readings' typical
//     total noise: scale-free) that carries them across the parts no reading reaches;
//   - N_inter and the smoothness chosen by the held-out RMS residual (4 folds, by pose);
//   - the covariance of the calibration's parameters, marginal over the planes, from the
//     normal matrix scaled by the reduced χ² when it is above 1.
// No thermal term (the campaign's temperature span is what it is; see SelfCalOptions) and no
// outlier or moving-bin cuts (the campaign's bins are static by construction): both are in
// sensor::fit_calibration and would be wanted here.
#pragma once

#include <string>
#include <vector>

#include "core/status.h"
#include "sensor/calibration.h"
#include "sensor/fit.h"

namespace plumb::selfcal {

struct TubeFitOptions {
  // Candidate grids (N_inter; 0 = affine only) and smoothness values; one of each is chosen by
  // held-out validation unless a single candidate is given.
  std::vector<int> n_inter = {0, 16, 32, 64};
  std::vector<double> smoothness = {300, 3000, 30000};
  int folds = 4;
  int max_iterations = 30;
};

struct TubeFitReport {
  sensor::Calibration calibration;  // sigma, covariance, model_sigma_g and stats filled in
  struct Plane {
    int run;
    Eigen::RowVector3d n;
    double c;
  };
  std::vector<Plane> planes;
  std::vector<std::string> messages;
};

// A known direction of one reading (index into sphere, then circles), unit vector in the
// calibration's frame: a plate-solved pose through the pointing model (selfcal.h, step 2).
// It adds a row a − direction per axis, with the reading's noise.
struct DirectionTarget {
  size_t reading = 0;
  Eigen::RowVector3d direction = Eigen::RowVector3d::UnitZ();
};

// `sphere`: static readings (spherical constraints only), with `sphere_pose` the pose each
// belongs to (bins of one pose share a validation fold); `circles`: readings with their
// sweep's run id (spherical and planar constraints; a sweep's stops are spread over the
// folds). kInsufficientData when the ellipsoid start fails or too few readings; kNotConverged
// when no candidate converges.
Result<TubeFitReport> fit_tube(const std::vector<sensor::Reading>& sphere,
                               const std::vector<int>& sphere_pose,
                               const std::vector<sensor::Reading>& circles,
                               const TubeFitOptions& options,
                               const std::vector<DirectionTarget>& targets = {});

}  // namespace plumb::selfcal
