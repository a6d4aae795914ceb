#include "indi/sim_source.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

namespace plumb::indi {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180;
constexpr double kT0 = 1797109200.0;

TEST(SimulatedSource, SlewTakesTheLongerAxisOverTheRate) {
  SimulatedSource::Options o;
  o.slew_rate_rad_s = 2 * kDeg;
  SimulatedSource sim(o);
  sim.truth(kT0);
  sim.set_target({30 * kDeg, 10 * kDeg}, false, kT0);
  const MechanicalAngles mid = sim.truth(kT0 + 5);
  EXPECT_NEAR(mid.ha_rad, 10 * kDeg, 1e-9);
  EXPECT_NEAR(mid.dec_rad, 10 * kDeg, 1e-9);  // the shorter axis has arrived
  EXPECT_TRUE(sim.moving(kT0 + 14.9));
  EXPECT_FALSE(sim.moving(kT0 + 15.0 + 1e-6));
  const MechanicalAngles end = sim.truth(kT0 + 20);
  EXPECT_DOUBLE_EQ(end.ha_rad, 30 * kDeg);
  EXPECT_DOUBLE_EQ(end.dec_rad, 10 * kDeg);
}

TEST(SimulatedSource, FlippedTargetPointsTheSameWay) {
  SimulatedSource::Options o;
  o.slew_rate_rad_s = 1000;  // instant
  SimulatedSource sim(o);
  sim.truth(kT0);
  const MechanicalAngles t = sim.set_target({-40 * kDeg, 25 * kDeg}, true, kT0);
  EXPECT_GT(std::abs(t.dec_rad), kPi / 2);
  const SkyAxes sky = to_sky_axes(sim.truth(kT0 + 1));
  EXPECT_NEAR(sky.ha_rad, -40 * kDeg, 1e-12);
  EXPECT_NEAR(sky.dec_rad, 25 * kDeg, 1e-12);
  EXPECT_EQ(sky.pier, PierSide::kEast);  // flipped while pointing east
}

TEST(SimulatedSource, HourAxisTakesTheShortWayRound) {
  SimulatedSource::Options o;
  o.start = {170 * kDeg, 0};
  o.slew_rate_rad_s = 1 * kDeg;
  SimulatedSource sim(o);
  sim.truth(kT0);
  sim.set_target({-170 * kDeg, 0}, false, kT0);
  EXPECT_NEAR(wrap_pi(sim.truth(kT0 + 10).ha_rad - kPi), 0, 1e-9);
  EXPECT_FALSE(sim.moving(kT0 + 20 + 1e-6));
}

TEST(SimulatedSource, ReadsGiveAnAltitudeConsistentWithThePointing) {
  SimulatedSource::Options o;
  o.start = {0, 0};
  SimulatedSource sim(o);
  const Result<LiveSample> r = sim.read(kT0);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->flag, SolutionFlag::kOk);
  // Meridian, equator: altitude 90° − φ.
  EXPECT_NEAR(r->alt_rad, kPi / 2 - o.latitude_rad, 2e-3);
}

}  // namespace
}  // namespace plumb::indi
