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

// One static reading prepared for the fit.
struct Point {
  Eigen::RowVector3d raw;
  Eigen::RowVector3d sig;  // standard error in output units (≈ raw σ / raw scale)
  double temp_c;
  int plane = -1;  // index of its circle run's plane, -1 for sphere points
  bool sphere_res = true;
  bool planar_res = false;
  bool active = true;
};

// The least-squares problem of Eqs. 7 and 16 for one model structure: the calibration's
// parameters followed by (n, C) of each plane. Gauss–Newton with step halving, iterated until
// χ² stops decreasing.
class Problem {
 public:
  Problem(Calibration cal, std::vector<Point>* points, int planes, const FitOptions& opt)
      : cal_(std::move(cal)), pts_(points), opt_(opt) {
    np_ = cal_.parameter_count();
    plane_n_.assign(planes, Eigen::RowVector3d(0, 0, 1));
    plane_c_.assign(planes, 0.0);
    free_.assign(total(), true);
  }

  bool has_plane(const Point& p) const {
    return p.plane >= 0 && p.plane < static_cast<int>(plane_n_.size());
  }
  int total() const { return np_ + 4 * static_cast<int>(plane_n_.size()); }
  int plane_index(int j) const { return np_ + 4 * j; }
  Calibration& cal() { return cal_; }
  const Calibration& cal() const { return cal_; }
  std::vector<bool>& free_mask() { return free_; }
  bool gauge = true;
  bool smooth = true;
  int iterations = 0;
  double data_chi2 = 0;
  int data_rows = 0;
  Eigen::MatrixXd normal;  // the last normal matrix (with priors), for the covariance

  Eigen::RowVector3d& plane_n(int j) { return plane_n_[j]; }
  double& plane_c(int j) { return plane_c_[j]; }

