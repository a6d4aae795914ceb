// Rotations of the mount model: the paper's matrices and exact small rotations.
//
// Everything here follows docs/conventions.md: row vectors post-multiplied by matrices, so a
// reading is a = v·R (Eq. 19 with v = −g = (0, 0, 1)). The matrices are the paper's:
//
//   Eigen::Matrix3d R = latitude_matrix(phi) * hour_matrix(tau) * dec_matrix(delta);
//   Eigen::RowVector3d a = kUp * R;      // ideal tube reading (Eq. 45) when A = I
//
// Small rotations are exact exponentials of the skew matrix laid out as in Eqs. 29-31,
// skew(w) = [[0, -w3, w2], [w3, 0, -w1], [-w2, w1, 0]], so exp_so3((a, b, c)) is the H of
// Eq. 29, exp_so3((d, e, f)) the X of Eq. 30 and exp_so3((g, h, i)) the T of Eq. 31 (with the
// erratum: its first-order second row is (i, 1, -g)).
#pragma once

#include <Eigen/Core>

namespace plumb::mount {

// v = −g in the local frame (x0 south, y0 east, z0 zenith), units of local gravity.
inline const Eigen::RowVector3d kUp(0.0, 0.0, 1.0);

// The skew matrix of Eqs. 29-31: for a column vector x, skew(w) * x = w × x.
Eigen::Matrix3d skew(const Eigen::Vector3d& w);

// exp(skew(w)): the rotation by |w| radians about w (Rodrigues). Exact for any |w|; below
// |w| = 1e-4 the coefficients sin|w|/|w| and (1 − cos|w|)/|w|² use their Taylor series, which
// are exact there to double precision (the direct formulas lose digits to cancellation).
Eigen::Matrix3d exp_so3(const Eigen::Vector3d& w);

// The inverse of exp_so3 for a rotation matrix R: w with |w| in [0, π]. Near |w| = π the axis
// is taken from the symmetric part of R (the antisymmetric part vanishes there).
Eigen::Vector3d log_so3(const Eigen::Matrix3d& R);

// The left Jacobian of SO(3): exp(skew(w + dw)) = exp(skew(J_l(w) dw)) · exp(skew(w)) to first
// order in dw. Used to carry a covariance of exponential coordinates to a rotation.
Eigen::Matrix3d left_jacobian_so3(const Eigen::Vector3d& w);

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

// The nearest rotation matrix (polar decomposition through the SVD, det = +1). Used for Eq. 34,
// which is orthonormal only to about 1e-4 (paper README, erratum 7).
Eigen::Matrix3d nearest_rotation(const Eigen::Matrix3d& M);

// Wraps an angle to (−π, π].
double wrap_pi(double angle_rad);

}  // namespace plumb::mount
