#include "sim/rigs.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/status.h"
#include "rig/single_axis.h"

namespace plumb::sim {
namespace {

constexpr uint64_t kTwoAxisLabel = 0x7477'6f61'7869'73ULL;  // "twoaxis"
constexpr uint64_t kSingleAxisLabel = 0x7368'6166'74ULL;    // "shaft"
constexpr uint64_t kStreamLabel = 0x7374'7265'616dULL;      // "stream"

Eigen::Vector3d gaussian_vector(Rng& rng, double sigma) {
  return sigma * Eigen::Vector3d(rng.normal(), rng.normal(), rng.normal());
}

Eigen::Matrix3d small_rotation(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (angle == 0.0) return Eigen::Matrix3d::Identity();
  return rotation(w / angle, angle);
}

}  // namespace

TwoAxisRig::TwoAxisRig(const TwoAxisRigParams& params, uint64_t seed)
    : params_(params), rng_(mix_seed(seed, kTwoAxisLabel)) {
  base_ = small_rotation(gaussian_vector(rng_, params_.base_tilt_sigma_rad));
  const double skew = params_.arm_skew_sigma_rad * rng_.normal();
  arm_axis_ = Eigen::Vector3d(std::cos(skew), std::sin(skew), 0.0);
  mount_ = small_rotation(gaussian_vector(rng_, params_.mount_sigma_rad));
}

// The specific force at rest is gravity in physical units, |f| = γ (Eq. 1), here γ = gravity.
Eigen::RowVector3d TwoAxisRig::specific_force(const rig::GearAngles& a, double gravity) const {
  const rig::TiltRoll d = rig::tilt_roll(a);
  const Eigen::RowVector3d up(0.0, 0.0, gravity);
  return up * base_ * rotation(Eigen::Vector3d::UnitY(), d.tilt_rad) *
         rotation(arm_axis_, d.roll_rad) * mount_;
}

std::vector<TwoAxisPoint> TwoAxisRig::scan(const std::vector<Eigen::RowVector3d>& mesh,
                                           double gravity) {
  std::vector<TwoAxisPoint> out;
  out.reserve(mesh.size());
  for (const auto& dir : mesh) {
    TwoAxisPoint p;
    p.commanded = dir.normalized();
    p.commanded_angles = rig::gear_angles_for(p.commanded);
    p.actual_angles = {p.commanded_angles.gear1_rad + params_.step_error_sigma_rad * rng_.normal(),
                       p.commanded_angles.gear2_rad + params_.step_error_sigma_rad * rng_.normal()};
    p.f_sensor_g = specific_force(p.actual_angles, gravity);
    out.push_back(p);
  }
  return out;
}

SingleAxisRig::SingleAxisRig(const SingleAxisRigParams& params, uint64_t seed)
    : params_(params), rng_(mix_seed(seed, kSingleAxisLabel)) {
  PLUMB_CHECK(params_.shift_run >= 0 && params_.shift_run <= 4);
  const auto nominal = rig::holder_normals();
  for (int k = 0; k < 4; ++k) {
    const double sign = rng_.uniform() < 0.5 ? -1.0 : 1.0;
    tilt_[k] = sign * rng_.uniform(params_.tilt_min_rad, params_.tilt_max_rad);
    // The holder face: a rotation that takes the shaft axis (y) to the normal, perturbed by
    // the mounting error, with an arbitrary twist about the shaft.
    const Eigen::Vector3d n =
        (small_rotation(gaussian_vector(rng_, params_.mount_sigma_rad)) * nominal[k].transpose())
            .normalized();
    const Eigen::Matrix3d to_normal =
        Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitY(), n).toRotationMatrix();
    const double twist = rng_.uniform(0.0, 2.0 * std::numbers::pi);
    // y·M = n  ⇔  Mᵀ·ŷ = n: Mᵀ = to_normal · rot(y, twist).
    attitude_[k] = (to_normal * rotation(Eigen::Vector3d::UnitY(), twist)).transpose();
    wobble_phase_[k] = rng_.uniform(0.0, 2.0 * std::numbers::pi);
  }
}

