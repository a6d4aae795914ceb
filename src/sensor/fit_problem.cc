// The least-squares problem of the calibration fit and its solver (sensor/fit_problem.h).
//
// Ceres minimises χ² = Σ w·r² over the rows of Eq. 7 (|a|² − 1) and Eq. 16 (n·a − C) and the
// priors, with Levenberg–Marquardt on an analytic sparse Jacobian (docs/calibration.md, "The
// solver"). The parameter vector is cut into Ceres blocks so that a reading's residual touches
// only what its Jacobian touches: the affine step (A, d: 9), each table node (1), the thermal
// term (9) and each plane (n, C: 4). A reading's rows come from Problem::rows_of, the same
// function that builds the normal matrix for the covariance, so that the solver and the
// uncertainties cannot disagree on the model.
#include "sensor/fit_problem.h"

#include <ceres/ceres.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <map>
#include <string>

namespace plumb::sensor::fit_detail {

// --- the Ceres problem of one structure

// A contiguous range of the parameter vector that is one Ceres parameter block.
struct Block {
  int start = 0;
  int size = 0;
};

// The rows of a group of readings that touch the same parameter blocks (sphere, and planar
// when a reading has a plane). The Problem's calibration holds the point being evaluated
// (CeresProblem::PrepareForEvaluation puts it there), so the rows are Problem::rows_of's;
// this scatters their gradients into Ceres's blocks. Grouping costs nothing in the numbers
// and saves Ceres bookkeeping per residual block (its symbolic analysis of JᵀJ, the
// evaluation loop).
class PointCost final : public ceres::CostFunction {
 public:
  struct Member {
    size_t point;
    bool sphere, planar;
  };
  // `misses` (the paper's order only): the readings' table nodes can leave the blocks; a
  // Jacobian that misses some is reported there.
  PointCost(const Problem* prob, std::vector<Member> members, bool* misses,
            std::vector<Block> blocks)
      : prob_(prob), members_(std::move(members)), misses_(misses), blocks_(std::move(blocks)) {
    int rows = 0;
    for (const Member& m : members_) rows += int{m.sphere} + int{m.planar};
    set_num_residuals(rows);
    for (const Block& b : blocks_) mutable_parameter_block_sizes()->push_back(b.size);
  }

  bool Evaluate(double const* const* /*parameters: the Problem holds them*/, double* residuals,
                double** jacobians) const override {
    int row = 0;
    if (!jacobians) {
      for (const Member& m : members_) {
        double rs, rp;
        prob_->residuals(prob_->points()[m.point], &rs, &rp, nullptr);
        if (m.sphere) residuals[row++] = std::sqrt(prob_->sphere_weight(m.point)) * rs;
        if (m.planar) residuals[row++] = std::sqrt(prob_->planar_weight(m.point)) * rp;
      }
      return true;
    }
    for (size_t b = 0; b < blocks_.size(); ++b)
      if (jacobians[b]) std::fill_n(jacobians[b], num_residuals() * blocks_[b].size, 0.0);
    for (const Member& m : members_) {
      Problem::Row rs, rp;
      prob_->rows_of(prob_->points()[m.point], &rs, &rp);
      if (m.sphere)
        scatter(rs, std::sqrt(prob_->sphere_weight(m.point)), row++, residuals, jacobians);
      if (m.planar)
        scatter(rp, std::sqrt(prob_->planar_weight(m.point)), row++, residuals, jacobians);
    }
    return true;
  }

 private:
  // Row `row` of the residual block: √w·r, and √w·∂r/∂p in each block's columns. The residual
  // is exact wherever the parameters are; a gradient entry outside every block (a table node
  // beyond the reading's window) is left out and reported: the run ends after that iteration
  // (StopOnMiss), and the next run's windows are around the readings' nodes.
  void scatter(const Problem::Row& r, double sw, int row, double* residuals,
               double** jacobians) const {
    residuals[row] = sw * r.r;
    for (int i = 0; i < r.count; ++i) {
      const int idx = r.idx[i];
      size_t b = 0;
      while (b < blocks_.size() &&
             (idx < blocks_[b].start || idx >= blocks_[b].start + blocks_[b].size))
        ++b;
      if (b < blocks_.size()) {
        if (jacobians[b])
          jacobians[b][row * blocks_[b].size + idx - blocks_[b].start] += sw * r.grad[i];
      } else if (r.grad[i] != 0 && misses_) {
        *misses_ = true;
      }
    }
  }

