#include "selfcal/hour_model.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <complex>
#include <nlohmann/json.hpp>

#include "core/rotation.h"

namespace plumb::selfcal {
namespace {

using json = nlohmann::json;

Status bad(const std::string& m) { return Status(StatusCode::kInvalidInput, m); }

// The row of the design matrix at θ: (1, cos θ, sin θ, ..., cos Kθ, sin Kθ).
Eigen::RowVectorXd basis(double theta, int order) {
  Eigen::RowVectorXd g(2 * order + 1);
  g(0) = 1;
  for (int k = 1; k <= order; ++k) {
    g(2 * k - 1) = std::cos(k * theta);
    g(2 * k) = std::sin(k * theta);
  }
  return g;
}

// |∂θ/∂raw|: θ = atan2(q_y, q_x) with q = ((r − c)·P − q0)·W.
double theta_gradient(const HourModel& m, const Eigen::RowVector3d& raw) {
  const Eigen::RowVector2d q = ((raw - m.center) * m.plane - m.q0) * m.whiten;
  const Eigen::RowVector2d dq(-q(1), q(0));
  const Eigen::Vector3d g = m.plane * m.whiten * (dq / q.squaredNorm()).transpose();
  return g.norm();
}

struct Linear {
  Eigen::VectorXd x;  // (δτ0, α_1, β_1, ...)
  Eigen::MatrixXd cov;
  bool ok = false;
};

// Weighted least squares of y on the basis at θ, over the samples where use[i].
Linear solve_linear(const std::vector<double>& theta, const std::vector<double>& y,
                    const std::vector<double>& var, const std::vector<bool>& use, int order) {
  const int p = 2 * order + 1;
  Eigen::MatrixXd n = Eigen::MatrixXd::Zero(p, p);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(p);
  int count = 0;
  for (size_t i = 0; i < theta.size(); ++i) {
    if (!use[i]) continue;
    const Eigen::RowVectorXd g = basis(theta[i], order);
    n += g.transpose() * g / var[i];
    b += g.transpose() * y[i] / var[i];
    ++count;
  }
  Linear out;
  if (count < p + 2) return out;
  Eigen::LDLT<Eigen::MatrixXd> ldlt(n);
  if (ldlt.info() != Eigen::Success || ldlt.vectorD().minCoeff() <= 1e-12 * n.trace()) return out;
  out.x = ldlt.solve(b);
  out.cov = ldlt.solve(Eigen::MatrixXd::Identity(p, p));
  out.ok = true;
  return out;
}

// The model variance σ_m² (≥ 0) for which Σ r²/(v + σ_m²) = dof, by bisection.
double model_variance(const std::vector<double>& r, const std::vector<double>& v,
                      const std::vector<bool>& use, int dof) {
  auto chi2 = [&](double m) {
    double s = 0;
    for (size_t i = 0; i < r.size(); ++i)
      if (use[i]) s += r[i] * r[i] / (v[i] + m);
    return s;
  };
  if (dof <= 0 || chi2(0) <= dof) return 0;
  double lo = 0, hi = 1;
  while (chi2(hi) > dof) hi *= 4;
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + hi);
    (chi2(mid) > dof ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

struct Fitted {
  Linear lin;
  double model_var = 0;
  double chi2 = 0;
  int n = 0;
};

// The fit at one order on the samples `use`: weights 1/(declared + σ_m²), σ_m² re-estimated
// from the residuals twice.
Fitted fit_order(const std::vector<double>& theta, const std::vector<double>& y,
                 const std::vector<double>& var, const std::vector<bool>& use, int order) {
  Fitted f;
  std::vector<double> v = var;
  for (int pass = 0; pass < 3; ++pass) {
    f.lin = solve_linear(theta, y, v, use, order);
    if (!f.lin.ok) return f;
    std::vector<double> r(theta.size(), 0);
    f.n = 0;
    for (size_t i = 0; i < theta.size(); ++i) {
      if (!use[i]) continue;
      r[i] = y[i] - basis(theta[i], order).dot(f.lin.x);
      ++f.n;
    }
    f.model_var = model_variance(r, var, use, f.n - (2 * order + 1));
    for (size_t i = 0; i < v.size(); ++i) v[i] = var[i] + f.model_var;
    if (pass == 2) {
      f.chi2 = 0;
      for (size_t i = 0; i < r.size(); ++i)
        if (use[i]) f.chi2 += r[i] * r[i] / v[i];
    }
  }
  return f;
}

}  // namespace

double HourModel::theta(const Eigen::RowVector3d& raw, double* radius) const {
  const Eigen::RowVector2d q = ((raw - center) * plane - q0) * whiten;
  if (radius) *radius = q.norm();
  return std::atan2(q(1), q(0));
}

HourEstimate HourModel::estimate(const Eigen::RowVector3d& raw, double raw_sem) const {
  HourEstimate e;
  double radius = 0;
  e.theta_rad = theta(raw, &radius);
  e.off_circle = std::abs(radius - 1);
  const Eigen::RowVectorXd g = basis(e.theta_rad, order);
  double tau = sense * e.theta_rad + tau0_rad;
  double slope = sense;  // dτ/dθ
  for (int k = 1; k <= order; ++k) {
    tau += harmonics(2 * k - 2) * g(2 * k - 1) + harmonics(2 * k - 1) * g(2 * k);
    slope += k * (-harmonics(2 * k - 2) * g(2 * k) + harmonics(2 * k - 1) * g(2 * k - 1));
  }
  e.tau_rad = wrap_pi(tau);
  const double model_var = g.dot(covariance * g.transpose()) + model_sigma_rad * model_sigma_rad;
  e.model_sigma_rad = std::sqrt(std::max(0.0, model_var));
  const double reading = std::abs(slope) * raw_sem * theta_gradient(*this, raw);
  e.sigma_rad = std::sqrt(e.model_sigma_rad * e.model_sigma_rad + reading * reading);
  return e;
}

Result<HourModel> fit_hour_model(const std::vector<HourSample>& samples,
                                 const HourFitOptions& options) {
  const size_t n = samples.size();
  if (n < 12)
    return Status(StatusCode::kInsufficientData,
                  "the hour-axis sensor has " + std::to_string(n) +
                      " readings; its model of tau needs at least 12");
  for (size_t i = 0; i < n; ++i) {
    const HourSample& s = samples[i];
    if (!s.raw.allFinite() || !std::isfinite(s.tau_rad) || !(s.tau_sigma_rad > 0) ||
        !(s.raw_sem >= 0))
      return bad("hour sample " + std::to_string(i) +
                 ": a non-finite reading or tau, or a sigma <= 0");
  }
  HourModel m;
  m.samples = static_cast<int>(n);
  // 1. The plane: the mean and the two principal directions.
  for (const HourSample& s : samples) m.center += s.raw;
  m.center /= static_cast<double>(n);
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const HourSample& s : samples) {
    const Eigen::RowVector3d d = s.raw - m.center;
    scatter += d.transpose() * d;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(scatter);
  m.plane.col(0) = es.eigenvectors().col(2);
  m.plane.col(1) = es.eigenvectors().col(1);
  const double scale = std::sqrt(es.eigenvalues()(2) / static_cast<double>(n));
  if (!(scale > 0) || es.eigenvalues()(1) < 1e-6 * es.eigenvalues()(2))
    return Status(StatusCode::kInsufficientData,
                  "the hour-axis sensor's readings lie on a line, not round a circle; the "
                  "campaign needs its tau sweeps");
  // 2. The ellipse, A x² + B xy + C y² + D x + E y = 1 on coordinates scaled to about ±1.
  Eigen::MatrixXd design(n, 5);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::RowVector2d p = (samples[i].raw - m.center) * m.plane / scale;
    design.row(i) << p(0) * p(0), p(0) * p(1), p(1) * p(1), p(0), p(1);
  }
  const Eigen::VectorXd conic =
      design.colPivHouseholderQr().solve(Eigen::VectorXd::Ones(static_cast<Eigen::Index>(n)));
  Eigen::Matrix2d quad;
  quad << conic(0), 0.5 * conic(1), 0.5 * conic(1), conic(2);
  const Eigen::RowVector2d lin(conic(3), conic(4));
  const Eigen::RowVector2d q0 = -0.5 * lin * quad.inverse();
  const double k = 1 + q0.dot(q0 * quad);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> qs(quad / k);
  if (!(qs.eigenvalues().minCoeff() > 0))
    return Status(StatusCode::kInsufficientData,
                  "the hour-axis sensor's readings do not lie on an ellipse (their conic is not "
                  "one); the campaign needs its tau sweeps");
  m.q0 = q0 * scale;
  m.whiten = qs.eigenvectors() * qs.eigenvalues().cwiseSqrt().asDiagonal() *
             qs.eigenvectors().transpose() / scale;
  // 3. θ of every sample, the sense and τ0 by the circular mean.
  std::vector<double> theta(n), var(n);
  double radius_ss = 0;
  double min_th = 10, max_th = -10;
  std::vector<double> sorted;
  for (size_t i = 0; i < n; ++i) {
    double radius = 0;
    theta[i] = m.theta(samples[i].raw, &radius);
    radius_ss += (radius - 1) * (radius - 1);
    sorted.push_back(theta[i]);
    const double s_theta = samples[i].raw_sem * theta_gradient(m, samples[i].raw);
    var[i] = samples[i].tau_sigma_rad * samples[i].tau_sigma_rad + s_theta * s_theta;
    min_th = std::min(min_th, theta[i]);
    max_th = std::max(max_th, theta[i]);
  }
  m.circle_rms = std::sqrt(radius_ss / static_cast<double>(n));
  // The largest gap between neighbouring angles: the circle must be sampled round.
  std::sort(sorted.begin(), sorted.end());
  double gap = sorted.front() + 2 * M_PI - sorted.back();
  for (size_t i = 1; i < n; ++i) gap = std::max(gap, sorted[i] - sorted[i - 1]);
  if (gap > 1.5 * M_PI)
    return Status(StatusCode::kInsufficientData,
                  "the hour-axis sensor's readings span less than 90 deg of its circle; the "
                  "campaign needs its tau sweeps");
  std::complex<double> plus = 0, minus = 0;
  for (size_t i = 0; i < n; ++i) {
    plus += std::polar(1 / var[i], samples[i].tau_rad - theta[i]);
    minus += std::polar(1 / var[i], samples[i].tau_rad + theta[i]);
  }
  m.sense = std::abs(plus) >= std::abs(minus) ? 1 : -1;
  const double tau0 = std::arg(m.sense > 0 ? plus : minus);
  std::vector<double> y(n);
  for (size_t i = 0; i < n; ++i) y[i] = wrap_pi(samples[i].tau_rad - m.sense * theta[i] - tau0);

