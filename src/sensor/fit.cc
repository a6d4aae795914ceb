// The calibration fit (docs/calibration.md). The pipeline of fit_calibration, each step a
// function of its own:
//   1. validate the readings and cut the moving bins (find_moving);
//   2. prepare: the ellipsoid start, the points in output units, coverage (prepare);
//   3. the affine (+ thermal) stage and the first noise model (fit_affine_stage);
//   4. model selection: N_inter and the table order by held-out validation (select_model);
//   5. the final fit: the noise model re-estimated, the smoothness by REML, moving bins kept
//      when their residuals allow it, circle runs and outliers rejected (fit_final);
//   6. covariance, predicted errors and the summary (finish).
#include "sensor/fit.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <numeric>
#include <sstream>

#include "core/units.h"
#include "sensor/fit_problem.h"

namespace plumb::sensor {
namespace {

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  return v[mid];
}

std::string fmt(double v, int digits = 3) {
  std::ostringstream s;
  s.precision(digits);
  s << v;
  return s.str();
}

// The prepared readings, the noise model and the least-squares problem with its solver
// (Ceres) live in sensor/fit_problem.{h,cc}.
using fit_detail::NoiseModel;
using fit_detail::Point;
using fit_detail::Problem;

double rms_sphere_points(const Calibration& cal, const std::vector<Point>& pts, bool sphere_only) {
  double s = 0;
  int n = 0;
  for (const Point& p : pts) {
    if (!p.active || (sphere_only && p.plane >= 0)) continue;
    double e = cal.apply(p.raw, p.temp_c).norm() - 1;
    s += e * e;
    ++n;
  }
  return n ? std::sqrt(s / n) : 0;
}

Eigen::Matrix3d sqrtm_spd(const Eigen::Matrix3d& m) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(m);
  return es.eigenvectors() * es.eigenvalues().cwiseMax(0).cwiseSqrt().asDiagonal() *
         es.eigenvectors().transpose();
}

// Robust rejection: points whose normalised sphere residual lies beyond opt.outlier_sigma
// robust standard deviations (1.4826 × MAD) of all points are deactivated; returns how many
// changed state.
int reject_outliers(Problem& prob, std::vector<Point>& pts, const FitOptions& opt,
                    std::vector<bool>& outlier, double floor_scale = 0) {
  std::vector<double> z(pts.size(), 0);
  std::vector<double> zs;
  for (size_t i = 0; i < pts.size(); ++i) {
    if (!pts[i].active && !outlier[i]) continue;  // rejected otherwise
    double rs, rp;
    prob.residuals(pts[i], &rs, &rp, nullptr);
    z[i] = rs * std::sqrt(prob.sphere_weight(i));
    zs.push_back(z[i]);
  }
  double med = median(zs);
  std::vector<double> dev;
  for (double v : zs) dev.push_back(std::abs(v - med));
  // Under a settled noise model z is N(0, 1): a point is an outlier only beyond both the
  // robust scatter and the noise model (with few points the MAD alone can be tiny).
  double scale = std::max(1.4826 * median(dev), floor_scale);
  int changed = 0;
  int kept = 0;
  for (size_t i = 0; i < pts.size(); ++i)
    if (pts[i].active || outlier[i]) kept += std::abs(z[i] - med) <= opt.outlier_sigma * scale;
  if (kept < 2 * prob.total()) return 0;  // too few would remain to fit: reject none
  for (size_t i = 0; i < pts.size(); ++i) {
    if (!pts[i].active && !outlier[i]) continue;
    bool bad = std::abs(z[i] - med) > opt.outlier_sigma * scale;
    if (bad != outlier[i]) {
      ++changed;
      outlier[i] = bad;
      pts[i].active = !bad;
    }
  }
  return changed;
}

// The "moving" cut (docs/calibration.md, "Moving bins"). A static bin's sample variance on
// axis k scatters about the noise variance σ_k² as σ_k²·χ²(n−1)/(n−1); a swinging rig rotates
// the force (adding variance without changing |a|, which the sphere residual cannot see), a
// knock adds a burst. The statistic of bin i is q_i = mean_k s_ik²/σ̂_k², with σ̂_k the median
// of s_ik over all bins (robust to a minority of spoiled bins): for Gaussian noise q has mean
// ≈ 1 and standard deviation √(2/(3(n−1))). A bin is moving when
// q_i − median(q) > z·max(√(2/(3(n_i−1))), 1.4826·MAD(q)), the second term covering real
// sensors whose spread varies more than white noise would. Bins without per-axis spreads
// (samples unknown) use (spread/median spread)² and the robust term alone.
std::vector<bool> find_moving(const FitInput& input, const FitOptions& opt, FitStats* stats,
                              std::vector<std::string>* messages, std::vector<double>* q_out) {
  const size_t ns = input.sphere.size(), nc = input.circles.size();
  auto reading = [&](size_t i) -> const Reading& {
    return i < ns ? input.sphere[i] : input.circles[i - ns];
  };
  auto per_axis = [](const Reading& r) { return r.samples > 1 && r.sigma.minCoeff() > 0; };
  std::array<std::vector<double>, 3> axis_spreads;
  std::vector<double> scalar_spreads;
  for (size_t i = 0; i < ns + nc; ++i) {
    const Reading& r = reading(i);
    if (per_axis(r)) {
      for (int k = 0; k < 3; ++k) axis_spreads[k].push_back(r.sigma(k) * std::sqrt(r.samples));
    } else if (r.spread > 0) {
      scalar_spreads.push_back(r.spread);
    }
  }
  Eigen::RowVector3d static_sd;
  for (int k = 0; k < 3; ++k) static_sd(k) = median(axis_spreads[k]);
  const double static_scalar = median(scalar_spreads);

  std::vector<double> q(ns + nc, std::numeric_limits<double>::quiet_NaN());
  std::vector<double> known;
  for (size_t i = 0; i < ns + nc; ++i) {
    const Reading& r = reading(i);
    if (per_axis(r) && static_sd.minCoeff() > 0) {
      const Eigen::RowVector3d s = r.sigma * std::sqrt(r.samples);
      q[i] = s.cwiseQuotient(static_sd).squaredNorm() / 3;
    } else if (!per_axis(r) && r.spread > 0 && static_scalar > 0) {
      q[i] = std::pow(r.spread / static_scalar, 2);
    }
    if (!std::isnan(q[i])) known.push_back(q[i]);
  }
  *q_out = q;
  std::vector<bool> moving(ns + nc, false);
  if (!(opt.moving_sigma > 0) || known.size() < 3) return moving;
  const double q_med = median(known);
  std::vector<double> dev;
  for (double v : known) dev.push_back(std::abs(v - q_med));
  const double robust = std::max(1.4826 * median(dev), 1e-6 * q_med);
  auto theory = [](double samples) {
    return samples > 1 ? std::sqrt(2.0 / (3.0 * (samples - 1))) : 0.0;
  };
  std::vector<double> sizes;
  for (size_t i = 0; i < ns + nc; ++i)
    if (reading(i).samples > 1) sizes.push_back(reading(i).samples);
  stats->moving_variance_ratio_limit =
      q_med + opt.moving_sigma * std::max(theory(median(sizes)), robust);

  int count = 0, sphere_count = 0;
  double worst = 0;
  for (size_t i = 0; i < ns + nc; ++i) {
    if (std::isnan(q[i])) continue;
    const double limit = q_med + opt.moving_sigma * std::max(theory(reading(i).samples), robust);
    if (q[i] > limit) {
      moving[i] = true;
      ++count;
      sphere_count += i < ns;
      worst = std::max(worst, q[i]);
    }
  }
  stats->points_rejected_moving = count;
  if (count > 0)
    messages->push_back(
        std::to_string(count) + " bin" + (count > 1 ? "s" : "") + " flagged as moving (" +
        std::to_string(sphere_count) + " sphere, " + std::to_string(count - sphere_count) +
        " circle): spread above a static bin's, variance ratio > " +
        fmt(stats->moving_variance_ratio_limit, 3) + " (" + fmt(opt.moving_sigma, 2) +
        " sigma of a static bin's scatter; the worst " + fmt(worst, 3) +
        "): the rig was still swinging or was knocked; each is refitted with its excess "
        "spread as extra noise and rejected unless its residuals allow it; --moving-sigma "
        "sets the cut");
  return moving;
}

