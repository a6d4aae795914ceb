// From a catalogue place and a time to where the telescope points: ERFA's ICRS → observed.
//
// The pointing fit takes reference positions either from the mount's encoders or from
// astrometry of images: the J2000 (ICRS) RA/Dec of the image centre, the UTC of the exposure
// and the site. This turns the latter into the observed hour angle and declination, with
// precession, nutation, aberration, light deflection, diurnal aberration and refraction, by
// eraAtco13 (ERFA/SOFA):
//
//   Result<UtcJd> t = parse_utc("2013-04-02T23:15:43.55Z");
//   Result<ObservedPlace> p = observed_place(star, t.value(), site, weather, eop);
//   p->ha_rad, p->dec_rad    // observed, west-positive hour angle; refracted declination
//
// Defaults (documented in docs/pointing.md): ΔUT1 = 0 and polar motion 0 unless given — an
// error of at most 0.9 s of time in hour angle (13.5″·cos δ) and ≈0.3″, below the sensors'
// ≈50″ but not negligible for a 1″ astrometric reference; pressure from the standard
// atmosphere at the site's height when not given (refraction on); 10 °C, 50 % humidity,
// 0.55 µm.
//
// The hour angle and declination found here are the reference (τ_k, δ_k) of Eq. 36.
#pragma once

#include <string>
#include <string_view>

#include "core/status.h"

namespace plumb::astro {

// UTC as ERFA's two-part quasi Julian date (leap seconds handled as eraDtf2d does).
struct UtcJd {
  double jd1 = 0;
  double jd2 = 0;
};

// ISO 8601 UTC, "YYYY-MM-DDTHH:MM:SS[.fff][Z]" (a space may replace the T; no other time
// zones). kInvalidInput saying what is wrong otherwise.
Result<UtcJd> parse_utc(std::string_view text);

// The inverse of parse_utc: "YYYY-MM-DDTHH:MM:SS.sssZ" (milliseconds, eraD2dtf).
std::string format_utc(const UtcJd& utc);

struct Site {
  double longitude_rad = 0;  // east positive
  double latitude_rad = 0;   // geodetic (WGS-84), north positive
  double height_m = 0;       // above the ellipsoid
};

struct Weather {
  double pressure_hpa = -1;  // < 0: standard atmosphere at the site's height; 0: no refraction
  double temperature_c = 10;
  double relative_humidity = 0.5;  // 0..1
  double wavelength_um = 0.55;
};

struct EarthOrientation {
  double dut1_s = 0;  // UT1 − UTC, seconds (IERS Bulletin A)
  double xp_rad = 0;  // polar motion, radians
  double yp_rad = 0;
};

// A catalogue place at epoch J2000.0 with optional space motion (eraAtco13's conventions).
struct Star {
  double ra_rad = 0;               // ICRS right ascension
  double dec_rad = 0;              // ICRS declination
  double pm_ra_rad_per_year = 0;   // dRA/dt (not × cos δ)
  double pm_dec_rad_per_year = 0;  // dDec/dt
  double parallax_arcsec = 0;
  double radial_velocity_km_s = 0;  // positive receding
};

struct ObservedPlace {
  double ha_rad = 0;      // observed hour angle, radians, west positive, (−π, π]
  double dec_rad = 0;     // observed declination, radians
  double az_rad = 0;      // observed azimuth, radians, north through east, [0, 2π)
  double zenith_rad = 0;  // observed zenith distance, radians
  double ra_rad = 0;      // observed CIO-based right ascension, radians
  double eo_rad = 0;      // equation of the origins (ERA − GST), radians
};

// Standard-atmosphere pressure at a height, hPa: 1013.25·(1 − 2.25577e-5·h)^5.25588.
double standard_pressure_hpa(double height_m);

// kInvalidInput for an unacceptable date or site; a "dubious year" (outside ERFA's leap-second
// table) is accepted, as ERFA does.
Result<ObservedPlace> observed_place(const Star& star, const UtcJd& utc, const Site& site,
                                     const Weather& weather, const EarthOrientation& eop = {});

// The inverse, for simulations and checks: the ICRS place (no space motion) that is observed at
// hour angle ha_rad (west positive) and declination dec_rad, by eraAtoc13 ("H"). Round trip
// with observed_place to about 5e-8 rad (0.01″) above 10° altitude: ERFA's refraction model
// is inverted approximately.
Result<Star> icrs_from_observed(double ha_rad, double dec_rad, const UtcJd& utc, const Site& site,
                                const Weather& weather, const EarthOrientation& eop = {});

}  // namespace plumb::astro
