#include "sim/profile_check.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "core/status.h"
#include "sim/rigs.h"

namespace plumb::sim {
namespace {

// Parameter order: Δx, Δy, Δz, Axx, Ayy, Azz, Ayz, Axz, Axy.
AffineCorrection from_params(const Eigen::Matrix<double, 9, 1>& p) {
  AffineCorrection c;
  c.delta = p.head<3>().transpose();
  c.a.diagonal() = p.segment<3>(3);
  c.a(1, 2) = c.a(2, 1) = p[6];
  c.a(0, 2) = c.a(2, 0) = p[7];
  c.a(0, 1) = c.a(1, 0) = p[8];
  return c;
}

}  // namespace

AffineCorrection fit_affine(const std::vector<Eigen::RowVector3d>& readings) {
  PLUMB_CHECK(readings.size() >= 9);
  Eigen::Matrix<double, 9, 1> p = Eigen::Matrix<double, 9, 1>::Zero();
  for (int iter = 0; iter < 50; ++iter) {
    const AffineCorrection c = from_params(p);
    Eigen::Matrix<double, 9, 9> jtj = Eigen::Matrix<double, 9, 9>::Zero();
    Eigen::Matrix<double, 9, 1> jtr = Eigen::Matrix<double, 9, 1>::Zero();
    for (const auto& r : readings) {
      const Eigen::RowVector3d rp = c.apply(r);
      const double norm = rp.norm();
      const Eigen::RowVector3d u = rp / norm;  // d|r'|/dr'
      Eigen::Matrix<double, 1, 9> j;
      j << u[0], u[1], u[2], u[0] * r[0], u[1] * r[1], u[2] * r[2], u[1] * r[2] + u[2] * r[1],
          u[0] * r[2] + u[2] * r[0], u[0] * r[1] + u[1] * r[0];
      jtj += j.transpose() * j;
      jtr += j.transpose() * (norm - 1.0);
    }
    const Eigen::Matrix<double, 9, 1> step = jtj.ldlt().solve(-jtr);
    p += step;
    if (step.norm() < 1e-13) break;
  }
  return from_params(p);
}

double rms_norm_error(const std::vector<Eigen::RowVector3d>& readings) {
  PLUMB_CHECK(!readings.empty());
  double sum = 0.0;
  for (const auto& r : readings) sum += (r.norm() - 1.0) * (r.norm() - 1.0);
  return std::sqrt(sum / readings.size());
}

double table_error_variance(const Nonlinearity& nl, int m) {
  const int grid = 20001;
  const double step = 2.0 / m;
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(m + 1, m + 1);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(m + 1);
  auto cell = [&](double x, int& l, double& u) {
    const double t = (x + 1.0) / step;
    l = std::min(static_cast<int>(t), m - 1);
    u = t - l;
  };
  for (int k = 0; k < grid; ++k) {
    const double x = -1.0 + 2.0 * k / (grid - 1);
    int l;
    double u;
    cell(x, l, u);
    const double y = nl(x);
    a(l, l) += (1 - u) * (1 - u);
    a(l, l + 1) += (1 - u) * u;
    a(l + 1, l) += (1 - u) * u;
    a(l + 1, l + 1) += u * u;
    b(l) += (1 - u) * y;
    b(l + 1) += u * y;
  }
  const Eigen::VectorXd c = a.ldlt().solve(b);
  double sum = 0;
  for (int k = 0; k < grid; ++k) {
    const double x = -1.0 + 2.0 * k / (grid - 1);
    int l;
    double u;
    cell(x, l, u);
    const double e = nl(x) - (c(l) * (1 - u) + c(l + 1) * u);
    sum += x * x * e * e;
  }
  return sum / grid;
}

ProfileStats measure_profile(const SensorParams& unit, int n_points, double temp_c) {
  const SensorSimulator node(unit, 0);
  const auto dirs = fibonacci_sphere(n_points);
  std::vector<Eigen::RowVector3d> at_t, at_t1;
  for (const auto& d : dirs) {
    at_t.push_back(node.expected_g(d, temp_c));
    at_t1.push_back(node.expected_g(d, temp_c + 1.0));
  }
  ProfileStats s;
  s.raw_rms = rms_norm_error(at_t);
  const AffineCorrection fit = fit_affine(at_t);
  std::vector<Eigen::RowVector3d> fixed_t, fixed_t1;
  double thermal = 0.0;
  for (size_t k = 0; k < dirs.size(); ++k) {
    fixed_t.push_back(fit.apply(at_t[k]));
    const double d = fit.apply(at_t1[k]).norm() - fixed_t.back().norm();
    thermal += d * d;
  }
  s.affine_rms = rms_norm_error(fixed_t);
  s.thermal_rms_per_k = std::sqrt(thermal / dirs.size());
  return s;
}

}  // namespace plumb::sim
