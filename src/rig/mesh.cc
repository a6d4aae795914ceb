#include "rig/mesh.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <tuple>

#include "core/status.h"

namespace plumb::rig {

std::vector<Eigen::RowVector3d> fibonacci_sphere(int n) {
  PLUMB_CHECK(n >= 1);
  const double golden_angle = std::numbers::pi * (3.0 - std::sqrt(5.0));
  std::vector<Eigen::RowVector3d> points;
  points.reserve(n);
  for (int k = 0; k < n; ++k) {
    const double z = -1.0 + (2.0 * k + 1.0) / n;
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    const double phi = golden_angle * k;
    points.emplace_back(r * std::cos(phi), r * std::sin(phi), z);
  }
  return points;
}

std::vector<Eigen::RowVector3d> geodesic_mesh(int frequency) {
  PLUMB_CHECK(frequency >= 1);
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Eigen::Vector3d> v = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                                    {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                                    {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  for (auto& p : v) p.normalize();
  const int faces[20][3] = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                            {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                            {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                            {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  // Points shared by neighbouring faces are merged on a fine grid (they agree to ~1e-15).
  std::map<std::tuple<long, long, long>, Eigen::RowVector3d> unique;
  const int nu = frequency;
  for (const auto& f : faces) {
    for (int i = 0; i <= nu; ++i) {
      for (int j = 0; j <= nu - i; ++j) {
        const int k = nu - i - j;
        const Eigen::Vector3d p = ((i * v[f[0]] + j * v[f[1]] + k * v[f[2]]) / nu).normalized();
        const auto key = std::make_tuple(std::lround(p.x() * 1e7), std::lround(p.y() * 1e7),
                                         std::lround(p.z() * 1e7));
        unique.emplace(key, p.transpose());
      }
    }
  }
  std::vector<Eigen::RowVector3d> points;
  points.reserve(unique.size());
  for (const auto& [key, p] : unique) points.push_back(p);
  PLUMB_CHECK(points.size() == static_cast<size_t>(10 * nu * nu + 2));
  return points;
}

}  // namespace plumb::rig