// --- 2. Preparation: the ellipsoid start, the points in output units, coverage.

struct Setup {
  std::vector<Point> pts;
  std::vector<int> run_ids;  // plane index -> run id
  Calibration start;         // prescale + affine start
  bool thermal = false;
  double t0_c = 20;
  bool have_sigma = false;  // some readings declare their noise
  int planes() const { return static_cast<int>(run_ids.size()); }
};

const Reading& reading_at(const FitInput& input, size_t i) {
  return i < input.sphere.size() ? input.sphere[i] : input.circles[i - input.sphere.size()];
}

Status prepare(const FitInput& input, const std::vector<bool>& moving, const std::vector<double>& q,
               Setup* su, FitStats* stats, const FitOptions& opt) {
  const size_t ns = input.sphere.size(), nc = input.circles.size();
  std::vector<Eigen::RowVector3d> raws;
  for (size_t i = 0; i < ns + nc; ++i)
    if (!moving[i]) raws.push_back(reading_at(input, i).raw);

  // Start: the closed-form ellipsoid, split into a pre-scale and a symmetric affine step (the
  // rotation of the polar decomposition is the gauge that no sphere can see).
  Result<Ellipsoid> ell = fit_ellipsoid(raws);
  if (!ell.ok()) return ell.status();
  // One common scale for all axes: with it the symmetric A of Eq. 3 is the same gauge as the
  // paper's (a per-axis scale would tilt the frame by a second-order rotation).
  double common = 0;
  for (int k = 0; k < 3; ++k) common += 1 / ell->shape.col(k).norm() / 3;
  Eigen::RowVector3d scale = Eigen::RowVector3d::Constant(common);
  Eigen::Matrix3d K = scale.asDiagonal() * ell->shape;  // u·K = (r − c)·S
  Eigen::Matrix3d IA = sqrtm_spd(K * K.transpose());
  Calibration& start = su->start;
  start.set_prescale(ell->center, scale);
  {
    Eigen::VectorXd p(9);
    p << IA(0, 0) - 1, IA(1, 1) - 1, IA(2, 2) - 1, IA(0, 1), IA(0, 2), IA(1, 2), 0, 0, 0;
    start.set_parameters(p);
  }

  // Declared standard errors in output units; unknown ones take the median of the known ones,
  // or an arbitrary common value (the noise model scales them to the residual anyway).
  std::vector<double> known;
  for (size_t i = 0; i < ns + nc; ++i) {
    const Reading& r = reading_at(input, i);
    if (r.sigma.minCoeff() > 0) known.push_back(r.sigma.cwiseQuotient(scale).norm() / std::sqrt(3));
  }
  su->have_sigma = !known.empty();
  const double sig_default = su->have_sigma ? median(known) : 1e-3;

  // Temperatures.
  double tmin = 1e300, tmax = -1e300, tsum = 0;
  int tn = 0;
  for (size_t i = 0; i < ns + nc; ++i) {
    const Reading& r = reading_at(input, i);
    if (std::isnan(r.temp_c) || moving[i]) continue;
    tmin = std::min(tmin, r.temp_c), tmax = std::max(tmax, r.temp_c), tsum += r.temp_c, ++tn;
  }
  su->t0_c = tn ? tsum / tn : 20;
  su->thermal = tn > 0 && tmax - tmin >= opt.min_temperature_span_k;

  std::map<int, int> plane_of_run;
  for (size_t i = 0; i < ns + nc; ++i) {
    const Reading& r = reading_at(input, i);
    Point p;
    p.raw = r.raw;
    p.sig = r.sigma.minCoeff() > 0 ? Eigen::RowVector3d(r.sigma.cwiseQuotient(scale))
                                   : Eigen::RowVector3d::Constant(sig_default);
    p.sig_declared = p.sig;
    p.temp_c = std::isnan(r.temp_c) ? su->t0_c : r.temp_c;
    if (i >= ns) {
      auto it = plane_of_run.find(r.run);
      if (it == plane_of_run.end()) {
        it = plane_of_run.emplace(r.run, static_cast<int>(su->run_ids.size())).first;
        su->run_ids.push_back(r.run);
      }
      p.plane = it->second;
    }
    p.moving = moving[i];
    p.active = !moving[i];
    su->pts.push_back(p);
  }
  // A flagged bin's excess: per axis (q − 1)·σ_static², σ_static² its declared variance over
  // q when its spreads are per axis, else the typical declared variance of a static bin.
  std::vector<double> sem2;
  for (const Point& p : su->pts)
    if (!p.moving) sem2.push_back(p.sig.squaredNorm() / 3);
  const double typical = median(sem2);
  for (size_t i = 0; i < su->pts.size(); ++i) {
    Point& p = su->pts[i];
    if (!p.moving || std::isnan(q[i])) continue;
    const double static_var =
        reading_at(input, i).samples > 1 ? p.sig.squaredNorm() / 3 / q[i] : typical;
    p.excess_var = (q[i] - 1) * static_var;
  }

  // Coverage: every one of the six axis directions needs readings within 60° of it.
  const char* names[6] = {"+x", "-x", "+y", "-y", "+z", "-z"};
  for (int dir = 0; dir < 6; ++dir) {
    int count = 0;
    for (const Point& p : su->pts) {
      if (!p.active) continue;
      Eigen::RowVector3d a = start.apply(p.raw, p.temp_c);
      double cosang = a(dir / 2) / a.norm() * (dir % 2 ? -1 : 1);
      if (cosang > 0.5) ++count;
    }
    if (count == 0)
      return Status(StatusCode::kInsufficientData,
                    std::string("coverage too poor: no reading within 60° of the sensor's ") +
                        names[dir] + " axis; record poses over the whole sphere");
  }

  std::vector<double> norms;
  for (auto& r : raws) norms.push_back(r.norm());
  const double med_norm = median(norms);
  if (med_norm > 0.5 && med_norm < 2) {
    double s = 0;
    for (auto& r : raws) s += (r.norm() - 1) * (r.norm() - 1);
    stats->stages.push_back({"raw", std::sqrt(s / raws.size()), 0});
  }
  stats->stages.push_back({"ellipsoid", rms_sphere_points(start, su->pts, false), 9});
  return Status::Ok();
}

// --- The noise model.

