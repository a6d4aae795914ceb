// Where the tube actually points, from the mount's mechanical angles and its model — and back.
//
// The pointing solver (mount::Solver) answers in the mount's mechanical angles (τ, δ): the
// angles of its two axes, which a misaligned mount turns into a slightly different direction
// on the sky. The optical axis, in the frame of the true celestial pole, is (Eqs. 19–31, column
// form of the row-vector product)
//
//   q = H · Pt(τ) · X · Pd(δ) · T · e_x,     sky declination = asin q_z,
//                                           sky hour angle  = atan2(−q_y, q_x)  (west positive)
//
// the latitude matrix G(φ) cancelling out, since it only carries the horizon frame into the
// ideal equatorial one. With H = X = T = I this is the ideal mount (to_sky_axes). The optional
// tube-flexure term (TF) bends the sensor's frame, not this axis, and is not applied here.
//
//   HaDec sky = pointing_of(model, {tau, delta});                 // where it points
//   Result<MechanicalAngles> m = mechanical_for(model, sky, flip); // how to get there
//
// These belong with the mount model; they live here until src/mount offers them.
#pragma once

#include "core/status.h"
#include "indi/sky.h"
#include "mount/model.h"

namespace plumb::indi {

// The sky hour angle (radians, west positive, (−π, π]) and declination (radians) of the optical
// axis when the mount's axes stand at `mech`.
HaDec pointing_of(const mount::MountModel& model, const MechanicalAngles& mech);

// The mechanical angles that point the optical axis at `sky`, on the normal side of the pier
// (|δ_mech| ≤ 90° for an ideal mount) or the flipped one: Newton iterations from the ideal
// mount's answer, to 1e-12 rad. kNotConverged at the pole itself (where the hour angle of the
// target has no meaning and the iteration's Jacobian is singular) or if it fails otherwise.
Result<MechanicalAngles> mechanical_for(const mount::MountModel& model, const HaDec& sky,
                                        bool flipped);

}  // namespace plumb::indi
