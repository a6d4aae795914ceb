#include "mount/fit.h"

#include <ceres/ceres.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>

#include "core/units.h"
#include "mount/rotation.h"

namespace plumb::mount {
namespace {

using plumb::units::kArcsec;
// Full parameter space: the terms, then the tube attitude θ (3), then the hour attitude θ1
// (3), in one array that the Ceres parameter blocks slice (kBlockH below). Parameters the fit
// does not estimate are held constant (ceres::SubsetManifold, or a constant block).
constexpr int kTubeTheta = kTermCount;
constexpr int kHourTheta = kTermCount + 3;
constexpr int kFullCount = kTermCount + 6;
using Params = std::array<double, kFullCount>;

std::string parameter_name(int p) {
  if (p < kTermCount) return term_info(p).letter;
  static const char* axes[] = {"x", "y", "z"};
  if (p < kHourTheta) return std::string("A.") + axes[p - kTubeTheta];
  return std::string("A1.") + axes[p - kHourTheta];
}

// --- The model of model.h, templated on the scalar for Ceres' automatic derivatives.
// tube_reading and hour_reading (model.cc) are the reference: fit_pointing checks the two
// against each other at every answer, and the tests fit noiseless readings of the simulator's
// own kinematics to rounding.

template <typename T>
using Row3 = Eigen::Matrix<T, 1, 3>;

// v·exp([w]×) for a row vector v: the rotation exp_so3 (core/rotation.h) of w = (w1, w2, w3)
// applied without forming its matrix. v·[w]× = v × w, so v·exp([w]×) = v + s1·(v × w) +
// s2·(v × w) × w (Rodrigues). Below |w| = 0.1 rad, which holds every misalignment term and
// attitude increment in practice, s1 and s2 are their Taylor series in |w|² to |w|⁸: exact to
// double precision there (the next terms are below 3e-18), and for Jets only products and sums,
// where the closed form needs a square root, a sine, a cosine and two divisions. The series
// also matters at w = 0, where every term starts: |w| = √(w·w) has no derivative there. V is
// double or T.
template <typename T, typename V>
Row3<T> turn(const Row3<V>& v, const T& w1, const T& w2, const T& w3) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  const T t2 = w1 * w1 + w2 * w2 + w3 * w3;
  T s1, s2;  // sin t / t and (1 − cos t) / t²
  if (t2 < 1e-2) {
    s1 = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0)));
    s2 = 0.5 * (1.0 - t2 / 12.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0 * (1.0 - t2 / 90.0))));
  } else {
    const T t = sqrt(t2);
    s1 = sin(t) / t;
    s2 = (1.0 - cos(t)) / t2;
  }
  const Row3<T> c(v(1) * w3 - v(2) * w2, v(2) * w1 - v(0) * w3, v(0) * w2 - v(1) * w1);
  const Row3<T> cc(c(1) * w3 - c(2) * w2, c(2) * w1 - c(0) * w3, c(0) * w2 - c(1) * w1);
  return Row3<T>(v(0) + s1 * c(0) + s2 * cc(0), v(1) + s1 * c(1) + s2 * cc(1),
                 v(2) + s1 * c(2) + s2 * cc(2));
}

// v·M for a constant matrix M (products with doubles, not with constant Jets).
template <typename T>
Row3<T> times(const Row3<T>& v, const Eigen::Matrix3d& M) {
  Row3<T> r;
  for (int j = 0; j < 3; ++j) r(j) = v(0) * M(0, j) + v(1) * M(1, j) + v(2) * M(2, j);
  return r;
}

// The parameter blocks, each a slice of Params: H (a, b, c), X (d, e, f), T (g, h, i), tf,
// θ, θ1. The residuals see only the blocks they depend on, so that automatic differentiation
// carries fewer derivatives than 16: the hour axis 6; the tube 13 for the gauge, and 10 in the
// fit, which never frees both T and θ (with A estimated, T·A is seen only as a product and the
// gauge fixes T at I; with A given, θ is 0).
constexpr int kBlockH = kTermA, kBlockX = kTermD, kBlockT = kTermG;
static_assert(kTermB == kTermA + 1 && kTermC == kTermA + 2 && kTermD == kTermA + 3 &&
              kTermG == kTermA + 6 && kTermTF == kTermA + 9 && kTermCount == 10);

// measured − model of the tube sensor at one reference position, 3 channels, g:
// a = v·G·H·Pt(τ)·X·Pd(δ)·T·F·exp(θ)·A0 (Eq. 19 a = −g·R, Eq. 24, Eq. 28 P = H·Pt·X·Pd·T; the
// small rotations of Eq. 29, Eq. 30, Eq. 31 exact; F the flexure of model.h). Eq. 35 writes the
// same comparison as −g·G·P = a·Aᵀ; here the model is carried to the sensor frame instead.
struct TubeResidual {
  Eigen::RowVector3d vG;  // v·G(φ)
  Eigen::Matrix3d Pt, Pd, A0;
  Eigen::RowVector3d measured_g;
  bool flexure = false;  // tf is a candidate (else it is 0 and F = I)

