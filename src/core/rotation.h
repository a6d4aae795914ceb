// Rotations in 3-D: the one helper set of plumb (exp, log, skew, nearest rotation, angle wrap).
//
// The pointing model (src/mount), the rig and telescope physics (src/sim) and the campaign's
// scenes all build their rotations from these. They live in core, below all of them, so that
// the simulator needs nothing of the estimator's layer to turn a frame (docs/architecture.md).
//
// One vector convention, docs/conventions.md: vectors are **row vectors**, post-multiplied by
// matrices. R = exp_so3(w) is the active rotation by |w| radians (right-handed) about the axis
// w: its columns are the rotated frame's axes in the parent frame, so a row vector v given in
// the parent frame has the coordinates v·R in the rotated frame, and a chain of frames reads
// left to right, as the paper's a = −g·G·Pt·Pd·A (Eqs. 19–24). (For column vectors the same
// matrix rotates: R·x is x turned by |w| about w.)
//
//   Eigen::Matrix3d R = exp_so3(angle_rad * axis_unit);   // child frame in the parent's
//   Eigen::RowVector3d v_child = v_parent * R;
//   Eigen::Vector3d w = log_so3(R);                        // |w| in [0, π]
//
// The skew matrix is laid out as in Eqs. 29–31, skew(w) = [[0, −w3, w2], [w3, 0, −w1],
// [−w2, w1, 0]], so exp_so3((a, b, c)) is the H of Eq. 29, exp_so3((d, e, f)) the X of Eq. 30
// and exp_so3((g, h, i)) the T of Eq. 31 (with the erratum: its first-order second row is
// (i, 1, −g)).
#pragma once

#include <Eigen/Core>

namespace plumb {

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

// The nearest rotation matrix (polar decomposition through the SVD, det = +1). Used for Eq. 34,
// which is orthonormal only to about 1e-4 (paper README, erratum 7).
Eigen::Matrix3d nearest_rotation(const Eigen::Matrix3d& M);

// Wraps an angle to (−π, π].
double wrap_pi(double angle_rad);

}  // namespace plumb