  const Problem* prob_;
  std::vector<Member> members_;
  bool* misses_;
  std::vector<Block> blocks_;
};

// A prior row linear in the table nodes, √w·Σ c_i·x_i, with w the gauge's (prior_weight())
// or the smoothness's (smooth_weight) at each evaluation: the table gauge of Eq. 8's
// degeneracy with the affine step, Σ C_m/n = 0 and Σ (m/N)·C_m/n = 0, or one second
// difference C[m−1] − 2·C[m] + C[m+1].
class LinearPrior final : public ceres::CostFunction {
 public:
  struct Term {
    int block;   // index into the cost's parameter blocks
    int offset;  // within the block
    double c;
  };
  LinearPrior(const Problem* prob, bool smoothness, const std::vector<Block>& blocks,
              std::vector<Term> terms)
      : prob_(prob), smoothness_(smoothness), terms_(std::move(terms)) {
    set_num_residuals(1);
    for (const Block& b : blocks) mutable_parameter_block_sizes()->push_back(b.size);
  }
  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    const double sw = std::sqrt(smoothness_ ? prob_->smooth_weight : prob_->prior_weight());
    residuals[0] = 0;
    for (const Term& t : terms_) residuals[0] += sw * t.c * x[t.block][t.offset];
    if (!jacobians) return true;
    for (size_t b = 0; b < parameter_block_sizes().size(); ++b)
      if (jacobians[b]) std::fill_n(jacobians[b], parameter_block_sizes()[b], 0.0);
    for (const Term& t : terms_)
      if (jacobians[t.block]) jacobians[t.block][t.offset] += sw * t.c;
    return true;
  }

 private:
  const Problem* prob_;
  bool smoothness_;
  std::vector<Term> terms_;
};

// |n|² − 1 of one plane (Eq. 14), weight prior_weight().
class UnitNormalCost final : public ceres::SizedCostFunction<1, 4> {
 public:
  explicit UnitNormalCost(const Problem* prob) : prob_(prob) {}
  bool Evaluate(double const* const* x, double* residuals, double** jacobians) const override {
    const double sw = std::sqrt(prob_->prior_weight());
    const double* n = x[0];
    residuals[0] = sw * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2] - 1);
    if (jacobians && jacobians[0])
      for (int q = 0; q < 4; ++q) jacobians[0][q] = q < 3 ? 2 * sw * n[q] : 0;
    return true;
  }

 private:
  const Problem* prob_;
};

// Ends a run after an iteration whose Jacobian missed table nodes (the next run has them).
class StopOnMiss final : public ceres::IterationCallback {
 public:
  explicit StopOnMiss(const bool* misses) : misses_(misses) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary&) override {
    return *misses_ ? ceres::SOLVER_TERMINATE_SUCCESSFULLY : ceres::SOLVER_CONTINUE;
  }

 private:
  const bool* misses_;
};

// The Ceres problem of one structure: which rows are in, which parameters are free, each
// reading's blocks. Kept by its Problem between solves while that structure holds (the
// weights, the noise model and the smoothness are read at each evaluation, so a new noise
// model needs no rebuild).
class CeresProblem final : public ceres::EvaluationCallback {
 public:
  explicit CeresProblem(Problem* prob) : prob_(prob) {}

  enum class End { kConverged, kOutOfSteps, kWindows };