  // t or theta null: that rotation is the identity.
  template <typename T>
  bool operator()(const T* h, const T* x, const T* t, const T* tf, const T* theta, T* r) const {
    Row3<T> u = turn<T>(vG, h[0], h[1], h[2]);
    u = turn(times(u, Pt), x[0], x[1], x[2]);
    u = times(u, Pd);
    if (t) u = turn(u, t[0], t[1], t[2]);
    if (flexure) u = turn(u, T(0.0), -tf[0] * u(2), tf[0] * u(1));  // exp(tf · ex × u)
    if (theta) u = turn(u, theta[0], theta[1], theta[2]);
    const Row3<T> a = times(u, A0);
    for (int k = 0; k < 3; ++k) r[k] = measured_g(k) - a(k);
    return true;
  }
};

// The tube residual in the fit: one of T and θ is a parameter block (`side`), the other is
// the identity.
struct TubeSideResidual {
  TubeResidual full;
  bool side_is_T = false;

  template <typename T>
  bool operator()(const T* h, const T* x, const T* side, const T* tf, T* r) const {
    const T* none = nullptr;
    return side_is_T ? full(h, x, side, tf, none, r) : full(h, x, none, tf, side, r);
  }
};

// measured − model of the hour-axis sensor: a1 = v·G·H·Pt(τ)·exp(θ1)·A1_0.
struct HourResidual {
  Eigen::RowVector3d vG;
  Eigen::Matrix3d Pt, A0;
  Eigen::RowVector3d measured_g;

  template <typename T>
  bool operator()(const T* h, const T* theta1, T* r) const {
    const Row3<T> u = times(turn<T>(vG, h[0], h[1], h[2]), Pt);
    const Row3<T> a = times(turn(u, theta1[0], theta1[1], theta1[2]), A0);
    for (int k = 0; k < 3; ++k) r[k] = measured_g(k) - a(k);
    return true;
  }
};

// The residual blocks of all observations: per observation the tube block, then the hour block.
struct Blocks {
  struct Block {
    std::unique_ptr<ceres::CostFunction> cost;
    int observation;
    std::vector<int> start;  // of each parameter block in Params
  };
  std::vector<Block> block;
  int channels_of(const std::vector<bool>& active) const {
    int n = 0;
    for (const Block& b : block) n += active[b.observation] ? 3 : 0;
    return n;
  }
};

// Which tube blocks the residuals take: all five (for the gauge, which must see every
// candidate), or H, X, tf and one of T and θ (for the fit).
enum class TubeSide { kAll, kT, kTheta };

Blocks make_blocks(const std::vector<Observation>& obs, const MountModel& base, bool flexure,
                   TubeSide side) {
  Blocks blocks;
  const Eigen::RowVector3d vG = kUp * latitude_matrix(base.latitude_rad);
  for (size_t k = 0; k < obs.size(); ++k) {
    const Observation& o = obs[k];
    const int ko = static_cast<int>(k);
    const TubeResidual tube{
        vG, hour_matrix(o.tau_rad), dec_matrix(o.delta_rad), base.tube_attitude, o.tube_g, flexure};
    if (side == TubeSide::kAll)
      blocks.block.push_back(
          {std::make_unique<ceres::AutoDiffCostFunction<TubeResidual, 3, 3, 3, 3, 1, 3>>(
               new TubeResidual(tube)),
           ko,
           {kBlockH, kBlockX, kBlockT, kTermTF, kTubeTheta}});
    else
      blocks.block.push_back(
          {std::make_unique<ceres::AutoDiffCostFunction<TubeSideResidual, 3, 3, 3, 3, 1>>(
               new TubeSideResidual{tube, side == TubeSide::kT}),
           ko,
           {kBlockH, kBlockX, side == TubeSide::kT ? kBlockT : kTubeTheta, kTermTF}});
    if (o.has_hour)
      blocks.block.push_back(
          {std::make_unique<ceres::AutoDiffCostFunction<HourResidual, 3, 3, 3>>(
               new HourResidual{vG, hour_matrix(o.tau_rad), base.hour_attitude, o.hour_g}),
           ko,
           {kBlockH, kHourTheta}});
  }
  return blocks;
}

