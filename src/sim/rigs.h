// The calibration rigs of the paper and a hand-held recording, as geometry: each gives the
// true specific force in the sensor frame for a sequence of rig positions. Feed those vectors
// to SensorSimulator (sim/sensor.h) to get what the node reports.
//
// Frames and conventions (docs/conventions.md): row vectors post-multiplied by matrices; the
// world frame is x0 south, y0 east, z0 zenith; at rest the specific force is
// f_world = −g = (0, 0, γ), γ = local gravity / standard gravity. A chain of frames reads
// f_sensor = f_world · Q1 · Q2 · …, where each Q is the active rotation of a child frame
// relative to its parent (the child's axes are the columns of Q in the parent frame), as in
// the paper's a = −g·G·Pt·Pd·A (Eqs. 19–24). The rotations are core/rotation.h's.
//
// The ideal geometry that real rigs share (the meshes, the differential's inverse kinematics,
// the holder's normals) is the rig module's (src/rig); these classes add a real rig's
// imperfections to it.
//
//   sim::TwoAxisRig rig({}, seed);
//   for (const auto& p : rig.scan(rig::fibonacci_sphere(10000), 1.0)) use(p.f_sensor_g);
//
//   sim::SingleAxisRig shaft({}, seed);
//   auto points = shaft.run(1, 720, 1.0);   // run 1 of 4, 720 steps over one revolution
//
// Every imperfection is drawn once from the seed at construction; positioning errors per
// step are drawn from the same stream in order, so a rig is deterministic for a seed.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <vector>

#include "core/rotation.h"
#include "rig/mesh.h"
#include "rig/two_axis.h"
#include "sim/random.h"

namespace plumb::sim {

// exp_so3(angle_rad · axis_unit) (core/rotation.h): the child frame turned by angle_rad
// (right-handed) about the unit vector axis_unit of its parent; row vectors of the parent
// frame times it give the child's coordinates.
inline Eigen::Matrix3d rotation(const Eigen::Vector3d& axis_unit, double angle_rad) {
  return exp_so3(angle_rad * axis_unit);
}

// The meshes the rigs scan (rig/mesh.h), also under their old names here.
using rig::fibonacci_sphere;
using rig::geodesic_mesh;

// The two-axis differential (paper Sec. 3.1.1; ideal kinematics in rig/two_axis.h): two driven
// bevel gears on a horizontal axis (world y0) at α1, α2; the cross tilts by θ = (α1 + α2)/2
// about that axis, the platform rolls by ψ = (α1 − α2)/2 about the cross's arm. A real rig's
// platform attitude is
//   f_platform = f_world · B · rot(y, θ) · rot(arm, ψ),   f_sensor = f_platform · M,
// B a small base tilt, arm a little off the cross's x axis, M the sensor's mounting on the
// platform. With B = M = I and the arm ⊥ it is the ideal rig::ideal_direction.
struct TwoAxisRigParams {
  double base_tilt_sigma_rad = 1e-3;   // driven axis off horizontal / base not level
  double arm_skew_sigma_rad = 5e-4;    // arm axis not exactly ⊥ to the driven axis
  double mount_sigma_rad = 1e-2;       // sensor mounting on the platform (per axis)
  double step_error_sigma_rad = 2e-4;  // per gear and commanded position ("points off")
};

struct TwoAxisPoint {
  Eigen::RowVector3d commanded;      // the mesh point: wanted gravity direction, platform frame
  rig::GearAngles commanded_angles;  // what the motors were told (rig::gear_angles_for)
  rig::GearAngles actual_angles;     // with the step error
  Eigen::RowVector3d f_sensor_g;     // truth: specific force in the sensor frame, standard g
};

class TwoAxisRig {
 public:
  TwoAxisRig(const TwoAxisRigParams& params, uint64_t seed);

  // Truth with this rig's imperfections: the specific force in the sensor frame for gear
  // angles `angles` and local gravity `gravity` (units of standard gravity).
  Eigen::RowVector3d specific_force(const rig::GearAngles& angles, double gravity) const;

  // Visits the mesh in order; each commanded position gets a fresh step error.
  std::vector<TwoAxisPoint> scan(const std::vector<Eigen::RowVector3d>& mesh, double gravity);

  const Eigen::Matrix3d& mount() const { return mount_; }