Eigen::RowVector3d SingleAxisRig::normal(int run) const {
  PLUMB_CHECK(run >= 1 && run <= 4);
  return Eigen::RowVector3d::UnitY() * attitude_[run - 1];
}

// |f| = γ at rest (Eq. 1), as for the two-axis rig.
Eigen::RowVector3d SingleAxisRig::specific_force(int run, double shaft_rad, double gravity,
                                                 bool shifted) const {
  PLUMB_CHECK(run >= 1 && run <= 4);
  const int k = run - 1;
  const double tilt = tilt_[k] + (shifted ? params_.shift_rad : 0.0);
  const double wp = shaft_rad + wobble_phase_[k];
  const Eigen::Vector3d wobble_axis(std::cos(wp), 0.0, std::sin(wp));
  const Eigen::RowVector3d up(0.0, 0.0, gravity);
  return up * rotation(Eigen::Vector3d::UnitX(), tilt) * rotation(wobble_axis, params_.wobble_rad) *
         rotation(Eigen::Vector3d::UnitY(), shaft_rad) * attitude_[k];
}

std::vector<CirclePoint> SingleAxisRig::run(int run, int n, double gravity) {
  PLUMB_CHECK(run >= 1 && run <= 4 && n >= 3);
  const int shift_from = params_.shift_run == run
                             ? static_cast<int>(std::floor(params_.shift_at_fraction * n))
                             : n + 1;
  std::vector<CirclePoint> out;
  out.reserve(n);
  for (int step = 0; step < n; ++step) {
    CirclePoint p;
    p.run = run;
    p.step = step;
    p.shaft_rad = 2.0 * std::numbers::pi * step / n + params_.step_error_sigma_rad * rng_.normal();
    p.shifted = step >= shift_from;
    p.f_sensor_g = specific_force(run, p.shaft_rad, gravity, p.shifted);
    out.push_back(p);
  }
  return out;
}

HandheldStream::HandheldStream(const StreamParams& params, int n_poses, double gravity,
                               uint64_t seed)
    : params_(params), gravity_(gravity) {
  PLUMB_CHECK(n_poses >= 1);
  Rng rng(mix_seed(seed, kStreamLabel));
  for (int j = 0; j < n_poses; ++j) {
    // A uniform random rotation: a normalised 4-D Gaussian.
    Eigen::Quaterniond q(rng.normal(), rng.normal(), rng.normal(), rng.normal());
    poses_.push_back(q.normalized());
  }
  double t = 0.0;
  for (int j = 0; j < n_poses; ++j) {
    const double hold = rng.uniform(params_.static_min_s, params_.static_max_s);
    segments_.push_back({t, t + hold, true, j, Eigen::RowVector3d::Zero()});
    t += hold;
    if (j + 1 < n_poses) {
      const double move = rng.uniform(params_.move_min_s, params_.move_max_s);
      Eigen::RowVector3d dir(rng.normal(), rng.normal(), rng.normal());
      segments_.push_back({t, t + move, false, j, dir.normalized()});
      t += move;
    }
  }
}

StreamState HandheldStream::at(double t_s) const {
  PLUMB_CHECK(!segments_.empty());
  auto it = std::upper_bound(segments_.begin(), segments_.end(), t_s,
                             [](double t, const Segment& s) { return t < s.end_s; });
  if (it == segments_.end()) --it;
  const Segment& s = *it;
  const Eigen::RowVector3d up(0.0, 0.0, gravity_);
  if (s.is_static) {
    return {up * poses_[s.pose].toRotationMatrix(), true};
  }
  const double u = std::clamp((t_s - s.start_s) / (s.end_s - s.start_s), 0.0, 1.0);
  const double smooth = u * u * (3.0 - 2.0 * u);
  const Eigen::Quaterniond q = poses_[s.pose].slerp(smooth, poses_[s.pose + 1]);
  // Specific force = linear acceleration − g: a bump out and back (zero net velocity change).
  const Eigen::RowVector3d f_world =
      up + params_.move_accel_g * std::sin(2.0 * std::numbers::pi * u) * s.accel_dir;
  return {f_world * q.toRotationMatrix(), false};
}

}  // namespace plumb::sim