  // Fits each plane of (n, C) to its run's currently calibrated points (Eqs. 13–14).
  void init_planes(bool only_outside_d0) {
    int m = static_cast<int>(plane_n_.size());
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

  // Fixes the residual weights from the current model: var(|a|² − 1) = Σ (2 a_k σ_k)²,
  // var(n·a − C) = Σ (n_k σ_k)².
  void set_weights() {
    w_sphere_.assign(pts_->size(), 0);
    w_planar_.assign(pts_->size(), 0);
    for (size_t i = 0; i < pts_->size(); ++i) {
      const Point& p = (*pts_)[i];
      Eigen::RowVector3d a = cal_.apply(p.raw, p.temp_c);
      double vs = (2 * a.cwiseProduct(p.sig)).squaredNorm();
      w_sphere_[i] = 1 / std::max(vs, 1e-30);
      if (has_plane(p)) {
        double vp = plane_n_[p.plane].cwiseProduct(p.sig).squaredNorm();
        w_planar_[i] = 1 / std::max(vp, 1e-30);
      }
    }
  }

  Status solve() {
    set_weights();
    double prev = objective(nullptr, nullptr);
    for (iterations = 0; iterations < opt_.max_iterations; ++iterations) {
      Eigen::VectorXd b;
      objective(&normal, &b);
      int n = total();
      for (int i = 0; i < n; ++i)
        if (!free_[i]) {
          normal.row(i).setZero();
          normal.col(i).setZero();
          normal(i, i) = 1;
          b(i) = 0;
        }
      Eigen::LLT<Eigen::MatrixXd> llt(normal);
      Eigen::VectorXd delta;
      if (llt.info() == Eigen::Success) {
        delta = -llt.solve(b);
      } else {
        Eigen::LDLT<Eigen::MatrixXd> ldlt(normal);
        if (ldlt.info() != Eigen::Success)
          return Status(StatusCode::kSingular, "the normal matrix of the fit is singular");
        delta = -ldlt.solve(b);
      }
      Eigen::VectorXd x0 = get();
      double step = 1, now = prev;
      for (int h = 0; h < 12; ++h) {
        put(x0 + step * delta);
        now = objective(nullptr, nullptr);
        if (now <= prev) break;
        step /= 2;
      }
      if (now > prev) {  // no descent along the Gauss–Newton direction: at the minimum
        put(x0);
        now = prev;
      }
      double gain = prev - now;
      prev = now;
      if (gain <= 1e-10 * now + 1e-300 || step * delta.cwiseAbs().maxCoeff() < 1e-13) {
        ++iterations;
        objective(&normal, &b);
        return Status::Ok();
      }
    }
    return Status(StatusCode::kNotConverged, "the calibration fit did not converge in " +
                                                 std::to_string(opt_.max_iterations) +
                                                 " iterations");
  }

  // The normal matrix at the current parameters, without a step (for the covariance).
  void linearize() {
    set_weights();
    Eigen::VectorXd b;
    objective(&normal, &b);
  }

  // Residuals of one point with the current parameters: sphere (|a|² − 1) and planar (n·a − C).
  void residuals(const Point& p, double* rs, double* rp, Eigen::RowVector3d* a_out) const {
    Eigen::RowVector3d a = cal_.apply(p.raw, p.temp_c);
    *rs = a.squaredNorm() - 1;
    *rp = has_plane(p) ? plane_n_[p.plane].dot(a) - plane_c_[p.plane] : 0;
    if (a_out) *a_out = a;
  }
  double sphere_weight(size_t i) const { return w_sphere_[i]; }
  double planar_weight(size_t i) const { return w_planar_[i]; }

 private:
  Eigen::VectorXd get() const {
    Eigen::VectorXd x(total());
    x.head(np_) = cal_.parameters();
    for (size_t j = 0; j < plane_n_.size(); ++j) {
      x.segment<3>(plane_index(j)) = plane_n_[j].transpose();
      x(plane_index(j) + 3) = plane_c_[j];
    }
    return x;
  }
  void put(const Eigen::VectorXd& x) {
    cal_.set_parameters(x.head(np_));
    for (size_t j = 0; j < plane_n_.size(); ++j) {
      plane_n_[j] = x.segment<3>(plane_index(j)).transpose();
      plane_c_[j] = x(plane_index(j) + 3);
    }
  }

  // χ² of data and priors; with H and b, also the Gauss–Newton normal equations H·δ = −b.
  double objective(Eigen::MatrixXd* H, Eigen::VectorXd* b) {
    const int n = total();
    if (H) {
      H->setZero(n, n);
      b->setZero(n);
    }
    double chi2 = 0;
    int rows = 0;
    Calibration::SparseJacobian jac;
    int idx[Calibration::kMaxJacobianEntries + 4];
    double grad[Calibration::kMaxJacobianEntries + 4];
    // One residual row r of weight w, gradient grad[0..count) at parameters idx[0..count): into
    // χ² and, with H, into the normal equations. Data rows are counted (the reduced χ²), prior
    // rows are not.
    auto add_row = [&](int count, double r, double w, bool data) {
      chi2 += w * r * r;
      rows += data;
      if (!H) return;
      for (int i = 0; i < count; ++i) {
        double wi = w * grad[i];
        (*b)(idx[i]) += wi * r;
        for (int j = 0; j < count; ++j) (*H)(idx[i], idx[j]) += wi * grad[j];
      }
    };
    for (size_t k = 0; k < pts_->size(); ++k) {
      const Point& p = (*pts_)[k];
      if (!p.active) continue;
      Eigen::RowVector3d a = cal_.apply_sparse(p.raw, p.temp_c, H ? &jac : nullptr);
      if (p.sphere_res) {
        int c = 0;
        if (H)
          for (int i = 0; i < jac.count; ++i) {
            idx[c] = jac.index[i];
            grad[c++] = 2 * a.dot(jac.value[i]);
          }
        add_row(c, a.squaredNorm() - 1, w_sphere_[k], true);
      }
      if (p.planar_res && has_plane(p)) {
        const Eigen::RowVector3d& nv = plane_n_[p.plane];
        int c = 0;
        if (H) {
          for (int i = 0; i < jac.count; ++i) {
            idx[c] = jac.index[i];
            grad[c++] = nv.dot(jac.value[i]);
          }
          int o = plane_index(p.plane);
          for (int q = 0; q < 3; ++q) {
            idx[c] = o + q;
            grad[c++] = a(q);
          }
          idx[c] = o + 3;
          grad[c++] = -1;
        }
        add_row(c, nv.dot(a) - plane_c_[p.plane], w_planar_[k], true);
      }
    }
    data_chi2 = chi2;
    data_rows = rows;

    // Priors: the table gauge, the second-difference prior, |n| = 1.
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
        if (smooth) {
          double sigma = opt_.smoothness;
          double w = 1 / (sigma * sigma);
          for (int m = 1; m + 1 < ts; ++m) {
            idx[0] = base + m - 1, idx[1] = base + m, idx[2] = base + m + 1;
            grad[0] = 1, grad[1] = -2, grad[2] = 1;
            add_row(3, tab[k][m - 1] - 2 * tab[k][m] + tab[k][m + 1], w, false);
          }
        }
      }
    }
    for (size_t j = 0; j < plane_n_.size(); ++j) {
      int o = plane_index(j);
      for (int q = 0; q < 3; ++q) idx[q] = o + q, grad[q] = 2 * plane_n_[j](q);
      add_row(3, plane_n_[j].squaredNorm() - 1, wg, false);
    }
    return chi2;
  }

  Calibration cal_;
  std::vector<Point>* pts_;
  const FitOptions& opt_;
  int np_;
  std::vector<Eigen::RowVector3d> plane_n_;
  std::vector<double> plane_c_;
  std::vector<bool> free_;
  std::vector<double> w_sphere_, w_planar_;
  double wg_ = 1;
};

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

