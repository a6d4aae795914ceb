#include "mount/optical_axis.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "core/units.h"
#include "mount/rotation.h"

namespace plumb::mount {

// Eq. 20, x = R·x0, for the optical axis, with R = P of Eq. 28 (G left out: see the header).
// The tube frame's other axes (Eq. 21, Eq. 22) are not needed.
HaDec pointing_of(const MountModel& model, const MechanicalAngles& mech) {
  const Eigen::Vector3d q = model.H() * hour_matrix(mech.ha_rad) * model.X() *
                            dec_matrix(mech.dec_rad) * model.T() * Eigen::Vector3d::UnitX();
  return {wrap_pi(std::atan2(-q.y(), q.x())), std::asin(std::clamp(q.z(), -1.0, 1.0))};
}

Result<MechanicalAngles> mechanical_for(const MountModel& model, const HaDec& sky, bool flipped) {
  using units::kPi;
  MechanicalAngles m = flipped ? MechanicalAngles{wrap_pi(sky.ha_rad + kPi), kPi - sky.dec_rad}
                               : MechanicalAngles{sky.ha_rad, sky.dec_rad};
  // Residual in (hour angle × cos δ, declination): well scaled everywhere but at the pole.
  auto residual = [&](const MechanicalAngles& x) {
    const HaDec p = pointing_of(model, x);
    return Eigen::Vector2d(wrap_pi(p.ha_rad - sky.ha_rad) * std::cos(sky.dec_rad),
                           p.dec_rad - sky.dec_rad);
  };
  constexpr double kStep = 1e-7;
  for (int iteration = 0; iteration < 20; ++iteration) {
    const Eigen::Vector2d r = residual(m);
    if (r.norm() < 1e-12) return m;
    Eigen::Matrix2d j;
    j.col(0) = (residual({m.ha_rad + kStep, m.dec_rad}) - r) / kStep;
    j.col(1) = (residual({m.ha_rad, m.dec_rad + kStep}) - r) / kStep;
    if (std::abs(j.determinant()) < 1e-6)
      return Status(StatusCode::kNotConverged,
                    "the target is too close to the celestial pole for an hour angle");
    const Eigen::Vector2d step = j.lu().solve(r);
    m.ha_rad = wrap_pi(m.ha_rad - step(0));
    m.dec_rad = wrap_pi(m.dec_rad - step(1));
  }
  if (residual(m).norm() < 1e-9) return m;
  return Status(StatusCode::kNotConverged, "no mechanical position reaches the target");
}

}  // namespace plumb::mount
