// The abort action's rules (limit_guard.h), driven by scripted events.
#include "indi/limit_guard.h"

#include <gtest/gtest.h>

#include "core/units.h"

namespace plumb::indi {
namespace {

using units::kDeg;
using D = LimitGuard::Decision;

LimitGuard enabled_guard() {
  LimitGuard g(/*resend_s=*/1.0);
  g.set_enabled(true);
  g.set_clear_altitude(11 * kDeg);
  return g;
}

TEST(LimitGuard, ATripAbortsOnceWhateverTheMountIsDoing) {
  LimitGuard g = enabled_guard();
  EXPECT_EQ(g.on_horizon(false, 0).kind, D::kNone);
  const D d = g.on_horizon(true, 0.1);
  EXPECT_EQ(d.kind, D::kAbort);
  EXPECT_EQ(d.reason, D::kTrip);
  // Staying below does not abort again while the mount is not seen slewing.
  for (int i = 2; i < 30; ++i) EXPECT_EQ(g.on_horizon(true, 0.1 * i).kind, D::kNone);
  EXPECT_EQ(g.aborts(), 1);
}

TEST(LimitGuard, UnknownFromTheStartIsATrip) {
  LimitGuard g = enabled_guard();
  EXPECT_EQ(g.on_horizon(true, 0).reason, D::kTrip);
}

TEST(LimitGuard, DisabledDecidesNothingAndEnablingWhileBelowTrips) {
  LimitGuard g;
  g.set_clear_altitude(11 * kDeg);
  EXPECT_EQ(g.on_horizon(true, 0).kind, D::kNone);
  EXPECT_EQ(g.on_motion(true, 0.1).kind, D::kNone);
  g.set_enabled(true);
  EXPECT_EQ(g.on_horizon(true, 0.2).reason, D::kTrip);
}

TEST(LimitGuard, ANewSlewWhileBelowIsAbortedUnlessItLeadsBackAbove) {
  LimitGuard g = enabled_guard();
  g.on_horizon(false, 0);
  g.on_target(-20 * kDeg, 0.5);  // the slew that goes down
  g.on_motion(true, 0.6);
  EXPECT_EQ(g.on_horizon(true, 1.0).reason, D::kTrip);
  EXPECT_EQ(g.on_motion(false, 1.2).kind, D::kNone);  // the mount stopped

  // Another goto to a low target: aborted as it starts.
  g.on_target(5 * kDeg, 2.0);
  const D low = g.on_motion(true, 2.1);
  EXPECT_EQ(low.kind, D::kAbort);
  EXPECT_EQ(low.reason, D::kNewSlew);
  g.on_motion(false, 2.2);

  // A goto that leads back above the clear altitude is let through, and stays so.
  g.on_target(40 * kDeg, 3.0);
  EXPECT_EQ(g.on_motion(true, 3.1).kind, D::kAllow);
  for (int i = 0; i < 20; ++i) {
    EXPECT_EQ(g.on_motion(true, 3.2 + 0.25 * i).kind, D::kNone);
    EXPECT_EQ(g.on_horizon(true, 3.2 + 0.25 * i).kind, D::kNone);
  }
  // Just below the clear altitude is not "above".
  g.on_motion(false, 9.0);
  g.on_target(11 * kDeg - 1e-9, 9.5);
  EXPECT_EQ(g.on_motion(true, 9.6).kind, D::kAbort);
}

TEST(LimitGuard, ANewTargetDuringASlewIsJudgedAsANewSlew) {
  LimitGuard g = enabled_guard();
  g.on_horizon(true, 0);  // trip
  g.on_target(40 * kDeg, 0.5);
  EXPECT_EQ(g.on_motion(true, 0.6).kind, D::kAllow);
  // Redirected, while still Busy, to a target below: aborted.
  const D d = g.on_target(0, 1.0);
  EXPECT_EQ(d.kind, D::kAbort);
  EXPECT_EQ(d.reason, D::kNewSlew);
}

TEST(LimitGuard, ASlewWithNoKnownTargetIsAborted) {
  LimitGuard g = enabled_guard();
  g.on_horizon(true, 0);
  g.on_motion(false, 0.1);
  EXPECT_EQ(g.on_motion(true, 0.2).reason, D::kUnknownTarget);
}

TEST(LimitGuard, AMountThatIgnoresTheAbortIsAbortedAgainOncePerResendPeriod) {
  LimitGuard g = enabled_guard();
  g.on_target(-20 * kDeg, 0);
  g.on_motion(true, 0.1);
  ASSERT_EQ(g.on_horizon(true, 0.2).reason, D::kTrip);
  int aborts = 0;
  // Busy reported every 0.25 s for 3 s after the trip: one re-abort per second at most.
  for (int i = 1; i <= 12; ++i) {
    const D d = g.on_motion(true, 0.2 + 0.25 * i);
    if (d.kind == D::kAbort) {
      EXPECT_EQ(d.reason, D::kStillSlewing);
      ++aborts;
    }
  }
  EXPECT_GE(aborts, 2);
  EXPECT_LE(aborts, 3);
}

TEST(LimitGuard, ClearingAboveEndsTheStopAndANewTripAbortsAgain) {
  LimitGuard g = enabled_guard();
  EXPECT_EQ(g.on_horizon(true, 0).kind, D::kAbort);
  EXPECT_EQ(g.on_horizon(false, 1).kind, D::kNone);
  g.on_target(-5 * kDeg, 1.5);
  EXPECT_EQ(g.on_motion(true, 1.6).kind, D::kNone);  // above: slews are the mount's business
  EXPECT_EQ(g.on_horizon(true, 2).reason, D::kTrip);
  EXPECT_EQ(g.aborts(), 2);
}

TEST(LimitGuard, AnUnknownClearAltitudeLetsNoSlewThrough) {
  LimitGuard g;
  g.set_enabled(true);
  g.on_horizon(true, 0);
  g.on_target(80 * kDeg, 0.5);
  EXPECT_EQ(g.on_motion(true, 0.6).kind, D::kAbort);
}

}  // namespace
}  // namespace plumb::indi