// The noise model that the residuals of `prob` support (docs/calibration.md, "The noise
// model"). With r the residual rows, v their declared variances and f = rows/(rows − params)
// the correction for the fitted parameters, ratio² = f·mean(r²/v):
// - ratio² ≤ 1 + 2·√(2/rows) (the readings scatter no more than they declare, to within the
//   statistical scatter of ratio² itself; or less: over-declared noise, e.g. per-sample
//   spreads without n), or no noise declared: scale2 = ratio², model_var = 0;
// - otherwise: scale2 = 1 and model_var such that f·Σ r²/(v + c·model_var) = rows: what the
//   declared noise does not explain is model error (conservative: it is not averaged down).
NoiseModel estimate_noise(const Problem& prob, const std::vector<Point>& pts, double params,
                          bool have_sigma, double* ratio) {
  std::vector<double> r2, v, c;
  for (size_t i = 0; i < pts.size(); ++i) {
    const Point& p = pts[i];
    if (!p.active) continue;
    double rs, rp;
    prob.residuals(p, &rs, &rp, nullptr);
    if (p.sphere_res) r2.push_back(rs * rs), v.push_back(prob.declared_sphere(i)), c.push_back(4);
    if (p.planar_res && prob.has_plane(p))
      r2.push_back(rp * rp), v.push_back(prob.declared_planar(i)), c.push_back(1);
  }
  const double n = static_cast<double>(r2.size());
  NoiseModel out;
  if (n < 1) return out;
  const double f = n / std::max(1.0, n - params);
  double sum = 0;
  for (size_t i = 0; i < r2.size(); ++i) sum += f * r2[i] / std::max(v[i], 1e-300);
  const double ratio2 = sum / n;
  *ratio = std::sqrt(ratio2);
  // An excess within two standard errors of a χ² mean (√(2/rows)) is not evidence of model
  // error: the declared noise is then scaled, as when it is over-declared.
  if (!have_sigma || ratio2 <= 1 + 2 * std::sqrt(2 / n)) {
    out.scale2 = ratio2;
    return out;
  }
  auto excess = [&](double s) {  // Σ f r²/(v + c s) − n, decreasing in s
    double t = 0;
    for (size_t i = 0; i < r2.size(); ++i) t += f * r2[i] / (v[i] + c[i] * s);
    return t - n;
  };
  double hi = 0;
  for (size_t i = 0; i < r2.size(); ++i) hi = std::max(hi, f * r2[i] / c[i]);
  double lo = 0;
  for (int it = 0; it < 100 && hi > 0; ++it) {
    const double mid = 0.5 * (lo + hi);
    (excess(mid) > 0 ? lo : hi) = mid;
  }
  out.scale2 = 1;
  out.model_var = 0.5 * (lo + hi);
  return out;
}

bool noise_close(const NoiseModel& a, const NoiseModel& b) {
  return std::abs(a.scale2 - b.scale2) <= 0.05 * std::max(a.scale2, b.scale2) &&
         std::abs(a.model_var - b.model_var) <= 0.05 * std::max(a.model_var, b.model_var) + 1e-30;
}

// σ̄: the typical total noise of one reading per axis, g (median over the sphere rows).
double typical_sigma(const Problem& prob, const std::vector<Point>& pts) {
  std::vector<double> v;
  for (size_t i = 0; i < pts.size(); ++i)
    if (pts[i].active && pts[i].sphere_res) v.push_back(1 / prob.sphere_weight(i) / 4);
  return std::sqrt(std::max(median(v), 1e-30));
}

// The second-difference prior's σ for a smoothness s on a grid of N (FitOptions::smoothness).
double smooth_sigma(double s, double sigma_bar, int n_inter) {
  return s * sigma_bar * std::pow(static_cast<double>(n_inter), -1.5);
}

// --- Building and solving one model structure.

// `from` with tables on a grid of n_inter in `order`: affine and thermal parameters kept, the
// tables resampled from from's (piecewise-linear; exact when n_inter is a multiple of from's)
// or zero.
Calibration resampled(const Calibration& from, int n_inter, TableOrder order) {
  Calibration c = from;
  c.set_tables(n_inter, order);
  Eigen::VectorXd q = c.parameters();
  const int n0 = from.n_inter();
  if (n0 > 0 && n_inter > 0 && from.order() == order) {
    const int ts = c.table_size();
    for (int k = 0; k < 3; ++k) {
      const std::vector<double>& t0 = from.tables()[k];
      for (int m = 0; m < ts; ++m) {
        const double x = double(m - n_inter) / n_inter * n0;
        const int left = std::clamp(static_cast<int>(std::floor(x)), -n0, n0 - 1);
        const double f = x - left;
        q(c.table_offset() + k * ts + m) = t0[left + n0] * (1 - f) + t0[left + n0 + 1] * f;
      }
    }
  }
  c.set_parameters(q);
  return c;
}

// How solve_structure solves a joint problem: from scratch; from a start that a change of the
// weights (the noise model, the smoothness) may have left at the minimum already, so that the
// Newton decrement is checked before Ceres runs; or by one Gauss–Newton step.
enum class Start { kCold, kWarm, kOneStep };

// Solves prob jointly, or by the paper's sequence (Sec. 3.2.2) when `sequential` (whose stages
// are always solved from scratch).
Status solve_structure(Problem* prob, std::vector<Point>& pts, bool sequential,
                       const FitOptions& opt, Start start = Start::kCold) {
  for (Point& p : pts) {
    p.sphere_res = true;
    p.planar_res = p.plane >= 0;
  }
  auto& freem = prob->free_mask();
  std::fill(freem.begin(), freem.end(), true);
  prob->gauge = true;
  const int N = prob->cal().n_inter();
  if (!sequential || N == 0 || prob->planes() == 0) {
    if (start == Start::kOneStep) return prob->gauss_newton_step();
    return prob->solve(start == Start::kWarm);
  }
  // 1: sphere only, |m| ≤ D0/Δ fixed at zero.
  const int nd0 = static_cast<int>(std::floor(opt.d0 * N));
  for (Point& p : pts) p.planar_res = false;
  const int np = prob->cal().parameter_count();
  for (int j = np; j < prob->total(); ++j) freem[j] = false;
  auto d0_node = [&](int i) {
    int rel = i - prob->cal().table_offset();
    if (rel < 0 || rel >= 3 * prob->cal().table_size()) return false;
    int m = rel % prob->cal().table_size() - N;
    return std::abs(m) <= nd0;
  };
  for (int i = 0; i < np; ++i) freem[i] = !d0_node(i);
  Status s = prob->solve();
  if (!s.ok()) return s;
  // 2: each run's plane from its points outside the D0 region.
  prob->init_planes(true);
  // 3: the D0 entries from the planar constraints of Eq. 16 alone.
  for (Point& p : pts) {
    p.sphere_res = false;
    p.planar_res = p.plane >= 0;
  }
  for (int i = 0; i < prob->total(); ++i) freem[i] = d0_node(i);
  prob->gauge = false;
  s = prob->solve();
  for (Point& p : pts) {
    p.sphere_res = true;
    p.planar_res = p.plane >= 0;
  }
  return s;
}

// --- 3. The affine stage.

// The affine fit of Eq. 3 on every reading as a spherical constraint, with outliers rejected
// against the declared noise, then the thermal term if the temperatures span enough; the
// noise model of its residuals starts the selection. Its outliers are active again after it:
// the full model judges them anew.
Status fit_affine_stage(Setup& su, const FitOptions& opt, FitStats* stats, Calibration* affine,
                        NoiseModel* noise) {
  std::vector<bool> outlier(su.pts.size(), false);
  auto prob = std::make_unique<Problem>(su.start, &su.pts, 0, opt);
  if (Status s = prob->solve(); !s.ok()) return s;
  for (int round = 0; round < 3; ++round) {
    if (reject_outliers(*prob, su.pts, opt, outlier) == 0) break;
    if (Status s = prob->solve(); !s.ok()) return s;
  }
  stats->stages.push_back({"affine", rms_sphere_points(prob->cal(), su.pts, false), 9});
  if (su.thermal) {
    Calibration c = prob->cal();
    Eigen::VectorXd p = c.parameters();
    c.set_thermal(true, su.t0_c);
    Eigen::VectorXd q = Eigen::VectorXd::Zero(c.parameter_count());
    q.head(9) = p;
    c.set_parameters(q);
    prob = std::make_unique<Problem>(c, &su.pts, 0, opt);
    if (Status s = prob->solve(); !s.ok()) return s;
    stats->stages.push_back({"affine+thermal", rms_sphere_points(prob->cal(), su.pts, false), 18});
  }
  *affine = prob->cal();
  double ratio = 0;
  *noise = estimate_noise(*prob, su.pts, affine->parameter_count(), su.have_sigma, &ratio);
  for (size_t i = 0; i < su.pts.size(); ++i)
    if (outlier[i]) su.pts[i].active = true;
  return Status::Ok();
}

