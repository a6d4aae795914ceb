// Where the tube actually points, from the mount's mechanical angles and its model — and back.
//
// The pointing solver (mount::Solver) answers in the mount's mechanical angles (τ, δ): the
// angles of its two axes, which a misaligned mount turns into a slightly different direction
// on the sky. The optical axis, in the frame of the true celestial pole, is (Eqs. 19–31, column
// form of the row-vector product: the tube frame's x axis x = R·x0 of Eq. 20, with P = H·Pt·X·Pd·T
// of Eq. 28 in place of R)
//
//   q = H · Pt(τ) · X · Pd(δ) · T · e_x,     sky declination = asin q_z,
//                                           sky hour angle  = atan2(−q_y, q_x)  (west positive)
//
// the latitude matrix G(φ) cancelling out, since it only carries the horizon frame into the
// ideal equatorial one. With H = X = T = I the sky angles are the mechanical ones (for
// |δ| ≤ π/2; the flipped side's (τ + π, π − δ) otherwise). The optional tube-flexure term (TF)
// bends the sensor's frame, not this axis, and is not applied here.
//
//   HaDec sky = pointing_of(model, {tau, delta});                 // where it points
//   Result<MechanicalAngles> m = mechanical_for(model, sky, flip); // how to get there
#pragma once

#include "core/status.h"
#include "mount/model.h"

namespace plumb::mount {

// The mount's mechanical angles, as the solver reports them.
struct MechanicalAngles {
  double ha_rad = 0;  // mechanical hour angle τ, radians, west positive, (−π, π]
  double dec_rad = 0;  // mechanical declination δ, radians, (−π, π]; |δ| > π/2 is the flipped side
};

// A direction as an observed (topocentric, refracted) hour angle and declination. Radians.
struct HaDec {
  double ha_rad = 0;   // west positive, (−π, π]
  double dec_rad = 0;  // [−π/2, π/2]
};

// The sky hour angle (radians, west positive, (−π, π]) and declination (radians) of the optical
// axis when the mount's axes stand at `mech`.
HaDec pointing_of(const MountModel& model, const MechanicalAngles& mech);

// The mechanical angles that point the optical axis at `sky`, on the normal side of the pier
// (|δ_mech| ≤ 90° for an ideal mount) or the flipped one: Newton iterations from the ideal
// mount's answer, to 1e-12 rad. kNotConverged at the pole itself (where the hour angle of the
// target has no meaning and the iteration's Jacobian is singular) or if it fails otherwise.
Result<MechanicalAngles> mechanical_for(const MountModel& model, const HaDec& sky, bool flipped);

}  // namespace plumb::mount
