#include "core/units.h"

#include <cmath>

#include <gtest/gtest.h>

namespace plumb::units {
namespace {

// Golden values: 1 rad = 57.295779513082320876798... degrees = 206264.80624709636 arcseconds.
TEST(Units, GoldenValues) {
  EXPECT_NEAR(rad_to_deg(1.0), 57.295779513082320876798, 1e-13);
  EXPECT_NEAR(rad_to_arcsec(1.0), 206264.80624709636, 1e-9);
  EXPECT_NEAR(1.0 / kArcmin, 3437.7467707849392526, 1e-10);
  EXPECT_NEAR(24 * kHourAngle, 2 * std::acos(-1.0), 1e-15);
}

// Invariants: 60 arcseconds make an arcminute, 60 arcminutes a degree; conversions round-trip.
TEST(Units, RatiosAndRoundTrips) {
  EXPECT_DOUBLE_EQ(60 * kArcsec, kArcmin);
  EXPECT_DOUBLE_EQ(60 * kArcmin, kDeg);
  EXPECT_DOUBLE_EQ(15 * kDeg, kHourAngle);
  for (const double x : {-180.0, -0.5, 0.0, 1e-7, 47.5, 359.9}) {
    EXPECT_NEAR(rad_to_deg(deg_to_rad(x)), x, 1e-12 * (1 + std::abs(x)));
    EXPECT_NEAR(arcsec_to_rad(rad_to_arcsec(x)), x, 1e-12 * (1 + std::abs(x)));
  }
}

}  // namespace
}  // namespace plumb::units
