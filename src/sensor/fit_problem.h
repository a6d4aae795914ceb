// The least-squares problem of the calibration fit (internal to sensor/fit.cc; not a public
// header): the prepared readings, their noise model, and one model structure's problem of
// Eqs. 7 and 16, solved by Ceres (docs/calibration.md, "The solver").
#pragma once

#include <Eigen/Core>
#include <array>
#include <memory>
#include <vector>

#include "core/status.h"
#include "sensor/calibration.h"
#include "sensor/fit.h"

namespace plumb::sensor::fit_detail {

// One static reading prepared for the fit.
struct Point {
  Eigen::RowVector3d raw;
  Eigen::RowVector3d sig;  // declared standard error in output units (≈ raw σ / raw scale)
  Eigen::RowVector3d sig_declared;  // as declared (sig also carries a kept moving bin's excess)
  double temp_c;
  int plane = -1;  // index of its circle run's plane, -1 for sphere points
  bool sphere_res = true;
  bool planar_res = false;
  bool active = true;
  bool moving = false;  // flagged by the spread cut (inactive unless restored)
  // For a flagged bin: the variance per axis its motion adds to its mean, were the motion
  // white (declared units): (q − 1)·σ_static², q its variance ratio (find_moving) and σ_static²
  // the declared variance of the bin if static.
  double excess_var = 0;
};

// The noise model of one reading (docs/calibration.md, "The noise model"): per axis, the
// variance of its error is scale2·σ_declared² + model_var. A residual row |a|² − 1 has
// declared variance Σ(2·a_k·σ_k)² and model variance 4·model_var (it is ≈ 2·(|a| − 1)); a
// planar row n·a − C has Σ(n_k·σ_k)² and model_var.
struct NoiseModel {
  double scale2 = 1;
  double model_var = 0;
  double sphere(double declared) const { return scale2 * declared + 4 * model_var; }
  double planar(double declared) const { return scale2 * declared + model_var; }
};

class CeresProblem;  // fit_problem.cc: the Ceres problem of one structure, kept between solves

// The least-squares problem of Eqs. 7 and 16 (Eq. 7, Eq. 16) for one model structure: the
// calibration's parameters followed by (n, C) of each plane. Priors: the table gauge, the
// second-difference smoothness prior (weight smooth_weight per row), |n| = 1 (Eq. 14).
// solve() minimises χ² with Ceres (Levenberg–Marquardt, analytic sparse Jacobian); the normal
// matrix of the solution is kept for the covariance, the effective parameters and REML.
class Problem {
 public:
  Problem(Calibration cal, std::vector<Point>* points, int planes, const FitOptions& opt);
  ~Problem();
  Problem(const Problem&) = delete;
  Problem& operator=(const Problem&) = delete;

  bool has_plane(const Point& p) const {
    return p.plane >= 0 && p.plane < static_cast<int>(plane_n_.size());
  }
  int planes() const { return static_cast<int>(plane_n_.size()); }
  int total() const { return np_ + 4 * planes(); }
  int plane_index(int j) const { return np_ + 4 * j; }
  Calibration& cal() { return cal_; }
  const Calibration& cal() const { return cal_; }
  std::vector<bool>& free_mask() { return free_; }
  bool gauge = true;
  double smooth_weight = 0;  // 1/σ² of a second difference; 0: no smoothness prior
  NoiseModel noise;
  int iterations = 0;
  double data_chi2 = 0;
  int data_rows = 0;
  Eigen::MatrixXd normal;  // the last normal matrix (with priors), for the covariance

  Eigen::RowVector3d& plane_n(int j) { return plane_n_[j]; }
  double& plane_c(int j) { return plane_c_[j]; }
  const Eigen::RowVector3d& plane_n(int j) const { return plane_n_[j]; }
  double plane_c(int j) const { return plane_c_[j]; }
  // A plane without data (its run rejected): its parameters stay where they are.
  void kill_plane(int j) { dead_[j] = true; }
  bool plane_dead(int j) const { return dead_[j]; }
  void copy_planes(const Problem& other);

  // Fits each plane of (n, C) to its run's currently calibrated points (Eqs. 13–14: Eq. 13 the
  // plane n·a = C, Eq. 14 |n| = 1).
  void init_planes(bool only_outside_d0);

  // Fixes the residual weights from the current model and the noise model: the declared
  // variances var(|a|² − 1) = Σ (2 a_k σ_k)², var(n·a − C) = Σ (n_k σ_k)², through `noise`.
  void set_weights();