// The residuals (measured − model) of the active blocks and, if J is given, their Jacobian
// with respect to all kFullCount parameters (d r / d p: the sign does not matter for the rank,
// the gauge's coefficients or the covariance).
Eigen::VectorXd evaluate(const Blocks& blocks, const std::vector<bool>& active, const Params& x,
                         Eigen::MatrixXd* J) {
  const int n = blocks.channels_of(active);
  Eigen::VectorXd r(n);
  if (J) J->setZero(n, kFullCount);
  double jb[5][9];  // per parameter block, 3 × its size, row-major
  int row = 0;
  for (const Blocks::Block& b : blocks.block) {
    if (!active[b.observation]) continue;
    const std::vector<int32_t>& sizes = b.cost->parameter_block_sizes();
    const double* params[5];
    double* jacobians[5];
    for (size_t k = 0; k < b.start.size(); ++k) {
      params[k] = x.data() + b.start[k];
      jacobians[k] = jb[k];
    }
    b.cost->Evaluate(params, r.data() + row, J ? jacobians : nullptr);
    if (J)
      for (size_t k = 0; k < b.start.size(); ++k)
        J->block(row, b.start[k], 3, sizes[k]) =
            Eigen::Map<const Eigen::Matrix<double, 3, Eigen::Dynamic, Eigen::RowMajor>>(
                jacobians[k], 3, sizes[k]);
    row += 3;
  }
  return r;
}

// One least-squares solve from x over the active observations, with the parameters not in
// `free` held constant; `loss` (may be null: plain least squares) on every block. Plain least
// squares minimises Eq. 36, χ² = Σ_k |−g·G·P_k·A − a_k|² (|·| unchanged by Aᵀ), over the exact
// model rather than its first-order expansion, and over both sensors.
Status solve(const Blocks& blocks, const std::vector<bool>& active, const std::vector<int>& free,
             ceres::LossFunction* loss, int max_iterations, Params* x, int* iterations) {
  if (free.empty()) return Status();
  ceres::Problem::Options po;
  po.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  for (const Blocks::Block& b : blocks.block) {
    if (!active[b.observation]) continue;
    std::vector<double*> params;
    for (int start : b.start) params.push_back(x->data() + start);
    problem.AddResidualBlock(b.cost.get(), loss, params);
  }
  // Hold what is not free: whole blocks constant, or a subset of a block.
  for (int start : {kBlockH, kBlockX, kBlockT, int{kTermTF}, kTubeTheta, kHourTheta}) {
    double* block = x->data() + start;
    if (!problem.HasParameterBlock(block)) continue;
    const int size = problem.ParameterBlockSize(block);
    std::vector<int> constant;
    for (int k = 0; k < size; ++k)
      if (std::find(free.begin(), free.end(), start + k) == free.end()) constant.push_back(k);
    if (static_cast<int>(constant.size()) == size)
      problem.SetParameterBlockConstant(block);
    else if (!constant.empty())
      problem.SetManifold(block, new ceres::SubsetManifold(size, constant));
  }

  ceres::Solver::Options so;
  so.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  so.max_num_iterations = max_iterations;
  // Every parameter is an angle of at most a few 1e-2 rad and the noise is ≥ 1e-5 g: stopping
  // at a relative cost change of 1e-12 or a step of 1e-12 rad is far inside the noise. The
  // robust fit only picks the outliers: 1e-8 is enough there.
  so.function_tolerance = loss ? 1e-6 : 1e-12;
  so.parameter_tolerance = loss ? 1e-6 : 1e-12;
  so.gradient_tolerance = 1e-16;
  so.num_threads = 1;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  *iterations += static_cast<int>(summary.iterations.size());
  if (summary.termination_type == ceres::NO_CONVERGENCE)
    return Status(StatusCode::kNotConverged,
                  "the pointing fit did not converge in " + std::to_string(max_iterations) +
                      " iterations; check the reference positions and the latitude");
  if (!summary.IsSolutionUsable() || summary.termination_type != ceres::CONVERGENCE)
    return Status(StatusCode::kNotConverged,
                  "the pointing fit failed: " + summary.message +
                      "; check the reference positions and the latitude");
  return Status();
}

// A noise estimate per channel that outliers do not inflate: 1.4826 · median |r| (the normal
// distribution's MAD about zero), scaled by √(n/(n − p)) as s² is by n/(n − p).
double robust_noise(const Eigen::VectorXd& r, int p) {
  std::vector<double> a(r.size());
  for (int k = 0; k < r.size(); ++k) a[k] = std::abs(r(k));
  std::nth_element(a.begin(), a.begin() + a.size() / 2, a.end());
  const double n = static_cast<double>(r.size());
  return 1.4826 * a[a.size() / 2] * std::sqrt(n / (n - p));
}

// Per observation, the larger of its sensors' |r|²/σ², from the residuals of all observations.
std::vector<double> observation_chi2(const Blocks& blocks, const Eigen::VectorXd& r_all,
                                     double sigma, size_t count) {
  std::vector<double> chi2(count, 0.0);
  for (size_t b = 0; b < blocks.block.size(); ++b) {
    const double c = r_all.segment<3>(3 * static_cast<int>(b)).squaredNorm() / (sigma * sigma);
    double& o = chi2[blocks.block[b].observation];
    o = std::max(o, c);
  }
  return chi2;
}

