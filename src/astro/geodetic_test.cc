// site_from_geocentric against the closed-form geodetic → geocentric formulas of WGS-84
// (written here, not ERFA's), at sites over the globe.
#include "astro/geodetic.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/units.h"

namespace plumb::astro {
namespace {

using units::kDeg;

// X = (N + h) cos φ cos λ, Y = (N + h) cos φ sin λ, Z = (N (1 − e²) + h) sin φ,
// N = a / sqrt(1 − e² sin² φ); a = 6378137 m, f = 1/298.257223563.
void geocentric(double lon, double lat, double h, double* x, double* y, double* z) {
  const double a = 6378137.0, f = 1 / 298.257223563, e2 = f * (2 - f);
  const double n = a / std::sqrt(1 - e2 * std::sin(lat) * std::sin(lat));
  *x = (n + h) * std::cos(lat) * std::cos(lon);
  *y = (n + h) * std::cos(lat) * std::sin(lon);
  *z = (n * (1 - e2) + h) * std::sin(lat);
}

TEST(Geodetic, InvertsTheWgs84Formulas) {
  const double sites[][3] = {{19.894, 47.917, 940},      {-70.7366, -30.2407, 2715},
                             {-155.4681, 19.8207, 4205}, {0, 0, 0},
                             {139.7, 35.7, 40},          {-3.2, 89.5, -20}};
  for (const auto& s : sites) {
    double x, y, z;
    geocentric(s[0] * kDeg, s[1] * kDeg, s[2], &x, &y, &z);
    Result<Site> got = site_from_geocentric(x, y, z);
    ASSERT_TRUE(got.ok()) << got.status().message();
    EXPECT_NEAR(got->longitude_rad / kDeg, s[0], 1e-9);
    EXPECT_NEAR(got->latitude_rad / kDeg, s[1], 1e-9);
    EXPECT_NEAR(got->height_m, s[2], 1e-4);
  }
}

TEST(Geodetic, RefusesAPointOffTheSurface) {
  Result<Site> got = site_from_geocentric(0, 0, 0);
  ASSERT_FALSE(got.ok());
  EXPECT_NE(got.status().message().find("not on the Earth's surface"), std::string::npos);
  EXPECT_FALSE(site_from_geocentric(NAN, 0, 6.4e6).ok());
}

}  // namespace
}  // namespace plumb::astro
