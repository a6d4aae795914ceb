#include "mount/fit.h"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <cmath>
#include <cstdio>
#include <numbers>

#include "mount/rotation.h"

namespace plumb::mount {
namespace {

constexpr double kArcsec = std::numbers::pi / 180.0 / 3600.0;
// Full parameter space: the terms, then the tube attitude θ (3), then the hour attitude θ1 (3).
constexpr int kTubeTheta = kTermCount;
constexpr int kHourTheta = kTermCount + 3;
constexpr int kFullCount = kTermCount + 6;

std::string parameter_name(int p) {
  if (p < kTermCount) return term_info(p).letter;
  static const char* axes[] = {"x", "y", "z"};
  if (p < kHourTheta) return std::string("A.") + axes[p - kTubeTheta];
  return std::string("A1.") + axes[p - kHourTheta];
}

// The state of the fit: a base model plus attitude increments.
struct State {
  MountModel base;
  Eigen::Matrix<double, kFullCount, 1> p = Eigen::Matrix<double, kFullCount, 1>::Zero();

  MountModel model() const {
    MountModel m = base;
    for (int k = 0; k < kTermCount; ++k) m.terms[k] = p(k);
    m.tube_attitude = exp_so3(p.segment<3>(kTubeTheta)) * base.tube_attitude;
    m.hour_attitude = exp_so3(p.segment<3>(kHourTheta)) * base.hour_attitude;
    return m;
  }
};

int channel_count(const std::vector<Observation>& obs) {
  int n = 0;
  for (const Observation& o : obs) n += o.has_hour ? 6 : 3;
  return n;
}

// measured − model for every channel, observation by observation (tube, then hour).
Eigen::VectorXd residuals(const MountModel& m, const std::vector<Observation>& obs, int n) {
  Eigen::VectorXd r(n);
  int row = 0;
  for (const Observation& o : obs) {
    r.segment<3>(row) = (o.tube_g - tube_reading(m, o.tau_rad, o.delta_rad)).transpose();
    row += 3;
    if (o.has_hour) {
      r.segment<3>(row) = (o.hour_g - hour_reading(m, o.tau_rad)).transpose();
      row += 3;
    }
  }
  return r;
}

// Central differences of the residuals with respect to the parameters in `which`. The model is
// smooth and every parameter is an angle near zero, so a fixed step of 1e-6 rad gives about
// 1e-12 relative accuracy, far below the noise.
Eigen::MatrixXd jacobian(const State& s, const std::vector<int>& which,
                         const std::vector<Observation>& obs, int n) {
  constexpr double h = 1e-6;
  Eigen::MatrixXd J(n, static_cast<int>(which.size()));
  for (size_t c = 0; c < which.size(); ++c) {
    State plus = s, minus = s;
    plus.p(which[c]) += h;
    minus.p(which[c]) -= h;
    J.col(static_cast<int>(c)) =
        (residuals(plus.model(), obs, n) - residuals(minus.model(), obs, n)) / (2 * h);
  }
  return J;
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

}  // namespace

Result<FitResult> fit_pointing(const std::vector<Observation>& obs, const FitOptions& options) {
  if (obs.size() < 3)
    return Status(
        StatusCode::kInsufficientData,
        "the pointing fit needs at least 3 reference positions, got " + std::to_string(obs.size()));
  if (std::abs(options.latitude_rad) > 89.0 * std::numbers::pi / 180.0)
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
  const int n = channel_count(obs);

  // 1. Closed-form start (terms zero).
  State state;
  state.base.latitude_rad = options.latitude_rad;
  state.base.has_hour_sensor = any_hour;
  {
    std::vector<Eigen::RowVector3d> measured, ideal, hour_measured, hour_ideal;
    for (const Observation& o : obs) {
      measured.push_back(o.tube_g.normalized());
      ideal.push_back(vertical_in_optical_frame(state.base, o.tau_rad, o.delta_rad));
      if (o.has_hour) {
        hour_measured.push_back(o.hour_g.normalized());
        hour_ideal.push_back(vertical_in_mount(state.base) * hour_matrix(o.tau_rad));
      }
    }
    if (options.fixed_tube_attitude) {
      state.base.tube_attitude = nearest_rotation(*options.fixed_tube_attitude);
    } else {
      Result<Eigen::Matrix3d> A = kabsch(measured, ideal, "tube");
      if (!A.ok()) return A.status();
      state.base.tube_attitude = A.value();
    }
    if (any_hour) {
      Result<Eigen::Matrix3d> A1 = kabsch(hour_measured, hour_ideal, "hour-axis");
      if (!A1.ok()) return A1.status();
      state.base.hour_attitude = A1.value();
    }
  }

  // 2. Gauge: candidates in priority order, kept if they add a direction.
  std::vector<int> priority;
  if (!options.fixed_tube_attitude)
    for (int k = 0; k < 3; ++k) priority.push_back(kTubeTheta + k);
  if (any_hour)
    for (int k = 0; k < 3; ++k) priority.push_back(kHourTheta + k);
  for (int t : {kTermB, kTermA, kTermD, kTermF, kTermC, kTermE, kTermH, kTermG, kTermI, kTermTF})
    if (options.candidate[t]) priority.push_back(t);
  FitResult out;
  std::vector<int> free;
  {
    const Eigen::MatrixXd Jall = jacobian(state, priority, obs, n);
    Eigen::JacobiSVD<Eigen::MatrixXd> all(Jall);
    const Eigen::VectorXd sv = all.singularValues();
    for (int k = 0; k < sv.size(); ++k)
      if (sv(k) < options.rank_tolerance * sv(0)) ++out.null_space_dimension;
    std::vector<int> cols;
    for (size_t c = 0; c < priority.size(); ++c) {
      std::vector<int> trial = cols;
      trial.push_back(static_cast<int>(c));
      Eigen::MatrixXd Jt(n, static_cast<int>(trial.size()));
      for (size_t j = 0; j < trial.size(); ++j) Jt.col(static_cast<int>(j)) = Jall.col(trial[j]);
      Eigen::JacobiSVD<Eigen::MatrixXd> svd(Jt);
      const Eigen::VectorXd s = svd.singularValues();
      if (s(s.size() - 1) >= options.rank_tolerance * s(0)) {
        cols = trial;
        continue;
      }
      // Unobservable: express its column through the free ones.
      Eigen::MatrixXd Jf(n, static_cast<int>(cols.size()));
      for (size_t j = 0; j < cols.size(); ++j) Jf.col(static_cast<int>(j)) = Jall.col(cols[j]);
      const Eigen::VectorXd beta = Jf.colPivHouseholderQr().solve(Jall.col(static_cast<int>(c)));
      Unobservable u;
      u.parameter = parameter_name(priority[c]);
      std::vector<int> tied;
      for (int j = 0; j < beta.size(); ++j) {
        if (std::abs(beta(j)) < 1e-3) continue;
        char buf[64];
        std::snprintf(buf, sizeof buf, "%s%+.3g·%s", u.equals.empty() ? "" : " ", beta(j),
                      parameter_name(priority[cols[j]]).c_str());
        u.equals += buf;
        tied.push_back(priority[cols[j]]);
      }
      if (u.equals.empty()) u.equals = "0 (no effect on any reading)";
      u.why = explain(priority[c], tied);
      out.unobservable.push_back(u);
    }
    for (int c : cols) free.push_back(priority[c]);
  }
  const int p = static_cast<int>(free.size());
  if (n <= p)
    return Status(StatusCode::kInsufficientData,
                  "the fit has " + std::to_string(p) + " free parameters but only " +
                      std::to_string(n) + " channels; add reference positions");

  // 3. Levenberg-Marquardt.
  Eigen::VectorXd r = residuals(state.model(), obs, n);
  double cost = r.squaredNorm();
  double lambda = 1e-3;
  bool converged = false;
  for (int it = 0; it < options.max_iterations; ++it) {
    out.iterations = it + 1;
    const Eigen::MatrixXd J = jacobian(state, free, obs, n);
    // r = measured − model, so d r/d p = −d model/d p = J; the step solves J δ ≈ −r.
    const Eigen::MatrixXd JtJ = J.transpose() * J;
    const Eigen::VectorXd g = J.transpose() * r;
    bool improved = false;
    for (int tries = 0; tries < 20; ++tries) {
      Eigen::MatrixXd Am = JtJ;
      Am.diagonal() += lambda * JtJ.diagonal();
      const Eigen::VectorXd step = Am.ldlt().solve(-g);
      State trial = state;
      for (int j = 0; j < p; ++j) trial.p(free[j]) += step(j);
      const Eigen::VectorXd rt = residuals(trial.model(), obs, n);
      const double ct = rt.squaredNorm();
      if (ct <= cost) {
        const double decrease = cost - ct;
        state = trial;
        r = rt;
        cost = ct;
        lambda = std::max(lambda / 10, 1e-12);
        improved = true;
        if (decrease <= 1e-14 * cost || step.norm() < 1e-13) converged = true;
        break;
      }
      lambda *= 10;
    }
    if (!improved) converged = true;  // no step lowers the cost: at the minimum to rounding
    if (converged) break;
  }
  if (!converged)
    return Status(StatusCode::kNotConverged,
                  "the pointing fit did not converge in " + std::to_string(options.max_iterations) +
                      " iterations; check the reference positions and the latitude");

  // Fold the attitude increments into the base so that θ = 0 at the answer.
  {
    MountModel m = state.model();
    state.base.tube_attitude = m.tube_attitude;
    state.base.hour_attitude = m.hour_attitude;
    state.p.segment<3>(kTubeTheta).setZero();
    state.p.segment<3>(kHourTheta).setZero();
  }

  // 4. Statistics.
  const Eigen::MatrixXd J = jacobian(state, free, obs, n);
  out.channels = n;
  out.rms_g = std::sqrt(cost / n);
  out.noise_g = std::sqrt(cost / (n - p));
  out.bic = n * std::log(cost / n) + p * std::log(static_cast<double>(n));
  const Eigen::MatrixXd cov =
      out.noise_g * out.noise_g * (J.transpose() * J).ldlt().solve(Eigen::MatrixXd::Identity(p, p));
  out.correlation.resize(p, p);
  for (int a = 0; a < p; ++a)
    for (int b = 0; b < p; ++b)
      out.correlation(a, b) = cov(a, b) / std::sqrt(cov(a, a) * cov(b, b));

  MountModel model = state.model();
  model.noise_g = out.noise_g;
  for (int j = 0; j < p; ++j) {
    ParameterEstimate e;
    e.name = parameter_name(free[j]);
    e.value = state.p(free[j]);
    e.sigma = std::sqrt(cov(j, j));
    if (free[j] < kTermCount) {
      e.tpoint = term_info(free[j]).tpoint;
      model.fitted[free[j]] = true;
      model.sigma[free[j]] = e.sigma;
    }
    out.free.push_back(e);
  }
  for (const Unobservable& u : out.unobservable)
    model.fit.gauge.push_back(u.parameter + " = 0 (equals " + u.equals + "): " + u.why);
  model.fit.observations = static_cast<int>(obs.size());
  model.fit.parameters = p;
  model.fit.rms_g = out.rms_g;
  model.fit.noise_g = out.noise_g;
  model.fit.bic = out.bic;

  // Per-observation residuals and outliers.
  int row = 0;
  const double s2 = out.noise_g * out.noise_g;
  for (const Observation& o : obs) {
    ObservationResidual res;
    res.tube_g = r.segment<3>(row).transpose();
    row += 3;
    res.tube_arcsec = res.tube_g.norm() / kArcsec;
    res.outlier = res.tube_g.squaredNorm() / s2 > options.outlier_chi2;
    if (o.has_hour) {
      res.hour_g = r.segment<3>(row).transpose();
      row += 3;
      res.hour_arcsec = res.hour_g.norm() / kArcsec;
      res.outlier |= res.hour_g.squaredNorm() / s2 > options.outlier_chi2;
    }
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