  // One Ceres run from the Problem's current parameters, at most max_iterations steps; leaves
  // the Problem at its end. kConverged: Ceres stopped on its tolerances (the caller checks
  // that it is a minimum); kWindows: the Jacobian needed table nodes beyond a reading's window
  // (the next run has them). *stepped: it lowered χ²; *damped: some step was rejected (the
  // trust region shrank, and the last steps may have been short of Gauss–Newton's).
  Status run(int max_iterations, int data_rows, int* iterations, bool* stepped, bool* damped,
             End* end) {
    const std::vector<unsigned char> sig = signature();
    if (!problem_ || sig != signature_ || !windows_hold()) build(sig);
    misses_ = false;
    const Eigen::VectorXd x = prob_->get();
    std::copy(x.data(), x.data() + x.size(), x_.begin());
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    // Debian's Ceres has SuiteSparse; a build without it still has Eigen's sparse Cholesky
    // (1.2-1.5x slower here).
    if (!ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE))
      so.sparse_linear_algebra_library_type = ceres::EIGEN_SPARSE;
    so.max_num_iterations = max_iterations;
    // Ceres stops when a step lowers χ² by less than 10⁻³ of a residual's mean χ² (relative,
    // so that the declared noise scale does not change where it stops). A short step after
    // rejected ones can pass that far from the minimum: Problem::solve checks the Newton
    // decrement.
    so.function_tolerance = 1e-3 / std::max(data_rows, 1);
    so.parameter_tolerance = 1e-13;
    // And when the gradient of ½χ² is below 1e-10 in every parameter: noise-free readings,
    // whose χ² falls to round-off, where a relative tolerance never holds. Such a gradient
    // moves a parameter of standard error σ by 1e-10·σ² (σ ≤ 1: every parameter is a
    // dimensionless correction or in units of g).
    so.gradient_tolerance = 1e-10;
    so.num_threads = 1;
    so.logging_type = ceres::SILENT;
    StopOnMiss stop(&misses_);
    if (after_affine_) so.callbacks.push_back(&stop);
    ceres::Solver::Summary summary;
    ceres::Solve(so, problem_.get(), &summary);
    prob_->put(x_.data());
    *iterations = static_cast<int>(summary.iterations.size()) - 1;  // entry 0 is the start
    *stepped = summary.final_cost < summary.initial_cost;
    *damped = summary.num_unsuccessful_steps > 0;
    if (misses_) {
      *end = End::kWindows;
      return Status::Ok();
    }
    *end = summary.termination_type == ceres::CONVERGENCE ? End::kConverged : End::kOutOfSteps;
    if (summary.termination_type == ceres::NO_CONVERGENCE || *end == End::kConverged)
      return Status::Ok();
    return Status(StatusCode::kSingular, "the calibration fit failed: " + summary.message +
                                             " (is the normal matrix singular?)");
  }

  void PrepareForEvaluation(bool /*jacobians*/, bool new_point) override {
    if (new_point) prob_->put(x_.data());
  }

 private:
  // What the structure depends on: each reading's rows, the free parameters, the priors in use.
  std::vector<unsigned char> signature() const {
    const auto& pts = prob_->points();
    std::vector<unsigned char> s;
    s.reserve(pts.size() + prob_->total() + prob_->planes() + 2);
    for (const Point& p : pts)
      s.push_back(static_cast<unsigned char>(p.active | (p.sphere_res << 1) |
                                             ((p.planar_res && prob_->has_plane(p)) << 2)));
    for (int i = 0; i < prob_->total(); ++i) s.push_back(prob_->is_free(i));
    for (int j = 0; j < prob_->planes(); ++j) s.push_back(prob_->plane_dead(j));
    s.push_back(prob_->gauge);
    s.push_back(prob_->smooth_weight > 0);
    return s;
  }

  // The table nodes of each axis that reading p's Jacobian touches now, as [first, last].
  void touched(const Point& p, std::array<int, 3>* first, std::array<int, 3>* last) const {
    const Calibration& cal = prob_->cal();
    const int ts = cal.table_size(), t0 = cal.table_offset();
    Calibration::SparseJacobian jac;
    cal.apply_sparse(p.raw, p.temp_c, &jac);
    first->fill(ts);
    last->fill(-1);
    for (int i = 0; i < jac.count; ++i) {
      const int rel = jac.index[i] - t0;
      if (rel < 0 || rel >= 3 * ts) continue;
      const int k = rel / ts;
      (*first)[k] = std::min((*first)[k], rel % ts);
      (*last)[k] = std::max((*last)[k], rel % ts);
    }
  }

  // The paper's order: whether every reading's table nodes lie inside its window, off the
  // window's edges (unless the edge is the table's end), so that the next step has slack.
  bool windows_hold() const {
    if (!after_affine_) return true;
    const auto& pts = prob_->points();
    const int ts = prob_->cal().table_size();
    for (size_t i = 0; i < pts.size(); ++i) {
      if (window_lo_[i][0] < 0) continue;  // no residual block
      std::array<int, 3> first, last;
      touched(pts[i], &first, &last);
      for (int k = 0; k < 3; ++k) {
        const int lo = window_lo_[i][k], hi = window_hi_[i][k];
        if (first[k] <= lo && lo > 0) return false;
        if (last[k] >= hi && hi < ts - 1) return false;
      }
    }
    return true;
  }

  void build(std::vector<unsigned char> sig) {
    signature_ = std::move(sig);
    costs_.clear();
    ceres::Problem::Options po;
    po.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.evaluation_callback = this;
    problem_ = std::make_unique<ceres::Problem>(po);
    const Calibration& cal = prob_->cal();
    const int N = cal.n_inter(), ts = cal.table_size();
    const int np = cal.parameter_count();
    after_affine_ = N > 0 && cal.order() == TableOrder::kAfterAffine;
    // The paper's order moves a reading's table input with the affine step: its window has a
    // node of slack either side (each node a reading carries costs Ceres's symbolic analysis
    // of JᵀJ; after the affine stage the inputs rarely move by a node).
    const int slack = after_affine_ ? 1 : 0;
    x_.assign(prob_->total(), 0.0);
    const Eigen::VectorXd x = prob_->get();
    std::copy(x.data(), x.data() + x.size(), x_.begin());
    prob_->put(x_.data());

    const auto& pts = prob_->points();
    window_lo_.assign(pts.size(), {-1, -1, -1});
    window_hi_.assign(pts.size(), {-1, -1, -1});
    std::vector<Block> used;  // every block in the problem, for holding the frozen parameters
    std::vector<bool> noted(prob_->total(), false);
    auto note = [&](const Block& b) {
      if (noted[b.start]) return;
      noted[b.start] = true;
      used.push_back(b);
    };
    // Readings with the same blocks share a residual block (at most kGroup of them).
    std::map<std::vector<int>, std::vector<PointCost::Member>> groups;
    auto flush = [&](const std::vector<int>& key, std::vector<PointCost::Member>* members) {
      std::vector<Block> blocks;
      for (size_t q = 0; q < key.size(); q += 2) blocks.push_back({key[q], key[q + 1]});
      for (const Block& b : blocks) note(b);
      add(std::make_unique<PointCost>(prob_, std::move(*members),
                                      after_affine_ ? &misses_ : nullptr, blocks),
          blocks);
      members->clear();
    };
    for (size_t i = 0; i < pts.size(); ++i) {
      const Point& p = pts[i];
      const bool sphere = p.active && p.sphere_res;
      const bool planar = p.active && p.planar_res && prob_->has_plane(p);
      if (!sphere && !planar) continue;
      std::vector<int> key{0, 9};  // the blocks, as (start, size) pairs
      if (cal.thermal()) key.insert(key.end(), {cal.thermal_offset(), 9});
      if (N > 0) {
        std::array<int, 3> first, last;
        touched(p, &first, &last);
        for (int k = 0; k < 3; ++k) {
          // The window: the chunks that hold the nodes with their slack, all of them.
          const int c0 = std::max(first[k] - slack, 0) / kChunk;
          const int c1 = std::min(last[k] + slack, ts - 1) / kChunk;
          window_lo_[i][k] = c0 * kChunk;
          window_hi_[i][k] = std::min((c1 + 1) * kChunk, ts) - 1;
          for (int c = c0; c <= c1; ++c) {
            const Block b = chunk(k, c);
            key.insert(key.end(), {b.start, b.size});
          }
        }
      } else {
        window_lo_[i] = {0, 0, 0};
        window_hi_[i] = {0, 0, 0};
      }
      if (planar) key.insert(key.end(), {prob_->plane_index(p.plane), 4});
      std::vector<PointCost::Member>& members = groups[key];
      members.push_back({i, sphere, planar});
      if (members.size() == kGroup) flush(key, &members);
    }
    for (auto& [key, members] : groups)
      if (!members.empty()) flush(key, &members);
    if (N > 0) {
      for (int k = 0; k < 3; ++k) {
        // A prior over nodes [lo, hi] of axis k with coefficients c(m).
        auto prior = [&](bool smoothness, int lo, int hi, auto c) {
          std::vector<Block> blocks;
          std::vector<LinearPrior::Term> terms;
          for (int ch = lo / kChunk; ch <= hi / kChunk; ++ch) blocks.push_back(chunk(k, ch));
          for (int m = lo; m <= hi; ++m)
            terms.push_back({m / kChunk - lo / kChunk, m % kChunk, c(m)});
          for (const Block& b : blocks) note(b);
          add(std::make_unique<LinearPrior>(prob_, smoothness, blocks, std::move(terms)), blocks);
        };
        if (prob_->gauge) {
          prior(false, 0, ts - 1, [&](int) { return 1.0 / ts; });
          prior(false, 0, ts - 1, [&](int m) { return (m - N) / double(N) / ts; });
        }
        if (prob_->smooth_weight > 0 && ts >= 3)
          for (int m = 1; m + 1 < ts; ++m)
            prior(true, m - 1, m + 1, [&](int q) { return q == m ? -2.0 : 1.0; });
      }
    }
    for (int j = 0; j < prob_->planes(); ++j) {
      if (prob_->plane_dead(j)) continue;
      const Block b{prob_->plane_index(j), 4};
      note(b);
      add(std::make_unique<UnitNormalCost>(prob_), {b});
    }
    // Held parameters: a dead plane, and those the free mask (the paper's sequence) holds.
    for (const Block& b : used) {
      std::vector<int> held;
      const bool dead = b.start >= np && prob_->plane_dead((b.start - np) / 4);
      for (int q = 0; q < b.size; ++q)
        if (dead || !prob_->is_free(b.start + q)) held.push_back(q);
      double* ptr = x_.data() + b.start;
      if (static_cast<int>(held.size()) == b.size)
        problem_->SetParameterBlockConstant(ptr);
      else if (!held.empty())
        problem_->SetManifold(ptr, new ceres::SubsetManifold(b.size, held));
    }
  }

  // Ceres's symbolic analysis of JᵀJ, on every solve, costs in proportion to the pairs of
  // blocks that share a residual: a table is cut into chunks of kChunk nodes, which a reading
  // touches one or two of per axis.
  static constexpr int kChunk = 8;
  static constexpr size_t kGroup = 64;
  Block chunk(int axis, int c) const {
    const Calibration& cal = prob_->cal();
    const int ts = cal.table_size(), start = c * kChunk;
    return {cal.table_offset() + axis * ts + start, std::min(kChunk, ts - start)};
  }

  void add(std::unique_ptr<ceres::CostFunction> cost, const std::vector<Block>& blocks) {
    std::vector<double*> ptrs;
    ptrs.reserve(blocks.size());
    for (const Block& b : blocks) ptrs.push_back(x_.data() + b.start);
    problem_->AddResidualBlock(cost.get(), nullptr, ptrs);
    costs_.push_back(std::move(cost));
  }

  Problem* prob_;
  std::vector<double> x_;  // the parameters Ceres works on (the blocks point into it)
  std::unique_ptr<ceres::Problem> problem_;
  std::vector<std::unique_ptr<ceres::CostFunction>> costs_;
  std::vector<unsigned char> signature_;
  bool after_affine_ = false;
  std::vector<std::array<int, 3>> window_lo_, window_hi_;
  // Set when a Jacobian needed table nodes beyond a reading's window (the paper's order: a
  // reading's table input moves with the affine step).
  bool misses_ = false;
};

