// Campaign plans: the sphere tour visits every mesh point once with short gear moves, and the
// reference positions of the pointing campaign lie above the horizon on both sides of the pier.
#include "campaign/plans.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/units.h"
#include "mount/model.h"
#include "rig/mesh.h"

namespace plumb::campaign {
namespace {

using plumb::units::kDeg;

TEST(SphereTour, VisitsEveryPointOnceWithShortMoves) {
  const auto mesh = rig::fibonacci_sphere(2000);
  const std::vector<size_t> order = sphere_tour(mesh);
  ASSERT_EQ(order.size(), mesh.size());
  std::vector<size_t> sorted = order;
  std::sort(sorted.begin(), sorted.end());
  for (size_t k = 0; k < sorted.size(); ++k) ASSERT_EQ(sorted[k], k);
  const protocol::MotorConfig c = {3200, 300, 48000, 96000, 400, 0};
  const Plan given = sphere_plan(mesh, {21, 22}, {c, c});
  const Plan tour = sphere_plan(mesh, {21, 22}, {c, c}, true);
  EXPECT_NE(given.signature, tour.signature);
  // The largest gear move between neighbours in the tour: a few mesh spacings
  // (sqrt(4π/N) = 4.5° here) except near the rig's poles θ = ±90°, where ψ is degenerate;
  // against the mesh order, whose consecutive points are 137.5° apart in longitude.
  const double given_travel = plan_travel_steps(given), tour_travel = plan_travel_steps(tour);
  EXPECT_LT(tour_travel, given_travel / 10) << given_travel << " vs " << tour_travel;
  // The same points: the tour's step k is mesh point order[k].
  for (size_t k = 0; k < mesh.size(); k += 97) {
    EXPECT_EQ(tour.steps[k].targets, given.steps[order[k]].targets);
  }
}

TEST(ReferencePositions, AboveTheHorizonOnBothSides) {
  const double phi = 47.5 * kDeg;
  auto pos = reference_positions(23, phi, 20 * kDeg);
  ASSERT_EQ(pos.size(), 23u);
  mount::MountModel ideal;
  ideal.latitude_rad = phi;
  int flipped = 0;
  for (auto [tau, delta] : pos) {
    EXPECT_GT(mount::altitude(ideal, tau, delta), 20 * kDeg);
    if (std::abs(delta) > std::numbers::pi / 2) ++flipped;
  }
  EXPECT_EQ(flipped, 11);
}

}  // namespace
}  // namespace plumb::campaign
