#include "campaign/plans.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/status.h"
#include "core/units.h"
#include "io/csv.h"
#include "mount/model.h"
#include "mount/rotation.h"
#include "rig/mesh.h"
#include "rig/two_axis.h"

namespace plumb::campaign {

using io::format_number;
using plumb::units::kDeg;

std::vector<size_t> sphere_tour(const std::vector<Eigen::RowVector3d>& mesh) {
  const size_t n = mesh.size();
  std::vector<size_t> order(n);
  for (size_t k = 0; k < n; ++k) order[k] = k;
  if (n < 3) return order;
  // Rig angles of every point; bands of θ with about the mesh spacing as height.
  std::vector<double> theta(n), psi(n);
  for (size_t k = 0; k < n; ++k) {
    const rig::TiltRoll a = rig::tilt_roll(rig::gear_angles_for(mesh[k]));
    theta[k] = a.tilt_rad;
    psi[k] = a.roll_rad;
  }
  const double spacing = std::sqrt(4 * std::numbers::pi / static_cast<double>(n));
  const int bands = std::max(1, static_cast<int>(std::lround(std::numbers::pi / spacing)));
  auto band_of = [&](size_t k) {
    const double u = (theta[k] + std::numbers::pi / 2) / std::numbers::pi;  // 0..1
    return std::clamp(static_cast<int>(u * bands), 0, bands - 1);
  };
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    const int ba = band_of(a), bb = band_of(b);
    if (ba != bb) return ba < bb;
    // Even bands sweep ψ upwards, odd ones downwards; ties by index keep the sort strict.
    if (psi[a] != psi[b]) return (ba % 2 == 0) ? psi[a] < psi[b] : psi[a] > psi[b];
    return a < b;
  });
  return order;
}

double plan_travel_steps(const Plan& plan) {
  double total = 0;
  for (size_t k = 1; k < plan.steps.size(); ++k) {
    double most = 0;
    for (size_t m = 0; m < plan.steps[k].targets.size(); ++m) {
      most = std::max(most, std::abs(static_cast<double>(plan.steps[k].targets[m]) -
                                     plan.steps[k - 1].targets[m]));
    }
    total += most;
  }
  return total;
}

Plan sphere_plan(const std::vector<Eigen::RowVector3d>& mesh_in, const std::vector<uint8_t>& motors,
                 const std::vector<protocol::MotorConfig>& configs, bool tour) {
  PLUMB_CHECK(motors.size() == 2 && configs.size() == 2);
  std::vector<Eigen::RowVector3d> mesh;
  if (tour) {
    for (size_t k : sphere_tour(mesh_in)) mesh.push_back(mesh_in[k]);
  } else {
    mesh = mesh_in;
  }
  Plan p;
  p.kind = "sphere";
  p.motors = motors;
  p.columns = {"dir_x", "dir_y", "dir_z", "gear1_deg", "gear2_deg"};
  for (const Eigen::RowVector3d& d : mesh) {
    const rig::GearAngles a = rig::gear_angles_for(d);
    PlanStep s;
    s.targets = {protocol::motor_steps_for(a.gear1_rad, configs[0]),
                 protocol::motor_steps_for(a.gear2_rad, configs[1])};
    s.extra = {format_number(d.x()), format_number(d.y()), format_number(d.z()),
               format_number(a.gear1_rad / kDeg), format_number(a.gear2_rad / kDeg)};
    p.steps.push_back(std::move(s));
  }
  p.signature = "sphere points=" + std::to_string(mesh.size()) +
                " motors=" + std::to_string(motors[0]) + "," + std::to_string(motors[1]) +
                (tour ? " order=tour" : "");
  return p;
}

Plan circles_plan(int steps_per_circle, const std::vector<uint8_t>& motors,
                  const std::vector<protocol::MotorConfig>& configs) {
  PLUMB_CHECK((motors.size() == 1 || motors.size() == 2) && configs.size() == motors.size() &&
              steps_per_circle >= 3);
  const bool manual = motors.size() == 1;
  Plan p;
  p.kind = "circles";
  p.motors = motors;
  p.columns = {"run", "step", "shaft_deg"};
  for (int run = 1; run <= 4; ++run) {
    for (int k = 0; k < steps_per_circle; ++k) {
      const double shaft = 2 * std::numbers::pi * k / steps_per_circle;
      PlanStep s;
      s.targets = {protocol::motor_steps_for(shaft, configs[0])};
      if (!manual) s.targets.push_back(run - 1);
      s.extra = {std::to_string(run), std::to_string(k), format_number(shaft / kDeg)};
      if (manual) {
        s.operator_prompt = "turn the holder to attitude " + std::to_string(run) +
                            " of 4 (a face not used before), fix it, and keep hands off the rig";
      }
      p.steps.push_back(std::move(s));
    }
  }
  p.signature = "circles steps=" + std::to_string(steps_per_circle) +
                " motors=" + std::to_string(motors[0]) +
                (manual ? " holder=manual" : "," + std::to_string(motors[1]));
  return p;
}

Plan pointing_plan(const std::vector<std::pair<double, double>>& positions,
                   const std::vector<uint8_t>& motors,
                   const std::vector<protocol::MotorConfig>& configs, uint8_t astrometry) {
  PLUMB_CHECK(motors.size() == 2 && configs.size() == 2);
  Plan p;
  p.kind = "pointing";
  p.motors = motors;
  p.columns = {"cmd_ha_deg", "cmd_dec_deg"};
  p.astrometry = astrometry;
  for (const auto& [tau, delta] : positions) {
    PlanStep s;
    s.targets = {protocol::motor_steps_for(tau, configs[0]),
                 protocol::motor_steps_for(delta, configs[1])};
    s.extra = {format_number(tau / kDeg), format_number(delta / kDeg)};
    p.steps.push_back(std::move(s));
  }
  p.signature = "pointing positions=" + std::to_string(positions.size()) +
                " motors=" + std::to_string(motors[0]) + "," + std::to_string(motors[1]) +
                " astrometry=" + std::to_string(astrometry);
  return p;
}

std::vector<std::pair<double, double>> reference_positions(int count, double latitude_rad,
                                                           double min_alt_rad) {
  // Candidates: a near-uniform lattice of (τ, δ) directions; kept when an ideal mount at this
  // latitude points above min_alt_rad + 5° and away from the pole; `count` of them evenly
  // spaced along the lattice, alternating the side of the pier.
  mount::MountModel ideal;
  ideal.latitude_rad = latitude_rad;
  std::vector<std::pair<double, double>> candidates;
  for (const Eigen::RowVector3d& v : rig::fibonacci_sphere(40 * std::max(count, 1))) {
    const double delta = std::asin(std::clamp(v.z(), -1.0, 1.0));
    const double tau = std::atan2(v.y(), v.x());
    if (std::abs(delta) > 1.35) continue;
    if (mount::altitude(ideal, tau, delta) < min_alt_rad + 0.09) continue;
    candidates.push_back({tau, delta});
  }
  std::vector<std::pair<double, double>> out;
  if (candidates.empty()) return out;
  for (int k = 0; k < count; ++k) {
    const auto [tau, delta] = candidates[(2 * k + 1) * candidates.size() / (2 * count)];
    if (k % 2 == 0) {
      out.push_back({tau, delta});
    } else {
      out.push_back(
          {mount::wrap_pi(tau + std::numbers::pi), mount::wrap_pi(std::numbers::pi - delta)});
    }
  }
  return out;
}

}  // namespace plumb::campaign