// --- Problem

// Parameter i held where it is: its row and column of the normal equations become the
// identity's, its gradient zero.
static void freeze(Eigen::MatrixXd* h, Eigen::VectorXd* b, int i) {
  h->row(i).setZero();
  h->col(i).setZero();
  (*h)(i, i) = 1;
  (*b)(i) = 0;
}

Problem::Problem(Calibration cal, std::vector<Point>* points, int planes, const FitOptions& opt)
    : cal_(std::move(cal)), pts_(points), opt_(opt) {
  np_ = cal_.parameter_count();
  plane_n_.assign(planes, Eigen::RowVector3d(0, 0, 1));
  plane_c_.assign(planes, 0.0);
  dead_.assign(planes, false);
  free_.assign(total(), true);
}

Problem::~Problem() = default;

void Problem::copy_planes(const Problem& other) {
  for (int j = 0; j < std::min(planes(), other.planes()); ++j) {
    plane_n_[j] = other.plane_n_[j];
    plane_c_[j] = other.plane_c_[j];
  }
}

void Problem::init_planes(bool only_outside_d0) {
  int m = planes();
  std::vector<std::vector<Eigen::RowVector3d>> per(m);
  for (const Point& p : *pts_) {
    if (!p.active || p.plane < 0) continue;
    Eigen::RowVector3d a = cal_.apply(p.raw, p.temp_c);
    if (only_outside_d0 && a.cwiseAbs().minCoeff() <= opt_.d0) continue;
    per[p.plane].push_back(a);
  }
  for (int j = 0; j < m; ++j) {
    if (per[j].size() < 3) continue;
    Eigen::RowVector3d mean = Eigen::RowVector3d::Zero();
    for (auto& a : per[j]) mean += a;
    mean /= per[j].size();
    Eigen::Matrix3d s = Eigen::Matrix3d::Zero();
    for (auto& a : per[j]) s += (a - mean).transpose() * (a - mean);
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(s);
    Eigen::RowVector3d n = es.eigenvectors().col(0).transpose();
    double c = n.dot(mean);
    if (c < 0) {
      n = -n;
      c = -c;
    }
    plane_n_[j] = n;
    plane_c_[j] = c;
  }
}