// Wahba's problem: the rotation R minimising Σ |a_k − b_k·R|², by the SVD of Σ a_kᵀ b_k.
Result<Eigen::Matrix3d> kabsch(const std::vector<Eigen::RowVector3d>& measured,
                               const std::vector<Eigen::RowVector3d>& ideal, const char* what) {
  Eigen::Matrix3d K = Eigen::Matrix3d::Zero();
  for (size_t k = 0; k < measured.size(); ++k) K += measured[k].transpose() * ideal[k];
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(K, Eigen::ComputeFullU | Eigen::ComputeFullV);
  if (svd.singularValues()(1) < 1e-6 * svd.singularValues()(0))
    return Status(
        StatusCode::kInsufficientData,
        std::string("the reference positions give the ") + what +
            " sensor only one direction of gravity; add positions at other " +
            (std::string(what) == "hour-axis" ? "hour angles" : "hour angles and declinations"));
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
  return Eigen::Matrix3d(svd.matrixV() * D * svd.matrixU().transpose());
}

// Why parameter `p` is unobservable, in words, given the free parameters it is tied to.
std::string explain(int p, const std::vector<int>& tied) {
  auto tied_to = [&](int q) {
    for (int t : tied)
      if (t == q) return true;
    return false;
  };
  const bool tube_att = tied_to(kTubeTheta) || tied_to(kTubeTheta + 1) || tied_to(kTubeTheta + 2);
  const bool hour_att = tied_to(kHourTheta) || tied_to(kHourTheta + 1) || tied_to(kHourTheta + 2);
  switch (p) {
    case kTermC:
      return "a rotation of the polar axis about the local vertical, (a, b, c) ∝ (cos φ, 0, sin "
             "φ), "
             "leaves every reading unchanged: no accelerometer can see it (the paper drops c′)";
    case kTermF:
      return "f and c both turn about the polar axis, next to Pt(τ): to first order only c′ = c + "
             "f "
             "is seen, and c′ is tied to a by the invisible rotation about the vertical";
    case kTermE:
    case kTermH:
      if (tube_att)
        return "a rotation about the declination axis commutes with Pd(δ): it cannot be told from "
               "the tube sensor's attitude A (only the product T·A is seen)";
      return "e and h both turn about the declination axis, next to Pd(δ): only e′ = e + h is seen";
    case kTermG:
    case kTermI:
      if (tube_att)
        return "T enters only as the product T·A with the tube sensor's attitude: the fitted A "
               "absorbs it (give a reference attitude to express T·A in these letters)";
      break;
    case kTermA:
      return "a is tied to the hour-angle index by the invisible rotation about the vertical";
    default:
      break;
  }
  if (hour_att) return "absorbed by the hour-axis sensor's attitude A1";
  if (tube_att) return "absorbed by the tube sensor's attitude A";
  return "the reference positions do not constrain it; add positions that cover more sky";
}

MountModel model_of(const MountModel& base, const Params& x) {
  MountModel m = base;
  for (int k = 0; k < kTermCount; ++k) m.terms[k] = x[k];
  m.tube_attitude = exp_so3(Eigen::Vector3d(x[kTubeTheta], x[kTubeTheta + 1], x[kTubeTheta + 2])) *
                    base.tube_attitude;
  m.hour_attitude = exp_so3(Eigen::Vector3d(x[kHourTheta], x[kHourTheta + 1], x[kHourTheta + 2])) *
                    base.hour_attitude;
  return m;
}

// Step 1: the closed-form start, terms zero (Kabsch for each sensor that is not given).
Result<MountModel> closed_form_start(const std::vector<Observation>& obs, const FitOptions& options,
                                     bool hour) {
  MountModel base;
  base.latitude_rad = options.latitude_rad;
  base.has_hour_sensor = hour;
  std::vector<Eigen::RowVector3d> measured, ideal, hour_measured, hour_ideal;
  for (const Observation& o : obs) {
    measured.push_back(o.tube_g.normalized());
    ideal.push_back(vertical_in_optical_frame(base, o.tau_rad, o.delta_rad));
    if (o.has_hour) {
      hour_measured.push_back(o.hour_g.normalized());
      hour_ideal.push_back(vertical_in_mount(base) * hour_matrix(o.tau_rad));
    }
  }
  if (options.fixed_tube_attitude) {
    base.tube_attitude = nearest_rotation(*options.fixed_tube_attitude);
  } else {
    Result<Eigen::Matrix3d> A = kabsch(measured, ideal, "tube");
    if (!A.ok()) return A.status();
    base.tube_attitude = A.value();
  }
  if (hour) {
    Result<Eigen::Matrix3d> A1 = kabsch(hour_measured, hour_ideal, "hour-axis");
    if (!A1.ok()) return A1.status();
    base.hour_attitude = A1.value();
  }
  return base;
}

