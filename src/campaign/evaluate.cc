#include "campaign/evaluate.h"

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>

#include "mount/horizon.h"
#include "mount/rotation.h"
#include "mount/solve.h"

namespace plumb::campaign {

CalibrationScore score_calibration(const sensor::Calibration& cal,
                                   const std::vector<Eigen::RowVector3d>& raw,
                                   const std::vector<double>& temp_c,
                                   const std::vector<Eigen::RowVector3d>& truth) {
  PLUMB_CHECK(raw.size() == truth.size() && raw.size() == temp_c.size());
  CalibrationScore s;
  s.points = raw.size();
  if (raw.empty()) return s;
  std::vector<Eigen::RowVector3d> a(raw.size()), t(raw.size());
  double raw2 = 0, n2 = 0;
  Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
  for (size_t k = 0; k < raw.size(); ++k) {
    const Eigen::RowVector3d c = cal.apply(raw[k], temp_c[k]);
    raw2 += std::pow(raw[k].norm() - 1, 2);
    n2 += std::pow(c.norm() - 1, 2);
    a[k] = c.normalized();
    t[k] = truth[k].normalized();
    m += a[k].transpose() * t[k];
  }
  s.raw_norm_rms_g = std::sqrt(raw2 / raw.size());
  s.norm_rms_g = std::sqrt(n2 / raw.size());
  // Kabsch: the rotation R minimising Σ |a_k·R − t_k|².
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) d(2, 2) = -1;
  const Eigen::Matrix3d r = svd.matrixU() * d * svd.matrixV().transpose();
  s.frame_rotation_rad = mount::log_so3(r).norm();
  double e2 = 0;
  for (size_t k = 0; k < a.size(); ++k) {
    const Eigen::RowVector3d ar = a[k] * r;
    const double e = std::atan2(ar.cross(t[k]).norm(), ar.dot(t[k]));
    e2 += e * e;
    s.angle_max_rad = std::max(s.angle_max_rad, e);
  }
  s.angle_rms_rad = std::sqrt(e2 / a.size());
  return s;
}

PointingScore score_pointing(const mount::MountModel& model,
                             const std::vector<Eigen::RowVector3d>& tube,
                             const std::vector<Eigen::RowVector3d>& hour,
                             const std::vector<double>& true_ha_rad,
                             const std::vector<double>& true_dec_rad) {
  PLUMB_CHECK(tube.size() == hour.size() && tube.size() == true_ha_rad.size() &&
              tube.size() == true_dec_rad.size());
  PointingScore s;
  s.readings = tube.size();
  const mount::Solver solver(model);
  double e2 = 0, p2 = 0;
  size_t ok = 0;
  for (size_t k = 0; k < tube.size(); ++k) {
    const mount::Solution sol = solver.solve(tube[k], model.has_hour_sensor ? &hour[k] : nullptr);
    if (sol.flag != mount::Flag::kOk) {
      ++s.flagged;
      continue;
    }
    const double dha = mount::wrap_pi(sol.ha_rad - true_ha_rad[k]) * std::cos(true_dec_rad[k]);
    const double ddec = mount::wrap_pi(sol.dec_rad - true_dec_rad[k]);
    const double e = std::hypot(dha, ddec);
    s.dha_rad.push_back(dha);
    s.ddec_rad.push_back(ddec);
    e2 += e * e;
    p2 += sol.sigma_rad * sol.sigma_rad;
    s.error_max_rad = std::max(s.error_max_rad, e);
    ++ok;
  }
  if (ok) {
    s.error_rms_rad = std::sqrt(e2 / ok);
    s.predicted_rms_rad = std::sqrt(p2 / ok);
  }
  return s;
}

HorizonScore score_horizon(const mount::MountModel& model,
                           const std::vector<Eigen::RowVector3d>& tube,
                           const std::vector<double>& true_alt_rad, double limit_rad,
                           double hysteresis_rad, double margin_rad, double band_rad) {
  PLUMB_CHECK(tube.size() == true_alt_rad.size());
  HorizonScore s;
  s.readings = tube.size();
  const mount::Solver solver(model);
  mount::HorizonLimit guard(limit_rad, hysteresis_rad, margin_rad);
  const double sigma = model.noise_g;  // a reading's direction error, radians
  double e2 = 0;
  for (size_t k = 0; k < tube.size(); ++k) {
    const double alt = solver.altitude_from_tube(tube[k]);
    e2 += std::pow(alt - true_alt_rad[k], 2);
    const bool below = guard.update(alt, sigma);
    const bool truly_below = true_alt_rad[k] < limit_rad;
    s.decisions.push_back(below);
    s.true_below += truly_below;
    s.tripped += below;
    if (below == truly_below) {
      ++s.agree;
    } else if (truly_below && true_alt_rad[k] < limit_rad - band_rad) {
      ++s.missed;
    } else if (!truly_below &&
               true_alt_rad[k] > limit_rad + margin_rad + hysteresis_rad + band_rad) {
      ++s.false_alarm;
    } else {
      ++s.in_band;
    }
  }
  if (!tube.empty()) s.alt_error_rms_rad = std::sqrt(e2 / tube.size());
  return s;
}

}  // namespace plumb::campaign