struct Setup {
  std::vector<Point> pts;
  std::vector<int> run_ids;  // plane index -> run id
  Calibration start;         // prescale + affine start
  bool thermal = false;
  double t0_c = 20;
};

// Robust rejection: points whose normalised sphere residual lies beyond opt.outlier_sigma
// robust standard deviations (1.4826 × MAD) of all points are deactivated; returns how many
// changed state.
int reject_outliers(Problem& prob, std::vector<Point>& pts, const FitOptions& opt,
                    std::vector<bool>& outlier) {
  std::vector<double> z(pts.size(), 0);
  std::vector<double> zs;
  for (size_t i = 0; i < pts.size(); ++i) {
    if (outlier.size() > i && !pts[i].active && !outlier[i]) continue;  // rejected otherwise
    double rs, rp;
    prob.residuals(pts[i], &rs, &rp, nullptr);
    z[i] = rs * std::sqrt(prob.sphere_weight(i));
    zs.push_back(z[i]);
  }
  double med = median(zs);
  std::vector<double> dev;
  for (double v : zs) dev.push_back(std::abs(v - med));
  double scale = 1.4826 * median(dev);
  int changed = 0;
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
                              std::vector<std::string>* messages) {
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
        std::to_string(count) + " bin" + (count > 1 ? "s" : "") + " rejected as moving (" +
        std::to_string(sphere_count) + " sphere, " + std::to_string(count - sphere_count) +
        " circle): spread above a static bin's, variance ratio > " +
        fmt(stats->moving_variance_ratio_limit, 3) + " (" + fmt(opt.moving_sigma, 2) +
        " sigma of a static bin's scatter; the worst " + fmt(worst, 3) +
        "); the rig was still swinging or was knocked; --moving-sigma sets the cut");
  return moving;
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
  if (ns + nc < 9)
    return Status(StatusCode::kInsufficientData,
                  "too few readings: the affine model (9 parameters) needs at least 9, better "
                  "30 or more; got " +
                      std::to_string(ns + nc));
  auto finite = [](const Reading& r) {
    return r.raw.allFinite() && r.sigma.allFinite() && !(r.sigma.minCoeff() < 0) &&
           !std::isinf(r.temp_c);
  };
  for (size_t i = 0; i < ns + nc; ++i) {
    const Reading& r = i < ns ? input.sphere[i] : input.circles[i - ns];
    if (!finite(r))
      return Status(StatusCode::kInvalidInput, std::string(i < ns ? "sphere" : "circles") +
                                                   " reading " +
                                                   std::to_string(i < ns ? i + 1 : i - ns + 1) +
                                                   " is not finite (or has a negative spread)");
  }

  const std::vector<bool> moving = find_moving(input, opt, &stats, &report.messages);
  Setup su;
  std::vector<Eigen::RowVector3d> raws;
  for (size_t i = 0; i < ns + nc; ++i) {
    const Reading& r = i < ns ? input.sphere[i] : input.circles[i - ns];
    if (!moving[i]) raws.push_back(r.raw);
  }
  report.sphere_moving.assign(moving.begin(), moving.begin() + ns);
  report.circles_moving.assign(moving.begin() + ns, moving.end());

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
  Calibration start;
  start.set_prescale(ell->center, scale);
  {
    Eigen::VectorXd p(9);
    p << IA(0, 0) - 1, IA(1, 1) - 1, IA(2, 2) - 1, IA(0, 1), IA(0, 2), IA(1, 2), 0, 0, 0;
    start.set_parameters(p);
  }

  // Standard errors in output units; unknown ones take the median of the known ones, or an
  // arbitrary common value (the covariance is scaled by the reduced χ² anyway).
  std::vector<double> known;
  for (size_t i = 0; i < ns + nc; ++i) {
    const Reading& r = i < ns ? input.sphere[i] : input.circles[i - ns];
    if (r.sigma.minCoeff() > 0) known.push_back(r.sigma.cwiseQuotient(scale).norm() / std::sqrt(3));
  }
  const bool have_sigma = !known.empty();
  const double sig_default = have_sigma ? median(known) : 1e-3;

  // Temperatures.
  double tmin = 1e300, tmax = -1e300, tsum = 0;
  int tn = 0;
  for (size_t i = 0; i < ns + nc; ++i) {
    const Reading& r = i < ns ? input.sphere[i] : input.circles[i - ns];
    if (std::isnan(r.temp_c) || moving[i]) continue;
    tmin = std::min(tmin, r.temp_c), tmax = std::max(tmax, r.temp_c), tsum += r.temp_c, ++tn;
  }
  su.t0_c = tn ? tsum / tn : 20;
  su.thermal = tn > 0 && tmax - tmin >= opt.min_temperature_span_k;

  std::map<int, int> plane_of_run;
  for (size_t i = 0; i < ns + nc; ++i) {
    const Reading& r = i < ns ? input.sphere[i] : input.circles[i - ns];
    Point p;
    p.raw = r.raw;
    p.sig = r.sigma.minCoeff() > 0 ? Eigen::RowVector3d(r.sigma.cwiseQuotient(scale))
                                   : Eigen::RowVector3d::Constant(sig_default);
    p.temp_c = std::isnan(r.temp_c) ? su.t0_c : r.temp_c;
    if (i >= ns) {
      auto it = plane_of_run.find(r.run);
      if (it == plane_of_run.end()) {
        it = plane_of_run.emplace(r.run, static_cast<int>(su.run_ids.size())).first;
        su.run_ids.push_back(r.run);
      }
      p.plane = it->second;
    }
    p.active = !moving[i];
    su.pts.push_back(p);
  }
  const int n_planes = static_cast<int>(su.run_ids.size());

  // Coverage: every one of the six axis directions needs readings within 60° of it.
  {
    const char* names[6] = {"+x", "-x", "+y", "-y", "+z", "-z"};
    for (int dir = 0; dir < 6; ++dir) {
      int count = 0;
      for (const Point& p : su.pts) {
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
  }

  if (!raws.empty()) {
    double med_norm = 0;
    std::vector<double> norms;
    for (auto& r : raws) norms.push_back(r.norm());
    med_norm = median(norms);
    if (med_norm > 0.5 && med_norm < 2) {
      double s = 0;
      for (auto& r : raws) s += (r.norm() - 1) * (r.norm() - 1);
      stats.stages.push_back({"raw", std::sqrt(s / raws.size()), 0});
    }
  }
  stats.stages.push_back({"ellipsoid", rms_sphere_points(start, su.pts, false), 9});

  // --- Stage 1: the affine fit of Eq. 3 on all readings as spherical constraints.
  std::vector<bool> outlier(su.pts.size(), false);
  Calibration affine = start;
  {
    Problem prob(start, &su.pts, 0, opt);
    Status s = prob.solve();
    if (!s.ok()) return s;
    for (int round = 0; round < 3; ++round) {
      if (reject_outliers(prob, su.pts, opt, outlier) == 0) break;
      s = prob.solve();
      if (!s.ok()) return s;
    }
    affine = prob.cal();
  }
  stats.stages.push_back({"affine", rms_sphere_points(affine, su.pts, false), 9});
  if (su.thermal) {
    Calibration c = affine;
    Eigen::VectorXd p = c.parameters();
    c.set_thermal(true, su.t0_c);
    Eigen::VectorXd q = Eigen::VectorXd::Zero(c.parameter_count());
    q.head(9) = p;
    c.set_parameters(q);
    Problem prob(c, &su.pts, 0, opt);
    Status s = prob.solve();
    if (!s.ok()) return s;
    affine = prob.cal();
    stats.stages.push_back({"affine+thermal", rms_sphere_points(affine, su.pts, false), 18});
  }

  // Builds and solves the full model on the active points.
  auto fit_full = [&](int n_inter, TableOrder order, std::vector<Point>& pts,
                      std::unique_ptr<Problem>* out) -> Status {
    Calibration c = affine;
    Eigen::VectorXd base = affine.parameters();
    c.set_tables(n_inter, order);
    Eigen::VectorXd q = Eigen::VectorXd::Zero(c.parameter_count());
    q.head(9) = base.head(9);
    if (affine.thermal()) q.tail(9) = base.tail(9);
    c.set_parameters(q);
    *out = std::make_unique<Problem>(c, &pts, n_planes, opt);
    Problem* prob = out->get();
    for (Point& p : pts) {
      p.sphere_res = true;
      p.planar_res = p.plane >= 0;
    }
    const int N = n_inter;
    const int nd0 = N > 0 ? static_cast<int>(std::floor(opt.d0 * N)) : -1;
    if (!opt.sequential || N == 0 || n_planes == 0) {
      prob->init_planes(false);
      return prob->solve();
    }
    // The paper's sequence (Sec. 3.2.2). 1: sphere only, |m| ≤ D0/Δ fixed at zero.
    for (Point& p : pts) p.planar_res = false;
    auto& freem = prob->free_mask();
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
    return prob->solve();
  };

  // Held-out RMS of |a| − 1 of one structure: fit on the training split, evaluate the rest.
  auto heldout = [&](int n_inter, TableOrder order, double* rms) -> Status {
    std::vector<Point> pts = su.pts;
    std::vector<size_t> test;
    for (size_t i = 0; i < pts.size(); ++i) {
      if (!pts[i].active || pts[i].plane >= 0) continue;
      uint64_t h = (i + 1) * 0x9E3779B97F4A7C15ull;
      h ^= h >> 29;
      if ((h % 1000) < opt.heldout_fraction * 1000) {
        pts[i].active = false;
        test.push_back(i);
      }
    }
    std::unique_ptr<Problem> prob;
    Status s = fit_full(n_inter, order, pts, &prob);
    if (!s.ok()) return s;
    double sum = 0;
    for (size_t i : test) {
      double e = prob->cal().apply(pts[i].raw, pts[i].temp_c).norm() - 1;
      sum += e * e;
    }
    *rms = test.empty() ? 0 : std::sqrt(sum / test.size());
    return Status::Ok();
  };

  int active_points = 0;
  for (const Point& p : su.pts) active_points += p.active;
  auto params_of = [&](int n_inter) {
    return 9 + (n_inter > 0 ? 3 * (2 * n_inter + 1) : 0) + (su.thermal ? 9 : 0) + 4 * n_planes;
  };
  std::vector<int> candidates;
  if (opt.n_inter >= 0) {
    candidates = {opt.n_inter};
    if (2 * params_of(opt.n_inter) > active_points)
      return Status(StatusCode::kInsufficientData,
                    "too few readings for N_inter = " + std::to_string(opt.n_inter) + ": " +
                        std::to_string(params_of(opt.n_inter)) + " parameters need at least " +
                        std::to_string(2 * params_of(opt.n_inter)) + " readings; got " +
                        std::to_string(active_points));
  } else {
    for (int c : opt.n_inter_candidates)
      if (2 * params_of(c) <= active_points) candidates.push_back(c);
    if (candidates.empty()) candidates = {0};
  }
  std::vector<TableOrder> orders;
  if (opt.order == FitOptions::Order::kAuto)
    orders = {TableOrder::kAfterAffine, TableOrder::kBeforeAffine};
  else
    orders = {opt.order == FitOptions::Order::kAfterAffine ? TableOrder::kAfterAffine
                                                           : TableOrder::kBeforeAffine};

  int best_n = candidates.front();
  TableOrder best_order = orders.front();
  if (candidates.size() > 1 || (orders.size() > 1 && candidates.front() > 0)) {
    double best = 1e300;
    std::vector<std::pair<int, TableOrder>> tried;
    std::string order_note;
    for (int c : candidates) {
      for (TableOrder o : orders) {
        if (c == 0 && o != orders.front()) continue;
        double rms;
        Status s = heldout(c, o, &rms);
        if (!s.ok()) continue;
        stats.validation.push_back({c, rms});
        if (orders.size() > 1 && c > 0)
          order_note +=
              std::string(table_order_name(o)) + " N=" + std::to_string(c) + ": " + fmt(rms) + "; ";
        // A larger model must beat the best so far by 1 % to be preferred (no overfitting).
        if (rms < best * 0.99) {
          best = rms;
          best_n = c;
          best_order = o;
        }
      }
    }
    if (orders.size() > 1) stats.order_choice = "held-out: " + order_note;
  }
  if (stats.order_choice.empty())
    stats.order_choice = opt.order == FitOptions::Order::kAuto ? "auto" : "given";

  // --- Final fit on all readings: circle runs whose shaft moved, then outliers, rejected.
  std::unique_ptr<Problem> prob;
  Status s = fit_full(best_n, best_order, su.pts, &prob);
  if (!s.ok()) return s;
  auto reduced_sphere = [&](Problem& pr) {
    double chi = 0;
    int n = 0;
    for (size_t i = 0; i < su.pts.size(); ++i) {
      if (!su.pts[i].active || su.pts[i].plane >= 0) continue;
      double rs, rp;
      pr.residuals(su.pts[i], &rs, &rp, nullptr);
      chi += rs * rs * pr.sphere_weight(i);
      ++n;
    }
    return n ? chi / n : 0.0;
  };
  if (n_planes > 0) {
    double ref = std::max(reduced_sphere(*prob), 1e-12);
    std::vector<int> bad;
    for (int j = 0; j < n_planes; ++j) {
      double chi = 0, sq = 0;
      int n = 0;
      for (size_t i = 0; i < su.pts.size(); ++i) {
        if (!su.pts[i].active || su.pts[i].plane != j) continue;
        double rs, rp;
        prob->residuals(su.pts[i], &rs, &rp, nullptr);
        chi += rp * rp * prob->planar_weight(i);
        sq += rp * rp;
        ++n;
      }
      if (n > 0 && chi / n > opt.circle_reject_ratio * ref) {
        bad.push_back(j);
        report.messages.push_back(
            "circle run " + std::to_string(su.run_ids[j]) + " rejected: its plane residual (" +
            fmt(std::sqrt(sq / n)) + " g RMS) is " + fmt(std::sqrt(chi / n / ref), 2) +
            "× what the sphere fit leads to expect; the shaft's tilt changed during the run; "
            "repeat it");
      }
    }
    if (!bad.empty()) {
      for (Point& p : su.pts)
        if (p.plane >= 0 && std::find(bad.begin(), bad.end(), p.plane) != bad.end())
          p.active = false;
      for (int j : bad) stats.circle_runs_rejected.push_back(su.run_ids[j]);
      s = fit_full(best_n, best_order, su.pts, &prob);
      if (!s.ok()) return s;
    }
  }
  for (int round = 0; round < 3; ++round) {
    if (reject_outliers(*prob, su.pts, opt, outlier) == 0) break;
    s = fit_full(best_n, best_order, su.pts, &prob);
    if (!s.ok()) return s;
  }

  // --- Results: parameters, covariance, statistics.
  Calibration cal = prob->cal();
  cal.set_calibration_site(input.site);
  stats.iterations = prob->iterations;
  int used = 0, circle_used = 0;
  for (size_t i = 0; i < su.pts.size(); ++i) {
    if (su.pts[i].active) (su.pts[i].plane >= 0 ? circle_used : used)++;
  }
  stats.points_used = used + circle_used;
  stats.circle_points_used = circle_used;
  stats.points_rejected_outlier =
      static_cast<int>(std::count(outlier.begin(), outlier.end(), true));
  int n_total = prob->total();
  int free_count = n_total;
  // Covariance from the final normal matrix (data + priors) on all parameters jointly.
  for (Point& p : su.pts) {
    p.sphere_res = true;
    p.planar_res = p.plane >= 0;
  }
  for (int i = 0; i < n_total; ++i) prob->free_mask()[i] = true;
  prob->gauge = true;
  prob->linearize();
  int dof = std::max(1, prob->data_rows - free_count);
  double red = prob->data_chi2 / dof;
  stats.reduced_chi2 = have_sigma ? red : 0;
  Eigen::MatrixXd cov = prob->normal.ldlt().solve(Eigen::MatrixXd::Identity(n_total, n_total));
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
  double sq = 0, sqp = 0, noise = 0, ang = 0, ang_max = 0;
  int nsq = 0, nsp = 0;
  for (size_t i = 0; i < su.pts.size(); ++i) {
    const Point& p = su.pts[i];
    if (!p.active) continue;
    Eigen::RowVector3d a = cal.apply(p.raw, p.temp_c);
    if (p.plane >= 0) {
      double rp = prob->plane_n(p.plane).dot(a) - prob->plane_c(p.plane);
      sqp += rp * rp;
      ++nsp;
      continue;
    }
    double e = a.norm() - 1;
    sq += e * e;
    Eigen::RowVector3d dir = a / a.norm();
    noise += dir.cwiseProduct(p.sig).squaredNorm();
    ++nsq;
    const double sigma_rad = cal.direction_sigma_rad(p.raw, p.temp_c);
    ang += sigma_rad * sigma_rad;
    ang_max = std::max(ang_max, sigma_rad);
  }
  stats.residual_rms_g = nsq ? std::sqrt(sq / nsq) : 0;
  stats.planar_rms_g = nsp ? std::sqrt(sqp / nsp) : 0;
  stats.noise_floor_g = have_sigma && nsq ? std::sqrt(noise / nsq) : 0;
  stats.predicted_angle_rms_rad = nsq ? std::sqrt(ang / nsq) : 0;
  stats.predicted_angle_max_rad = ang_max;
  if (best_n > 0)
    stats.stages.push_back({"tables N_inter=" + std::to_string(best_n) + " " +
                                table_order_name(best_order) + (n_planes ? " + planar" : ""),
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
        double r = prob->plane_n(j).dot(cal.apply(p.raw, p.temp_c)) - prob->plane_c(j);
        s2 += r * r;
        ++n;
      }
    report.planes.push_back(
        {su.run_ids[j], prob->plane_n(j), prob->plane_c(j), n ? std::sqrt(s2 / n) : 0});
  }
  report.sphere_used.assign(ns, false);
  report.circles_used.assign(nc, false);
  for (size_t i = 0; i < su.pts.size(); ++i)
    (i < ns ? report.sphere_used[i] : report.circles_used[i - ns]) = su.pts[i].active;
  FitStats keep = stats;
  report.calibration = cal;
  report.calibration.stats = keep;
  return report;
}

}  // namespace plumb::sensor
