#include "sim/telescope.h"

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>

#include "mount/rotation.h"

namespace plumb::sim {

TelescopeConfig paper_telescope() {
  TelescopeConfig c;
  mount::MountModel& m = c.truth;
  m.latitude_rad = 47.9 * std::numbers::pi / 180.0;
  Eigen::Matrix3d A;
  A << 0.6307, -0.7759, -0.0135, -0.3365, -0.2577, -0.9057, 0.6993, 0.5758, -0.4237;  // Eq. 34
  m.tube_attitude = mount::nearest_rotation(A);
  m.terms[mount::kTermA] = -0.00091;  // Eq. 39
  m.terms[mount::kTermB] = +0.00019;  // Eq. 40
  m.terms[mount::kTermD] = -0.00011;  // Eq. 41
  m.terms[mount::kTermH] = +0.00975;  // Eq. 42, e′ = e + h
  m.terms[mount::kTermG] = +0.00082;  // Eq. 43
  m.terms[mount::kTermI] = -0.00070;  // Eq. 44
  m.has_hour_sensor = true;
  m.hour_attitude = mount::exp_so3(Eigen::Vector3d(0.05, -0.03, 1.2));
  c.tube_noise_g = 2.5e-4;
  c.hour_noise_g = 2.5e-4;
  m.noise_g = 2.5e-4;
  return c;
}

Eigen::Matrix3d random_attitude(Rng& rng) {
  Eigen::Quaterniond q(rng.normal(), rng.normal(), rng.normal(), rng.normal());
  q.normalize();
  return q.toRotationMatrix();
}

Telescope::Telescope(TelescopeConfig config, uint64_t seed)
    : config_(std::move(config)), rng_(mix_seed(seed, 0x7e1e5c0be)) {}

Eigen::RowVector3d Telescope::true_tube_gravity(double tau_rad, double delta_rad) const {
  return mount::tube_reading(config_.truth, tau_rad, delta_rad);
}

Eigen::RowVector3d Telescope::true_hour_gravity(double tau_rad) const {
  return mount::hour_reading(config_.truth, tau_rad);
}

double Telescope::true_altitude(double tau_rad, double delta_rad) const {
  return mount::altitude(config_.truth, tau_rad, delta_rad);
}

TelescopeReading Telescope::read(double tau_rad, double delta_rad) {
  return read_mean(tau_rad, delta_rad, 1);
}

TelescopeReading Telescope::read_mean(double tau_rad, double delta_rad, int n) {
  TelescopeReading r;
  r.tau_rad = tau_rad;
  r.delta_rad = delta_rad;
  const double k = 1.0 / std::sqrt(static_cast<double>(n));
  const Eigen::RowVector3d tube = true_tube_gravity(tau_rad, delta_rad);
  for (int i = 0; i < 3; ++i) r.tube_g(i) = tube(i) + config_.tube_noise_g * k * rng_.normal();
  if (config_.truth.has_hour_sensor) {
    const Eigen::RowVector3d hour = true_hour_gravity(tau_rad);
    for (int i = 0; i < 3; ++i) r.hour_g(i) = hour(i) + config_.hour_noise_g * k * rng_.normal();
  }
  return r;
}

void random_position(const Telescope& scope, Rng& rng, double min_alt_rad, double* tau_rad,
                     double* delta_rad) {
  constexpr double pi = std::numbers::pi;
  for (;;) {
    const double tau = rng.uniform(-pi, pi);
    const double delta = std::asin(rng.uniform(-1.0, 1.0));
    if (scope.true_altitude(tau, delta) < min_alt_rad) continue;
    if (rng.uniform() < 0.5) {
      *tau_rad = tau;
      *delta_rad = delta;
    } else {
      *tau_rad = mount::wrap_pi(tau + pi);
      *delta_rad = mount::wrap_pi(pi - delta);
    }
    return;
  }
}

std::vector<mount::Observation> random_observations(Telescope& scope, Rng& rng, int count,
                                                    double min_alt_rad, bool hour) {
  std::vector<mount::Observation> obs;
  for (int k = 0; k < count; ++k) {
    mount::Observation o;
    random_position(scope, rng, min_alt_rad, &o.tau_rad, &o.delta_rad);
    const TelescopeReading r = scope.read(o.tau_rad, o.delta_rad);
    o.tube_g = r.tube_g;
    o.has_hour = hour;
    o.hour_g = r.hour_g;
    obs.push_back(o);
  }
  return obs;
}

}  // namespace plumb::sim