// Step 2: the gauge. `Jall` is the Jacobian of all kFullCount parameters at the start; returns
// the free parameters in priority order and fills out->unobservable, null_space_dimension.
std::vector<int> choose_gauge(const Eigen::MatrixXd& Jall, const FitOptions& options, bool hour,
                              FitResult* out) {
  std::vector<int> priority;
  if (!options.fixed_tube_attitude)
    for (int k = 0; k < 3; ++k) priority.push_back(kTubeTheta + k);
  if (hour)
    for (int k = 0; k < 3; ++k) priority.push_back(kHourTheta + k);
  for (int t : {kTermB, kTermA, kTermD, kTermF, kTermC, kTermE, kTermH, kTermG, kTermI, kTermTF})
    if (options.candidate[t]) priority.push_back(t);
  const int n = static_cast<int>(Jall.rows());
  auto columns = [&](const std::vector<int>& which) {
    Eigen::MatrixXd J(n, static_cast<int>(which.size()));
    for (size_t j = 0; j < which.size(); ++j) J.col(static_cast<int>(j)) = Jall.col(which[j]);
    return J;
  };
  {
    Eigen::JacobiSVD<Eigen::MatrixXd> all(columns(priority));
    const Eigen::VectorXd sv = all.singularValues();
    for (int k = 0; k < sv.size(); ++k)
      if (sv(k) < options.rank_tolerance * sv(0)) ++out->null_space_dimension;
  }
  std::vector<int> free;
  for (int candidate : priority) {
    std::vector<int> trial = free;
    trial.push_back(candidate);
    Eigen::JacobiSVD<Eigen::MatrixXd> svd(columns(trial));
    const Eigen::VectorXd s = svd.singularValues();
    if (s(s.size() - 1) >= options.rank_tolerance * s(0)) {
      free = trial;
      continue;
    }
    // Unobservable: express its column through the free ones.
    const Eigen::VectorXd beta = columns(free).colPivHouseholderQr().solve(Jall.col(candidate));
    Unobservable u;
    u.parameter = parameter_name(candidate);
    std::vector<int> tied;
    for (int j = 0; j < beta.size(); ++j) {
      if (std::abs(beta(j)) < 1e-3) continue;
      char buf[64];
      std::snprintf(buf, sizeof buf, "%s%+.3g·%s", u.equals.empty() ? "" : " ", beta(j),
                    parameter_name(free[j]).c_str());
      u.equals += buf;
      tied.push_back(free[j]);
    }
    if (u.equals.empty()) u.equals = "0 (no effect on any reading)";
    u.why = explain(candidate, tied);
    out->unobservable.push_back(u);
  }
  return free;
}

// The answer of steps 3-4: parameters and the observations kept.
struct Estimate {
  Params x{};
  std::vector<bool> active;
  std::vector<double> chi2;  // per observation, against `sigma`
  double sigma = 0;          // noise of the final least-squares fit, sqrt(RSS / (n − p))
  Eigen::VectorXd r;         // residuals of all observations at x
  Eigen::MatrixXd J;         // their Jacobian, all kFullCount columns
  int iterations = 0;
};