// --- 4. Model selection.

double reml_weight(Problem* prob, bool rougher_only = false);

// Held-out score of a fit: per test point its χ² under a fixed noise model (the affine stage's,
// the same for every candidate; sphere row and, on a circle, planar row), their mean per row,
// and the RMS of |a| − 1.
struct Score {
  std::vector<double> z2;
  double chi2 = 0;
  double rms_g = 0;
};

Score score_heldout(const Problem& prob, const std::vector<Point>& pts,
                    const std::vector<size_t>& test, const NoiseModel& metric) {
  Score s;
  double sum = 0, sq = 0;
  int rows = 0;
  for (size_t i : test) {
    double rs, rp;
    Eigen::RowVector3d a;
    prob.residuals(pts[i], &rs, &rp, &a);
    double z = rs * rs / std::max(metric.sphere(prob.declared_sphere(i)), 1e-30);
    ++rows;
    if (prob.has_plane(pts[i]))
      z += rp * rp / std::max(metric.planar(prob.declared_planar(i)), 1e-30), ++rows;
    s.z2.push_back(z);
    sum += z;
    sq += (a.norm() - 1) * (a.norm() - 1);
  }
  s.chi2 = rows ? sum / rows : 0;
  s.rms_g = test.empty() ? 0 : std::sqrt(sq / test.size());
  return s;
}

// Paired comparison on the same held-out points: is `a` better than `b` by at least 1 % and by
// more than two standard errors of the difference?
bool significantly_better(const Score& a, const Score& b) {
  const size_t n = std::min(a.z2.size(), b.z2.size());
  if (n < 2) return a.chi2 < b.chi2;
  double m = 0, m2 = 0;
  for (size_t i = 0; i < n; ++i) m += a.z2[i] - b.z2[i];
  m /= n;
  for (size_t i = 0; i < n; ++i) m2 += (a.z2[i] - b.z2[i] - m) * (a.z2[i] - b.z2[i] - m);
  const double se = std::sqrt(m2 / (n - 1) / n);
  return a.chi2 < 0.99 * b.chi2 && m < -2 * se;
}

// A chosen structure and the state to start the final fit from.
struct Choice {
  int n_inter = 0;
  TableOrder order = TableOrder::kBeforeAffine;
  double smooth_sigma_g = 0;  // σ of a second difference (0: no tables)
  Calibration cal;
  std::vector<Eigen::RowVector3d> plane_n;
  std::vector<double> plane_c;
  NoiseModel noise;      // estimated from the training fit
  double sigma_bar = 0;  // σ̄ of the affine stage, the unit of FitOptions::smoothness
  Score score;
};

Choice choice_of(const Problem& prob, double sigma_g, NoiseModel noise, Score score) {
  Choice c;
  c.n_inter = prob.cal().n_inter();
  c.order = prob.cal().order();
  c.smooth_sigma_g = sigma_g;
  c.cal = prob.cal();
  for (int j = 0; j < prob.planes(); ++j) {
    c.plane_n.push_back(prob.plane_n(j));
    c.plane_c.push_back(prob.plane_c(j));
  }
  c.noise = noise;
  c.score = std::move(score);
  return c;
}

int parameters_of(int n_inter, bool thermal, int planes) {
  return 9 + (n_inter > 0 ? 3 * (2 * n_inter + 1) : 0) + (thermal ? 9 : 0) + 4 * planes;
}

// Where the smoothness starts (FitOptions::smoothness relative to the affine stage's noise):
// the maximum-marginal-likelihood value of the paper-profile unit, to within the factor 2 of
// the final search, so that the search is short; any start gives the same result.
constexpr double kSmoothStart = 256;