 private:
  TwoAxisRigParams params_;
  Rng rng_;
  Eigen::Matrix3d base_;
  Eigen::Vector3d arm_axis_;
  Eigen::Matrix3d mount_;
};

// The single-axis rig (paper Sec. 3.2.1): a shaft a little off horizontal (along y0, tilted
// by ε about x0), the unit on a polyhedral holder in one of four attitudes whose shaft
// direction in the sensor frame is near one of rig::holder_normals(),
//   (1, 1, 1)/√3, (1, −1, −1)/√3, (−1, 1, −1)/√3, (−1, −1, 1)/√3.
//   f_sensor = f_world · rot(x, ε_k) · W(φ) · rot(y, φ) · M_k
// φ the shaft angle, M_k the attitude (y·M_k = n_k), W(φ) a once-per-revolution bearing
// wobble. Without wobble the true vectors lie exactly on the plane n_k·f = γ·sin ε_k (Eq. 13,
// C = cosine of the angle between shaft and vertical).
struct SingleAxisRigParams {
  double tilt_min_rad = 0.009;    // |ε| per attitude, uniform in [min, max], random sign
  double tilt_max_rad = 0.035;    //   (0.5° … 2°); the tilt differs per attitude
  double mount_sigma_rad = 0.02;  // attitude on the holder vs. the ideal normal (per axis)
  double wobble_rad = 2e-5;       // bearing wobble amplitude
  double step_error_sigma_rad = 1e-4;
  // Optional fault: in run `shift_run` (1..4; 0 = none) the shaft tilt changes by shift_rad
  // from step floor(shift_at_fraction · n) on ("shaft moved, run rejected").
  int shift_run = 0;
  double shift_rad = 0.0;
  double shift_at_fraction = 0.5;
};

struct CirclePoint {
  int run;                        // 1..4
  int step;                       // 0..n−1
  double shaft_rad;               // actual shaft angle φ (commanded 2π·step/n + step error)
  bool shifted;                   // after the fault's shaft shift
  Eigen::RowVector3d f_sensor_g;  // truth
};

class SingleAxisRig {
 public:
  SingleAxisRig(const SingleAxisRigParams& params, uint64_t seed);

  // True shaft direction in the sensor frame in run (1..4): the circle normal n_k.
  Eigen::RowVector3d normal(int run) const;
  // True shaft tilt ε_k of run (1..4), radians, before any fault.
  double tilt_rad(int run) const { return tilt_[run - 1]; }

  Eigen::RowVector3d specific_force(int run, double shaft_rad, double gravity, bool shifted) const;

  // n ≥ 3 steps over one revolution of the shaft in run (1..4).
  std::vector<CirclePoint> run(int run, int n, double gravity);

 private:
  SingleAxisRigParams params_;
  Rng rng_;
  std::array<double, 4> tilt_;
  std::array<Eigen::Matrix3d, 4> attitude_;
  std::array<double, 4> wobble_phase_;
};

// A hand-held recording: the unit held still in n_poses random attitudes (uniform on SO(3))
// for a few seconds each, with moves in between (a smooth rotation plus a linear
// acceleration bump of the hand). Starts and ends with a static pose.
struct StreamParams {
  double static_min_s = 2.5;
  double static_max_s = 5.0;
  double move_min_s = 0.8;
  double move_max_s = 1.6;
  double move_accel_g = 0.15;  // peak linear acceleration of the hand during a move
};

struct StreamState {
  Eigen::RowVector3d f_sensor_g;  // truth
  bool is_static;
};

class HandheldStream {
 public:
  HandheldStream(const StreamParams& params, int n_poses, double gravity, uint64_t seed);

  double duration_s() const { return segments_.empty() ? 0.0 : segments_.back().end_s; }
  // The state at time t_s ∈ [0, duration_s()].
  StreamState at(double t_s) const;

 private:
  struct Segment {
    double start_s, end_s;
    bool is_static;
    int pose;                      // static: the pose; move: from pose to pose + 1
    Eigen::RowVector3d accel_dir;  // move only, world frame
  };
  StreamParams params_;
  double gravity_;
  std::vector<Eigen::Quaterniond> poses_;
  std::vector<Segment> segments_;
};

}  // namespace plumb::sim