void Problem::set_weights() {
  const size_t n = pts_->size();
  decl_sphere_.assign(n, 0);
  decl_planar_.assign(n, 0);
  w_sphere_.assign(n, 0);
  w_planar_.assign(n, 0);
  for (size_t i = 0; i < n; ++i) {
    const Point& p = (*pts_)[i];
    Eigen::RowVector3d a = cal_.apply(p.raw, p.temp_c);
    decl_sphere_[i] = (2 * a.cwiseProduct(p.sig)).squaredNorm();
    w_sphere_[i] = 1 / std::max(noise.sphere(decl_sphere_[i]), 1e-30);
    if (has_plane(p)) {
      decl_planar_[i] = plane_n_[p.plane].cwiseProduct(p.sig).squaredNorm();
      w_planar_[i] = 1 / std::max(noise.planar(decl_planar_[i]), 1e-30);
    }
  }
}

Status Problem::solve(bool warm) {
  set_weights();
  update_prior_weight();
  iterations = 0;
  // Converged when the Gauss–Newton step from here would lower χ² (data and priors) by at most
  // 10⁻³ of its mean per data row, Ceres's own function tolerance (the step would move the
  // parameters by about 0.03 of their standard error): the Newton decrement bᵀ·H⁻¹·b of the
  // normal equations, with the held parameters held.
  auto converged = [&](const Eigen::VectorXd& b, double chi2) {
    return newton_decrement(b) <= 1e-3 * chi2 / std::max(data_rows, 1);
  };
  if (warm) {
    Eigen::VectorXd b;
    const double chi2 = objective(&normal, &b);
    if (converged(b, chi2)) return Status::Ok();
  } else {
    objective(nullptr, nullptr);  // counts the data rows for the convergence test
  }
  if (!ceres_) ceres_ = std::make_unique<CeresProblem>(this);
  const int budget = opt_.max_iterations;
  while (true) {
    int used = 0;
    bool stepped = false, damped = false;
    CeresProblem::End end = CeresProblem::End::kOutOfSteps;
    if (Status s = ceres_->run(budget - iterations, data_rows, &used, &stepped, &damped, &end);
        !s.ok())
      return s;
    iterations += used;
    const bool steps_left = iterations < budget;
    if (end == CeresProblem::End::kWindows && steps_left) continue;
    if (end != CeresProblem::End::kConverged)
      return Status(StatusCode::kNotConverged, "the calibration fit did not converge in " +
                                                   std::to_string(budget) + " iterations");
    Eigen::VectorXd b;
    const double chi2 = objective(&normal, &b);
    // A run that lowered χ² by nothing, from a fresh trust region, is at the minimum that
    // double precision resolves (noise-free readings: the noise model then scales the
    // round-off up to χ² ≈ rows, and no relative test holds).
    // Without a rejected step the trust region only grew from a radius at which the
    // Levenberg–Marquardt step is the Gauss–Newton step to 10⁻⁴, so Ceres's test was already
    // this one.
    if (!stepped || !damped || converged(b, chi2)) return Status::Ok();
    if (!steps_left)
      return Status(StatusCode::kNotConverged, "the calibration fit did not converge in " +
                                                   std::to_string(budget) + " iterations");
  }
}