// N_inter and order by held-out validation (docs/calibration.md, "Model selection"): a fixed
// pseudo-random fraction of the sphere and circle points is held out; on the rest the grid is
// refined 25, 50, 100, ... (10, 20, ... for small data sets; each fit started from the coarser one,
// exactly representable on the doubled grids) while the held-out χ² improves significantly. The
// smoothness is a continuous penalty, the same on every grid; the final fit chooses its weight
// (REML).
Result<Choice> select_model(const Setup& su, const Calibration& affine, const NoiseModel& noise,
                            const FitOptions& opt, FitStats* stats, std::string* why) {
  std::vector<Point> pts = su.pts;
  std::vector<size_t> test;
  int active = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    if (!pts[i].active) continue;
    ++active;
    uint64_t h = (i + 1) * 0x9E3779B97F4A7C15ull;
    h ^= h >> 29;
    if ((h % 1000) < opt.heldout_fraction * 1000) {
      pts[i].active = false;
      test.push_back(i);
    }
  }
  const int n_planes = su.planes();
  std::vector<int> ladder;
  int capped = 0;  // the first grid the data would support above opt.max_n_inter
  if (opt.n_inter > 0) {
    ladder = {opt.n_inter};
  } else if (opt.n_inter < 0) {
    // 25, 50, 100, ...: each fit starts exactly from the one before. A data set too small for
    // 25 intervals (a few hundred readings) tries 10. Not 10 first for every data set: a grid
    // too coarse to follow fine structure would not improve on the affine fit, and the ladder
    // would stop before the grid that does (the fine-ripple design: 244" at 10 against 75"
    // at 200).
    const bool small = 2 * parameters_of(25, su.thermal, n_planes) > active;
    for (int n = small ? 10 : 25; 2 * parameters_of(n, su.thermal, n_planes) <= active; n *= 2) {
      if (n > opt.max_n_inter) {
        capped = n;
        break;
      }
      ladder.push_back(n);
    }
  }
  std::vector<TableOrder> orders;
  if (opt.order == FitOptions::Order::kAuto)
    orders = {TableOrder::kAfterAffine, TableOrder::kBeforeAffine};
  else
    orders = {opt.order == FitOptions::Order::kAfterAffine ? TableOrder::kAfterAffine
                                                           : TableOrder::kBeforeAffine};

  auto base = std::make_unique<Problem>(affine, &pts, n_planes, opt);
  base->noise = noise;
  base->init_planes(false);
  if (Status s = solve_structure(base.get(), pts, false, opt); !s.ok()) return s;
  const double sigma_bar = typical_sigma(*base, pts);
  Choice best = choice_of(*base, 0, noise, score_heldout(*base, pts, test, noise));
  best.sigma_bar = sigma_bar;
  stats->validation.push_back({0, 0, best.score.rms_g, best.score.chi2});
  if (ladder.empty()) {
    *why = opt.n_inter == 0 ? "affine only, as asked"
                            : "affine only: too few readings for tables (10 intervals need " +
                                  std::to_string(2 * parameters_of(10, su.thermal, n_planes)) +
                                  ", got " + std::to_string(active) + ")";
    return best;
  }
  const bool auto_smooth = opt.smoothness < 0 && !opt.sequential;
  const Choice affine_choice = best;
  std::string order_note, stop_note;
  bool first_order = true;
  for (TableOrder order : orders) {
    Choice cur = affine_choice;
    std::unique_ptr<Problem> prev;
    std::string stop;
    double s = opt.smoothness > 0 ? opt.smoothness : kSmoothStart;
    for (int N : ladder) {
      const Calibration& from = prev ? prev->cal() : base->cal();
      auto prob = std::make_unique<Problem>(resampled(from, N, order), &pts, n_planes, opt);
      prob->copy_planes(prev ? *prev : *base);
      prob->noise = cur.noise;
      prob->smooth_weight = std::pow(smooth_sigma(s, sigma_bar, N), -2);
      // A grid starts from the affine fit (tables zero) or from the coarser fit, which it
      // represents exactly, and takes one Gauss–Newton step (the normal equations at that
      // start, solved densely; no Ceres run, whose setup costs more than the step here): the
      // problem is nearly quadratic (on the paper unit the next step lowers χ² by 10⁻⁷ of the
      // first, moving the parameters by < 0.01 σ), so the step is the fit for the held-out
      // decision and the start of the next grid; the final fit (Ceres) converges. A grid that
      // does not contain the one before, and the paper's sequential procedure, are solved.
      const bool refine = !opt.sequential && (prev == nullptr || N % prev->cal().n_inter() == 0);
      if (Status st = solve_structure(prob.get(), pts, opt.sequential, opt,
                                      refine ? Start::kOneStep : Start::kCold);
          !st.ok())
        return st;
      Score sc = score_heldout(*prob, pts, test, noise);
      stats->validation.push_back({N, s, sc.rms_g, sc.chi2});
      if (opt.n_inter > 0 || significantly_better(sc, cur.score)) {
        double ratio = 0;
        const NoiseModel nm =
            estimate_noise(*prob, pts, prob->total() - 4 * n_planes, su.have_sigma, &ratio);
        if (auto_smooth) {
          // A rougher table for this grid and the next, where REML under this grid's noise
          // model asks for one: a sensor with structure finer than the paper's (the
          // fine-ripple design) needs it, and with the start's smoothness a finer grid would
          // not show its gain (N_inter 200 and 75" against 28" at 800). Never smoother: a
          // grid too coarse for the structure takes what it cannot follow as noise, and a
          // smoother prior would hide what the next grid gains. The final fit's REML sets the
          // weight of the grid chosen.
          prob->noise = nm;
          prob->linearize();
          const double w = reml_weight(prob.get(), true);
          if (w != prob->smooth_weight) {
            prob->smooth_weight = w;
            s = std::pow(w, -0.5) / smooth_sigma(1, sigma_bar, N);
            sc = score_heldout(*prob, pts, test, noise);
            stats->validation.push_back({N, s, sc.rms_g, sc.chi2});
          }
        }
        cur = choice_of(*prob, smooth_sigma(s, sigma_bar, N), nm, std::move(sc));
        cur.sigma_bar = sigma_bar;
        prev = std::move(prob);
        continue;
      }
      stop = "N_inter " + std::to_string(N) + " did not improve the held-out chi2 significantly (" +
             fmt(sc.chi2, 4) + " against " + fmt(cur.score.chi2, 4) + ")";
      break;
    }
    if (stop.empty() && opt.n_inter < 0)
      stop = capped > 0 ? "N_inter " + std::to_string(capped) +
                              " not tried: the data would support it, but it is above the "
                              "limit of " +
                              std::to_string(opt.max_n_inter) +
                              " (max_n_inter; the time grows as N_inter^3)"
                        : "a finer grid would need more than the " + std::to_string(active) +
                              " readings (two per parameter)";
    if (orders.size() > 1)
      order_note += std::string(table_order_name(order)) + " N=" + std::to_string(cur.n_inter) +
                    ": chi2 " + fmt(cur.score.chi2, 4) + "; ";
    if (first_order || cur.score.chi2 < best.score.chi2) {
      best = std::move(cur);
      stop_note = stop;
    }
    first_order = false;
  }
  if (orders.size() > 1) stats->order_choice = "held-out: " + order_note;
  if (best.n_inter == 0)
    *why = "affine only: tables did not improve the held-out chi2 significantly";
  else if (opt.n_inter > 0)
    *why = "N_inter " + std::to_string(best.n_inter) + " as asked";
  else
    *why = "N_inter " + std::to_string(best.n_inter) + " by held-out validation (" +
           std::to_string(test.size()) + " readings held out): " + stop_note;
  return best;
}

// The smoothness by maximum marginal likelihood (REML; docs/calibration.md, "Model
// selection"): with the data weighted by the noise model and the prior's row weight w,
// −2·log p(data | w) = min over x of [χ²_data + w·|D·x|²] + log det(H_data + w·P) − rank(P)·log w
// up to a constant. Each ladder step (factor 2 in w) is evaluated from the converged fit to
// first order in x and exactly in χ²; the walk goes on while the criterion falls. Returns the
// best smoothness weight and leaves the parameters at the step to it (the refit's first step).
// With `rougher_only`, the walk goes only to smaller weights.
double reml_weight(Problem* prob, bool rougher_only) {
  const int ts = prob->cal().table_size();
  if (ts < 3) return prob->smooth_weight;
  const double rank_p = 3.0 * (ts - 2);
  const Eigen::VectorXd x0 = prob->get();
  const Eigen::VectorXd g1 = prob->smoothness_gradient();
  const double w0 = prob->smooth_weight;
  Eigen::VectorXd delta, best_delta;
  auto evaluate = [&](double w, double* out) {
    Eigen::MatrixXd h = prob->normal;
    prob->add_smoothness(&h, w - w0);
    Eigen::LLT<Eigen::MatrixXd> llt(h);
    if (llt.info() != Eigen::Success) return false;
    delta = -llt.solve((w - w0) * g1);
    prob->put(x0 + delta);
    const double save = prob->smooth_weight;
    prob->smooth_weight = w;
    const double penalised = prob->chi2_now();
    prob->smooth_weight = save;
    prob->put(x0);
    double logdet = 0;
    for (int i = 0; i < h.rows(); ++i) logdet += 2 * std::log(llt.matrixLLT()(i, i));
    *out = penalised + logdet - rank_p * std::log(w);
    return true;
  };
  double best_w = w0, best = 0;
  if (!evaluate(w0, &best)) return w0;
  for (double dir : {0.5, 2.0}) {  // a weight 2x smaller is a smoothness √2 larger
    if (rougher_only && dir > 1) break;
    bool moved = false;
    for (double w = w0 * dir; w > 1e-12 && w < 1e40; w *= dir) {
      double c;
      if (!evaluate(w, &c) || !(c < best)) break;
      best = c;
      best_w = w;
      best_delta = delta;
      moved = true;
    }
    if (moved) break;
  }
  if (best_w != w0) prob->put(x0 + best_delta);  // the linearised step to the new weight
  return best_w;
}

// --- 5. The final fit.

// Re-estimates the noise model from prob's residuals and refits until it settles (at most
// three rounds).
Status settle_noise(Problem* prob, std::vector<Point>& pts, const Setup& su, const FitOptions& opt,
                    double* ratio) {
  // The paper's sequence leaves the normal matrix of its last stage (planar rows only): the
  // effective parameters need the one of every row.
  if (opt.sequential) prob->linearize();
  const double params = prob->effective_parameters();
  for (int round = 0; round < 3; ++round) {
    const NoiseModel nm = estimate_noise(*prob, pts, params, su.have_sigma, ratio);
    if (noise_close(nm, prob->noise)) return Status::Ok();
    prob->noise = nm;
    if (Status s = solve_structure(prob, pts, opt.sequential, opt, Start::kWarm); !s.ok()) return s;
  }
  return Status::Ok();
}

struct Final {
  std::unique_ptr<Problem> prob;
  std::vector<bool> outlier;
  int restored = 0;
  double ratio = 0;   // residual ÷ declared noise
  bool reml = false;  // the smoothness was chosen by REML (else as the selection left it)
};