  // Sets the weights, minimises χ² (Ceres) and leaves the normal matrix of the solution. With
  // `warm`, it first checks whether the current parameters are a minimum already (the Newton
  // decrement test below, on the normal matrix here) and runs Ceres only if they are not.
  Status solve(bool warm = false);

  // Sets the weights and takes one Gauss–Newton step from the current parameters, solving the
  // normal equations H·δ = −b at this point (dense Cholesky, the held parameters held): the
  // linear prediction of the minimum, for a trial fit whose start is already close to it (a
  // finer grid started from the coarser fit). Above kDenseStepMax parameters, one Ceres step
  // instead (sparse; the same step to 10⁻⁴). Leaves no normal matrix. kSingular when H is not
  // positive definite.
  Status gauss_newton_step();
  // Measured crossover (2026-12-20): the dense step is faster at N_inter 200 (1,212
  // parameters), the sparse one at 400 (2,412).
  static constexpr int kDenseStepMax = 1800;

  // χ² of data and priors at the current parameters, with the current weights.
  double chi2_now() { return objective(nullptr, nullptr); }

  // The number of parameters the data determine: tr((H_data + priors)⁻¹·H_data), which the
  // smoothness prior, the gauge rows and |n| = 1 make smaller than total() (the residuals'
  // degrees of freedom are rows − this), from the last normal matrix.
  double effective_parameters() const;

  // The normal matrix at the current parameters, without a step (for the covariance).
  void linearize();

  // Residuals of one point with the current parameters: sphere (|a|² − 1, the target |a| = 1
  // of Eq. 2; its rows are Eq. 7's) and planar (n·a − C, Eq. 13; their χ² is Eq. 16).
  void residuals(const Point& p, double* rs, double* rp, Eigen::RowVector3d* a_out) const;
  double sphere_weight(size_t i) const { return w_sphere_[i]; }
  double planar_weight(size_t i) const { return w_planar_[i]; }
  double declared_sphere(size_t i) const { return decl_sphere_[i]; }
  double declared_planar(size_t i) const { return decl_planar_[i]; }

  // The sphere (Eq. 2 linearised, Eq. 7) and planar (Eq. 13, Eq. 16) rows of point p:
  // residual and gradient (sparse, in the problem's parameter vector). Returns the number of
  // rows (1, or 2 with a plane).
  struct Row {
    double r = 0;
    int count = 0;
    std::array<int, Calibration::kMaxJacobianEntries + 4> idx;
    std::array<double, Calibration::kMaxJacobianEntries + 4> grad;
  };
  int rows_of(const Point& p, Row* sphere, Row* planar) const;

  // The smoothness prior's normal matrix at unit weight, added to *h with weight w, and its
  // gradient at unit weight (P·x): for changing the smoothness without refitting.
  void add_smoothness(Eigen::MatrixXd* h, double w) const;
  Eigen::VectorXd smoothness_gradient() const;

  // The priors' part of the normal matrix (the gauge, smoothness and |n| = 1 rows, with the
  // weights of the last normal matrix) as B·Bᵀ: one column per prior row, √weight times its
  // gradient; a dead plane's four parameters, held by identity rows, as unit columns.
  Eigen::MatrixXd prior_factor() const;

  Eigen::VectorXd get() const;
  void put(const Eigen::VectorXd& x);
  void put(const double* x);

  const std::vector<Point>& points() const { return *pts_; }
  // The weight of the gauge and |n| = 1 rows: the mean diagonal of the data's normal matrix
  // over the free calibration parameters (so that the rows weigh as much as a parameter's data).
  double prior_weight() const { return wg_; }
  bool is_free(int i) const { return free_[i]; }

 private:
  // χ² of data and priors; with H and b, also the Gauss–Newton normal equations H·δ = −b.
  double objective(Eigen::MatrixXd* H, Eigen::VectorXd* b);
  // bᵀ·H⁻¹·b of the last normal matrix with the held parameters held: how much the
  // Gauss–Newton step would lower χ².
  double newton_decrement(const Eigen::VectorXd& b) const;
  // The gauge and |n| = 1 rows' weight from the data rows' normal diagonal (see prior_weight).
  void update_prior_weight();

  Calibration cal_;
  std::vector<Point>* pts_;
  const FitOptions& opt_;
  int np_;
  std::vector<Eigen::RowVector3d> plane_n_;
  std::vector<double> plane_c_;
  std::vector<bool> free_;
  std::vector<bool> dead_;
  std::vector<double> w_sphere_, w_planar_, decl_sphere_, decl_planar_;
  double wg_ = 1;
  std::unique_ptr<CeresProblem> ceres_;
};

}  // namespace plumb::sensor::fit_detail