  // 4. The order: held-out χ² per sample over the folds (by pose).
  const int folds = std::max(2, options.folds);
  int chosen = options.order;
  // The chosen order's held-out residual variance beyond the declared noise: the model's
  // error as readings it was not fitted to show it (the in-sample estimate is smaller).
  double heldout_excess = 0;
  if (chosen < 0) {
    double best = INFINITY;
    for (int order : options.orders) {
      double chi2 = 0, ss = 0, score = 0, excess = 0;
      int count = 0;
      bool ok = true;
      for (int f = 0; f < folds && ok; ++f) {
        std::vector<bool> train(n);
        for (size_t i = 0; i < n; ++i) train[i] = ((samples[i].group % folds) + folds) % folds != f;
        const Fitted fit = fit_order(theta, y, var, train, order);
        if (!fit.lin.ok) {
          ok = false;
          break;
        }
        for (size_t i = 0; i < n; ++i) {
          if (train[i]) continue;
          const Eigen::RowVectorXd g = basis(theta[i], order);
          const double r = y[i] - g.dot(fit.lin.x);
          chi2 += r * r / (var[i] + fit.model_var + g.dot(fit.lin.cov * g.transpose()));
          score += r * r / var[i];
          excess += r * r - var[i] - g.dot(fit.lin.cov * g.transpose());
          ss += r * r;
          ++count;
        }
      }
      if (!ok || count == 0) break;
      m.validation.push_back({order, std::sqrt(ss / count), chi2 / count});
      // By the held-out residual under the declared noise alone: a candidate's own model
      // error would bring a poor candidate's χ² back to 1.
      if (score / count < best) {
        best = score / count;
        chosen = order;
        heldout_excess = excess / count;
      }
    }
    if (chosen < 0)
      return Status(StatusCode::kInsufficientData,
                    "too few hour-axis readings per validation fold for even a constant offset");
    m.selection = "K = " + std::to_string(chosen) +
                  ": the lowest held-out mean squared residual over the declared noise, of K = " +
                  std::to_string(m.validation.front().order) + ".." +
                  std::to_string(m.validation.back().order) + " (" + std::to_string(folds) +
                  "-fold, by pose)";
  } else {
    m.selection = "K = " + std::to_string(chosen) + " as given";
  }
  const std::vector<bool> all(n, true);
  const Fitted fit = fit_order(theta, y, var, all, chosen);
  if (!fit.lin.ok)
    return Status(StatusCode::kInsufficientData, "the hour-axis model of order " +
                                                     std::to_string(chosen) +
                                                     " is not determined by these readings");
  m.order = chosen;
  m.tau0_rad = wrap_pi(tau0 + fit.lin.x(0));
  m.harmonics = fit.lin.x.tail(2 * chosen);
  const int dof = fit.n - (2 * chosen + 1);
  m.reduced_chi2 = dof > 0 ? fit.chi2 / dof : 0;
  m.covariance = fit.lin.cov * std::max(1.0, m.reduced_chi2);
  m.model_sigma_rad = std::sqrt(std::max(fit.model_var, heldout_excess));
  double ss = 0;
  for (size_t i = 0; i < n; ++i) {
    const double r = y[i] - basis(theta[i], chosen).dot(fit.lin.x);
    ss += r * r;
  }
  m.rms_rad = std::sqrt(ss / static_cast<double>(n));
  return m;
}

std::string hour_model_to_json(const HourModel& m) {
  json j;
  j["format"] = "plumb-hour-model";
  j["version"] = HourModel::kFormatVersion;
  j["center"] = {m.center(0), m.center(1), m.center(2)};
  j["plane"] = {{m.plane(0, 0), m.plane(1, 0), m.plane(2, 0)},
                {m.plane(0, 1), m.plane(1, 1), m.plane(2, 1)}};
  j["q0"] = {m.q0(0), m.q0(1)};
  j["whiten"] = {{m.whiten(0, 0), m.whiten(0, 1)}, {m.whiten(1, 0), m.whiten(1, 1)}};
  j["sense"] = m.sense;
  j["tau0_rad"] = m.tau0_rad;
  j["order"] = m.order;
  j["harmonics_rad"] =
      std::vector<double>(m.harmonics.data(), m.harmonics.data() + m.harmonics.size());
  json cov = json::array();
  for (int r = 0; r < m.covariance.rows(); ++r) {
    json row = json::array();
    for (int c = 0; c < m.covariance.cols(); ++c) row.push_back(m.covariance(r, c));
    cov.push_back(row);
  }
  j["covariance_rad2"] = cov;
  j["model_sigma_rad"] = m.model_sigma_rad;
  json v = json::array();
  for (const auto& c : m.validation)
    v.push_back({{"order", c.order},
                 {"heldout_rms_rad", c.heldout_rms_rad},
                 {"heldout_chi2", c.heldout_chi2}});
  j["fit"] = {
      {"samples", m.samples},       {"rms_rad", m.rms_rad}, {"reduced_chi2", m.reduced_chi2},
      {"circle_rms", m.circle_rms}, {"validation", v},      {"selection", m.selection}};
  return j.dump(1);
}

Result<HourModel> parse_hour_model_json(std::string_view text) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::parse_error& e) {
    return bad("byte " + std::to_string(e.byte) + ": not JSON (" + e.what() + ")");
  }
  HourModel m;
  try {
    if (!j.is_object() || j.value("format", "") != "plumb-hour-model")
      return bad(
          "'format' is not \"plumb-hour-model\": not an hour model file (plumb calibrate "
          "--mount writes one)");
    if (j.value("version", 0) != HourModel::kFormatVersion)
      return bad("'version' " + j["version"].dump() + " is not " +
                 std::to_string(HourModel::kFormatVersion) + "; refit with this plumb");
    auto need = [&](const char* key) -> const json& {
      if (!j.contains(key)) throw std::runtime_error(std::string("no '") + key + "'");
      return j[key];
    };
    auto num = [](const json& v, const std::string& key) {
      if (!v.is_number()) throw std::runtime_error("'" + key + "' is not a number");
      const double x = v.get<double>();
      if (!std::isfinite(x)) throw std::runtime_error("'" + key + "' is not finite");
      return x;
    };
    auto vec = [&](const json& v, size_t size, const std::string& key) {
      if (!v.is_array() || v.size() != size)
        throw std::runtime_error("'" + key + "' is not an array of " + std::to_string(size) +
                                 " numbers");
      std::vector<double> out;
      for (size_t i = 0; i < size; ++i)
        out.push_back(num(v[i], key + "[" + std::to_string(i) + "]"));
      return out;
    };
    const auto c = vec(need("center"), 3, "center");
    m.center = {c[0], c[1], c[2]};
    const json& pl = need("plane");
    if (!pl.is_array() || pl.size() != 2) throw std::runtime_error("'plane' is not two 3-vectors");
    for (int k = 0; k < 2; ++k) {
      const auto e = vec(pl[k], 3, "plane[" + std::to_string(k) + "]");
      m.plane.col(k) << e[0], e[1], e[2];
    }
    const auto q = vec(need("q0"), 2, "q0");
    m.q0 = {q[0], q[1]};
    const json& w = need("whiten");
    if (!w.is_array() || w.size() != 2) throw std::runtime_error("'whiten' is not a 2x2 matrix");
    for (int r = 0; r < 2; ++r) {
      const auto row = vec(w[r], 2, "whiten[" + std::to_string(r) + "]");
      m.whiten.row(r) << row[0], row[1];
    }
    m.sense = num(need("sense"), "sense");
    if (m.sense != 1 && m.sense != -1) throw std::runtime_error("'sense' is not 1 or -1");
    m.tau0_rad = num(need("tau0_rad"), "tau0_rad");
    const json& o = need("order");
    if (!o.is_number_integer() || o.get<int>() < 0 || o.get<int>() > 64)
      throw std::runtime_error("'order' is not an integer 0..64");
    m.order = o.get<int>();
    const auto h = vec(need("harmonics_rad"), 2 * m.order, "harmonics_rad");
    m.harmonics = Eigen::Map<const Eigen::VectorXd>(h.data(), static_cast<Eigen::Index>(h.size()));
    const int p = 2 * m.order + 1;
    const json& cv = need("covariance_rad2");
    if (!cv.is_array() || static_cast<int>(cv.size()) != p)
      throw std::runtime_error("'covariance_rad2' is not " + std::to_string(p) + " rows");
    m.covariance.resize(p, p);
    for (int r = 0; r < p; ++r) {
      const auto row = vec(cv[r], p, "covariance_rad2[" + std::to_string(r) + "]");
      for (int cc = 0; cc < p; ++cc) m.covariance(r, cc) = row[cc];
    }
    m.model_sigma_rad = num(need("model_sigma_rad"), "model_sigma_rad");
    if (m.model_sigma_rad < 0) throw std::runtime_error("'model_sigma_rad' is negative");
    if (j.contains("fit") && j["fit"].is_object()) {
      m.samples = j["fit"].value("samples", 0);
      m.rms_rad = j["fit"].value("rms_rad", 0.0);
      m.reduced_chi2 = j["fit"].value("reduced_chi2", 0.0);
      m.circle_rms = j["fit"].value("circle_rms", 0.0);
      m.selection = j["fit"].value("selection", "");
    }
  } catch (const std::exception& e) {
    return bad(std::string(e.what()) + "; the hour model file is damaged, refit it");
  }
  return m;
}

}  // namespace plumb::selfcal
