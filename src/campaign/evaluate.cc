#include "campaign/evaluate.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "core/units.h"
#include "mount/horizon.h"
#include "mount/rotation.h"
#include "mount/solve.h"

namespace plumb::campaign {

CalibrationScore score_calibration(const sensor::Calibration& cal,
                                   const std::vector<Eigen::RowVector3d>& raw,
                                   const std::vector<double>& temp_c,
                                   const std::vector<Eigen::RowVector3d>& truth,
                                   const std::vector<double>& sem_g) {
  PLUMB_CHECK(raw.size() == truth.size() && raw.size() == temp_c.size());
  PLUMB_CHECK(sem_g.empty() || sem_g.size() == raw.size());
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
  // Kabsch: the rotation R minimising Σ |a_k·R − t_k|² is the nearest rotation to Σ a_kᵀ t_k.
  const Eigen::Matrix3d r = mount::nearest_rotation(m);
  s.frame_rotation_rad = mount::log_so3(r).norm();
  double e2 = 0;
  for (size_t k = 0; k < a.size(); ++k) {
    const Eigen::RowVector3d ar = a[k] * r;
    const double e = std::atan2(ar.cross(t[k]).norm(), ar.dot(t[k]));
    e2 += e * e;
    s.angle_max_rad = std::max(s.angle_max_rad, e);
  }
  s.angle_rms_rad = std::sqrt(e2 / a.size());
  if (!sem_g.empty()) {
    double v = 0;
    for (double x : sem_g) v += x * x;
    v /= static_cast<double>(sem_g.size());
    // Isotropic noise σ per axis moves a unit vector by σ in each of the two perpendicular
    // directions (angle² = 2σ²) and its length by σ.
    s.noise_angle_rms_rad = std::sqrt(2 * v);
    s.angle_rms_net_rad = std::sqrt(std::max(0.0, e2 / a.size() - 2 * v));
    s.norm_rms_net_g = std::sqrt(std::max(0.0, n2 / raw.size() - v));
  }
  return s;
}

PointingScore score_pointing(const mount::MountModel& model,
                             const std::vector<Eigen::RowVector3d>& tube,
                             const std::vector<Eigen::RowVector3d>& hour,
                             const std::vector<double>& true_ha_rad,
                             const std::vector<double>& true_dec_rad, size_t window, double noise_g,
                             double floor_g) {
  PLUMB_CHECK(tube.size() == hour.size() && tube.size() == true_ha_rad.size() &&
              tube.size() == true_dec_rad.size() && window >= 1);
  PointingScore s;
  s.window = window;
  mount::SolveOptions so;
  const double white = noise_g > 0 ? noise_g : model.noise_g;
  so.noise_g = std::sqrt(white * white / static_cast<double>(window) + floor_g * floor_g);
  const mount::Solver solver(model, so);
  constexpr double kJump = units::kDeg;
  auto jump = [&](size_t a, size_t b) {
    return std::abs(mount::wrap_pi(true_ha_rad[a] - true_ha_rad[b])) > kJump ||
           std::abs(mount::wrap_pi(true_dec_rad[a] - true_dec_rad[b])) > kJump;
  };
  double e2 = 0, p2 = 0, d2 = 0;
  size_t ok = 0, pairs = 0;
  bool have_last = false;
  double last_dha = 0, last_ddec = 0;
  size_t last_end = 0;
  for (size_t k0 = 0; k0 + window <= tube.size(); k0 += window) {
    bool whole = true;
    for (size_t k = k0 + 1; k < k0 + window; ++k) whole = whole && !jump(k - 1, k);
    if (!whole) {
      have_last = false;
      continue;
    }
    Eigen::RowVector3d t = Eigen::RowVector3d::Zero(), h = Eigen::RowVector3d::Zero();
    double ha = 0, dec = 0;
    for (size_t k = k0; k < k0 + window; ++k) {
      t += tube[k];
      h += hour[k];
      ha += mount::wrap_pi(true_ha_rad[k] - true_ha_rad[k0]);
      dec += true_dec_rad[k];
    }
    t /= static_cast<double>(window);
    h /= static_cast<double>(window);
    ha = true_ha_rad[k0] + ha / static_cast<double>(window);
    dec /= static_cast<double>(window);
    ++s.readings;
    const mount::Solution sol = solver.solve(t, model.has_hour_sensor ? &h : nullptr);
    if (sol.flag != mount::Flag::kOk) {
      ++s.flagged;
      have_last = false;
      continue;
    }
    const double dha = mount::wrap_pi(sol.ha_rad - ha) * std::cos(dec);
    const double ddec = mount::wrap_pi(sol.dec_rad - dec);
    const double e = std::hypot(dha, ddec);
    s.dha_rad.push_back(dha);
    s.ddec_rad.push_back(ddec);
    e2 += e * e;
    p2 += sol.sigma_rad * sol.sigma_rad;
    s.error_max_rad = std::max(s.error_max_rad, e);
    if (have_last && !jump(last_end, k0)) {
      d2 += (dha - last_dha) * (dha - last_dha) + (ddec - last_ddec) * (ddec - last_ddec);
      ++pairs;
    }
    have_last = true;
    last_dha = dha;
    last_ddec = ddec;
    last_end = k0 + window - 1;
    ++ok;
  }
  if (ok) {
    s.error_rms_rad = std::sqrt(e2 / ok);
    s.predicted_rms_rad = std::sqrt(p2 / ok);
  }
  if (pairs) {
    s.noise_rms_rad = std::sqrt(d2 / pairs / 2);
    s.systematic_rms_rad = std::sqrt(
        std::max(0.0, s.error_rms_rad * s.error_rms_rad - s.noise_rms_rad * s.noise_rms_rad));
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
               true_alt_rad[k] > guard.trip_altitude_rad(sigma) + hysteresis_rad + band_rad) {
      // A tripped switch clears only once the measured altitude exceeds its trip altitude plus
      // the hysteresis; beyond that and `band` (smear + 3σ of error) a tripped switch is wrong.
      ++s.false_alarm;
    } else {
      ++s.in_band;
    }
  }
  if (!tube.empty()) s.alt_error_rms_rad = std::sqrt(e2 / tube.size());
  return s;
}

}  // namespace plumb::campaign