Status Problem::gauss_newton_step() {
  set_weights();
  if (total() > kDenseStepMax) {
    // One Levenberg–Marquardt step at Ceres's initial trust region, which is the Gauss–Newton
    // step to 10⁻⁴: above kDenseStepMax parameters the normal matrix is sparse enough that the
    // sparse factorisation beats the dense one (the fine-ripple fit, whose ladder reaches
    // N_inter 400: 14.7 s against 16.6 s for the whole fit).
    update_prior_weight();
    objective(nullptr, nullptr);
    if (!ceres_) ceres_ = std::make_unique<CeresProblem>(this);
    int used = 0;
    bool stepped = false, damped = false;
    CeresProblem::End end = CeresProblem::End::kOutOfSteps;
    if (Status s = ceres_->run(1, data_rows, &used, &stepped, &damped, &end); !s.ok()) return s;
    iterations = used;
    normal.resize(0, 0);
    return Status::Ok();
  }
  Eigen::VectorXd b;
  objective(&normal, &b);
  for (int i = 0; i < total(); ++i)
    if (!free_[i]) freeze(&normal, &b, i);
  Eigen::LLT<Eigen::MatrixXd> llt(normal);
  normal.resize(0, 0);
  if (llt.info() != Eigen::Success)
    return Status(StatusCode::kSingular,
                  "the calibration fit failed: the normal matrix is not positive definite");
  put(get() - llt.solve(b));
  iterations = 1;
  return Status::Ok();
}

double Problem::newton_decrement(const Eigen::VectorXd& b) const {
  Eigen::MatrixXd h = normal;
  Eigen::VectorXd g = b;
  for (int i = 0; i < total(); ++i)
    if (!free_[i]) freeze(&h, &g, i);
  Eigen::LLT<Eigen::MatrixXd> llt(h);
  if (llt.info() == Eigen::Success) return g.dot(llt.solve(g));
  return g.dot(h.ldlt().solve(g));
}

double Problem::effective_parameters() const {
  // With the priors' part written as B·Bᵀ and H = L·Lᵀ, tr(H⁻¹·H_data) = total() − tr(H⁻¹·B·Bᵀ)
  // = total() − |L⁻¹·B|²: one triangular solve instead of H⁻¹·H_data.
  // A column of B whose first non-zero is in row r has L⁻¹·b zero above r too (L is lower
  // triangular), so the columns are solved in groups by where they start, each on L's trailing
  // block from there: about a third of the arithmetic of one solve over all of L, since the
  // smoothness rows' columns start all along the tables.
  if (normal.rows() != total()) return total();
  Eigen::LLT<Eigen::MatrixXd> llt(normal);
  if (llt.info() != Eigen::Success) return total();
  const Eigen::MatrixXd b = prior_factor();
  const int n = total(), m = static_cast<int>(b.cols());
  std::vector<std::pair<int, int>> first(m);  // (first non-zero row, column)
  for (int c = 0; c < m; ++c) {
    int r = 0;
    while (r < n && b(r, c) == 0) ++r;
    first[c] = {r, c};
  }
  std::sort(first.begin(), first.end());
  const auto& l = llt.matrixLLT();
  double sum = 0;
  constexpr int kGroup = 32;
  for (int g = 0; g < m; g += kGroup) {
    const int width = std::min(kGroup, m - g), r0 = first[g].first;
    if (r0 >= n) break;  // empty columns (sorted last)
    Eigen::MatrixXd z(n - r0, width);
    for (int q = 0; q < width; ++q) z.col(q) = b.col(first[g + q].second).tail(n - r0);
    l.bottomRightCorner(n - r0, n - r0).triangularView<Eigen::Lower>().solveInPlace(z);
    sum += z.squaredNorm();
  }
  return total() - sum;
}

void Problem::linearize() {
  set_weights();
  Eigen::VectorXd b;
  objective(&normal, &b);
}

void Problem::residuals(const Point& p, double* rs, double* rp, Eigen::RowVector3d* a_out) const {
  Eigen::RowVector3d a = cal_.apply(p.raw, p.temp_c);
  *rs = a.squaredNorm() - 1;
  *rp = has_plane(p) ? plane_n_[p.plane].dot(a) - plane_c_[p.plane] : 0;
  if (a_out) *a_out = a;
}

