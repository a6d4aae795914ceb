// The pointing fit (Mészáros et al. 2014, Sec. 4.3): misalignment terms and sensor attitudes
// from reference positions.
//
//   std::vector<Observation> obs = ...;        // (τ_k, δ_k) from encoders or astrometry, a_k
//   FitOptions opt;  opt.latitude_rad = 0.836;
//   Result<FitResult> fit = fit_pointing(obs, opt);
//   fit->model;                                 // ready for Solver (mount/solve.h)
//
// Method (docs/pointing.md §3 has the details):
//   1. Closed-form start: with all terms zero, each sensor's attitude is the rotation that best
//      carries the ideal readings onto the measured ones (Wahba's problem, solved by the SVD of
//      Σ a_kᵀ b_k: Kabsch).
//   2. Gauge: the Jacobian of every candidate parameter (the terms allowed by `candidate`, both
//      attitudes) is built at the start. Parameters are taken one by one in a fixed priority
//      (attitudes, then b, a, d, f, c, e, h, g, i, tf); one whose column adds no new direction
//      (relative singular value below rank_tolerance) is unobservable, fixed at 0, and
//      reported with the combination of the others that it equals and why (e.g. c: a rotation
//      of the polar axis about the local vertical, which no accelerometer can see).
//   3. Least squares on the exact model (model.h) of the free parameters, by Ceres Solver
//      (Levenberg-Marquardt, derivatives by automatic differentiation), residuals of all
//      channels with equal weight; attitudes are updated multiplicatively, A = exp(θ)·A0.
//   4. Outliers (FitOptions::reject_outliers, on by default): a robust fit (`loss`, its scale
//      tied to the residuals' own robust noise estimate) finds them; an observation whose χ²
//      (of its studentized residual, the larger of its sensors') is above `outlier_chi2` is
//      left out and the fit is redone by plain least squares on the others, until the set left
//      out no longer changes. The parameters, their uncertainties, the noise and the BIC are
//      those of that final fit.
//   5. Uncertainties from s²(JᵀJ)⁻¹ with s² = RSS/(n − p) over the observations kept;
//      correlations; per-observation residuals of every observation against the final model
//      (those left out are flagged `outlier`); BIC.
#pragma once

#include <Eigen/Core>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "core/status.h"
#include "mount/model.h"