Status fit_final(Setup& su, const Choice& choice, const FitOptions& opt, FitReport* report,
                 Final* out) {
  FitStats& stats = report->calibration.stats;
  std::vector<Point>& pts = su.pts;
  const int n_planes = su.planes();
  out->prob = std::make_unique<Problem>(choice.cal, &pts, n_planes, opt);
  Problem& prob = *out->prob;
  for (int j = 0; j < n_planes; ++j) {
    prob.plane_n(j) = choice.plane_n[j];
    prob.plane_c(j) = choice.plane_c[j];
  }
  prob.noise = choice.noise;
  prob.smooth_weight = choice.n_inter > 0 ? std::pow(choice.smooth_sigma_g, -2) : 0;
  if (Status s = solve_structure(&prob, pts, opt.sequential, opt); !s.ok()) return s;
  if (Status s = settle_noise(&prob, pts, su, opt, &out->ratio); !s.ok()) return s;
  if (choice.n_inter > 0 && opt.smoothness < 0 && !opt.sequential) {
    for (int round = 0; round < 3; ++round) {
      const double w = reml_weight(&prob);
      if (w == prob.smooth_weight) break;
      prob.smooth_weight = w;
      if (Status s = solve_structure(&prob, pts, false, opt, Start::kWarm); !s.ok()) return s;
      if (Status s = settle_noise(&prob, pts, su, opt, &out->ratio); !s.ok()) return s;
    }
    out->reml = true;
  }

  // A bin flagged as moving is tried again with its excess spread as extra noise (what its
  // motion adds to its mean, were the motion white): it is fitted with the rest, and it stays
  // when its residuals are within 3σ of that noise, else it is rejected as moving. On a sensor
  // whose error is mostly model error (a real hand-held recording) a somewhat larger spread
  // does not make a pose worse than the others, and losing it can cost coverage; a bin that a
  // knock or a swing moved stays out.
  std::vector<size_t> tried;
  for (size_t i = 0; i < pts.size(); ++i) {
    Point& p = pts[i];
    if (!p.moving) continue;
    tried.push_back(i);
    p.active = true;
    p.sig = (p.sig.array().square() + p.excess_var).sqrt().matrix();
  }
  if (!tried.empty()) {
    if (Status s = solve_structure(&prob, pts, opt.sequential, opt); !s.ok()) return s;
    int rejected = 0;
    for (size_t i : tried) {
      Point& p = pts[i];
      double rs, rp;
      prob.residuals(p, &rs, &rp, nullptr);
      const bool ok = rs * rs * prob.sphere_weight(i) <= 9 &&
                      (!prob.has_plane(p) || rp * rp * prob.planar_weight(i) <= 9);
      if (ok) {
        p.moving = false;
        ++out->restored;
      } else {
        p.active = false;
        p.sig = p.sig_declared;
        ++rejected;
      }
    }
    if (rejected > 0)
      if (Status s = solve_structure(&prob, pts, opt.sequential, opt); !s.ok()) return s;
    if (out->restored > 0)
      report->messages.push_back(
          std::to_string(out->restored) +
          " of the bins flagged as moving kept, with their excess spread as extra noise: their "
          "residuals are within 3 sigma of it");
  }

  // Circle runs whose shaft moved: planar χ²/n far above the sphere's, both against the
  // declared noise alone (a model error adds the same to both; a moved shaft only to its run).
  auto reduced_sphere = [&]() {
    double chi = 0;
    int n = 0;
    for (size_t i = 0; i < pts.size(); ++i) {
      if (!pts[i].active || pts[i].plane >= 0) continue;
      double rs, rp;
      prob.residuals(pts[i], &rs, &rp, nullptr);
      chi += rs * rs / std::max(prob.declared_sphere(i), 1e-300);
      ++n;
    }
    return n ? chi / n : 0.0;
  };
  if (n_planes > 0) {
    const double ref = std::max(reduced_sphere(), 1e-12);
    std::vector<int> bad;
    for (int j = 0; j < n_planes; ++j) {
      double chi = 0, sq = 0;
      int n = 0;
      for (size_t i = 0; i < pts.size(); ++i) {
        if (!pts[i].active || pts[i].plane != j) continue;
        double rs, rp;
        prob.residuals(pts[i], &rs, &rp, nullptr);
        chi += rp * rp / std::max(prob.declared_planar(i), 1e-300);
        sq += rp * rp;
        ++n;
      }
      if (n > 0 && chi / n > opt.circle_reject_ratio * ref) {
        bad.push_back(j);
        report->messages.push_back(
            "circle run " + std::to_string(su.run_ids[j]) + " rejected: its plane residual (" +
            fmt(std::sqrt(sq / n)) + " g RMS) is " + fmt(std::sqrt(chi / n / ref), 2) +
            "× what the sphere fit leads to expect; the shaft's tilt changed during the run; "
            "repeat it");
      }
    }
    if (!bad.empty()) {
      for (Point& p : pts)
        if (p.plane >= 0 && std::find(bad.begin(), bad.end(), p.plane) != bad.end())
          p.active = false;
      for (int j : bad) {
        stats.circle_runs_rejected.push_back(su.run_ids[j]);
        prob.kill_plane(j);
      }
      if (Status s = solve_structure(&prob, pts, opt.sequential, opt); !s.ok()) return s;
      if (Status s = settle_noise(&prob, pts, su, opt, &out->ratio); !s.ok()) return s;
    }
  }

  // Outliers, against the noise model.
  out->outlier.assign(pts.size(), false);
  bool changed = false;
  for (int round = 0; round < 3; ++round) {
    if (reject_outliers(prob, pts, opt, out->outlier, 1.0) == 0) break;
    changed = true;
    if (Status s = solve_structure(&prob, pts, opt.sequential, opt); !s.ok()) return s;
  }
  if (changed)
    if (Status s = settle_noise(&prob, pts, su, opt, &out->ratio); !s.ok()) return s;
  return Status::Ok();
}

// The part of the model error that is correlated in time but not in direction: an offset
// that wanders (a sensor whose errors are not white). It is noise to the weights, but not a
// calibration error of any direction, so it does not enter the predicted error.
// A sphere residual is r ≈ 2·d·e, d the reading's direction and e its error vector. For two
// readings close in time (1 to 3 apart in the input order) but at least 20° apart in
// direction, a wander with per-axis variance σ_w² (shared by both) gives
// E[r_i·r_j] = 4·σ_w²·(d_i·d_j), while a systematic error of the model, being a function of the
// direction, does not correlate over that angle, nor does white noise. So
// σ_w² = Σ r_i·r_j·c_ij / (4·Σ c_ij²), c_ij = d_i·d_j, by least squares over those pairs. Without
// enough such pairs (a rig that steps to the next direction nearby, a few hand-held poses) it
// is 0 and the whole model error stays calibration error: an error correlated neither in time
// nor in direction (structure finer than the mesh) stays too.
double wander_variance(const Problem& prob, const std::vector<Point>& pts) {
  std::vector<Eigen::RowVector3d> dir;
  std::vector<double> r;
  for (const Point& p : pts) {
    if (!p.active || p.plane >= 0) continue;
    double rs, rp;
    Eigen::RowVector3d a;
    prob.residuals(p, &rs, &rp, &a);
    dir.push_back(a.normalized());
    r.push_back(rs);
  }
  const size_t n = r.size();
  const double max_c = std::cos(20 * units::kDeg);
  double num = 0, den = 0;
  int pairs = 0;
  for (size_t i = 0; i < n; ++i)
    for (size_t lag = 1; lag <= 3 && i + lag < n; ++lag) {
      const double c = dir[i].dot(dir[i + lag]);
      if (c > max_c) continue;
      num += r[i] * r[i + lag] * c;
      den += c * c;
      ++pairs;
    }
  if (pairs < 200 || den < 50) return 0;
  return std::max(0.0, num / (4 * den));
}

