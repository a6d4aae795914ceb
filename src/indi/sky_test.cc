#include "indi/sky.h"
#include "core/units.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

namespace plumb::indi {
namespace {

using plumb::units::kArcsec;
using plumb::units::kDeg;
using plumb::units::kPi;

// 2026-12-12T21:00:00Z as Unix seconds.
constexpr double kT0 = 1797109200.0;

// GMST by the IAU 1982 expression (Aoki et al.), a second method independent of ERFA's
// IAU 2006 one: the two differ by the equation of the equinoxes (|Δ| < 1.2 s of time = 18″)
// and the model difference (< 0.1″).
double gmst_iau1982_rad(double unix_s) {
  const double jd = 2440587.5 + unix_s / 86400.0;
  const double t = (jd - 2451545.0) / 36525.0;
  const double seconds =
      67310.54841 + (876600.0 * 3600 + 8640184.812866) * t + 0.093104 * t * t - 6.2e-6 * t * t * t;
  return std::remainder(seconds / 86400.0 * 2 * kPi, 2 * kPi);
}

TEST(SkyAxes, NormalSideIsTheMechanicalAngles) {
  const SkyAxes a = to_sky_axes({0.7, 0.4});
  EXPECT_DOUBLE_EQ(a.ha_rad, 0.7);
  EXPECT_DOUBLE_EQ(a.dec_rad, 0.4);
  EXPECT_EQ(a.pier, PierSide::kEast);  // pointing west (τ > 0)
  EXPECT_EQ(to_sky_axes({-0.7, 0.4}).pier, PierSide::kWest);
}

TEST(SkyAxes, FlippedSidePointsTheSameWayOnTheOtherSideOfThePier) {
  // (τ + π, π − δ) is the same direction as (τ, δ) (docs/conventions.md).
  for (double tau : {-2.5, -0.7, 0.3, 1.9}) {
    for (double dec : {-1.2, -0.1, 0.4, 1.5}) {
      const SkyAxes normal = to_sky_axes({tau, dec});
      const SkyAxes flipped = to_sky_axes({wrap_pi(tau + kPi), kPi - dec});
      EXPECT_NEAR(wrap_pi(flipped.ha_rad - normal.ha_rad), 0, 1e-12) << tau << " " << dec;
      EXPECT_NEAR(flipped.dec_rad, normal.dec_rad, 1e-12);
      EXPECT_NE(flipped.pier, normal.pier);
      EXPECT_NE(flipped.pier, PierSide::kUnknown);
    }
  }
}

TEST(SkyAxes, PierSideUnknownWhileTheCounterweightIsLevel) {
  EXPECT_EQ(to_sky_axes({0.005, 0.3}, 0.01).pier, PierSide::kUnknown);
  EXPECT_EQ(to_sky_axes({kPi - 0.005, 0.3}, 0.01).pier, PierSide::kUnknown);
  EXPECT_EQ(to_sky_axes({0.02, 0.3}, 0.01).pier, PierSide::kEast);
}

TEST(ToSky, RaIsSiderealTimeMinusHourAngle) {
  const Site site{47.9 * kDeg, 19.0 * kDeg, 300};
  for (double ha : {-2.0, -0.3, 0.0, 1.1, 3.0}) {
    const SkyPosition p = to_sky({ha, 0.35}, PierSide::kUnknown, site, kT0, Atmosphere{});
    const double expected_ra = gmst_iau1982_rad(kT0) + site.longitude_rad - ha;
    // Equation of the equinoxes (≤ 18″) plus diurnal aberration (≤ 0.3″).
    EXPECT_NEAR(wrap_pi(p.ra_rad - expected_ra), 0, 19 * kArcsec) << ha;
    EXPECT_NEAR(p.dec_rad, 0.35, 0.5 * kArcsec);
    EXPECT_GE(p.ra_rad, 0);
    EXPECT_LT(p.ra_rad, 2 * kPi);
    EXPECT_NEAR(wrap_pi(p.lst_rad - p.ra_rad - ha), 0, 0.5 * kArcsec);
  }
}

TEST(ToSky, HorizontalCoordinatesAzimuthFromNorthThroughEast) {
  const double lat = 47.9 * kDeg;
  const Site site{lat, 0, 0};
  // On the meridian south of the zenith: azimuth 180°, altitude 90° − (φ − δ).
  SkyPosition p = to_sky({0.0, 0.2}, PierSide::kUnknown, site, kT0, Atmosphere{});
  EXPECT_NEAR(p.az_rad, kPi, 1e-9);
  EXPECT_NEAR(p.alt_rad, kPi / 2 - (lat - 0.2), 1e-9);
  // Six hours east on the equator: rising in the east, on the horizon.
  p = to_sky({-kPi / 2, 0.0}, PierSide::kUnknown, site, kT0, Atmosphere{});
  EXPECT_NEAR(p.az_rad, kPi / 2, 1e-9);
  EXPECT_NEAR(p.alt_rad, 0, 1e-9);
  // The celestial pole: altitude = latitude, azimuth north.
  p = to_sky({0.3, kPi / 2 - 1e-9}, PierSide::kUnknown, site, kT0, Atmosphere{});
  EXPECT_NEAR(p.alt_rad, lat, 1e-6);
}

TEST(ToSky, RefractionMovesTheStarBelowTheTube) {
  const Site site{47.9 * kDeg, 19.0 * kDeg, 300};
  const HaDec mech{0.0, 47.9 * kDeg - 45 * kDeg};  // on the meridian at 45° altitude
  const SkyPosition vacuum = to_sky(mech, PierSide::kUnknown, site, kT0, Atmosphere{});
  Atmosphere air;
  air.pressure_hpa = 1000;
  air.temperature_c = 10;
  const SkyPosition refracted = to_sky(mech, PierSide::kUnknown, site, kT0, air);
  // The tube looks at the refracted (raised) image: the star is lower, i.e. further south on
  // the meridian, by the refraction at 45° (≈ 58″ at 1000 hPa, 10 °C).
  const double shift = (vacuum.dec_rad - refracted.dec_rad) / kArcsec;
  EXPECT_GT(shift, 50);
  EXPECT_LT(shift, 65);
  EXPECT_NEAR(wrap_pi(refracted.ra_rad - vacuum.ra_rad), 0, 1 * kArcsec);
}

TEST(ToSky, ObservedRoundTrip) {
  const Site site{-33.5 * kDeg, -70.6 * kDeg, 2400};
  Atmosphere air;
  air.pressure_hpa = 760;
  int checked = 0;
  for (double ha : {-1.5, 0.2, 2.0}) {
    for (double dec : {-1.2, -0.4, 0.3}) {
      const SkyPosition p = to_sky({ha, dec}, PierSide::kUnknown, site, kT0, air);
      // ERFA's refraction model inverts to better than 0.05″ only well above the horizon.
      if (p.alt_rad < 15 * kDeg) continue;
      ++checked;
      const HaDec back = jnow_to_observed(p.ra_rad, p.dec_rad, site, kT0, air);
      EXPECT_NEAR(wrap_pi(back.ha_rad - ha) * std::cos(dec), 0, 0.05 * kArcsec);
      EXPECT_NEAR(back.dec_rad, dec, 0.05 * kArcsec);
    }
  }
  EXPECT_GE(checked, 4);
}

TEST(Separation, ExactAtSmallAndLargeAngles) {
  EXPECT_NEAR(separation_rad(1.0, 0.5, 1.0, 0.5 + 1e-9), 1e-9, 1e-15);
  EXPECT_NEAR(separation_rad(0.0, 0.0, kPi, 0.0), kPi, 1e-12);
  EXPECT_NEAR(separation_rad(0.3, kPi / 2, 2.0, kPi / 2), 0, 1e-12);
}

TEST(WrapPi, RangeIsHalfOpen) {
  EXPECT_DOUBLE_EQ(wrap_pi(kPi), kPi);
  EXPECT_DOUBLE_EQ(wrap_pi(-kPi), kPi);
  EXPECT_NEAR(wrap_pi(3 * kPi + 0.1), -kPi + 0.1, 1e-12);
}

}  // namespace
}  // namespace plumb::indi
