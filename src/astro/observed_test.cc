#include "astro/observed.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/units.h"

namespace plumb::astro {
namespace {

using plumb::units::kArcmin;
using plumb::units::kArcsec;
using plumb::units::kDeg;
using plumb::units::kPi;

// Sexagesimal angles: degrees, arcminutes, arcseconds; hours, minutes and seconds of time are
// 15 times these.
double dms(double d, double m, double s) { return d * kDeg + m * kArcmin + s * kArcsec; }
double hms(double h, double m, double s) { return 15 * dms(h, m, s); }

// ERFA's own test of eraAtco13 (t_erfa_c.c, t_atco13). We pass the arguments through our
// wrapper; the expected values are ERFA's, to its tolerance of 1e-12 rad (relaxed to 1e-9 rad:
// 0.2 mas, for differences between ERFA releases' leap-second and model tables).
TEST(Observed, ErfaTestVector) {
  Star star;
  star.ra_rad = 2.71;
  star.dec_rad = 0.174;
  star.pm_ra_rad_per_year = 1e-5;
  star.pm_dec_rad_per_year = 5e-6;
  star.parallax_arcsec = 0.1;
  star.radial_velocity_km_s = 55.0;
  const UtcJd utc{2456384.5, 0.969254051};
  const Site site{-0.527800806, -1.2345856, 2738.0};
  Weather w;
  w.pressure_hpa = 731.0;
  w.temperature_c = 12.8;
  w.relative_humidity = 0.59;
  w.wavelength_um = 0.55;
  const EarthOrientation eop{0.1550675, 2.47230737e-7, 1.82640464e-6};
  Result<ObservedPlace> p = observed_place(star, utc, site, w, eop);
  ASSERT_TRUE(p.ok()) << p.status().message();
  EXPECT_NEAR(p->az_rad, 0.9251774485485515207e-1, 1e-9);
  EXPECT_NEAR(p->zenith_rad, 1.407661405256499357, 1e-9);
  EXPECT_NEAR(p->ha_rad, -0.9265154431529724692e-1, 1e-9);
  EXPECT_NEAR(p->dec_rad, 0.1716626560072526200, 1e-9);
  EXPECT_NEAR(p->ra_rad, 2.710260453504961012, 1e-9);
  EXPECT_NEAR(p->eo_rad, -0.003020548354802412839, 1e-12);
}

// The SOFA astrometry cookbook ("SOFA Astrometry Tools", example of Sec. 6): ICRS → observed
// for a star at 14h34m16.81183s −12°31′10.3965″, UTC 2013-04-02 23:15:43.55, at
// 5°41′54.2″ W, 15°57′42.8″ S, 625 m. The cookbook prints 14 34 16.9649106 −12 34 44.643094.
TEST(Observed, SofaCookbookExample) {
  Result<UtcJd> t = parse_utc("2013-04-02T23:15:43.55Z");
  ASSERT_TRUE(t.ok());
  const Site site{-dms(5, 41, 54.2), -dms(15, 57, 42.8), 625.0};
  Weather w;
  w.pressure_hpa = 952.0;
  w.temperature_c = 18.5;
  w.relative_humidity = 0.83;
  w.wavelength_um = 0.55;
  const EarthOrientation eop{155.0675e-3, 50.995e-3 * kArcsec, 376.723e-3 * kArcsec};
  Star s;
  s.ra_rad = hms(14, 34, 16.81183);
  s.dec_rad = -dms(12, 31, 10.3965);
  s.pm_ra_rad_per_year = std::atan2(-354.45e-3 * kArcsec, std::cos(s.dec_rad));
  s.pm_dec_rad_per_year = 595.35e-3 * kArcsec;
  s.parallax_arcsec = 164.99e-3;
  Result<ObservedPlace> p = observed_place(s, t.value(), site, w, eop);
  ASSERT_TRUE(p.ok());
  const double ra_expected = hms(14, 34, 16.9649106);
  const double dec_expected = -dms(12, 34, 44.643094);
  EXPECT_NEAR(p->ra_rad, ra_expected, 1e-4 * 15 * kArcsec);  // printed to 1e-7 s
  EXPECT_NEAR(p->dec_rad, dec_expected, 1e-5 * kArcsec);     // printed to 1e-6″
}

TEST(Observed, HourAngleIsWestPositive) {
  // A star on the meridian has HA ≈ 0; six sidereal hours later it is ≈ +90° (west).
  const Site site{19.0 * kDeg, 47.9 * kDeg, 940};
  Weather w;
  w.pressure_hpa = 0;  // geometry only
  Star s;
  s.ra_rad = 1.0;
  s.dec_rad = 0.3;
  Result<UtcJd> t0 = parse_utc("2026-01-10T20:00:00Z");
  ASSERT_TRUE(t0.ok());
  Result<ObservedPlace> p0 = observed_place(s, t0.value(), site, w);
  UtcJd t1 = t0.value();
  t1.jd2 += 0.25 / 1.00273790935;  // six sidereal hours
  Result<ObservedPlace> p1 = observed_place(s, t1, site, w);
  ASSERT_TRUE(p0.ok() && p1.ok());
  EXPECT_NEAR(std::remainder(p1->ha_rad - p0->ha_rad, 2 * kPi), kPi / 2, 1e-4);
}

TEST(Observed, RefractionLiftsTheStarAndDefaultsToTheStandardAtmosphere) {
  EXPECT_NEAR(standard_pressure_hpa(0), 1013.25, 1e-9);
  EXPECT_NEAR(standard_pressure_hpa(1000), 898.7, 0.5);
  const Site site{0.3, 0.8, 500};
  Star s;
  s.ra_rad = 2.0;
  s.dec_rad = 0.2;
  Result<UtcJd> t = parse_utc("2026-03-01 22:00:00");
  ASSERT_TRUE(t.ok());
  Weather none;
  none.pressure_hpa = 0;
  Result<ObservedPlace> dry = observed_place(s, t.value(), site, none);
  Result<ObservedPlace> std_atm = observed_place(s, t.value(), site, Weather{});
  ASSERT_TRUE(dry.ok() && std_atm.ok());
  const double lift = dry->zenith_rad - std_atm->zenith_rad;
  EXPECT_GT(lift, 0);
  // About 58″·tan z at sea level, scaled by pressure.
  EXPECT_NEAR(lift / kArcsec, 58.3 * std::tan(dry->zenith_rad) * 955 / 1013, 5);
}

TEST(Observed, InverseRoundTrip) {
  const Site site{0.33, 0.836, 940};
  Result<UtcJd> t = parse_utc("2026-12-12T21:03:04.5Z");
  ASSERT_TRUE(t.ok());
  for (double ha : {-1.5, -0.4, 0.0, 0.9})
    for (double dec : {-0.3, 0.4, 1.2}) {
      Result<Star> s = icrs_from_observed(ha, dec, t.value(), site, Weather{});
      ASSERT_TRUE(s.ok());
      Result<ObservedPlace> p = observed_place(s.value(), t.value(), site, Weather{});
      ASSERT_TRUE(p.ok());
      if (p->zenith_rad > 80 * kDeg) continue;
      EXPECT_NEAR(std::remainder(p->ha_rad - ha, 2 * kPi), 0, 5e-7) << ha << " " << dec;
      EXPECT_NEAR(p->dec_rad, dec, 5e-7) << ha << " " << dec;
    }
}

TEST(Observed, BadTimesAreRefused) {
  for (const char* bad :
       {"", "2026-13-01T00:00:00Z", "2026-02-30T00:00:00Z", "2026-01-01T25:00:00Z", "2026-01-01",
        "2026-01-01T00:00:00+01:00", "yesterday"}) {
    Result<UtcJd> t = parse_utc(bad);
    EXPECT_FALSE(t.ok()) << bad;
    if (!t.ok()) {
      EXPECT_NE(t.status().message().find("UTC"), std::string::npos);
    }
  }
  EXPECT_TRUE(parse_utc("2016-12-31T23:59:60.5Z").ok());  // a leap second
  Result<UtcJd> t = parse_utc("2026-12-12T21:03:04.5Z");
  ASSERT_TRUE(t.ok());
  EXPECT_EQ(format_utc(t.value()), "2026-12-12T21:03:04.500Z");
}

}  // namespace
}  // namespace plumb::astro