// --- 6. Covariance, predicted errors and the summary.

std::string diagnose(bool have_sigma, double ratio, double model_sigma_g) {
  if (!have_sigma)
    return "the readings declare no noise (no sx, sy, sz): the noise is taken from the residual, "
           "which cannot tell model error from noise";
  if (ratio < 0.5)
    return "the residual is " + fmt(ratio, 2) +
           " of the declared noise: the spreads are probably per-sample standard deviations "
           "with n missing (or the noise is over-declared); the noise is scaled to the residual, "
           "which then cannot tell model error from noise: the predicted error assumes no model "
           "error; give n to separate them";
  if (ratio > 1.5)
    return "the residual is " + fmt(ratio, 2) +
           "x the declared noise: the model is too small for this sensor, the poses were not "
           "static, or the sensor's errors are not white; the excess (" +
           fmt(model_sigma_g, 3) +
           " g per axis) is taken as model error in the weights, the cuts and the predicted "
           "error";
  return "the residual matches the declared noise (ratio " + fmt(ratio, 3) + ")";
}

Status finish(const FitInput& input, Setup& su, Final& fin, FitReport* report) {
  FitStats& stats = report->calibration.stats;
  Problem& prob = *fin.prob;
  const size_t ns = input.sphere.size(), nc = input.circles.size();
  const int n_planes = su.planes();
  Calibration cal = prob.cal();
  cal.set_calibration_site(input.site);
  stats.iterations = prob.iterations;
  int used = 0, circle_used = 0, moving = 0;
  for (const Point& p : su.pts) {
    if (p.active) (p.plane >= 0 ? circle_used : used)++;
    moving += p.moving;
  }
  stats.points_used = used + circle_used;
  stats.circle_points_used = circle_used;
  stats.points_rejected_moving = moving;
  stats.points_restored_moving = fin.restored;
  stats.points_rejected_outlier =
      static_cast<int>(std::count(fin.outlier.begin(), fin.outlier.end(), true));
  const int n_total = prob.total();
  // Covariance from the final normal matrix (data + priors) on all parameters jointly.
  for (Point& p : su.pts) {
    p.sphere_res = true;
    p.planar_res = p.plane >= 0;
  }
  std::fill(prob.free_mask().begin(), prob.free_mask().end(), true);
  prob.gauge = true;
  prob.linearize();
  const int dof = std::max(1, prob.data_rows - n_total);
  const double red = prob.data_chi2 / dof;
  stats.reduced_chi2 = red;
  Eigen::LLT<Eigen::MatrixXd> llt(prob.normal);
  Eigen::MatrixXd cov;
  if (llt.info() == Eigen::Success) {
    // H⁻¹ = L⁻ᵀ·L⁻¹, with L⁻¹ (lower triangular) solved a block of columns at a time on L's
    // trailing block: about a third of the arithmetic of solving H·X = I.
    const auto& l = llt.matrixLLT();
    Eigen::MatrixXd linv = Eigen::MatrixXd::Zero(n_total, n_total);
    constexpr int kBlock = 64;
    for (int j = 0; j < n_total; j += kBlock) {
      const int w = std::min(kBlock, n_total - j);
      Eigen::MatrixXd e = Eigen::MatrixXd::Identity(n_total - j, w);
      l.bottomRightCorner(n_total - j, n_total - j).triangularView<Eigen::Lower>().solveInPlace(e);
      linv.block(j, j, n_total - j, w) = e;
    }
    cov = linv.triangularView<Eigen::Lower>().transpose() * linv;
  } else {
    cov = prob.normal.ldlt().solve(Eigen::MatrixXd::Identity(n_total, n_total));
  }
  cov *= red;
  const int np = cal.parameter_count();
  cal.sigma = cov.diagonal().head(np).cwiseMax(0).cwiseSqrt();
  for (int i = 0; i < 9; ++i)
    if (cal.sigma(i) > 0.02)
      return Status(StatusCode::kInsufficientData,
                    "coverage too poor for the model: the affine parameter " +
                        cal.parameter_names()[i] + " is uncertain to ±" + fmt(cal.sigma(i)) +
                        "; record poses over the whole sphere");
  cal.covariance = cov.topLeftCorner(np, np);
  stats.declared_ratio = su.have_sigma ? fin.ratio : 0;
  stats.noise_scale = std::sqrt(prob.noise.scale2);
  stats.model_sigma_g = std::sqrt(prob.noise.model_var);
  const double wander =
      prob.noise.model_var > 0 ? std::min(prob.noise.model_var, wander_variance(prob, su.pts)) : 0;
  stats.wander_sigma_g = std::sqrt(wander);
  cal.model_sigma_g = std::sqrt(prob.noise.model_var - wander);
  stats.diagnosis = diagnose(su.have_sigma, fin.ratio, stats.model_sigma_g);
  if (wander > 0.25 * prob.noise.model_var)
    stats.diagnosis += "; of it, " + fmt(stats.wander_sigma_g, 3) +
                       " g per axis is correlated in time but not in direction (an offset that "
                       "wanders), noise rather than a calibration error: the predicted error "
                       "leaves it out";

  double sq = 0, sqp = 0, noise = 0, ang = 0, ang_max = 0;
  int nsq = 0, nsp = 0;
  for (const Point& p : su.pts) {
    if (!p.active) continue;
    Eigen::RowVector3d a = cal.apply(p.raw, p.temp_c);
    if (p.plane >= 0) {
      double rp = prob.plane_n(p.plane).dot(a) - prob.plane_c(p.plane);
      sqp += rp * rp;
      ++nsp;
      continue;
    }
    double e = a.norm() - 1;
    sq += e * e;
    Eigen::RowVector3d dir = a / a.norm();
    noise += dir.cwiseProduct(p.sig_declared).squaredNorm();
    ++nsq;
    const double sigma_rad = cal.direction_sigma_rad(p.raw, p.temp_c);
    ang += sigma_rad * sigma_rad;
    ang_max = std::max(ang_max, sigma_rad);
  }
  stats.residual_rms_g = nsq ? std::sqrt(sq / nsq) : 0;
  stats.planar_rms_g = nsp ? std::sqrt(sqp / nsp) : 0;
  stats.noise_floor_g = su.have_sigma && nsq ? std::sqrt(noise / nsq) : 0;
  stats.predicted_angle_rms_rad = nsq ? std::sqrt(ang / nsq) : 0;
  stats.predicted_angle_max_rad = ang_max;
  if (cal.n_inter() > 0)
    stats.stages.push_back({"tables N_inter=" + std::to_string(cal.n_inter()) + " " +
                                table_order_name(cal.order()) + (n_planes ? " + planar" : ""),
                            rms_sphere_points(cal, su.pts, false), np});
  stats.stages.push_back({"final (sphere points)", stats.residual_rms_g, np});

  for (int j = 0; j < n_planes; ++j) {
    if (std::find(stats.circle_runs_rejected.begin(), stats.circle_runs_rejected.end(),
                  su.run_ids[j]) != stats.circle_runs_rejected.end())
      continue;
    double s2 = 0;
    int n = 0;
    for (const Point& p : su.pts)
      if (p.active && p.plane == j) {
        double r = prob.plane_n(j).dot(cal.apply(p.raw, p.temp_c)) - prob.plane_c(j);
        s2 += r * r;
        ++n;
      }
    report->planes.push_back(
        {su.run_ids[j], prob.plane_n(j), prob.plane_c(j), n ? std::sqrt(s2 / n) : 0});
  }
  report->sphere_used.assign(ns, false);
  report->circles_used.assign(nc, false);
  report->sphere_moving.assign(ns, false);
  report->circles_moving.assign(nc, false);
  for (size_t i = 0; i < su.pts.size(); ++i) {
    (i < ns ? report->sphere_used[i] : report->circles_used[i - ns]) = su.pts[i].active;
    (i < ns ? report->sphere_moving[i] : report->circles_moving[i - ns]) = su.pts[i].moving;
  }
  FitStats keep = stats;
  report->calibration = cal;
  report->calibration.stats = keep;
  return Status::Ok();
}

}  // namespace

