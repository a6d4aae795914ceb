#include "rig/two_axis.h"

#include <cmath>

namespace plumb::rig {

TiltRoll tilt_roll(const GearAngles& a) {
  return {0.5 * (a.gear1_rad + a.gear2_rad), 0.5 * (a.gear1_rad - a.gear2_rad)};
}

GearAngles gear_angles_for(const Eigen::RowVector3d& platform_dir) {
  const Eigen::RowVector3d e = platform_dir.normalized();
  const double theta = std::atan2(-e.x(), std::hypot(e.y(), e.z()));
  const double psi = std::atan2(e.y(), e.z());
  return {theta + psi, theta - psi};
}

Eigen::RowVector3d ideal_direction(const GearAngles& a) {
  const TiltRoll d = tilt_roll(a);
  return Eigen::RowVector3d(-std::sin(d.tilt_rad), std::cos(d.tilt_rad) * std::sin(d.roll_rad),
                            std::cos(d.tilt_rad) * std::cos(d.roll_rad));
}

}  // namespace plumb::rig