namespace plumb::mount {

struct Observation {
  double tau_rad = 0;    // reference mechanical hour angle, radians, west positive
  double delta_rad = 0;  // reference mechanical declination, radians, (−π, π]
  Eigen::RowVector3d tube_g = Eigen::RowVector3d::Zero();  // calibrated tube reading, g
  bool has_hour = false;
  Eigen::RowVector3d hour_g = Eigen::RowVector3d::Zero();  // calibrated hour-axis reading, g
};

struct FitOptions {
  double latitude_rad = 0;  // φ, north positive
  // Terms the fit may estimate (the gauge still fixes the unobservable ones). Default: the
  // paper's nine letters; extras (tf) only on request.
  std::array<bool, kTermCount> candidate = {true, true, true, true, true,
                                            true, true, true, true, false};
  // A known tube attitude, kept fixed (the paper's procedure, Eq. 34), instead of estimating
  // it. Then g, h, i are observable and fitted.
  std::optional<Eigen::Matrix3d> fixed_tube_attitude;
  // A nominal attitude against which the fitted product T·A is expressed in the paper's letters
  // (e′, g, i) when A is estimated: T_equiv = T·A·A_refᵀ.
  std::optional<Eigen::Matrix3d> reference_attitude;
  double rank_tolerance = 1e-6;  // relative singular value of an unobservable direction
  // Per observation and sensor, on the studentized residual r·V⁻¹·r/s² (V its covariance
  // over σ², in the fit or as a prediction when left out): χ²₃ at 1e-3 false alarm.
  double outlier_chi2 = 16.27;
  // Leave the observations flagged as outliers out and refit without them (step 4 above).
  // false: one least-squares fit of all observations; outliers are only flagged.
  bool reject_outliers = true;
  // The loss of the fit that looks for outliers (the final fit is least squares), applied to
  // each sensor's 3-channel residual r of an observation: ρ(|r|²) with the scale
  // c = loss_scale · σ_r, σ_r = 1.4826 · median|channel residual| · √(n/(n − p)) of a first
  // least-squares fit (a robust noise estimate: an outlier does not inflate it, and the answer
  // does not change when all readings' noise is scaled). kCauchy: ρ(s) = c² ln(1 + s/c²);
  // kHuber: ρ(s) = s up to s = c², then 2c√s − c²; kNone: least squares, the outliers are
  // then peeled off by refitting until none is left (σ-clipping). Cauchy by default: with a
  // few outliers all three leave out the same references, but when many are wrong least
  // squares hides them and Cauchy finds the most (docs/pointing.md §3 has the figures).
  enum class Loss { kNone, kHuber, kCauchy };
  Loss loss = Loss::kCauchy;
  // √χ²₃(0.95) = 2.80: 95 % of good 3-channel residuals lie inside the loss's quadratic core.
  double loss_scale = 2.8;
  int max_iterations = 200;  // per least-squares solve
};

struct ParameterEstimate {
  std::string name;    // "a".."i", "tf", "A.x".."A.z", "A1.x".."A1.z"
  std::string tpoint;  // TPOINT name where one corresponds
  double value = 0;    // radians
  double sigma = 0;    // 1σ, radians
};

struct ObservationResidual {
  Eigen::RowVector3d tube_g = Eigen::RowVector3d::Zero();  // measured − model, g
  Eigen::RowVector3d hour_g = Eigen::RowVector3d::Zero();
  double tube_arcsec = 0;  // |tube residual| as an angle
  double hour_arcsec = 0;
  // χ² of the observation (the larger of its sensors' |r|²/s²) against the final noise s;
  // above FitOptions::outlier_chi2 for an outlier.
  double chi2 = 0;
  bool outlier = false;  // flagged; with reject_outliers, also left out of the final fit
};

struct Unobservable {
  std::string parameter;  // the parameter the gauge fixed
  std::string equals;     // e.g. "-1.11·a" : the combination of free ones it cannot be told from
  std::string why;        // in words
};

struct FitResult {
  MountModel model;
  std::vector<ParameterEstimate> free;  // the fitted parameters, in fit order
  Eigen::MatrixXd correlation;          // of `free`
  std::vector<Unobservable> unobservable;
  int null_space_dimension = 0;                // from the SVD of the full candidate Jacobian
  std::vector<ObservationResidual> residuals;  // one per observation, in input order
  // Indices (0-based, ascending) of the observations left out of the final fit as outliers.
  std::vector<int> excluded;
  // n, RSS and p below are those of the final fit: the observations kept.
  int channels = 0;
  double rms_g = 0;    // sqrt(RSS / n)
  double noise_g = 0;  // sqrt(RSS / (n − p))
  double bic = 0;      // n ln(RSS/n) + p ln n
  int iterations = 0;  // Ceres iterations, summed over every solve of the fit
  // The paper's letters for T·A against FitOptions::reference_attitude (when given and A was
  // estimated): T_equiv = exp(g, h, i); e′ = e + h. Radians, with 1σ.
  bool has_reference_view = false;
  double e_prime = 0, g = 0, i = 0;
  double e_prime_sigma = 0, g_sigma = 0, i_sigma = 0;
};

// kInsufficientData: fewer than 3 observations, or references that do not span two directions
// (also once the outliers are left out). kInvalidInput: a non-finite or zero reading.
// kNotConverged: the iteration limit, or the solver failed.
Result<FitResult> fit_pointing(const std::vector<Observation>& observations,
                               const FitOptions& options);

}  // namespace plumb::mount
