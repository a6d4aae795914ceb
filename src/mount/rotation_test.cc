#include "mount/rotation.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>

#include "core/units.h"

namespace plumb::mount {
namespace {

using plumb::units::kPi;

TEST(Rotation, PaperMatricesAreExponentials) {
  // Pt(τ) = exp(−τ ez) and Pd(δ) = exp(−δ ey) in the row-vector convention; G(φ) = exp((φ −
  // π/2) ey).
  for (double t : {-2.0, -0.3, 0.0, 0.7, 3.0}) {
    EXPECT_LT((hour_matrix(t) - exp_so3(Eigen::Vector3d(0, 0, -t))).norm(), 1e-15);
    EXPECT_LT((dec_matrix(t) - exp_so3(Eigen::Vector3d(0, -t, 0))).norm(), 1e-15);
  }
  EXPECT_LT((latitude_matrix(0.83) - exp_so3(Eigen::Vector3d(0, 0.83 - kPi / 2, 0))).norm(), 1e-15);
}

TEST(Rotation, AngleDerivativesAgainstNumericalDifferentiation) {
  const double h = 1e-6;
  for (double t : {-3.0, -1.0, 0.0, 0.4, 1.5707963, 2.9}) {
    const Eigen::Matrix3d dpt = (hour_matrix(t + h) - hour_matrix(t - h)) / (2 * h);
    const Eigen::Matrix3d dpd = (dec_matrix(t + h) - dec_matrix(t - h)) / (2 * h);
    EXPECT_LT((dpt - hour_matrix_derivative(t)).norm(), 1e-9);
    EXPECT_LT((dpd - dec_matrix_derivative(t)).norm(), 1e-9);
  }
}

}  // namespace
}  // namespace plumb::mount
