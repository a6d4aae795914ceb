#include "indi/driver_core.h"

#include <gtest/gtest.h>

#include <cmath>
#include <deque>
#include <numbers>
#include <vector>

#include "core/units.h"
#include "indi/sim_source.h"

namespace plumb::indi {
namespace {

using plumb::units::kDeg;
using plumb::units::kPi;
constexpr double kT0 = 1797109200.0;  // 2026-12-12T21:00:00Z

// An ideal mount without an hour-axis sensor whose tube sensor reads gravity along its x axis
// at the altitude: (sin h, 0, cos h) is a tube on the meridian at altitude h (its x axis is the
// optical axis, Eq. 50). Noise-free, with a model noise of next to nothing: σ ≈ 0.
live::Setup ideal_setup() {
  live::Setup s;
  s.model.latitude_rad = 47.9 * kDeg;
  s.model.noise_g = 1e-15;
  s.tube_node = 1;
  return s;
}

live::Bin at_altitude(double alt_deg) {
  live::Bin b;
  b.node = 1;
  b.raw_g = Eigen::RowVector3d(std::sin(alt_deg * kDeg), 0, std::cos(alt_deg * kDeg));
  return b;
}

// Answers with the queued results in order, then repeats the last one.
class ScriptedSource : public PositionSource {
 public:
  std::deque<Result<live::Bin>> script;
  std::vector<double> asked_at;

  Result<SourceBins> read(double now_unix_s) override {
    asked_at.push_back(now_unix_s);
    PLUMB_CHECK(!script.empty());
    Result<live::Bin> r = script.front();
    if (script.size() > 1) script.pop_front();
    if (!r.ok()) return r.status();
    SourceBins b;
    b.tube = r.value();
    b.tube.t_s = b.tube.received_s = now_unix_s;
    return b;
  }
  std::string describe() const override { return "scripted"; }
  const live::Setup& setup() const override { return setup_; }

