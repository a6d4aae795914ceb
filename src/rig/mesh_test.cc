#include "rig/mesh.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace plumb::rig {
namespace {

// Nearest-neighbour distances by brute force (small meshes only).
std::vector<double> nearest_distances(const std::vector<Eigen::RowVector3d>& p) {
  std::vector<double> d(p.size(), 1e9);
  for (size_t i = 0; i < p.size(); ++i)
    for (size_t j = 0; j < p.size(); ++j)
      if (i != j) d[i] = std::min(d[i], (p[i] - p[j]).norm());
  return d;
}

struct Spread {
  double mean, cv, min_over_mean, max_over_mean;
};

Spread spread(const std::vector<double>& d) {
  double sum = 0, sum2 = 0;
  for (double x : d) {
    sum += x;
    sum2 += x * x;
  }
  const double mean = sum / d.size();
  return {mean, std::sqrt(sum2 / d.size() - mean * mean) / mean,
          *std::min_element(d.begin(), d.end()) / mean,
          *std::max_element(d.begin(), d.end()) / mean};
}

TEST(Mesh, FibonacciIsUnitAndNearHomogeneous) {
  const auto p = fibonacci_sphere(2000);
  ASSERT_EQ(p.size(), 2000u);
  Eigen::RowVector3d centroid = Eigen::RowVector3d::Zero();
  for (const auto& x : p) {
    EXPECT_NEAR(x.norm(), 1.0, 1e-12);
    centroid += x;
  }
  EXPECT_LT(centroid.norm() / p.size(), 1e-3);
  const Spread s = spread(nearest_distances(p));
  // Every point's nearest neighbour is at ≈ 0.89 of the spacing of an ideal hexagonal packing,
  // √(8π / (√3·n)), with a spread of ~1 %.
  const double hex = std::sqrt(8.0 * std::numbers::pi / (std::sqrt(3.0) * 2000));
  EXPECT_NEAR(s.mean / hex, 0.89, 0.03);
  EXPECT_LT(s.cv, 0.03);
  EXPECT_GT(s.min_over_mean, 0.85);
  EXPECT_LT(s.max_over_mean, 1.1);
}

TEST(Mesh, GeodesicHasTenNuSquaredPlusTwoNearHomogeneousVertices) {
  EXPECT_EQ(geodesic_mesh(1).size(), 12u);
  EXPECT_EQ(geodesic_mesh(2).size(), 42u);
  EXPECT_EQ(geodesic_mesh(32).size(), 10242u);
  const auto p = geodesic_mesh(12);
  ASSERT_EQ(p.size(), 1442u);
  for (const auto& x : p) EXPECT_NEAR(x.norm(), 1.0, 1e-12);
  const Spread s = spread(nearest_distances(p));
  EXPECT_LT(s.cv, 0.1);
  EXPECT_GT(s.min_over_mean, 0.75);
  EXPECT_LT(s.max_over_mean, 1.25);
}

}  // namespace
}  // namespace plumb::rig
