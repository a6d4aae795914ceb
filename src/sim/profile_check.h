// Measured statistics of a simulated unit, to check a profile against the paper's figures
// (Sec. 3.1, 3.1.2, 3.3.1). Not a calibration (that is src/sensor): a plain reference affine
// fit of Eq. 3, by Gauss–Newton on r = |r'| − 1, used as an independent measuring stick.
//
//   sim::ProfileStats s = sim::measure_profile(sim::paper_profile(7), 5000, 20.0);
//   // s.raw_rms ≈ 0.021, s.affine_rms ≈ 0.0021, s.thermal_rms_per_k ≈ 13e-5
#pragma once

#include <Eigen/Core>
#include <vector>

#include "sim/sensor.h"

namespace plumb::sim {

// The affine correction of Eq. 3: r' = r + r·A + Δ with A symmetric (row vectors).
struct AffineCorrection {
  Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
  Eigen::RowVector3d delta = Eigen::RowVector3d::Zero();
  Eigen::RowVector3d apply(const Eigen::RowVector3d& r) const { return r + r * a + delta; }
};

// Least squares of Σ(|r'_ℓ| − 1)² over the 9 parameters of Eq. 3, iterated to convergence
// (at most 50 Gauss–Newton steps; the affine model is almost linear here, 3–4 suffice).
AffineCorrection fit_affine(const std::vector<Eigen::RowVector3d>& readings);

// RMS of |r| − 1 over the readings.
double rms_norm_error(const std::vector<Eigen::RowVector3d>& readings);

// The best least-squares piecewise-linear table with m intervals over [−1, 1] (hat basis, as
// Eqs. 8–12) for one channel's non-linearity; returns E[x²·error²] for x uniform (the error's
// contribution to the variance of |r| − 1 on a uniform sphere).
double table_error_variance(const Nonlinearity& nl, int m);

struct ProfileStats {
  double raw_rms;            // RMS of |r| − 1 of noise-free readings, uniform sphere
  double affine_rms;         // the same after the best affine fit (Eq. 3)
  double thermal_rms_per_k;  // RMS of |r(T+1 K)| − |r(T)| after the fit at T (Sec. 3.3.1)
};

// Noise-free readings (SensorSimulator::expected_g) of n_points uniform directions at
// standard gravity, at temp_c.
ProfileStats measure_profile(const SensorParams& unit, int n_points, double temp_c);

}  // namespace plumb::sim