 private:
  live::Setup setup_ = ideal_setup();
};

struct Fixture {
  ScriptedSource* source;
  DriverCore core;
  Fixture() : source(new ScriptedSource), core(std::unique_ptr<PositionSource>(source)) {}
};

TEST(DriverCore, HorizonAlarmHasHysteresis) {
  Fixture f;
  DriverConfig c;
  c.horizon_limit_rad = 10 * kDeg;
  c.horizon_hysteresis_rad = 1 * kDeg;
  ASSERT_TRUE(f.core.set_config(c).ok());
  // Down through the limit, jitter just above it, then clearly back up.
  const double alts[] = {20, 10.5, 9.9, 10.4, 10.9, 9.95, 11.2, 10.2};
  const HorizonState expected[] = {HorizonState::kAbove, HorizonState::kAbove, HorizonState::kBelow,
                                   HorizonState::kBelow, HorizonState::kBelow, HorizonState::kBelow,
                                   HorizonState::kAbove, HorizonState::kAbove};
  const bool changed[] = {true, false, true, false, false, false, true, false};
  for (size_t i = 0; i < std::size(alts); ++i) {
    f.source->script = {at_altitude(alts[i])};
    const Snapshot s = f.core.update(kT0 + double(i));
    ASSERT_TRUE(s.ok) << s.error;
    EXPECT_EQ(s.horizon, expected[i]) << "step " << i << " alt " << alts[i];
    EXPECT_EQ(s.horizon_changed, changed[i]) << "step " << i;
    EXPECT_NEAR(s.horizon_margin_rad, (alts[i] - 10) * kDeg, 1e-9);
    EXPECT_NEAR(s.sample.alt_rad, alts[i] * kDeg, 1e-12);
  }
}

TEST(DriverCore, StartingBetweenLimitAndHysteresisIsAbove) {
  Fixture f;
  DriverConfig c;
  c.horizon_limit_rad = 10 * kDeg;
  c.horizon_hysteresis_rad = 2 * kDeg;
  ASSERT_TRUE(f.core.set_config(c).ok());
  f.source->script = {at_altitude(11)};
  EXPECT_EQ(f.core.update(kT0).horizon, HorizonState::kAbove);
}

TEST(DriverCore, SourceErrorIsReportedAndClearsTheHorizonState) {
  Fixture f;
  f.source->script = {at_altitude(30), Status(StatusCode::kUnavailable, "node 2 did not answer")};
  EXPECT_EQ(f.core.update(kT0).horizon, HorizonState::kAbove);
  const Snapshot s = f.core.update(kT0 + 1);
  EXPECT_FALSE(s.ok);
  EXPECT_EQ(s.error, "node 2 did not answer");
  EXPECT_EQ(s.horizon, HorizonState::kUnknown);
  EXPECT_TRUE(s.horizon_changed);
}

// A tube bin with no usable mean (all zero) before any other: no solution yet.
TEST(DriverCore, NoDataIsNotASolution) {
  Fixture f;
  live::Bin empty;
  empty.node = 1;
  f.source->script = {empty};
  const Snapshot s = f.core.update(kT0);
  EXPECT_FALSE(s.ok);
  EXPECT_NE(s.error.find("no solution"), std::string::npos);
  EXPECT_EQ(s.sample.flag, SolutionFlag::kNoData);
}

TEST(DriverCore, ClockOffsetShiftsTheSkyNotTheSource) {
  Fixture f;
  DriverConfig c;
  c.site = {47.9 * kDeg, 19 * kDeg, 0};
  ASSERT_TRUE(f.core.set_config(c).ok());
  f.source->script = {at_altitude(40)};
  const Snapshot a = f.core.update(kT0);
  c.clock_offset_s = 3600;
  ASSERT_TRUE(f.core.set_config(c).ok());
  const Snapshot b = f.core.update(kT0);
  EXPECT_EQ(f.source->asked_at[1], kT0);  // the source runs on the system clock
  EXPECT_EQ(b.utc_unix_s, kT0 + 3600);
  // One hour later the same hour angle is 1 sidereal hour (15.041°) further east in RA.
  const double dra = wrap_pi(b.sky.ra_rad - a.sky.ra_rad) / kDeg;
  EXPECT_NEAR(dra, 15.0411, 1e-3);
}

TEST(DriverCore, RejectsBadConfigAndKeepsTheOldOne) {
  Fixture f;
  DriverConfig c;
  c.horizon_limit_rad = 5 * kDeg;
  ASSERT_TRUE(f.core.set_config(c).ok());
  DriverConfig bad = c;
  bad.site.latitude_rad = 95 * kDeg;
  Status st = f.core.set_config(bad);
  EXPECT_EQ(st.code(), StatusCode::kInvalidInput);
  EXPECT_NE(st.message().find("latitude"), std::string::npos);
  bad = c;
  bad.horizon_hysteresis_rad = -0.1;
  EXPECT_FALSE(f.core.set_config(bad).ok());
  bad = c;
  bad.atmosphere.pressure_hpa = NAN;
  EXPECT_FALSE(f.core.set_config(bad).ok());
  EXPECT_EQ(f.core.config().horizon_limit_rad, 5 * kDeg);
}

TEST(DriverCore, MountDifferenceAgainstAKnownOffset) {
  Fixture f;
  DriverConfig c;
  c.site = {47.9 * kDeg, 19 * kDeg, 0};
  ASSERT_TRUE(f.core.set_config(c).ok());
  f.source->script = {at_altitude(40)};
  Snapshot s = f.core.update(kT0);
  EXPECT_FALSE(s.mount.has_value());
  // The mount believes it is 100″ north and 60″/cos δ east in RA of where the sensors see.
  const double arcsec = kDeg / 3600;
  const double dec = s.sky.dec_rad;
  f.core.set_mount_position(s.sky.ra_rad + 60 * arcsec / std::cos(dec), dec + 100 * arcsec);
  s = f.core.update(kT0);
  ASSERT_TRUE(s.mount.has_value());
  EXPECT_NEAR(s.mount->dra_arcsec, -60, 0.01);
  EXPECT_NEAR(s.mount->ddec_arcsec, -100, 1e-6);
  EXPECT_NEAR(s.mount->separation_arcsec, std::hypot(60, 100), 0.05);
  f.core.clear_mount_position();
  EXPECT_FALSE(f.core.update(kT0).mount.has_value());
}

// The simulated telescope (white noise 2e-4 g per bin) at rest, then slewing: at rest no update
// reads as motion, during a slew every one does (the simulator's truth says which is which).
TEST(DriverCore, MotionIsDecidedAgainstTheSolutionsOwnSigma) {
  SimulatedSource::Options o;
  o.seed = 5;
  o.slew_rate_rad_s = 1000;
  auto sim_owned = std::make_unique<SimulatedSource>(o);
  SimulatedSource* sim = sim_owned.get();
  DriverCore core(std::move(sim_owned));
  DriverConfig c;
  c.site = {47.9 * kDeg, 19 * kDeg, 0};
  c.average_window_s = 0;
  ASSERT_TRUE(core.set_config(c).ok());
  sim->truth(kT0);
  ASSERT_TRUE(sim->set_target({0.7, 0.4}, false, kT0).ok());
  double t = kT0 + 1;
  int moving = 0, slow = 0;
  const int polls = 300;
  HaDec last{};
  for (int i = 0; i < polls; ++i, t += 0.2) {
    const Snapshot s = core.update(t);
    ASSERT_TRUE(s.ok) << s.error;
    ASSERT_EQ(s.sample.flag, SolutionFlag::kOk);
    if (i == 0) continue;
    moving += s.moving;
    // What the former fixed threshold, 0.05°/s between two polls' bins, would have said.
    if (i > 1) {
      const double sep = separation_rad(last.ha_rad, last.dec_rad, s.sample.pointing.ha_rad,
                                        s.sample.pointing.dec_rad);
      slow += sep / 0.2 > 0.05 * kDeg;
    }
    last = s.sample.pointing;
  }
  EXPECT_EQ(moving, 0) << "of " << polls - 1 << " updates at rest";
  EXPECT_GT(slow, 0) << "the fixed threshold, for comparison, flags some at rest";

  // A slew at 0.5°/s: 0.5° over the 1 s baseline, far above 4 × √2 × ≈ 60″ = 0.09°.
  sim->set_slew_rate(0.5 * kDeg);
  ASSERT_TRUE(sim->set_target({0.7, 0.4 - 20 * kDeg}, false, t).ok());
  int slewing = 0, during = 0;
  for (; sim->moving(t + 0.2); t += 0.2) {
    slewing += core.update(t + 0.2).moving;
    ++during;
  }
  EXPECT_GT(during, 150);
  EXPECT_GE(slewing, during - 1);  // the first poll sees 0.1° of it
  // At rest again: still once the baseline (1 s) has passed the stop.
  for (double dt = 0.4; dt < 1.5; dt += 0.2) core.update(t + dt);
  EXPECT_FALSE(core.update(t + 1.6).moving);
}

TEST(DriverCore, ATubeOnlySolutionIsAnAlertWithItsReason) {
  SimulatedSource::Options o;
  o.hour_node = 0;  // the model has an hour-axis sensor, its node is not read
  o.slew_rate_rad_s = 1000;
  auto sim_owned = std::make_unique<SimulatedSource>(o);
  SimulatedSource* sim = sim_owned.get();
  DriverCore core(std::move(sim_owned));
  DriverConfig c;
  c.site = {47.9 * kDeg, 19 * kDeg, 0};
  ASSERT_TRUE(core.set_config(c).ok());
  sim->truth(kT0);
  ASSERT_TRUE(sim->set_target({2 * 15 * kDeg, 40 * kDeg}, false, kT0).ok());
  const Snapshot s = core.update(kT0 + 1);
  ASSERT_TRUE(s.ok);
  EXPECT_EQ(s.sample.flag, SolutionFlag::kAmbiguous);
  EXPECT_NE(s.sky_alert.find("ambiguous"), std::string::npos) << s.sky_alert;
  EXPECT_NE(s.sky_alert.find("HOUR_NODE"), std::string::npos) << s.sky_alert;
  EXPECT_NE(s.bin_alert.find("ambiguous"), std::string::npos);
  // The altitude needs the tube alone: the horizon state is still known.
  EXPECT_EQ(s.horizon, HorizonState::kAbove);
}

TEST(DriverCore, AnInconsistentReadingMakesTheHorizonUnknown) {
  Fixture f;
  f.source->script = {at_altitude(30)};
  ASSERT_EQ(f.core.update(kT0).horizon, HorizonState::kAbove);
  live::Bin broken = at_altitude(30);
  broken.raw_g *= 1.3;  // |a| = 1.3 g at rest: no attitude reads that
  f.source->script = {broken};
  const Snapshot s = f.core.update(kT0 + 1);
  ASSERT_TRUE(s.ok);
  EXPECT_EQ(s.sample.flag, SolutionFlag::kInconsistent);
  EXPECT_EQ(s.horizon, HorizonState::kUnknown);
  EXPECT_TRUE(s.horizon_changed);
  EXPECT_NE(s.sky_alert.find("inconsistent"), std::string::npos);
}

TEST(DriverCore, NoSolutionIsAnAlertOnBothCoordinates) {
  Fixture f;
  f.source->script = {Status(StatusCode::kUnavailable, "node 1 did not answer")};
  const Snapshot s = f.core.update(kT0);
  EXPECT_EQ(s.sky_alert, "no solution: node 1 did not answer");
  EXPECT_EQ(s.bin_alert, s.sky_alert);
}

TEST(DriverCore, ASiteLatitudeThatDisagreesWithTheModelIsAnAlert) {
  Fixture f;  // the model is at 47.9°
  f.source->script = {at_altitude(40)};
  DriverConfig c;
  c.site = {47.95 * kDeg, 19 * kDeg, 0};
  ASSERT_TRUE(f.core.set_config(c).ok());
  Snapshot s = f.core.update(kT0);
  EXPECT_EQ(s.sky_alert.find("site"), std::string::npos) << s.sky_alert;
  EXPECT_EQ(s.bin_alert.find("site"), std::string::npos);
  c.site.latitude_rad = 30 * kDeg;
  ASSERT_TRUE(f.core.set_config(c).ok());
  s = f.core.update(kT0 + 1);
  EXPECT_NE(s.sky_alert.find("site latitude"), std::string::npos) << s.sky_alert;
  EXPECT_NE(s.sky_alert.find("47.9000"), std::string::npos) << s.sky_alert;
  EXPECT_EQ(s.bin_alert, s.sky_alert);
}

TEST(DriverCore, FlagNamesMatchThePointingSolveColumn) {
  EXPECT_STREQ(solution_flag_name(SolutionFlag::kOk), "ok");
  EXPECT_STREQ(solution_flag_name(SolutionFlag::kAmbiguous), "ambiguous");
  EXPECT_STREQ(solution_flag_name(SolutionFlag::kOffStripe), "off-stripe");
  EXPECT_STREQ(solution_flag_name(SolutionFlag::kInconsistent), "inconsistent");
  EXPECT_STREQ(solution_flag_name(SolutionFlag::kNearPole), "near-pole");
}

}  // namespace
}  // namespace plumb::indi
