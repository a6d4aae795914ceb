#include "core/rotation.h"

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <cmath>
#include <numbers>

namespace plumb {

Eigen::Matrix3d skew(const Eigen::Vector3d& w) {
  Eigen::Matrix3d s;
  s << 0, -w(2), w(1), w(2), 0, -w(0), -w(1), w(0), 0;
  return s;
}

Eigen::Matrix3d exp_so3(const Eigen::Vector3d& w) {
  const double t2 = w.squaredNorm();
  const double t = std::sqrt(t2);
  double s1, s2;  // sin t / t and (1 − cos t) / t²
  if (t < 1e-4) {
    s1 = 1.0 - t2 / 6.0 + t2 * t2 / 120.0;
    s2 = 0.5 - t2 / 24.0 + t2 * t2 / 720.0;
  } else {
    s1 = std::sin(t) / t;
    s2 = (1.0 - std::cos(t)) / t2;
  }
  const Eigen::Matrix3d k = skew(w);
  return Eigen::Matrix3d::Identity() + s1 * k + s2 * (k * k);
}

Eigen::Vector3d log_so3(const Eigen::Matrix3d& R) {
  const Eigen::Vector3d v(R(2, 1) - R(1, 2), R(0, 2) - R(2, 0), R(1, 0) - R(0, 1));  // 2 sin t n
  const double c = (R.trace() - 1.0) / 2.0;
  // atan2 keeps full precision at both ends, where acos or asin alone would lose half the digits.
  const double t = std::atan2(v.norm() / 2.0, c);
  if (t < 1e-4) return 0.5 * (1.0 + t * t / 6.0) * v;
  if (std::numbers::pi - t > 1e-2) return t / (2.0 * std::sin(t)) * v;
  // Near π the antisymmetric part vanishes: use the symmetric one,
  // (R + Rᵀ)/2 = cos t I + (1 − cos t) n nᵀ, and the sign of n from v.
  const Eigen::Matrix3d nn =
      ((R + R.transpose()) / 2.0 - c * Eigen::Matrix3d::Identity()) / (1.0 - c);
  int k = 0;
  nn.diagonal().maxCoeff(&k);
  Eigen::Vector3d n = nn.col(k) / std::sqrt(nn(k, k));
  n.normalize();
  if (n.dot(v) < 0) n = -n;
  return t * n;
}

Eigen::Matrix3d left_jacobian_so3(const Eigen::Vector3d& w) {
  const double t2 = w.squaredNorm();
  const double t = std::sqrt(t2);
  double c1, c2;  // (1 − cos t)/t² and (t − sin t)/t³
  if (t < 1e-4) {
    c1 = 0.5 - t2 / 24.0;
    c2 = 1.0 / 6.0 - t2 / 120.0;
  } else {
    c1 = (1.0 - std::cos(t)) / t2;
    c2 = (t - std::sin(t)) / (t2 * t);
  }
  const Eigen::Matrix3d k = skew(w);
  return Eigen::Matrix3d::Identity() + c1 * k + c2 * (k * k);
}

Eigen::Matrix3d nearest_rotation(const Eigen::Matrix3d& M) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  return svd.matrixU() * d * svd.matrixV().transpose();
}

double wrap_pi(double angle_rad) {
  constexpr double pi = std::numbers::pi, two_pi = 2.0 * std::numbers::pi;
  // The common case (within one turn) without fmod, which is slow on the solver's hot path.
  if (angle_rad > -3 * pi && angle_rad <= 3 * pi) {
    if (angle_rad > pi) return angle_rad - two_pi;
    if (angle_rad <= -pi) return angle_rad + two_pi;
    return angle_rad;
  }
  double a = std::fmod(angle_rad, two_pi);
  if (a <= -pi) a += two_pi;
  if (a > pi) a -= two_pi;
  return a;
}

}  // namespace plumb
