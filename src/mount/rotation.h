// Rotations of the mount model: the paper's matrices G, Pt and Pd (Eqs. 25-27).
//
// Everything here follows docs/conventions.md: row vectors post-multiplied by matrices, so a
// reading is a = v·R (Eq. 19 with v = −g = (0, 0, 1)):
//
//   Eigen::Matrix3d R = latitude_matrix(phi) * hour_matrix(tau) * dec_matrix(delta);
//   Eigen::RowVector3d a = kUp * R;      // ideal tube reading (Eq. 45) when A = I
//
// The generic rotation helpers (skew, exp_so3, log_so3, left_jacobian_so3, nearest_rotation,
// wrap_pi) are plumb's one set in core/rotation.h, shared with the simulator; they are named
// here too, as mount::exp_so3 etc., for the pointing code and its callers. The small
// rotations H, X and T of Eqs. 29-31 are exp_so3 of the terms (a, b, c), (d, e, f), (g, h, i).
#pragma once

#include <Eigen/Core>

#include "core/rotation.h"

namespace plumb::mount {

using plumb::exp_so3;
using plumb::left_jacobian_so3;
using plumb::log_so3;
using plumb::nearest_rotation;
using plumb::skew;
using plumb::wrap_pi;

// v = −g in the local frame (x0 south, y0 east, z0 zenith), units of local gravity.
inline const Eigen::RowVector3d kUp(0.0, 0.0, 1.0);

// G of Eq. 25: installs the hour axis at latitude phi (radians, north positive).
Eigen::Matrix3d latitude_matrix(double phi_rad);
// Pt of Eq. 26: turns the hour axis by the hour angle tau (radians, west positive).
Eigen::Matrix3d hour_matrix(double tau_rad);
// Pd of Eq. 27: turns the declination axis by delta (radians, north positive).
Eigen::Matrix3d dec_matrix(double delta_rad);
// Their derivatives with respect to the angle: d Pt/d tau = Pt · skew(−ez) and
// d Pd/d delta = Pd · skew(ey) (written out here directly).
Eigen::Matrix3d hour_matrix_derivative(double tau_rad);
Eigen::Matrix3d dec_matrix_derivative(double delta_rad);

}  // namespace plumb::mount
