// The hour-axis sensor's model of τ: what one mount campaign determines about that sensor.
//
// The hour-axis sensor turns only with τ about the polar axis, so its readings lie on one
// circle of its sphere (a cone of half-angle 90° − φ; docs/calibration.md, "Self-calibration
// on the mount"). One circle cannot determine a 3-D calibration, but it determines the reading
// as a function of τ, which is all the pointing solution needs from that sensor. The model:
//   1. the plane of the raw readings (their mean c and principal directions e1, e2: an affine
//      image of a circle is an ellipse in a plane);
//   2. the ellipse in that plane (closed-form conic fit) and the map that makes it a unit
//      circle: q = ((r − c)·[e1 e2] − q0)·W, θ = atan2(q_y, q_x), the reading's angle around
//      the cone's axis;
//   3. τ = s·θ + τ0 + Σ_{k=1..K} (α_k cos kθ + β_k sin kθ) (s = ±1: the sense of the
//      sensor's mounting), by weighted linear least squares against reference values of τ,
//      K chosen by held-out validation (5-fold, by pose: the held-out residuals over their
//      declared noise);
//   4. σ(τ): the coefficients' covariance (scaled by the reduced χ² when it is above 1)
//      carried to each θ, with the model error the residuals show beyond the declared noise
//      (the larger of the fit's and the held-out residuals' when K is chosen by validation),
//      and the reading's own noise carried through θ(r).
//
//   std::vector<HourSample> samples = ...;         // raw bin, its sem, reference τ and σ
//   Result<HourModel> m = fit_hour_model(samples, HourFitOptions{});
//   HourEstimate e = m->estimate(raw, raw_sem);    // τ (radians, (−π, π]) and its 1σ
//
// Units: raw readings in any units (the fit is invariant to their scale); angles in radians.
#pragma once

#include <Eigen/Core>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"

namespace plumb::selfcal {

struct HourSample {
  Eigen::RowVector3d raw = Eigen::RowVector3d::Zero();  // bin mean, raw units
  double raw_sem = 0;        // standard error of the mean per axis (raw units; 0: unknown)
  double tau_rad = 0;        // reference mechanical τ, radians
  double tau_sigma_rad = 0;  // its 1σ, radians (> 0)
  int group = 0;             // pose id: samples of one pose fall into one validation fold
};

struct HourEstimate {
  double tau_rad = 0;          // (−π, π]
  double sigma_rad = 0;        // 1σ: the model's and the reading's
  double model_sigma_rad = 0;  // the model's part alone
  double theta_rad = 0;        // the reading's angle around the cone's axis
  double off_circle = 0;       // |normalised radius − 1|: how far the reading is from the circle
};

struct HourFitOptions {
  // The K tried (ascending). High orders are needed: the converter's fine structure
  // (wavelengths down to 0.06 g on the paper's part) goes round the circle many times.
  std::vector<int> orders = {0, 1, 2, 3, 4, 6, 8, 12, 16, 24, 32};
  int order = -1;  // −1: by held-out validation; else this K
  int folds = 5;
};

struct HourModel {
  static constexpr int kFormatVersion = 1;
  Eigen::RowVector3d center = Eigen::RowVector3d::Zero();                   // c, raw units
  Eigen::Matrix<double, 3, 2> plane = Eigen::Matrix<double, 3, 2>::Zero();  // e1, e2 columns
  Eigen::RowVector2d q0 = Eigen::RowVector2d::Zero();    // ellipse centre in the plane
  Eigen::Matrix2d whiten = Eigen::Matrix2d::Identity();  // W: ellipse → unit circle
  double sense = 1;                                      // s
  double tau0_rad = 0;                                   // τ0
  int order = 0;                                         // K
  Eigen::VectorXd harmonics;                             // α_1, β_1, ..., α_K, β_K, radians
  Eigen::MatrixXd covariance;  // of (τ0, α_1, β_1, ...), radians², 2K + 1 square
  double model_sigma_rad = 0;  // what the residuals show beyond the declared noise
  // Fit statistics (informational).
  int samples = 0;
  double rms_rad = 0;  // weighted RMS residual
  double reduced_chi2 = 0;
  double circle_rms = 0;  // RMS of the normalised radius − 1 over the samples
  struct Candidate {
    int order;
    double heldout_rms_rad;
    double heldout_chi2;
  };
  std::vector<Candidate> validation;
  std::string selection;  // one sentence: why this K

  // The angle of a raw reading around the cone's axis, and its normalised radius.
  double theta(const Eigen::RowVector3d& raw, double* radius = nullptr) const;
  // τ of a reading, with the model's σ and the reading's own (raw_sem per axis, raw units).
  HourEstimate estimate(const Eigen::RowVector3d& raw, double raw_sem) const;
};

// kInsufficientData: fewer than 12 samples, or readings that do not go round (the circle's
// angles span less than 90°: the campaign's τ sweeps are missing). kInvalidInput: a non-finite
// value or a σ ≤ 0.
Result<HourModel> fit_hour_model(const std::vector<HourSample>& samples,
                                 const HourFitOptions& options);

// The hour model file (docs/formats.md, "Self-calibration outputs"): versioned JSON.
std::string hour_model_to_json(const HourModel& m);
// kInvalidInput naming the key (or "byte N" for malformed JSON).
Result<HourModel> parse_hour_model_json(std::string_view text);

}  // namespace plumb::selfcal
