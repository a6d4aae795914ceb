#include "indi/sim_source.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "core/units.h"
#include "mount/optical_axis.h"

namespace plumb::indi {
namespace {

using plumb::units::kArcsec;
using plumb::units::kDeg;
using plumb::units::kPi;
constexpr double kT0 = 1797109200.0;

// A perfectly aligned mount: mechanical angles are sky angles.
SimulatedSource::Options ideal_options() {
  SimulatedSource::Options o;
  mount::MountModel m;
  m.latitude_rad = 47.9 * kDeg;
  m.has_hour_sensor = true;
  o.model = m;
  return o;
}

TEST(SimulatedSource, SlewTakesTheLongerAxisOverTheRate) {
  SimulatedSource::Options o = ideal_options();
  o.slew_rate_rad_s = 2 * kDeg;
  SimulatedSource sim(o);
  sim.truth(kT0);
  ASSERT_TRUE(sim.set_target({30 * kDeg, 10 * kDeg}, false, kT0).ok());
  const MechanicalAngles mid = sim.truth(kT0 + 5);
  EXPECT_NEAR(mid.ha_rad, 10 * kDeg, 1e-9);
  EXPECT_NEAR(mid.dec_rad, 10 * kDeg, 1e-9);  // the shorter axis has arrived
  EXPECT_TRUE(sim.moving(kT0 + 14.9));
  EXPECT_FALSE(sim.moving(kT0 + 15.0 + 1e-6));
  const MechanicalAngles end = sim.truth(kT0 + 20);
  EXPECT_NEAR(end.ha_rad, 30 * kDeg, 1e-12);
  EXPECT_NEAR(end.dec_rad, 10 * kDeg, 1e-12);
}

TEST(SimulatedSource, HourAxisTakesTheShortWayRound) {
  SimulatedSource::Options o = ideal_options();
  o.start = {170 * kDeg, 0};
  o.slew_rate_rad_s = 1 * kDeg;
  SimulatedSource sim(o);
  sim.truth(kT0);
  ASSERT_TRUE(sim.set_target({-170 * kDeg, 0}, false, kT0).ok());
  EXPECT_NEAR(wrap_pi(sim.truth(kT0 + 10).ha_rad - kPi), 0, 1e-9);
  EXPECT_FALSE(sim.moving(kT0 + 20 + 1e-6));
}

TEST(SimulatedSource, TheMisalignedMountPointsWhereItWasSent) {
  SimulatedSource::Options o;  // the paper's telescope, misaligned
  o.slew_rate_rad_s = 1000;
  SimulatedSource sim(o);
  sim.truth(kT0);
  double t = kT0;
  for (bool flip : {false, true}) {
    ASSERT_TRUE(sim.set_target({-40 * kDeg, 25 * kDeg}, flip, t).ok());
    t += 1;
    const HaDec p = sim.true_pointing(t);
    EXPECT_NEAR(p.ha_rad, -40 * kDeg, 1e-9);
    EXPECT_NEAR(p.dec_rad, 25 * kDeg, 1e-9);
    // Pointing east: west of the pier normally, east of it when flipped.
    EXPECT_EQ(pier_side(sim.truth(t)), flip ? PierSide::kEast : PierSide::kWest);
    EXPECT_EQ(std::abs(sim.truth(t).dec_rad) > kPi / 2, flip);
  }
}

TEST(SimulatedSource, PlaceMovesAtOnceAndStaysThere) {
  SimulatedSource::Options o;  // the paper's telescope, misaligned
  SimulatedSource sim(o);
  sim.truth(kT0);
  for (bool flip : {false, true}) {
    const Result<MechanicalAngles> m = sim.place({2.5 * 15 * kDeg, -20 * kDeg}, flip, kT0 + 1);
    ASSERT_TRUE(m.ok());
    EXPECT_FALSE(sim.moving(kT0 + 1));
    const HaDec p = sim.true_pointing(kT0 + 30);  // no drift: the mount does not track
    EXPECT_NEAR(p.ha_rad, 2.5 * 15 * kDeg, 1e-9);
    EXPECT_NEAR(p.dec_rad, -20 * kDeg, 1e-9);
    EXPECT_EQ(std::abs(sim.truth(kT0 + 30).dec_rad) > kPi / 2, flip);
  }
}

TEST(SimulatedSource, SolutionsScatterAroundTheTruthByTheSensorNoise) {
  SimulatedSource::Options o;
  o.slew_rate_rad_s = 1000;
  o.seed = 11;
  SimulatedSource sim(o);
  sim.truth(kT0);
  ASSERT_TRUE(sim.set_target({1.0, 0.5}, false, kT0).ok());
  const HaDec truth = sim.true_pointing(kT0 + 1);
  live::Pipeline pipeline(sim.setup(), {.average_window_s = 0});
  double sum2 = 0, sigma2 = 0;
  const int n = 400;
  for (int i = 0; i < n; ++i) {
    const Result<SourceBins> r = sim.read(kT0 + 1 + i);
    ASSERT_TRUE(r.ok());
    ASSERT_TRUE(r->hour.has_value());
    EXPECT_EQ(r->tube.temp_lo_c, o.ambient_c);
    pipeline.add(*r->hour);
    const std::vector<live::Output> out = pipeline.add(r->tube);
    ASSERT_EQ(out.size(), 1u);
    ASSERT_EQ(out[0].solution.flag, mount::Flag::kOk);
    ASSERT_TRUE(out[0].hour_used);
    const HaDec p =
        mount::pointing_of(sim.setup().model, {out[0].solution.ha_rad, out[0].solution.dec_rad});
    const double e = separation_rad(p.ha_rad, p.dec_rad, truth.ha_rad, truth.dec_rad);
    sum2 += e * e;
    sigma2 += out[0].solution.sigma_rad * out[0].solution.sigma_rad;
    EXPECT_NEAR(out[0].tube.norm_error, 0, 1e-3);
  }
  // The scatter is what the solver's own 1σ says it is (within sampling error and the
  // non-Gaussian tail of a 2-D error), and it is not zero: the noise is really there.
  const double rms = std::sqrt(sum2 / n), predicted = std::sqrt(sigma2 / n);
  EXPECT_GT(rms, 0.75 * predicted) << rms / kArcsec << "″ vs " << predicted / kArcsec << "″";
  EXPECT_LT(rms, 1.25 * predicted) << rms / kArcsec << "″ vs " << predicted / kArcsec << "″";
  EXPECT_GT(predicted, 0.5 * o.noise_g);
}

}  // namespace
}  // namespace plumb::indi
