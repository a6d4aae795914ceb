#include "indi/sky.h"
#include "core/units.h"

#include <erfa.h>

#include <cmath>
#include <numbers>

namespace plumb::indi {
namespace {

using plumb::units::kPi;
constexpr double kUnixEpochJd = 2440587.5;

struct JulianDates {
  double utc1, utc2;
  double tt1, tt2;
};

JulianDates julian_dates(double utc_unix_s) {
  JulianDates jd{};
  jd.utc1 = kUnixEpochJd;
  jd.utc2 = utc_unix_s / 86400.0;
  double tai1 = 0, tai2 = 0;
  // Status 1 ("dubious year") only warns for dates far from the leap-second table; the result
  // is still the best available, so it is used as is.
  (void)eraUtctai(jd.utc1, jd.utc2, &tai1, &tai2);
  (void)eraTaitt(tai1, tai2, &jd.tt1, &jd.tt2);
  return jd;
}

}  // namespace

const char* pier_side_name(PierSide side) {
  switch (side) {
    case PierSide::kEast:
      return "east";
    case PierSide::kWest:
      return "west";
    case PierSide::kUnknown:
      break;
  }
  return "unknown";
}

PierSide pier_side(const MechanicalAngles& mech, double unknown_band_rad) {
  const double s = std::sin(mech.ha_rad);
  if (std::abs(s) <= std::sin(unknown_band_rad)) return PierSide::kUnknown;
  return s > 0 ? PierSide::kEast : PierSide::kWest;
}

SkyAxes to_sky_axes(const MechanicalAngles& mech, double unknown_band_rad) {
  SkyAxes sky;
  const double tau = wrap_pi(mech.ha_rad);
  const double delta = wrap_pi(mech.dec_rad);
  if (std::abs(delta) <= kPi / 2) {
    sky.ha_rad = tau;
    sky.dec_rad = delta;
  } else {
    sky.ha_rad = wrap_pi(tau + kPi);
    sky.dec_rad = wrap_pi(kPi - delta);  // in [−π/2, π/2] since |δ| > π/2
  }
  sky.pier = pier_side(mech, unknown_band_rad);
  return sky;
}

SkyPosition to_sky(const HaDec& pointing, PierSide pier, const Site& site, double utc_unix_s,
                   const Atmosphere& atmosphere) {
  const JulianDates jd = julian_dates(utc_unix_s);
  SkyPosition p;
  p.ha_rad = wrap_pi(pointing.ha_rad);
  p.pier = pier;

  double ri = 0, di = 0;
  (void)eraAtoi13("H", p.ha_rad, pointing.dec_rad, jd.utc1, jd.utc2, /*dut1=*/0.0,
                  site.longitude_rad, site.latitude_rad, site.height_m, /*xp=*/0.0, /*yp=*/0.0,
                  atmosphere.pressure_hpa, atmosphere.temperature_c, atmosphere.relative_humidity,
                  atmosphere.wavelength_um, &ri, &di);
  // CIRS RA is measured from the CIO; RA of date from the equinox is RA_CIRS − EO.
  p.ra_rad = eraAnp(ri - eraEo06a(jd.tt1, jd.tt2));
  p.dec_rad = di;

  double az = 0, alt = 0;
  eraHd2ae(p.ha_rad, pointing.dec_rad, site.latitude_rad, &az, &alt);
  p.az_rad = az;
  p.alt_rad = alt;
  p.lst_rad = eraAnp(eraGst06a(jd.utc1, jd.utc2, jd.tt1, jd.tt2) + site.longitude_rad);
  return p;
}

HaDec jnow_to_observed(double ra_rad, double dec_rad, const Site& site, double utc_unix_s,
                       const Atmosphere& atmosphere) {
  const JulianDates jd = julian_dates(utc_unix_s);
  const double ri = eraAnp(ra_rad + eraEo06a(jd.tt1, jd.tt2));
  double aob = 0, zob = 0, hob = 0, dob = 0, rob = 0;
  (void)eraAtio13(ri, dec_rad, jd.utc1, jd.utc2, /*dut1=*/0.0, site.longitude_rad,
                  site.latitude_rad, site.height_m, /*xp=*/0.0, /*yp=*/0.0, atmosphere.pressure_hpa,
                  atmosphere.temperature_c, atmosphere.relative_humidity, atmosphere.wavelength_um,
                  &aob, &zob, &hob, &dob, &rob);
  return {wrap_pi(hob), dob};
}

double separation_rad(double lon1_rad, double lat1_rad, double lon2_rad, double lat2_rad) {
  return eraSeps(lon1_rad, lat1_rad, lon2_rad, lat2_rad);
}

}  // namespace plumb::indi