int Problem::rows_of(const Point& p, Row* sphere, Row* planar) const {
  Calibration::SparseJacobian jac;
  Eigen::RowVector3d a = cal_.apply_sparse(p.raw, p.temp_c, &jac);
  sphere->r = a.squaredNorm() - 1;
  sphere->count = jac.count;
  for (int i = 0; i < jac.count; ++i) {
    sphere->idx[i] = jac.index[i];
    sphere->grad[i] = 2 * a.dot(jac.value[i]);
  }
  if (!has_plane(p)) return 1;
  const Eigen::RowVector3d& nv = plane_n_[p.plane];
  int c = 0;
  for (int i = 0; i < jac.count; ++i) {
    planar->idx[c] = jac.index[i];
    planar->grad[c++] = nv.dot(jac.value[i]);
  }
  int o = plane_index(p.plane);
  for (int q = 0; q < 3; ++q) {
    planar->idx[c] = o + q;
    planar->grad[c++] = a(q);
  }
  planar->idx[c] = o + 3;
  planar->grad[c++] = -1;
  planar->count = c;
  planar->r = nv.dot(a) - plane_c_[p.plane];
  return 2;
}

void Problem::add_smoothness(Eigen::MatrixXd* h, double w) const {
  const int ts = cal_.table_size();
  if (ts < 3) return;
  static const double g[3] = {1, -2, 1};
  for (int k = 0; k < 3; ++k) {
    const int base = cal_.table_offset() + k * ts;
    for (int m = 1; m + 1 < ts; ++m)
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) (*h)(base + m - 1 + i, base + m - 1 + j) += w * g[i] * g[j];
  }
}

Eigen::VectorXd Problem::smoothness_gradient() const {
  Eigen::VectorXd out = Eigen::VectorXd::Zero(total());
  const int ts = cal_.table_size();
  if (ts < 3) return out;
  const auto& tab = cal_.tables();
  for (int k = 0; k < 3; ++k) {
    const int base = cal_.table_offset() + k * ts;
    for (int m = 1; m + 1 < ts; ++m) {
      const double r = tab[k][m - 1] - 2 * tab[k][m] + tab[k][m + 1];
      out(base + m - 1) += r;
      out(base + m) -= 2 * r;
      out(base + m + 1) += r;
    }
  }
  return out;
}

Eigen::MatrixXd Problem::prior_factor() const {
  const int N = cal_.n_inter(), ts = cal_.table_size();
  const bool tables = N > 0;
  const int smooth_rows = tables && smooth_weight > 0 && ts >= 3 ? 3 * (ts - 2) : 0;
  const int gauge_rows = tables && gauge ? 6 : 0;
  int plane_cols = 0;
  for (int j = 0; j < planes(); ++j) plane_cols += dead_[j] ? 4 : 1;
  Eigen::MatrixXd b = Eigen::MatrixXd::Zero(total(), gauge_rows + smooth_rows + plane_cols);
  int c = 0;
  if (tables) {
    const double sg = std::sqrt(wg_), ss = std::sqrt(smooth_weight);
    for (int k = 0; k < 3; ++k) {
      const int base = cal_.table_offset() + k * ts;
      if (gauge) {
        for (int i = 0; i < ts; ++i) {
          b(base + i, c) = sg / ts;
          b(base + i, c + 1) = sg * (i - N) / double(N) / ts;
        }
        c += 2;
      }
      if (smooth_rows > 0)
        for (int m = 1; m + 1 < ts; ++m, ++c) {
          b(base + m - 1, c) = ss;
          b(base + m, c) = -2 * ss;
          b(base + m + 1, c) = ss;
        }
    }
  }
  for (int j = 0; j < planes(); ++j) {
    const int o = plane_index(j);
    if (dead_[j]) {
      for (int q = 0; q < 4; ++q) b(o + q, c++) = 1;
      continue;
    }
    for (int q = 0; q < 3; ++q) b(o + q, c) = std::sqrt(wg_) * 2 * plane_n_[j](q);
    ++c;
  }
  return b;
}

Eigen::VectorXd Problem::get() const {
  Eigen::VectorXd x(total());
  x.head(np_) = cal_.parameters();
  for (size_t j = 0; j < plane_n_.size(); ++j) {
    x.segment<3>(plane_index(j)) = plane_n_[j].transpose();
    x(plane_index(j) + 3) = plane_c_[j];
  }
  return x;
}

void Problem::put(const Eigen::VectorXd& x) { put(x.data()); }

void Problem::put(const double* x) {
  cal_.set_parameters(Eigen::Map<const Eigen::VectorXd>(x, np_));
  for (size_t j = 0; j < plane_n_.size(); ++j) {
    const int o = plane_index(static_cast<int>(j));
    plane_n_[j] = Eigen::RowVector3d(x[o], x[o + 1], x[o + 2]);
    plane_c_[j] = x[o + 3];
  }
}

