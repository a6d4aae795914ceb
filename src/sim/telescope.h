// The simulated telescope: an equatorial mount with true misalignment and two accelerometers.
//
// The truth for the pointing benchmarks and tests. A Telescope takes a mount::MountModel as the
// record of the true mount (latitude, terms, sensor attitudes A and A1) plus white noise of the
// calibrated readings. It gives the true gravity vector in each sensor's frame, which the demo
// can feed through the sensor physics (sim/sensor.h), and noisy calibrated readings with the
// true (τ, δ) attached:
//
//   sim::TelescopeConfig cfg = sim::paper_telescope();   // φ = 47.9°, Eq. 34, Eqs. 39-44
//   sim::Telescope scope(cfg, seed);
//   sim::TelescopeReading r = scope.read(tau_rad, delta_rad);   // r.tube_g, r.hour_g
//   Eigen::RowVector3d f = scope.true_tube_gravity(tau_rad, delta_rad);
//
// The truth comes from the telescope's own kinematics (telescope_frames, docs/simulator.md
// "The telescope"): the physical axes of the mount turned about one another, written here
// without src/mount's equations. Only the parameter record is the mount model's, so that a fit
// can be scored against it; tube_reading and hour_reading (mount/model.h) are checked against
// this truth to 1e-12 in telescope_test.cc, a second method.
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

// The moving parts of the mount at (τ, δ), as frames: world-from-body matrices whose columns are
// the body's axes in the world frame (x0 south, y0 east, z0 zenith). A world row vector v has
// the body coordinates v·W (docs/conventions.md); a point fixed in the body at r (body
// coordinates) is at r·Wᵀ in the world.
//   polar        the polar axis's housing on the pier: z along the polar axis (towards the
//                north pole at elevation φ for an ideal mount), y east, x = y × z (towards the
//                equator on the meridian); then turned by the small rotation (a, b, c) about
//                its own axes (the polar axis's misalignment).
//   hour         the hour axis: polar turned about its z axis (the true polar axis) by −τ (west
//                positive: the sky's sense of rotation). Sensor #1 rides on it.
//   declination  the declination housing: hour turned by the small rotation (d, e, f) about
//                its own axes, then about its y axis (the true declination axis) by −δ
//                (towards the pole for δ > 0).
//   optical      the tube: declination turned by the small rotation (g, h, i) about its own
//                axes; x is the optical axis.
//   tube_sensor  sensor #2: the tube sagged under gravity, optical turned about the horizontal
//                axis x × z0 by tf·|x × z0| = tf·cos h (the flexure term; tf > 0 turns the
//                tube's end towards the zenith), then mounted with attitude A (columns: its
//                axes in the sagged tube's frame).
//   hour_sensor  sensor #1: hour mounted with attitude A1.
struct TelescopeFrames {
  Eigen::Matrix3d polar;
  Eigen::Matrix3d hour;
  Eigen::Matrix3d declination;
  Eigen::Matrix3d optical;
  Eigen::Matrix3d tube_sensor;
  Eigen::Matrix3d hour_sensor;
};
TelescopeFrames telescope_frames(const mount::MountModel& truth, double tau_rad, double delta_rad);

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
  // True specific force (−g) in each sensor's frame, units of local gravity: |f| = 1 (the
  // zenith, seen from telescope_frames().tube_sensor and .hour_sensor). true_hour_gravity needs
  // truth.has_hour_sensor.
  Eigen::RowVector3d true_tube_gravity(double tau_rad, double delta_rad) const;
  Eigen::RowVector3d true_hour_gravity(double tau_rad) const;
  // One binned reading of both sensors, with independent white noise per axis.
  TelescopeReading read(double tau_rad, double delta_rad);
  // The mean of `n` binned readings (e.g. 10 bins = 1 s at 10 Hz): noise σ/√n.
  TelescopeReading read_mean(double tau_rad, double delta_rad, int n);
  // The true altitude of the optical axis (telescope_frames().optical's x), radians.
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