Result<Ellipsoid> fit_ellipsoid(const std::vector<Eigen::RowVector3d>& points) {
  const int n = static_cast<int>(points.size());
  if (n < 9)
    return Status(StatusCode::kInsufficientData,
                  "an ellipsoid needs at least 9 readings; got " + std::to_string(n));
  Eigen::RowVector3d c0 = Eigen::RowVector3d::Zero();
  for (auto& p : points) c0 += p;
  c0 /= n;
  double s0 = 0;
  for (auto& p : points) s0 += (p - c0).squaredNorm();
  s0 = std::sqrt(s0 / n);
  if (!(s0 > 0)) return Status(StatusCode::kInsufficientData, "all readings are identical");
  // q·Q·qᵀ + 2·b·q = 1 in the normalised coordinates q = (r − c0)/s0: linear in 9 unknowns.
  Eigen::MatrixXd D(n, 9);
  for (int i = 0; i < n; ++i) {
    Eigen::RowVector3d q = (points[i] - c0) / s0;
    D.row(i) << q(0) * q(0), q(1) * q(1), q(2) * q(2), 2 * q(0) * q(1), 2 * q(0) * q(2),
        2 * q(1) * q(2), 2 * q(0), 2 * q(1), 2 * q(2);
  }
  Eigen::VectorXd th = (D.transpose() * D).ldlt().solve(D.transpose() * Eigen::VectorXd::Ones(n));
  Eigen::Matrix3d Q;
  Q << th(0), th(3), th(4), th(3), th(1), th(5), th(4), th(5), th(2);
  Eigen::RowVector3d bq(th(6), th(7), th(8));
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(Q);
  if (!(es.eigenvalues().minCoeff() > 1e-6 * es.eigenvalues().maxCoeff()))
    return Status(StatusCode::kInsufficientData,
                  "coverage too poor: the readings do not determine an ellipsoid (they must "
                  "spread over the whole sphere, not one side or one circle)");
  Eigen::RowVector3d c = -bq * Q.inverse();
  double k = 1 + c * Q * c.transpose();
  if (!(k > 0))
    return Status(StatusCode::kInsufficientData,
                  "coverage too poor: the readings do not determine an ellipsoid");
  Ellipsoid e;
  e.center = c0 + s0 * c;
  e.shape = sqrtm_spd(Q / k) / s0;
  return e;
}

Reading bin_reading(const Eigen::RowVector3d& mean, const Eigen::RowVector3d& spread, int samples,
                    double temp_c) {
  PLUMB_CHECK(samples >= 1 && spread.minCoeff() >= 0);
  Reading r;
  r.raw = mean;
  r.sigma = spread / std::sqrt(double(samples));
  r.spread = spread.norm();
  r.samples = samples;
  r.temp_c = temp_c;
  return r;
}

double bin_mean_sem(const Eigen::RowVector3d& spread, int samples) {
  return std::sqrt(spread.squaredNorm() / (3.0 * std::max(1, samples)));
}

double sphere_rms(const Calibration& cal, const std::vector<Reading>& readings) {
  double s = 0;
  for (const Reading& r : readings) {
    double e = cal.apply(r.raw, r.temp_c).norm() - 1;
    s += e * e;
  }
  return readings.empty() ? 0 : std::sqrt(s / readings.size());
}

Result<FitReport> fit_calibration(const FitInput& input, const FitOptions& opt) {
  FitReport report;
  FitStats& stats = report.calibration.stats;
  const size_t ns = input.sphere.size(), nc = input.circles.size();
  stats.points_total = static_cast<int>(ns + nc);
  // --- 1. Validation and the moving cut.
  if (ns + nc < 9)
    return Status(StatusCode::kInsufficientData,
                  "too few readings: the affine model (9 parameters) needs at least 9, better "
                  "30 or more; got " +
                      std::to_string(ns + nc));
  for (size_t i = 0; i < ns + nc; ++i) {
    const Reading& r = reading_at(input, i);
    if (!(r.raw.allFinite() && r.sigma.allFinite() && !(r.sigma.minCoeff() < 0) &&
          !std::isinf(r.temp_c)))
      return Status(StatusCode::kInvalidInput, std::string(i < ns ? "sphere" : "circles") +
                                                   " reading " +
                                                   std::to_string(i < ns ? i + 1 : i - ns + 1) +
                                                   " is not finite (or has a negative spread)");
  }
  if (!(opt.smoothness < 0 || opt.smoothness > 0))
    return Status(StatusCode::kInvalidInput, "the smoothness must be positive, or -1 for auto");
  if (opt.max_n_inter < 1)
    return Status(StatusCode::kInvalidInput, "max_n_inter must be at least 1");
  std::vector<double> q;
  const std::vector<bool> moving = find_moving(input, opt, &stats, &report.messages, &q);

  // --- 2. Preparation.
  Setup su;
  if (Status s = prepare(input, moving, q, &su, &stats, opt); !s.ok()) return s;
  int active = 0;
  for (const Point& p : su.pts) active += p.active;
  if (opt.n_inter > 0 && 2 * parameters_of(opt.n_inter, su.thermal, su.planes()) > active)
    return Status(StatusCode::kInsufficientData,
                  "too few readings for N_inter = " + std::to_string(opt.n_inter) + ": " +
                      std::to_string(parameters_of(opt.n_inter, su.thermal, su.planes())) +
                      " parameters need at least " +
                      std::to_string(2 * parameters_of(opt.n_inter, su.thermal, su.planes())) +
                      " readings; got " + std::to_string(active));

  // --- 3. The affine fit of Eq. 3 (+ the thermal term) and the first noise model.
  Calibration affine;
  NoiseModel noise;
  if (Status s = fit_affine_stage(su, opt, &stats, &affine, &noise); !s.ok()) return s;

  // --- 4. Model selection.
  Result<Choice> choice = select_model(su, affine, noise, opt, &stats, &stats.selection);
  if (!choice.ok()) return choice.status();
  if (stats.order_choice.empty())
    stats.order_choice = opt.order == FitOptions::Order::kAuto ? "auto" : "given";

  // --- 5. The final fit on all readings.
  Final fin;
  if (Status s = fit_final(su, choice.value(), opt, &report, &fin); !s.ok()) return s;

  if (choice->n_inter > 0) {
    stats.smoothness_sigma_g = std::pow(fin.prob->smooth_weight, -0.5);
    stats.smoothness =
        stats.smoothness_sigma_g / smooth_sigma(1, choice->sigma_bar, choice->n_inter);
    const char* how = fin.reml             ? " by maximum marginal likelihood (REML) under "
                                             "the final noise model"
                      : opt.smoothness > 0 ? " as given"
                                           : " where the search starts (no REML with the "
                                             "paper's sequential procedure)";
    stats.selection += "; smoothness " + fmt(stats.smoothness) + how +
                       " (sigma of a second difference " + fmt(stats.smoothness_sigma_g, 3) + " g)";
  }
  // --- 6. Covariance and summary.
  if (Status s = finish(input, su, fin, &report); !s.ok()) return s;
  return report;
}

}  // namespace plumb::sensor