void Problem::update_prior_weight() {
  // The mean of diag(H_data) over the free calibration parameters, H_data = Σ w·gᵀg.
  Eigen::VectorXd diag = Eigen::VectorXd::Zero(np_);
  Row rs, rp;
  for (size_t k = 0; k < pts_->size(); ++k) {
    const Point& p = (*pts_)[k];
    if (!p.active) continue;
    const int nr = rows_of(p, &rs, &rp);
    auto add = [&](const Row& row, double w) {
      for (int i = 0; i < row.count; ++i)
        if (row.idx[i] < np_) diag(row.idx[i]) += w * row.grad[i] * row.grad[i];
    };
    if (p.sphere_res) add(rs, w_sphere_[k]);
    if (p.planar_res && nr == 2) add(rp, w_planar_[k]);
  }
  double sum = 0;
  int cnt = 0;
  for (int i = 0; i < np_; ++i)
    if (free_[i]) sum += diag(i), ++cnt;
  wg_ = cnt ? std::max(sum / cnt, 1e-6) : 1;
}

double Problem::objective(Eigen::MatrixXd* H, Eigen::VectorXd* b) {
  const int n = total();
  if (H) {
    H->setZero(n, n);
    b->setZero(n);
  }
  double chi2 = 0;
  int rows = 0;
  Row rs, rp;
  // One residual row of weight w into χ² and, with H, into the normal equations. Data rows
  // are counted (the reduced χ²), prior rows are not.
  auto add_row = [&](const Row& row, double w, bool data) {
    chi2 += w * row.r * row.r;
    rows += data;
    if (!H) return;
    for (int i = 0; i < row.count; ++i) {
      const double wi = w * row.grad[i];
      (*b)(row.idx[i]) += wi * row.r;
      for (int j = 0; j < row.count; ++j) (*H)(row.idx[i], row.idx[j]) += wi * row.grad[j];
    }
  };
  for (size_t k = 0; k < pts_->size(); ++k) {
    const Point& p = (*pts_)[k];
    if (!p.active) continue;
    if (!H) {
      double r_s, r_p;
      residuals(p, &r_s, &r_p, nullptr);
      if (p.sphere_res) chi2 += w_sphere_[k] * r_s * r_s, ++rows;
      if (p.planar_res && has_plane(p)) chi2 += w_planar_[k] * r_p * r_p, ++rows;
      continue;
    }
    const int nr = rows_of(p, &rs, &rp);
    if (p.sphere_res) add_row(rs, w_sphere_[k], true);
    if (p.planar_res && nr == 2) add_row(rp, w_planar_[k], true);
  }
  data_chi2 = chi2;
  data_rows = rows;

  // Priors: the table gauge, the second-difference prior, |n| = 1 (Eq. 14).
  double wg = 1;
  if (H) {
    double sum = 0;
    int cnt = 0;
    for (int i = 0; i < np_; ++i)
      if (free_[i]) sum += (*H)(i, i), ++cnt;
    wg = cnt ? std::max(sum / cnt, 1e-6) : 1;
    wg_ = wg;
  } else {
    wg = wg_;
  }
  const int N = cal_.n_inter();
  if (N > 0) {
    const int ts = cal_.table_size();
    const auto& tab = cal_.tables();
    for (int k = 0; k < 3; ++k) {
      int base = cal_.table_offset() + k * ts;
      if (gauge) {
        // Σ C_m = 0 and Σ (m/N) C_m = 0: a constant and a linear table are the affine step.
        double r0 = 0, r1 = 0;
        for (int m = 0; m < ts; ++m)
          r0 += tab[k][m] / ts, r1 += (m - N) / double(N) * tab[k][m] / ts;
        for (int pass = 0; pass < 2; ++pass) {
          // One prior row touches every node: add it directly (dense row).
          double r = pass == 0 ? r0 : r1;
          chi2 += wg * r * r;
          if (!H) continue;
          for (int i = 0; i < ts; ++i) {
            double gi = (pass == 0 ? 1.0 : (i - N) / double(N)) / ts;
            (*b)(base + i) += wg * gi * r;
            for (int j = 0; j < ts; ++j) {
              double gj = (pass == 0 ? 1.0 : (j - N) / double(N)) / ts;
              (*H)(base + i, base + j) += wg * gi * gj;
            }
          }
        }
      }
      if (smooth_weight > 0) {
        Row row;
        row.count = 3;
        row.grad = {};
        row.grad[0] = 1, row.grad[1] = -2, row.grad[2] = 1;
        for (int m = 1; m + 1 < ts; ++m) {
          row.idx[0] = base + m - 1, row.idx[1] = base + m, row.idx[2] = base + m + 1;
          row.r = tab[k][m - 1] - 2 * tab[k][m] + tab[k][m + 1];
          add_row(row, smooth_weight, false);
        }
      }
    }
  }
  for (size_t j = 0; j < plane_n_.size(); ++j) {
    int o = plane_index(j);
    Row row;
    row.count = 3;
    for (int q = 0; q < 3; ++q) row.idx[q] = o + q, row.grad[q] = 2 * plane_n_[j](q);
    row.r = plane_n_[j].squaredNorm() - 1;
    add_row(row, wg, false);
  }
  if (H)
    for (size_t j = 0; j < dead_.size(); ++j)
      if (dead_[j])
        for (int q = 0; q < 4; ++q) freeze(H, b, plane_index(static_cast<int>(j)) + q);
  return chi2;
}

}  // namespace plumb::sensor::fit_detail