// s = sqrt(RSS / (n − p)) of the active observations, and every observation's χ²: the larger
// over its sensors of the studentized residual r_bᵀ·V_b⁻¹·r_b / s², V_b the covariance of the
// sensor's residual over σ². For an observation in the fit V_b = I − J_b·C·J_bᵀ, C = (JᵀJ)⁻¹.
// One left out is judged as if it were put back: its prediction residual r_k has
// V_k = I + J_k·C·J_kᵀ, putting it back would add r_kᵀ·V_k⁻¹·r_k to the RSS and its channels to
// n, and its sensors' residuals would shrink by exactly that V. So an observation's verdict
// does not depend on whether it is in or out, and the χ² is χ²₃ under the noise in both cases.
void score(const Blocks& blocks, const std::vector<int>& free, Estimate* e) {
  const size_t count = e->active.size();
  e->r = evaluate(blocks, std::vector<bool>(count, true), e->x, &e->J);
  const Eigen::VectorXd& r_all = e->r;
  const Eigen::MatrixXd& Jfull = e->J;
  const int p = static_cast<int>(free.size());
  Eigen::MatrixXd J(Jfull.rows(), p);
  for (int j = 0; j < p; ++j) J.col(j) = Jfull.col(free[j]);
  // The rows of each observation: its blocks are consecutive.
  std::vector<int> first_row(count, -1), rows(count, 0);
  for (size_t b = 0; b < blocks.block.size(); ++b) {
    const int k = blocks.block[b].observation;
    if (first_row[k] < 0) first_row[k] = 3 * static_cast<int>(b);
    rows[k] += 3;
  }
  Eigen::MatrixXd JtJ = Eigen::MatrixXd::Zero(p, p);
  double rss = 0;
  int n = 0;
  for (size_t k = 0; k < count; ++k) {
    if (!e->active[k]) continue;
    const auto Jk = J.middleRows(first_row[k], rows[k]);
    JtJ += Jk.transpose() * Jk;
    rss += r_all.segment(first_row[k], rows[k]).squaredNorm();
    n += rows[k];
  }
  e->sigma = std::sqrt(rss / (n - p));
  const Eigen::MatrixXd C = JtJ.ldlt().solve(Eigen::MatrixXd::Identity(p, p));
  e->chi2.assign(count, 0.0);
  for (size_t k = 0; k < count; ++k) {
    const auto Jk = J.middleRows(first_row[k], rows[k]);
    const auto rk = r_all.segment(first_row[k], rows[k]);
    const Eigen::MatrixXd Hk = Jk * C * Jk.transpose();
    const double sign = e->active[k] ? -1.0 : 1.0;
    double s2 = e->sigma * e->sigma;
    if (!e->active[k]) {
      const Eigen::MatrixXd Vk = Eigen::MatrixXd::Identity(rows[k], rows[k]) + Hk;
      s2 = (rss + rk.dot(Vk.ldlt().solve(rk))) / (n + rows[k] - p);
    }
    for (int b = 0; b < rows[k]; b += 3) {
      const Eigen::Matrix3d V = Eigen::Matrix3d::Identity() + sign * Hk.block<3, 3>(b, b);
      // A direction the fit follows exactly (leverage 1) carries no residual: leave it out.
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(V);
      const Eigen::Vector3d z = es.eigenvectors().transpose() * rk.segment<3>(b);
      double chi2 = 0;
      for (int i = 0; i < 3; ++i)
        if (es.eigenvalues()(i) > 1e-9) chi2 += z(i) * z(i) / es.eigenvalues()(i);
      if (s2 > 0) e->chi2[k] = std::max(e->chi2[k], chi2 / s2);  // s = 0: readings without noise
    }
  }
}

// Steps 3-4: least squares; with reject_outliers, a robust fit flags the outliers and least
// squares is redone without them until the set left out is stable.
Result<Estimate> estimate(const Blocks& blocks, const std::vector<int>& free,
                          const FitOptions& options, size_t count) {
  const int p = static_cast<int>(free.size());
  Estimate e;
  e.active.assign(count, true);
  if (Status st =
          solve(blocks, e.active, free, nullptr, options.max_iterations, &e.x, &e.iterations);
      !st.ok())
    return st;
  score(blocks, free, &e);
  if (!options.reject_outliers) return e;
  const Estimate first = e;  // least squares on all: the answer again if nothing is left out

  std::vector<double> chi2 = e.chi2;
  bool least_squares = true;  // whether e.x is the least-squares answer for e.active
  const double c = options.loss_scale * robust_noise(e.r, p);
  if (options.loss != FitOptions::Loss::kNone && c > 0) {
    std::unique_ptr<ceres::LossFunction> loss;
    if (options.loss == FitOptions::Loss::kHuber)
      loss = std::make_unique<ceres::HuberLoss>(c);
    else
      loss = std::make_unique<ceres::CauchyLoss>(c);
    if (Status st =
            solve(blocks, e.active, free, loss.get(), options.max_iterations, &e.x, &e.iterations);
        !st.ok())
      return st;
    const std::vector<bool> all(count, true);
    const Eigen::VectorXd r = evaluate(blocks, all, e.x, nullptr);
    chi2 = observation_chi2(blocks, r, robust_noise(r, p), count);
    least_squares = false;
  }
  // Leave out what is flagged, refit, flag again against the new noise. Refuse to leave out
  // more than half: then the model or the latitude is wrong, not the references.
  const size_t min_kept = std::max<size_t>(3, (count + 1) / 2);
  for (int round = 0; round < 10; ++round) {
    std::vector<bool> keep(count);
    size_t kept = 0;
    for (size_t k = 0; k < count; ++k) kept += (keep[k] = chi2[k] <= options.outlier_chi2);
    if (kept < min_kept || blocks.channels_of(keep) <= p) keep.assign(count, true);
    if (keep == e.active && least_squares) break;
    if (std::find(keep.begin(), keep.end(), false) == keep.end()) {
      const int iterations = e.iterations;
      e = first;
      e.iterations = iterations;
      least_squares = true;
      chi2 = e.chi2;
      continue;
    }
    e.active = keep;
    if (Status st =
            solve(blocks, e.active, free, nullptr, options.max_iterations, &e.x, &e.iterations);
        !st.ok())
      return st;
    least_squares = true;
    score(blocks, free, &e);
    chi2 = e.chi2;
  }
  return e;
}

}  // namespace

