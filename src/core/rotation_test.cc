#include "core/rotation.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>

#include "core/units.h"

namespace plumb {
namespace {

using plumb::units::kPi;

Eigen::Matrix3d rodrigues_reference(const Eigen::Vector3d& w) {
  // Axis-angle through Eigen's own implementation: an independent second method.
  const double t = w.norm();
  if (t == 0) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(t, w / t).toRotationMatrix();
}

TEST(Rotation, SkewIsTheCrossProduct) {
  const Eigen::Vector3d w(0.3, -1.2, 2.0), x(-0.7, 0.4, 1.1);
  EXPECT_LT((skew(w) * x - w.cross(x)).norm(), 1e-15);
  // Layout of Eqs. 29-31: row 1 is (0, -w3, w2).
  EXPECT_EQ(skew(w)(0, 1), -2.0);
  EXPECT_EQ(skew(w)(0, 2), -1.2);
}

TEST(Rotation, ExpMatchesAxisAngleFromTinyToPi) {
  const Eigen::Vector3d axis = Eigen::Vector3d(1, -2, 0.5).normalized();
  for (double t : {0.0, 1e-12, 1e-8, 5e-5, 1e-4, 2e-4, 1e-3, 0.1, 1.0, 2.5, kPi - 1e-6, kPi}) {
    const Eigen::Matrix3d R = exp_so3(t * axis);
    EXPECT_LT((R - rodrigues_reference(t * axis)).norm(), 2e-15) << t;
    EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 4e-15) << t;
    EXPECT_NEAR(R.determinant(), 1.0, 1e-15);
  }
}

TEST(Rotation, ExpFirstOrderIsThePaperMatrix) {
  // Eq. 29: exp ≈ I + skew(w) with error O(|w|²).
  const Eigen::Vector3d w(1e-4, -2e-4, 3e-4);
  EXPECT_LT((exp_so3(w) - Eigen::Matrix3d::Identity() - skew(w)).cwiseAbs().maxCoeff(), 1e-7);
}

TEST(Rotation, LogInvertsExpEverywhereIncludingNearPi) {
  const Eigen::Vector3d axis = Eigen::Vector3d(-0.3, 0.8, 0.52).normalized();
  for (double t : {0.0, 1e-10, 1e-5, 1e-3, 0.5, 2.0, 3.0, kPi - 1e-4, kPi - 1e-7}) {
    const Eigen::Vector3d w = t * axis;
    EXPECT_LT((log_so3(exp_so3(w)) - w).norm(), 1e-9) << t;
  }
}

TEST(Rotation, LeftJacobianAgainstNumericalDifferentiation) {
  for (const Eigen::Vector3d& w :
       {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1e-6, 2e-6, -1e-6),
        Eigen::Vector3d(0.3, -0.2, 0.9), Eigen::Vector3d(1.5, 1.0, -1.2)}) {
    const Eigen::Matrix3d Jl = left_jacobian_so3(w);
    const Eigen::Matrix3d R = exp_so3(w);
    for (int k = 0; k < 3; ++k) {
      const double h = 1e-6;
      Eigen::Vector3d dw = Eigen::Vector3d::Zero();
      dw(k) = h;
      // exp(w + dw)·exp(w)ᵀ = exp(J_l dw): its log over h is column k of J_l.
      const Eigen::Vector3d col =
          (log_so3(exp_so3(w + dw) * R.transpose()) - log_so3(exp_so3(w - dw) * R.transpose())) /
          (2 * h);
      EXPECT_LT((col - Jl.col(k)).norm(), 1e-8) << w.transpose() << " k=" << k;
    }
  }
}

TEST(Rotation, NearestRotationOfEq34) {
  Eigen::Matrix3d A;
  A << 0.6307, -0.7759, -0.0135, -0.3365, -0.2577, -0.9057, 0.6993, 0.5758, -0.4237;
  const Eigen::Matrix3d R = nearest_rotation(A);
  EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-14);
  EXPECT_NEAR(R.determinant(), 1.0, 1e-14);
  EXPECT_LT((R - A).cwiseAbs().maxCoeff(), 2e-4);  // erratum 7: orthonormal to about 1e-4
}

TEST(Rotation, WrapPi) {
  EXPECT_DOUBLE_EQ(wrap_pi(kPi), kPi);
  EXPECT_DOUBLE_EQ(wrap_pi(-kPi), kPi);
  EXPECT_NEAR(wrap_pi(3 * kPi / 2), -kPi / 2, 1e-15);
  EXPECT_NEAR(wrap_pi(-7.0), -7.0 + 2 * kPi, 1e-15);
}

}  // namespace
}  // namespace plumb
