// The ideal kinematics of the two-axis differential rig (paper Sec. 3.1.1).
//
// Two driven bevel gears on a horizontal axis (world y0, east–west) at angles α1, α2 (radians,
// both right-handed about +y0). The cross turns about that axis by the tilt
// θ = (α1 + α2)/2; the free gear carrying the platform turns about the cross's arm (its x axis)
// by the roll ψ = (α1 − α2)/2 (equal gears). With a level axis and the arm ⊥ to it, the zenith
// seen from the platform is
//   ẑ·rot(y, θ)·rot(x, ψ) = (−sin θ, cos θ sin ψ, cos θ cos ψ)
// (row vectors, docs/conventions.md): every direction is reachable.
//
//   rig::GearAngles a = rig::gear_angles_for(dir);   // bring platform direction `dir` up
//   motor_steps_for(a.gear1_rad, config1); ...
//
// This is what a real rig is commanded with (campaign/plans.h); the simulated rig
// (sim::TwoAxisRig) adds the imperfections of a real one on top of it.
#pragma once

#include <Eigen/Core>

namespace plumb::rig {

struct GearAngles {
  double gear1_rad;  // α1
  double gear2_rad;  // α2
};

// The differential's own angles: θ (tilt of the cross about the driven axis) and ψ (roll of
// the platform about the arm), radians.
struct TiltRoll {
  double tilt_rad;  // θ = (α1 + α2)/2
  double roll_rad;  // ψ = (α1 − α2)/2
};
TiltRoll tilt_roll(const GearAngles& angles);

// Ideal inverse kinematics: gear angles that bring the unit vector `platform_dir` (platform
// frame) to the zenith. θ ∈ [−π/2, π/2], ψ ∈ (−π, π].
GearAngles gear_angles_for(const Eigen::RowVector3d& platform_dir);
// Ideal forward kinematics: the platform-frame direction of the zenith for gear angles.
Eigen::RowVector3d ideal_direction(const GearAngles& angles);

}  // namespace plumb::rig
