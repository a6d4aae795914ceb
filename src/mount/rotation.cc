#include "mount/rotation.h"

#include <cmath>

namespace plumb::mount {

Eigen::Matrix3d latitude_matrix(double phi_rad) {
  const double s = std::sin(phi_rad), c = std::cos(phi_rad);
  Eigen::Matrix3d g;
  g << s, 0, -c, 0, 1, 0, c, 0, s;
  return g;
}

Eigen::Matrix3d hour_matrix(double tau_rad) {
  const double s = std::sin(tau_rad), c = std::cos(tau_rad);
  Eigen::Matrix3d p;
  p << c, s, 0, -s, c, 0, 0, 0, 1;
  return p;
}

Eigen::Matrix3d dec_matrix(double delta_rad) {
  const double s = std::sin(delta_rad), c = std::cos(delta_rad);
  Eigen::Matrix3d p;
  p << c, 0, -s, 0, 1, 0, s, 0, c;
  return p;
}

Eigen::Matrix3d hour_matrix_derivative(double tau_rad) {
  const double s = std::sin(tau_rad), c = std::cos(tau_rad);
  Eigen::Matrix3d p;
  p << -s, c, 0, -c, -s, 0, 0, 0, 0;
  return p;
}

Eigen::Matrix3d dec_matrix_derivative(double delta_rad) {
  const double s = std::sin(delta_rad), c = std::cos(delta_rad);
  Eigen::Matrix3d p;
  p << -s, 0, -c, 0, 0, 0, c, 0, -s;
  return p;
}

}  // namespace plumb::mount
