#include "sim/telescope.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "core/rotation.h"
#include "core/status.h"
#include "core/units.h"

namespace plumb::sim {

namespace {

// The zenith (−g, units of local gravity) as a world row vector.
const Eigen::RowVector3d kZenith(0.0, 0.0, 1.0);

// `frame` turned about the world axis `axis_world` (a unit vector) by angle_rad.
Eigen::Matrix3d turned(const Eigen::Matrix3d& frame, const Eigen::Vector3d& axis_world,
                       double angle_rad) {
  return exp_so3(angle_rad * axis_world) * frame;
}

// `frame` turned by the small rotation w given in its own axes: about the world axis frame·w
// by |w|.
Eigen::Matrix3d misaligned(const Eigen::Matrix3d& frame, const Eigen::Vector3d& w_body) {
  return exp_so3(frame * w_body) * frame;
}

}  // namespace

TelescopeFrames telescope_frames(const mount::MountModel& m, double tau_rad, double delta_rad) {
  const auto term = [&m](int t) { return m.terms[t]; };
  // The ideal polar housing, from the site: the pole is north (−x0) at elevation φ.
  const double phi = m.latitude_rad;
  const Eigen::Vector3d pole(-std::cos(phi), 0.0, std::sin(phi));
  const Eigen::Vector3d east(0.0, 1.0, 0.0);
  Eigen::Matrix3d ideal_polar;
  ideal_polar.col(0) = east.cross(pole);
  ideal_polar.col(1) = east;
  ideal_polar.col(2) = pole;

  TelescopeFrames f;
  f.polar =
      misaligned(ideal_polar, {term(mount::kTermA), term(mount::kTermB), term(mount::kTermC)});
  f.hour = turned(f.polar, f.polar.col(2), -tau_rad);
  const Eigen::Matrix3d housing =
      misaligned(f.hour, {term(mount::kTermD), term(mount::kTermE), term(mount::kTermF)});
  f.declination = turned(housing, housing.col(1), -delta_rad);
  f.optical =
      misaligned(f.declination, {term(mount::kTermG), term(mount::kTermH), term(mount::kTermI)});
  // The sag: about the horizontal axis normal to the optical axis, by tf·cos h.
  const Eigen::Vector3d sag_axis = f.optical.col(0).cross(kZenith.transpose());
  const Eigen::Matrix3d sagged = exp_so3(term(mount::kTermTF) * sag_axis) * f.optical;
  f.tube_sensor = sagged * m.tube_attitude;
  f.hour_sensor = f.hour * m.hour_attitude;
  return f;
}

TelescopeConfig paper_telescope() {
  TelescopeConfig c;
  mount::MountModel& m = c.truth;
  m.latitude_rad = 47.9 * units::kDeg;
  Eigen::Matrix3d A;
  A << 0.6307, -0.7759, -0.0135, -0.3365, -0.2577, -0.9057, 0.6993, 0.5758, -0.4237;  // Eq. 34
  m.tube_attitude = nearest_rotation(A);
  m.terms[mount::kTermA] = -0.00091;  // Eq. 39
  m.terms[mount::kTermB] = +0.00019;  // Eq. 40
  m.terms[mount::kTermD] = -0.00011;  // Eq. 41
  m.terms[mount::kTermH] = +0.00975;  // Eq. 42, e′ = e + h
  m.terms[mount::kTermG] = +0.00082;  // Eq. 43
  m.terms[mount::kTermI] = -0.00070;  // Eq. 44
  m.has_hour_sensor = true;
  m.hour_attitude = exp_so3(Eigen::Vector3d(0.05, -0.03, 1.2));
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
  return kZenith * telescope_frames(config_.truth, tau_rad, delta_rad).tube_sensor;
}

Eigen::RowVector3d Telescope::true_hour_gravity(double tau_rad) const {
  PLUMB_CHECK(config_.truth.has_hour_sensor);
  return kZenith * telescope_frames(config_.truth, tau_rad, 0.0).hour_sensor;
}

double Telescope::true_altitude(double tau_rad, double delta_rad) const {
  const Eigen::Vector3d optical_axis =
      telescope_frames(config_.truth, tau_rad, delta_rad).optical.col(0);
  return std::asin(std::clamp(optical_axis.z(), -1.0, 1.0));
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
  for (;;) {
    const double tau = rng.uniform(-units::kPi, units::kPi);
    const double delta = std::asin(rng.uniform(-1.0, 1.0));
    if (scope.true_altitude(tau, delta) < min_alt_rad) continue;
    if (rng.uniform() < 0.5) {
      *tau_rad = tau;
      *delta_rad = delta;
    } else {
      *tau_rad = wrap_pi(tau + units::kPi);
      *delta_rad = wrap_pi(units::kPi - delta);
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
