// Inversion of the mount model: from calibrated readings to hour angle and declination
// (Mészáros et al. 2014, Sec. 4.4), with its uncertainty and a verdict.
//
//   Solver solver(model);                       // precomputes; cheap to copy; thread-safe
//   Solution s = solver.solve(tube_g);          // tube sensor alone: ± of Eq. 46 unresolved
//   Solution s = solver.solve(tube_g, &hour_g); // both sensors: joint weighted least squares
//   if (s.flag != Flag::kOk) ...                // never use a flagged answer silently
//
// Method. The rigid model a = v·G·H·Pt(τ)·X·Pd(δ)·T·A inverts in closed form, which is
// Eqs. 45-49 generalised to the exact H, X, T: with z = a·Aᵀ·Tᵀ/|a| (Eq. 35: a·Aᵀ = −g·G·P) and
// u' = v·G·H, z = u'·Pt(τ)·X·Pd(δ) (Eq. 45 when H = X = T = I) gives
//   z_y = α cos τ + β sin τ + γ       (α, β, γ from u' and X; Eq. 46 when H = X = I)
//   δ   = atan2(w_z z_x − w_x z_z, w_x z_x + w_z z_z),  w = u'·Pt(τ)·X   (Eqs. 47-49).
// For the ideal mount the two arguments of the atan2 are d_y of Eq. 49 and d_x of Eq. 48, and
// the atan2 is Eq. 47.
// Because every factor is a rotation, the unit vector z/|z| is also the maximum-likelihood
// estimate under isotropic white noise, so this start is already exact for the tube alone; the
// tube-flexure term (pose dependent) is removed first by a fixed-point iteration. With the
// hour-axis sensor, τ_h = atan2(c_y, c_x) − atan2(u'_y, u'_x), c = a1·A1ᵀ, picks the branch,
// and Gauss-Newton iterations on all six channels refine (τ, δ) to convergence.
//
// Verdicts (Flag): off-stripe when no (τ, δ) gives the tube reading (|z_y − γ| > R + 5σ, the
// stripe of Sec. 4.4); inconsistent when χ² of the residual exceeds the 1e-6 false-alarm level
// (a loose or tampered sensor, a calibration gone bad, or an acceleration); ambiguous when only
// the tube sensor is given, with no hint or a hint that does not tell the two branches apart
// (both within hint_tolerance_rad), and the branches differ by more than 3σ; near-pole
// when the optical axis is within near_pole_rad of the celestial pole, where hour angle has no
// meaning. The numbers are filled in for every flag so that a caller can show them, marked.
#pragma once

#include <Eigen/Core>

#include <initializer_list>

#include "core/units.h"
#include "mount/model.h"

namespace plumb::mount {

enum class Flag { kOk, kAmbiguous, kOffStripe, kInconsistent, kNearPole };
// "ok", "ambiguous", "off-stripe", "inconsistent", "near-pole" (the CSV `flag` column).
const char* flag_name(Flag flag);

struct SolveOptions {
  double noise_g = 0;               // per-axis 1σ of one reading, g; 0 takes the model's noise_g
  double chi2_limit_tube = 23.93;   // 1 degree of freedom, false alarm 1e-6
  double chi2_limit_joint = 33.38;  // 4 degrees of freedom, false alarm 1e-6
  double stripe_tolerance_sigma = 5;
  double near_pole_rad = 0.5 * units::kDeg;
  // How far a τ hint may be off: with a hint, the answer is ambiguous when the other branch
  // of Eq. 46 is also within this of the hint (and the branches have not merged).
  double hint_tolerance_rad = 10 * units::kDeg;
  int max_iterations = 8;
};

struct Solution {
  Flag flag = Flag::kOk;
  double ha_rad = 0;   // mechanical hour angle τ, radians, west positive, (−π, π]
  double dec_rad = 0;  // mechanical declination δ, radians, (−π, π]; |δ| > π/2: flipped side
  double alt_rad = 0;  // altitude of the optical axis, radians (Eq. 50 generalised)
  // 1σ pointing uncertainty on the sky, radians: sqrt(var τ · cos²δ + var δ).
  double sigma_rad = 0;
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();  // of (τ, δ), rad²
  double chi2 = 0;                                       // Σ r² / σ² over the channels used
  int dof = 0;                                           // channels − 2
  double residual_g = 0;                                 // RMS residual per channel, g
  bool has_alternative = false;  // the other branch of Eq. 46 (tube alone, no hint)
  double alt_ha_rad = 0;
  double alt_dec_rad = 0;
};

class Solver {
 public:
  explicit Solver(const MountModel& model, const SolveOptions& options = {});

