// The horizon limit switch: altitude from the tube sensor against a limit, with hysteresis and
// a margin for the acceleration of a slew (Mészáros et al. 2014, Sec. 4.4, Eq. 50).
//
//   HorizonLimit guard(limit_rad, hysteresis_rad, slew_error_rad({rate, 0, lever}));
//   for each reading: bool stop = guard.update(solver.altitude_from_tube(a), sigma_rad);
//
// A static accelerometer reads gravity only. While the mount slews at rate ω (rad/s) with
// angular acceleration α (rad/s²), a sensor r metres from the rotation axis also feels the
// centripetal ω²r and the tangential αr. Their sum over g0, in g, is the largest error they can
// make in the direction of the reading, and so, in radians, in the altitude (a unit-vector error
// ε in g turns the direction by at most ε rad). The paper's example: ω = 0.03 rad/s, r = 3 m
// give 2.8e-4 g ≈ 1′.
#pragma once

namespace plumb::mount {

struct SlewMotion {
  double rate_rad_s = 0;    // ω, angular speed of the fastest axis
  double accel_rad_s2 = 0;  // α, angular acceleration at the start and end of a slew
  double lever_arm_m = 0;   // r, distance of the sensor from that axis
};

// Standard gravity, m/s², for turning accelerations into units of g.
inline constexpr double kStandardGravity = 9.80665;

// (ω² r + |α| r) / g0: worst-case direction error of a reading during the slew, radians.
double slew_error_rad(const SlewMotion& motion, double g0 = kStandardGravity);

class HorizonLimit {
 public:
  // limit_rad: the lowest allowed altitude of the optical axis. hysteresis_rad ≥ 0: once
  // violated, the limit clears only above limit + hysteresis. margin_rad ≥ 0: added to the
  // limit (e.g. slew_error_rad).
  HorizonLimit(double limit_rad, double hysteresis_rad, double margin_rad = 0);

  // Feeds one altitude (radians) with its 1σ (radians, counted k_sigma = 3 times) and returns
  // whether the limit is violated after it.
  bool update(double alt_rad, double sigma_rad = 0);
  bool violated() const { return violated_; }
  // The altitude below which update() trips, radians.
  double trip_altitude_rad(double sigma_rad = 0) const;

 private:
  double limit_rad_, hysteresis_rad_, margin_rad_;
  bool violated_ = false;
};

}  // namespace plumb::mount
