#include "selfcal/tube_fit.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>

namespace plumb::selfcal {
namespace {

struct Row {
  Eigen::RowVector3d raw;
  double temp_c = 20;
  double sig = 0;  // declared standard error per axis, calibrated units (g)
  int plane = -1;  // index into the planes, −1: sphere only
  int fold = 0;
  bool has_target = false;  // a known direction (a plate-solved pose through the model)
  Eigen::RowVector3d target = Eigen::RowVector3d::Zero();
};

struct Model {
  sensor::Calibration cal;
  std::vector<Eigen::RowVector3d> n;
  std::vector<double> c;
};

struct Outcome {
  bool ok = false;
  double data_chi2 = 0;  // of the rows used, with model_var
  int data_rows = 0;
  int params = 0;
  Eigen::MatrixXd normal;                      // the last normal matrix with the priors
  std::vector<double> sphere_res, planar_res;  // per row (g), NaN where not used
};

Eigen::VectorXd pack(const Model& m) {
  const int p = m.cal.parameter_count();
  Eigen::VectorXd x(p + 4 * static_cast<int>(m.n.size()));
  x.head(p) = m.cal.parameters();
  for (size_t j = 0; j < m.n.size(); ++j) x.segment(p + 4 * j, 4) << m.n[j].transpose(), m.c[j];
  return x;
}

void unpack(const Eigen::VectorXd& x, Model* m) {
  const int p = m->cal.parameter_count();
  m->cal.set_parameters(x.head(p));
  for (size_t j = 0; j < m->n.size(); ++j) {
    m->n[j] = x.segment(p + 4 * j, 3).transpose();
    m->c[j] = x(p + 4 * j + 3);
  }
}

// The residual vector and Jacobian of the data rows (use[i]) and the priors at x.
void residuals(const Model& m, const std::vector<Row>& rows, const std::vector<bool>& use,
               double model_var, double smooth_sigma, double gauge_w, Eigen::VectorXd* r,
               Eigen::MatrixXd* jac, double* data_chi2, int* data_rows) {
  const int p = m.cal.parameter_count();
  const int np = p + 4 * static_cast<int>(m.n.size());
  const int nt = m.cal.table_size(), ni = m.cal.n_inter();
  int count = 0;
  for (size_t i = 0; i < rows.size(); ++i)
    if (use[i]) count += (rows[i].plane >= 0 ? 2 : 1) + (rows[i].has_target ? 3 : 0);
  const int priors = (nt > 0 ? 3 * (2 + (nt - 2)) : 0) + static_cast<int>(m.n.size());
  r->setZero(count + priors);
  if (jac) jac->setZero(count + priors, np);
  int k = 0;
  *data_chi2 = 0;
  *data_rows = count;
  sensor::Calibration::SparseJacobian sj;
  for (size_t i = 0; i < rows.size(); ++i) {
    if (!use[i]) continue;
    const Row& row = rows[i];
    const Eigen::RowVector3d a = m.cal.apply_sparse(row.raw, row.temp_c, jac ? &sj : nullptr);
    const double s = std::sqrt(row.sig * row.sig + model_var);
    (*r)(k) = 0.5 * (a.squaredNorm() - 1) / s;  // ≈ (|a| − 1)/σ: Eq. 7
    if (jac)
      for (int e = 0; e < sj.count; ++e) (*jac)(k, sj.index[e]) += a.dot(sj.value[e]) / s;
    ++k;
    if (row.plane >= 0) {  // Eq. 16: n·a − C
      const int j = row.plane;
      (*r)(k) = (m.n[j].dot(a) - m.c[j]) / s;
      if (jac) {
        for (int e = 0; e < sj.count; ++e) (*jac)(k, sj.index[e]) += m.n[j].dot(sj.value[e]) / s;
        jac->block(k, p + 4 * j, 1, 3) = a / s;
        (*jac)(k, p + 4 * j + 3) = -1 / s;
      }
      ++k;
    }
    if (row.has_target) {  // the calibrated reading against the direction the model predicts
      for (int c = 0; c < 3; ++c) {
        (*r)(k) = (a(c) - row.target(c)) / s;
        if (jac)
          for (int e = 0; e < sj.count; ++e) (*jac)(k, sj.index[e]) += sj.value[e](c) / s;
        ++k;
      }
    }
  }
  *data_chi2 = r->head(count).squaredNorm();
  if (nt > 0) {
    for (int ax = 0; ax < 3; ++ax) {
      const int o = m.cal.table_offset() + ax * nt;
      const auto& t = m.cal.tables()[ax];
      // Gauge: the table's constant and linear parts belong to the affine step.
      double s0 = 0, s1 = 0;
      for (int q = 0; q < nt; ++q) {
        s0 += t[q];
        s1 += (q - ni) * t[q];
        if (jac) {
          (*jac)(k, o + q) = gauge_w;
          (*jac)(k + 1, o + q) = gauge_w * (q - ni);
        }
      }
      (*r)(k) = gauge_w * s0;
      (*r)(k + 1) = gauge_w * s1;
      k += 2;
      for (int q = 1; q + 1 < nt; ++q) {  // the second-difference prior
        (*r)(k) = (t[q - 1] - 2 * t[q] + t[q + 1]) / smooth_sigma;
        if (jac) {
          (*jac)(k, o + q - 1) = 1 / smooth_sigma;
          (*jac)(k, o + q) = -2 / smooth_sigma;
          (*jac)(k, o + q + 1) = 1 / smooth_sigma;
        }
        ++k;
      }
    }
  }
  for (size_t j = 0; j < m.n.size(); ++j) {  // Eq. 14: |n| = 1
    (*r)(k) = gauge_w * 0.5 * (m.n[j].squaredNorm() - 1);
    if (jac) jac->block(k, p + 4 * j, 1, 3) = gauge_w * m.n[j];
    ++k;
  }
}

Outcome solve(Model* m, const std::vector<Row>& rows, const std::vector<bool>& use,
              double model_var, double smooth_sigma, double gauge_w, int iterations) {
  Outcome out;
  Eigen::VectorXd r;
  Eigen::MatrixXd jac;
  double chi2 = 0;
  int nrows = 0;
  double lambda = 1e-6;
  residuals(*m, rows, use, model_var, smooth_sigma, gauge_w, &r, &jac, &chi2, &nrows);
  double cost = r.squaredNorm();
  for (int it = 0; it < iterations; ++it) {
    const Eigen::MatrixXd jtj = jac.transpose() * jac;
    const Eigen::VectorXd g = jac.transpose() * r;
    bool improved = false;
    for (int tries = 0; tries < 10 && !improved; ++tries) {
      Eigen::MatrixXd a = jtj;
      a.diagonal() += lambda * jtj.diagonal().cwiseMax(1e-12);
      const Eigen::VectorXd step = a.ldlt().solve(-g);
      if (!step.allFinite()) {
        lambda *= 10;
        continue;
      }
      Model trial = *m;
      unpack(pack(*m) + step, &trial);
      Eigen::VectorXd r2;
      double c2 = 0;
      int n2 = 0;
      residuals(trial, rows, use, model_var, smooth_sigma, gauge_w, &r2, nullptr, &c2, &n2);
      const double cost2 = r2.squaredNorm();
      if (std::isfinite(cost2) && cost2 <= cost) {
        const double gain = cost - cost2;
        *m = trial;
        lambda = std::max(1e-9, lambda * 0.3);
        improved = true;
        residuals(*m, rows, use, model_var, smooth_sigma, gauge_w, &r, &jac, &chi2, &nrows);
        cost = r.squaredNorm();
        if (gain < 1e-6 * std::max(1.0, cost)) it = iterations;
      } else {
        lambda *= 10;
      }
    }
    if (!improved) break;
  }
  out.ok = std::isfinite(cost);
  out.data_chi2 = chi2;
  out.data_rows = nrows;
  out.params = static_cast<int>(pack(*m).size());
  out.normal = jac.transpose() * jac;
  return out;
}

// σ_m² ≥ 0 with Σ r²/(σ_i² + σ_m²) = dof over the used rows (0 when already below).
double model_variance(const Model& m, const std::vector<Row>& rows, const std::vector<bool>& use,
                      int dof) {
  std::vector<double> res2, var;
  for (size_t i = 0; i < rows.size(); ++i) {
    if (!use[i]) continue;
    const Eigen::RowVector3d a = m.cal.apply(rows[i].raw, rows[i].temp_c);
    res2.push_back(std::pow(0.5 * (a.squaredNorm() - 1), 2));
    var.push_back(rows[i].sig * rows[i].sig);
    if (rows[i].plane >= 0) {
      const int j = rows[i].plane;
      res2.push_back(std::pow(m.n[j].dot(a) - m.c[j], 2));
      var.push_back(rows[i].sig * rows[i].sig);
    }
    if (rows[i].has_target)
      for (int c = 0; c < 3; ++c) {
        res2.push_back(std::pow(a(c) - rows[i].target(c), 2));
        var.push_back(rows[i].sig * rows[i].sig);
      }
  }
  auto chi2 = [&](double mv) {
    double s = 0;
    for (size_t i = 0; i < res2.size(); ++i) s += res2[i] / (var[i] + mv);
    return s;
  };
  if (dof <= 0 || chi2(0) <= dof) return 0;
  double lo = 0, hi = 1e-8;
  while (chi2(hi) > dof && hi < 1) hi *= 4;
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + hi);
    (chi2(mid) > dof ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

struct Fit {
  Model model;
  Outcome outcome;
  double model_var = 0;
};

// The fit of one structure, then again with model_var estimated from its residuals. The
// smoothness prior's σ is smooth_factor times the typical total noise of a reading (declared
// and model error), so that the balance of data and prior does not depend on how the noise is
// declared.
Fit fit_structure(const Model& start, const std::vector<Row>& rows, const std::vector<bool>& use,
                  double smooth_factor, double sig_typical, double gauge_w, int iterations) {
  Fit f;
  f.model = start;
  for (int pass = 0; pass < 2; ++pass) {
    const double smooth_sigma = smooth_factor * std::sqrt(sig_typical * sig_typical + f.model_var);
    f.outcome = solve(&f.model, rows, use, f.model_var, smooth_sigma, gauge_w, iterations);
    if (!f.outcome.ok) return f;
    if (pass < 1) {
      // Effective parameters: the priors hold the table's gauge and much of its roughness, so
      // the plain count overstates them; half the rows at most.
      const int dof = f.outcome.data_rows - std::min(f.outcome.params, f.outcome.data_rows / 2);
      f.model_var = model_variance(f.model, rows, use, dof);
    }
  }
  return f;
}

// Held-out χ² per row of the rows with !use (sphere and planar), at model_var.
double heldout_chi2(const Model& m, const std::vector<Row>& rows, const std::vector<bool>& use,
                    double model_var, double* rms) {
  double chi2 = 0, ss = 0;
  int n = 0;
  for (size_t i = 0; i < rows.size(); ++i) {
    if (use[i]) continue;
    const Eigen::RowVector3d a = m.cal.apply(rows[i].raw, rows[i].temp_c);
    const double v = rows[i].sig * rows[i].sig + model_var;
    const double rs = 0.5 * (a.squaredNorm() - 1);
    chi2 += rs * rs / v;
    ss += rs * rs;
    ++n;
    if (rows[i].plane >= 0) {
      const int j = rows[i].plane;
      const double rp = m.n[j].dot(a) - m.c[j];
      chi2 += rp * rp / v;
      ss += rp * rp;
      ++n;
    }
  }
  *rms = n ? std::sqrt(ss / n) : 0;
  return n ? chi2 / n : 0;
}

Model start_model(const sensor::Calibration& affine, int n_inter, int planes) {
  Model m;
  m.cal = affine;
  const Eigen::VectorXd p9 = affine.parameters().head(9);
  m.cal.set_tables(n_inter, sensor::TableOrder::kBeforeAffine);
  Eigen::VectorXd p = Eigen::VectorXd::Zero(m.cal.parameter_count());
  p.head(9) = p9;
  m.cal.set_parameters(p);
  m.n.assign(planes, Eigen::RowVector3d::Zero());
  m.c.assign(planes, 0);
  return m;
}

// Each plane's (n, C) from its readings under the current calibration: the smallest
// principal direction of the calibrated readings, C their mean along it.
void start_planes(Model* m, const std::vector<Row>& rows) {
  for (size_t j = 0; j < m->n.size(); ++j) {
    Eigen::RowVector3d mean = Eigen::RowVector3d::Zero();
    std::vector<Eigen::RowVector3d> pts;
    for (const Row& r : rows)
      if (r.plane == static_cast<int>(j)) pts.push_back(m->cal.apply(r.raw, r.temp_c));
    for (const auto& q : pts) mean += q;
    mean /= static_cast<double>(pts.size());
    Eigen::Matrix3d s = Eigen::Matrix3d::Zero();
    for (const auto& q : pts) s += (q - mean).transpose() * (q - mean);
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(s);
    Eigen::RowVector3d n = es.eigenvectors().col(0).transpose();
    if (n.dot(mean) < 0) n = -n;
    m->n[j] = n;
    m->c[j] = n.dot(mean);
  }
}

}  // namespace

Result<TubeFitReport> fit_tube(const std::vector<sensor::Reading>& sphere,
                               const std::vector<int>& sphere_pose,
                               const std::vector<sensor::Reading>& circles,
                               const TubeFitOptions& options,
                               const std::vector<DirectionTarget>& targets) {
  PLUMB_CHECK(sphere_pose.size() == sphere.size());
  std::vector<Eigen::RowVector3d> raws;
  for (const auto& r : sphere) raws.push_back(r.raw);
  for (const auto& r : circles) raws.push_back(r.raw);
  if (raws.size() < 30)
    return Status(StatusCode::kInsufficientData,
                  "the tube sensor has " + std::to_string(raws.size()) +
                      " readings; its calibration needs at least 30");
  Result<sensor::Ellipsoid> ell = sensor::fit_ellipsoid(raws);
  if (!ell.ok()) return ell.status();
  // The sensor fit's split (sensor/fit.cc): one common pre-scale, the symmetric I + A.
  double common = 0;
  for (int k = 0; k < 3; ++k) common += 1 / ell->shape.col(k).norm() / 3;
  sensor::Calibration affine;
  affine.set_prescale(ell->center, Eigen::RowVector3d::Constant(common));
  {
    const Eigen::Matrix3d ia = 0.5 * common * (ell->shape + ell->shape.transpose());
    Eigen::VectorXd p(9);
    p << ia(0, 0) - 1, ia(1, 1) - 1, ia(2, 2) - 1, ia(0, 1), ia(0, 2), ia(1, 2), 0, 0, 0;
    affine.set_parameters(p);
  }
  // The rows: declared σ in calibrated units (unknown: the median of the known ones).
  std::vector<Row> rows;
  std::map<int, int> plane_of_run;
  std::vector<int> run_of_plane;
  std::vector<double> known;
  for (const auto* set : {&sphere, &circles})
    for (const auto& r : *set)
      if (r.sigma.minCoeff() > 0) known.push_back(r.sigma.norm() / std::sqrt(3.0) / common);
  std::sort(known.begin(), known.end());
  const double sig_default = known.empty() ? 1e-3 : known[known.size() / 2];
  const int folds = std::max(2, options.folds);
  std::map<int, int> stop_in_run;
  for (size_t i = 0; i < sphere.size() + circles.size(); ++i) {
    const bool circle = i >= sphere.size();
    const sensor::Reading& r = circle ? circles[i - sphere.size()] : sphere[i];
    Row row;
    row.raw = r.raw;
    row.temp_c = std::isfinite(r.temp_c) ? r.temp_c : 20;
    row.sig = r.sigma.minCoeff() > 0 ? r.sigma.norm() / std::sqrt(3.0) / common : sig_default;
    if (circle) {
      if (!plane_of_run.count(r.run)) {
        plane_of_run[r.run] = static_cast<int>(run_of_plane.size());
        run_of_plane.push_back(r.run);
      }
      row.plane = plane_of_run[r.run];
      row.fold = stop_in_run[r.run]++ % folds;
    } else {
      row.fold = ((sphere_pose[i] % folds) + folds) % folds;
    }
    rows.push_back(row);
  }
  for (const DirectionTarget& t : targets) {
    PLUMB_CHECK(t.reading < rows.size());
    rows[t.reading].has_target = true;
    rows[t.reading].target = t.direction;
  }
  const int planes = static_cast<int>(run_of_plane.size());
  double sig_typical = 0;
  for (const Row& r : rows) sig_typical += r.sig * r.sig;
  sig_typical = std::sqrt(sig_typical / rows.size());

  // Candidates, each scored by held-out χ² per row over the folds.
  struct Candidate {
    int n_inter;
    double smoothness;
    double chi2 = INFINITY, rms = INFINITY;
  };
  std::vector<Candidate> cands;
  for (int n : options.n_inter) {
    if (n == 0) {
      cands.push_back({0, 0});
      continue;
    }
    for (double s : options.smoothness) cands.push_back({n, s});
  }
  // The affine fit first: its tables' start and the typical noise with its model error.
  const double gauge_w = 1e3 / sig_typical;
  auto run = [&](const Candidate& c, const std::vector<bool>& use) {
    Model m = start_model(affine, c.n_inter, planes);
    start_planes(&m, rows);
    const double smooth = c.n_inter > 0 ? c.smoothness * std::pow(c.n_inter, -1.5) : 1;
    return fit_structure(m, rows, use, smooth, sig_typical, gauge_w, options.max_iterations);
  };
  size_t best = 0;
  if (cands.size() > 1) {
    for (size_t ci = 0; ci < cands.size(); ++ci) {
      double chi2 = 0, ss = 0;
      int nf = 0;
      for (int f = 0; f < folds; ++f) {
        std::vector<bool> use(rows.size());
        for (size_t i = 0; i < rows.size(); ++i) use[i] = rows[i].fold != f;
        const Fit fit = run(cands[ci], use);
        if (!fit.outcome.ok) {
          chi2 = INFINITY;
          break;
        }
        double rms = 0;
        chi2 += heldout_chi2(fit.model, rows, use, fit.model_var, &rms);
        ss += rms * rms;
        ++nf;
      }
      cands[ci].chi2 = nf ? chi2 / nf : INFINITY;
      cands[ci].rms = nf ? std::sqrt(ss / nf) : INFINITY;
      // By the held-out RMS: each candidate's χ² is normalised by its own model error, which
      // a poor candidate inflates until its χ² is 1 again.
      if (cands[ci].rms < cands[best].rms) best = ci;
    }
  }
  const std::vector<bool> all(rows.size(), true);
  Fit fit = run(cands[best], all);
  if (!fit.outcome.ok)
    return Status(StatusCode::kNotConverged, "the tube sensor's fit did not converge");

  TubeFitReport rep;
  sensor::Calibration& cal = fit.model.cal;
  // Covariance: the normal matrix's inverse, the calibration's block, scaled by χ²/dof > 1.
  const int p = cal.parameter_count();
  const int dof =
      std::max(1, fit.outcome.data_rows - std::min(fit.outcome.params, fit.outcome.data_rows / 2));
  const double red = fit.outcome.data_chi2 / dof;
  Eigen::MatrixXd cov = fit.outcome.normal.ldlt().solve(
      Eigen::MatrixXd::Identity(fit.outcome.normal.rows(), fit.outcome.normal.cols()));
  cal.covariance = cov.topLeftCorner(p, p) * std::max(1.0, red);
  cal.sigma = cal.covariance.diagonal().cwiseMax(0).cwiseSqrt();
  cal.model_sigma_g = std::sqrt(fit.model_var);
  sensor::FitStats& st = cal.stats;
  st = sensor::FitStats{};
  st.points_total = st.points_used = static_cast<int>(rows.size());
  st.circle_points_used = static_cast<int>(circles.size());
  double ss_s = 0, ss_p = 0, pred = 0;
  int np = 0;
  for (const Row& r : rows) {
    const Eigen::RowVector3d a = cal.apply(r.raw, r.temp_c);
    ss_s += std::pow(a.norm() - 1, 2);
    if (r.plane >= 0) {
      ss_p += std::pow(fit.model.n[r.plane].dot(a) - fit.model.c[r.plane], 2);
      ++np;
    }
    pred += std::pow(cal.direction_sigma_rad(r.raw, r.temp_c), 2);
    st.predicted_angle_max_rad =
        std::max(st.predicted_angle_max_rad, cal.direction_sigma_rad(r.raw, r.temp_c));
  }
  st.residual_rms_g = std::sqrt(ss_s / rows.size());
  st.planar_rms_g = np ? std::sqrt(ss_p / np) : 0;
  st.noise_floor_g = sig_typical;
  st.reduced_chi2 = red;
  st.model_sigma_g = cal.model_sigma_g;
  st.predicted_angle_rms_rad = std::sqrt(pred / rows.size());
  st.smoothness = cands[best].smoothness;
  for (const Candidate& c : cands)
    st.validation.push_back({c.n_inter, c.smoothness, c.rms, c.chi2});
  std::ostringstream sel;
  sel << "N_inter " << cands[best].n_inter << ", smoothness " << cands[best].smoothness
      << ": the lowest held-out RMS residual (" << folds << "-fold, by pose) of " << cands.size()
      << " candidates";
  st.selection = sel.str();
  st.order_choice = "before_affine (the mount campaign's fit)";
  st.diagnosis = "self-calibration on the mount: model error " + std::to_string(cal.model_sigma_g) +
                 " g per axis beyond the declared noise";
  for (int j = 0; j < planes; ++j)
    rep.planes.push_back({run_of_plane[j], fit.model.n[j], fit.model.c[j]});
  rep.calibration = cal;
  return rep;
}

}  // namespace plumb::selfcal