  // tube_g: calibrated tube reading, g. hour_g: the hour-axis reading or nullptr (ignored when
  // the model has no hour sensor). ha_hint_rad: a rough τ (e.g. from the mount's own encoder)
  // that picks the branch when there is no hour sensor, or nullptr. noise_g: per-axis 1σ of
  // this reading, g (e.g. a bin's standard error of the mean and the model's residual in
  // quadrature, see reading_noise_g); 0 takes the solver's (SolveOptions / model noise_g).
  // It scales the covariance, σ, χ² and the off-stripe test. Allocation-free.
  Solution solve(const Eigen::RowVector3d& tube_g, const Eigen::RowVector3d* hour_g = nullptr,
                 const double* ha_hint_rad = nullptr, double noise_g = 0) const;

  // The altitude of the optical axis from the tube reading alone, radians, without solving
  // for (τ, δ): sin h = x component of the reading carried into the optical frame (Eq. 50
  // generalised). Works anywhere, also off the stripe: this is the horizon switch.
  double altitude_from_tube(const Eigen::RowVector3d& tube_g) const;

  const MountModel& model() const { return model_; }

 private:
  // z = the tube reading carried into the frame of u'·Pt·X·Pd (flexure and T·A removed): the
  // a·Aᵀ of Eq. 35, with T moved to the reading's side.
  Eigen::RowVector3d tube_to_axes(const Eigen::RowVector3d& tube_g) const;

  MountModel model_;
  SolveOptions options_;
  double sigma_ = 0;
  Eigen::RowVector3d u_;  // v·G·H
  Eigen::Matrix3d X_;
  Eigen::Matrix3d tube_inv_;  // Aᵀ (flexure present) or Aᵀ·Tᵀ
  Eigen::Matrix3d t_inv_;     // Tᵀ
  Eigen::Matrix3d hour_inv_;  // A1ᵀ
  Eigen::Vector3d t_col0_;    // T's first column: sin h = (u'·Pt·X·Pd) · t_col0_
  double alpha_ = 0, beta_ = 0, gamma_ = 0, radius_ = 0, theta_ = 0;
  double hour_phase_ = 0;  // atan2(u'_y, u'_x)
};

// The per-axis 1σ a live reading carries, g: its bins' own white noise (standard error of the
// mean, spread / sqrt(n), mean square over the axes and the sensors given) and the model's
// residual noise (model.noise_g: calibration and model systematics, fitted on long bins) in
// quadrature. spread_g: per-axis sample spreads of one sensor's bin, g; samples: its n (> 0).
struct BinSpread {
  Eigen::RowVector3d spread_g = Eigen::RowVector3d::Zero();
  int samples = 0;
};
double reading_noise_g(const MountModel& model, std::initializer_list<BinSpread> bins);
// Its white part alone: sqrt(mean over the sensors of |spread|² / (3 n)), g per axis.
double bins_white_g(std::initializer_list<BinSpread> bins);

// A Solver built for one call.
Solution solve(const MountModel& model, const Eigen::RowVector3d& tube_g,
               const Eigen::RowVector3d* hour_g = nullptr, const double* ha_hint_rad = nullptr,
               const SolveOptions& options = {});

}  // namespace plumb::mount
