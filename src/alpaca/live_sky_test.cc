// What the devices may show from a DriverCore snapshot (alpaca::sky_state): a position only
// when it is fresh and ok; safe only above the limit with a fresh, usable solution.
#include "alpaca/live_sky.h"

#include <gtest/gtest.h>

#include "core/units.h"

namespace plumb::alpaca {
namespace {

using units::kDeg;
using units::kHourAngle;

indi::Snapshot above(double read_at_s) {
  indi::Snapshot s;
  s.ok = true;
  s.sample.flag = indi::SolutionFlag::kOk;
  s.sample.time_unix_s = read_at_s;
  s.sample.alt_rad = 30 * kDeg;
  s.horizon = indi::HorizonState::kAbove;
  s.horizon_trip_rad = 10.1 * kDeg;
  s.sky.ra_rad = 6 * kHourAngle;  // the average's
  s.sky.dec_rad = 20 * kDeg;
  s.bin_sky.ra_rad = 6.01 * kHourAngle;
  s.bin_sky.alt_rad = 30 * kDeg;
  s.bin_sky.az_rad = 250 * kDeg;
  s.bin_sky.pier = indi::PierSide::kWest;
  return s;
}

indi::DriverConfig config() {
  indi::DriverConfig c;
  c.site = {47.9 * kDeg, 19 * kDeg, 100};
  return c;
}

TEST(SkyState, AFreshOkSolutionAboveTheLimitIsShownAndSafe) {
  const double now = 1.8e9;
  SkyState s = sky_state(above(now - 0.3), config(), now, 2.0);
  EXPECT_TRUE(s.position_ok);
  EXPECT_EQ(s.error_number, 0);
  EXPECT_TRUE(s.safe) << s.safety;
  EXPECT_NEAR(s.ra_hours, 6, 1e-12);  // RA/Dec: the published (averaged) position
  EXPECT_NEAR(s.dec_deg, 20, 1e-12);
  EXPECT_NEAR(s.alt_deg, 30, 1e-12);  // Alt/Az/pier: the newest bin's
  EXPECT_NEAR(s.az_deg, 250, 1e-12);
  EXPECT_EQ(s.side_of_pier, 1);
  EXPECT_NEAR(s.site.longitude_deg, 19, 1e-12);
  EXPECT_FALSE(s.does_refraction);
  EXPECT_GE(s.sidereal_hours, 0);
  EXPECT_LT(s.sidereal_hours, 24);
}

TEST(SkyState, UnknownIsUnsafe) {
  const double now = 1.8e9;
  // Nothing read yet; a source error.
  SkyState none = sky_state(std::nullopt, config(), now, 2.0);
  EXPECT_FALSE(none.position_ok);
  EXPECT_FALSE(none.safe);
  EXPECT_EQ(none.error_number, kNoPosition);
  indi::Snapshot down;
  down.error = "bridge: connection refused";
  SkyState failed = sky_state(down, config(), now, 2.0);
  EXPECT_EQ(failed.error_number, kNoPosition);
  EXPECT_NE(failed.error.find("connection refused"), std::string::npos);
  EXPECT_FALSE(failed.safe);
  // Stale: the newest tube bin is older than stale_s.
  SkyState stale = sky_state(above(now - 2.5), config(), now, 2.0);
  EXPECT_EQ(stale.error_number, kStalePosition);
  EXPECT_FALSE(stale.position_ok);
  EXPECT_FALSE(stale.safe);
  EXPECT_NE(stale.error.find("2.5 s ago"), std::string::npos) << stale.error;
  // Below the limit: the position is still shown, but unsafe.
  indi::Snapshot low = above(now);
  low.horizon = indi::HorizonState::kBelow;
  SkyState below = sky_state(low, config(), now, 2.0);
  EXPECT_TRUE(below.position_ok);
  EXPECT_FALSE(below.safe);
  EXPECT_NE(below.safety.find("below the horizon limit"), std::string::npos) << below.safety;
  // Flagged solutions: no position; unsafe, except near the pole, where the altitude is good.
  for (indi::SolutionFlag f : {indi::SolutionFlag::kAmbiguous, indi::SolutionFlag::kOffStripe,
                               indi::SolutionFlag::kInconsistent, indi::SolutionFlag::kNoData}) {
    indi::Snapshot flagged = above(now);
    flagged.sample.flag = f;
    SkyState st = sky_state(flagged, config(), now, 2.0);
    EXPECT_EQ(st.error_number, kFlaggedSolution) << indi::solution_flag_name(f);
    EXPECT_NE(st.error.find(indi::solution_flag_name(f)), std::string::npos);
    EXPECT_FALSE(st.safe) << indi::solution_flag_name(f);
  }
  indi::Snapshot pole = above(now);
  pole.sample.flag = indi::SolutionFlag::kNearPole;
  SkyState at_pole = sky_state(pole, config(), now, 2.0);
  EXPECT_EQ(at_pole.error_number, kFlaggedSolution);
  EXPECT_TRUE(at_pole.safe) << at_pole.safety;
}

}  // namespace
}  // namespace plumb::alpaca
