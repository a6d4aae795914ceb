// The simulated telescope: an equatorial mount with true misalignment and two accelerometers.
//
// The truth for the pointing benchmarks and tests. A Telescope is a mount::MountModel taken as
// the true mount (latitude, terms, sensor attitudes A and A1) plus white noise of the
// calibrated readings. It gives the true gravity vector in each sensor's frame, which the demo
// can feed through the sensor physics (sim/sensor.h), and noisy calibrated readings with the
// true (τ, δ) attached:
//
//   sim::TelescopeConfig cfg = sim::paper_telescope();   // φ = 47.9°, Eq. 34, Eqs. 39-44
//   sim::Telescope scope(cfg, seed);
//   sim::TelescopeReading r = scope.read(tau_rad, delta_rad);   // r.tube_g, r.hour_g
//   Eigen::RowVector3d f = scope.true_tube_gravity(tau_rad, delta_rad);
//
// Angles in radians, mechanical (τ west positive, δ over (−π, π]: docs/conventions.md).
// Deterministic: the same config and seed give the same readings bit for bit (sim::Rng).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "mount/fit.h"
#include "mount/model.h"
#include "sim/random.h"

namespace plumb::sim {

struct TelescopeConfig {
  mount::MountModel truth;     // latitude, terms, A, A1 (has_hour_sensor: whether #1 exists)
  double tube_noise_g = 2e-4;  // per-axis 1σ of one binned calibrated reading, g
  double hour_noise_g = 2e-4;
};

// The paper's telescope (Sec. 4.3): φ = 47.9°, A of Eq. 34 orthonormalised, the terms of
// Eqs. 39-44 (c′ = 0, e′ carried by h), noise 2.5e-4 g, and an hour-axis sensor whose z axis is
// roughly along the polar axis (a fixed attitude a few degrees off, as on the fork).
TelescopeConfig paper_telescope();

// A random rotation, uniform on SO(3) (from a uniform unit quaternion).
Eigen::Matrix3d random_attitude(Rng& rng);

struct TelescopeReading {
  double tau_rad = 0;                                      // true mechanical hour angle
  double delta_rad = 0;                                    // true mechanical declination
  Eigen::RowVector3d tube_g = Eigen::RowVector3d::Zero();  // calibrated, with noise
  Eigen::RowVector3d hour_g = Eigen::RowVector3d::Zero();  // zero without an hour sensor
};

class Telescope {
 public:
  Telescope(TelescopeConfig config, uint64_t seed);

  const TelescopeConfig& config() const { return config_; }
  // True specific force (−g) in each sensor's frame, units of local gravity: |f| = 1.
  Eigen::RowVector3d true_tube_gravity(double tau_rad, double delta_rad) const;
  Eigen::RowVector3d true_hour_gravity(double tau_rad) const;
  // One binned reading of both sensors, with independent white noise per axis.
  TelescopeReading read(double tau_rad, double delta_rad);
  // The mean of `n` binned readings (e.g. 10 bins = 1 s at 10 Hz): noise σ/√n.
  TelescopeReading read_mean(double tau_rad, double delta_rad, int n);
  // The true altitude of the optical axis, radians.
  double true_altitude(double tau_rad, double delta_rad) const;

 private:
  TelescopeConfig config_;
  Rng rng_;
};

// A random position above `min_alt_rad` (true altitude), on either side of the pier
// (|δ| > π/2 half of the time): uniform in τ and in sin δ of the pointing.
void random_position(const Telescope& scope, Rng& rng, double min_alt_rad, double* tau_rad,
                     double* delta_rad);

// `count` pointing-fit references: at random_position()s above `min_alt_rad`, the true (τ, δ)
// with one binned reading of the tube sensor and, if `hour`, of the hour-axis sensor.
std::vector<mount::Observation> random_observations(Telescope& scope, Rng& rng, int count,
                                                    double min_alt_rad, bool hour);

}  // namespace plumb::sim