Result<FitResult> fit_pointing(const std::vector<Observation>& obs, const FitOptions& options) {
  if (obs.size() < 3)
    return Status(
        StatusCode::kInsufficientData,
        "the pointing fit needs at least 3 reference positions, got " + std::to_string(obs.size()));
  if (std::abs(options.latitude_rad) > 89.0 * units::kDeg)
    return Status(StatusCode::kInvalidInput,
                  "latitude within 1 degree of a pole: an equatorial mount has no stripe there");
  bool any_hour = false, all_hour = true;
  for (size_t k = 0; k < obs.size(); ++k) {
    const Observation& o = obs[k];
    const bool finite = std::isfinite(o.tau_rad) && std::isfinite(o.delta_rad) &&
                        o.tube_g.allFinite() && (!o.has_hour || o.hour_g.allFinite());
    if (!finite || o.tube_g.norm() < 0.5 || o.tube_g.norm() > 1.5 ||
        (o.has_hour && (o.hour_g.norm() < 0.5 || o.hour_g.norm() > 1.5)))
      return Status(StatusCode::kInvalidInput,
                    "observation " + std::to_string(k + 1) +
                        ": a reading is not finite or not near 1 g; are the readings calibrated?");
    any_hour |= o.has_hour;
    all_hour &= o.has_hour;
  }
  if (any_hour && !all_hour)
    return Status(StatusCode::kInvalidInput,
                  "some observations have an hour-axis reading and some do not; give all or none");

  // 1. Closed-form start (terms zero).
  Result<MountModel> start = closed_form_start(obs, options, any_hour);
  if (!start.ok()) return start.status();
  MountModel base = start.value();
  const bool flexure = options.candidate[kTermTF];

  // 2. Gauge: candidates in priority order, kept if they add a direction.
  FitResult out;
  std::vector<int> free;
  {
    Eigen::MatrixXd Jall;
    evaluate(make_blocks(obs, base, flexure, TubeSide::kAll), std::vector<bool>(obs.size(), true),
             Params{}, &Jall);
    free = choose_gauge(Jall, options, any_hour, &out);
  }
  // One of T and θ is free (see kBlockT); all five blocks only if a rank tolerance of 0 kept
  // both.
  const auto any_free = [&](int start) {
    return std::any_of(free.begin(), free.end(),
                       [&](int k) { return k >= start && k < start + 3; });
  };
  const TubeSide side = !any_free(kBlockT)      ? TubeSide::kTheta
                        : !any_free(kTubeTheta) ? TubeSide::kT
                                                : TubeSide::kAll;
  const Blocks blocks = make_blocks(obs, base, flexure, side);
  const int p = static_cast<int>(free.size());
  const int n_all = blocks.channels_of(std::vector<bool>(obs.size(), true));
  if (n_all <= p)
    return Status(StatusCode::kInsufficientData,
                  "the fit has " + std::to_string(p) + " free parameters but only " +
                      std::to_string(n_all) + " channels; add reference positions");

  // 3-4. Least squares, without the outliers.
  Result<Estimate> fitted = estimate(blocks, free, options, obs.size());
  if (!fitted.ok()) return fitted.status();
  Estimate& e = fitted.value();
  out.iterations = e.iterations;

  // 5. Statistics over the observations kept, from the Jacobian at the answer. The attitudes
  // are folded into the model (θ = 0 at the answer) and their uncertainties are those of a
  // left increment there, A = exp(δ)·A_fit: exp(θ + dθ) = exp(J_l(θ)·dθ)·exp(θ) to first
  // order, so d r/d δ = d r/d θ · J_l(θ)⁻¹.
  Eigen::MatrixXd Jfull = e.J;
  for (int start : {kTubeTheta, kHourTheta}) {
    const Eigen::Vector3d theta(e.x[start], e.x[start + 1], e.x[start + 2]);
    Jfull.middleCols<3>(start) = Jfull.middleCols<3>(start) * left_jacobian_so3(theta).inverse();
  }
  base = model_of(base, e.x);
  for (int k = kTubeTheta; k < kFullCount; ++k) e.x[k] = 0;
  const int n = blocks.channels_of(e.active);
  Eigen::MatrixXd J(n, p);
  Eigen::VectorXd r(n);
  for (size_t b = 0, row = 0; b < blocks.block.size(); ++b) {
    if (!e.active[blocks.block[b].observation]) continue;
    const int from = 3 * static_cast<int>(b);
    r.segment<3>(row) = e.r.segment<3>(from);
    for (int j = 0; j < p; ++j) J.block<3, 1>(row, j) = Jfull.block<3, 1>(from, free[j]);
    row += 3;
  }
  const Eigen::MatrixXd JtJ = J.transpose() * J;
  {
    // The gauge made J full rank on all references; without the outliers it may not be. The
    // singular values of J are the square roots of JᵀJ's eigenvalues (resolved far below
    // rank_tolerance²: their rounding is ≈ 1e-16 of the largest).
    const Eigen::VectorXd ev = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(JtJ).eigenvalues();
    if (p > 0 && ev(0) < options.rank_tolerance * options.rank_tolerance * ev(p - 1))
      return Status(StatusCode::kInsufficientData,
                    "without the " +
                        std::to_string(std::count(e.active.begin(), e.active.end(), false)) +
                        " outliers the reference positions no longer constrain every "
                        "parameter; add positions that cover more sky");
  }
  const double cost = r.squaredNorm();
  out.channels = n;
  out.rms_g = std::sqrt(cost / n);
  out.noise_g = std::sqrt(cost / (n - p));
  out.bic = n * std::log(cost / n) + p * std::log(static_cast<double>(n));
  const Eigen::MatrixXd cov =
      out.noise_g * out.noise_g * JtJ.ldlt().solve(Eigen::MatrixXd::Identity(p, p));
  out.correlation.resize(p, p);
  for (int a = 0; a < p; ++a)
    for (int b = 0; b < p; ++b)
      out.correlation(a, b) = cov(a, b) / std::sqrt(cov(a, a) * cov(b, b));

  MountModel model = base;
  model.noise_g = out.noise_g;
  for (int j = 0; j < p; ++j) {
    ParameterEstimate est;
    est.name = parameter_name(free[j]);
    est.value = e.x[free[j]];
    est.sigma = std::sqrt(cov(j, j));
    if (free[j] < kTermCount) {
      est.tpoint = term_info(free[j]).tpoint;
      model.fitted[free[j]] = true;
      model.sigma[free[j]] = est.sigma;
    }
    out.free.push_back(est);
  }
  for (const Unobservable& u : out.unobservable)
    model.fit.gauge.push_back(u.parameter + " = 0 (equals " + u.equals + "): " + u.why);
  model.fit.observations = static_cast<int>(std::count(e.active.begin(), e.active.end(), true));
  model.fit.parameters = p;
  model.fit.rms_g = out.rms_g;
  model.fit.noise_g = out.noise_g;
  model.fit.bic = out.bic;

  // Per-observation residuals of every observation, from model.h's equations; they must agree
  // with the templated copy that was fitted.
  const Eigen::VectorXd& r_all = e.r;
  int row = 0;
  for (size_t k = 0; k < obs.size(); ++k) {
    const Observation& o = obs[k];
    ObservationResidual res;
    res.tube_g = o.tube_g - tube_reading(model, o.tau_rad, o.delta_rad);
    PLUMB_CHECK((res.tube_g - r_all.segment<3>(row).transpose()).norm() < 1e-12);
    row += 3;
    res.tube_arcsec = res.tube_g.norm() / kArcsec;
    if (o.has_hour) {
      res.hour_g = o.hour_g - hour_reading(model, o.tau_rad);
      PLUMB_CHECK((res.hour_g - r_all.segment<3>(row).transpose()).norm() < 1e-12);
      row += 3;
      res.hour_arcsec = res.hour_g.norm() / kArcsec;
    }
    res.chi2 = e.chi2[k];
    res.outlier = res.chi2 > options.outlier_chi2;
    if (!e.active[k]) out.excluded.push_back(static_cast<int>(k));
    out.residuals.push_back(res);
  }

  // The paper's letters for T·A against a reference attitude.
  if (options.reference_attitude && !options.fixed_tube_attitude) {
    const Eigen::Matrix3d Tm =
        model.T() * model.tube_attitude * nearest_rotation(*options.reference_attitude).transpose();
    const Eigen::Vector3d w = log_so3(Tm);
    // θ perturbs A on the left: exp(w + J_l(w)⁻¹ θ) = exp(θ)·exp(w) to first order.
    Eigen::Matrix3d cov_theta = Eigen::Matrix3d::Zero();
    std::array<int, 3> idx{-1, -1, -1};
    for (int j = 0; j < p; ++j)
      if (free[j] >= kTubeTheta && free[j] < kHourTheta) idx[free[j] - kTubeTheta] = j;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b)
        if (idx[a] >= 0 && idx[b] >= 0) cov_theta(a, b) = cov(idx[a], idx[b]);
    const Eigen::Matrix3d Jinv = left_jacobian_so3(w).inverse();
    const Eigen::Matrix3d cov_w = Jinv * cov_theta * Jinv.transpose();
    out.has_reference_view = true;
    out.g = w(0);
    out.e_prime = w(1) + model.terms[kTermE];
    out.i = w(2);
    out.g_sigma = std::sqrt(cov_w(0, 0));
    out.e_prime_sigma = std::sqrt(cov_w(1, 1));
    out.i_sigma = std::sqrt(cov_w(2, 2));
  }
  out.model = model;
  return out;
}

}  // namespace plumb::mount
