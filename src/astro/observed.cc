#include "astro/observed.h"

#include <erfa.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>

namespace plumb::astro {
namespace {

Status bad_time(std::string_view text, const char* why) {
  return Status(StatusCode::kInvalidInput, "'" + std::string(text) + "' is not a UTC time (" + why +
                                               "); write e.g. 2026-12-12T21:03:04.5Z");
}

}  // namespace

Result<UtcJd> parse_utc(std::string_view text) {
  std::string s(text);
  if (!s.empty() && (s.back() == 'Z' || s.back() == 'z')) s.pop_back();
  int y, mo, d, h, mi, used = 0;
  double sec;
  if (std::sscanf(s.c_str(), "%4d-%2d-%2d%*1[T t]%2d:%2d:%lf%n", &y, &mo, &d, &h, &mi, &sec,
                  &used) != 6 ||
      used != static_cast<int>(s.size()))
    return bad_time(text, "expected YYYY-MM-DDTHH:MM:SS[.fff]Z");
  if (!std::isfinite(sec) || sec < 0) return bad_time(text, "bad seconds");
  UtcJd out;
  const int j = eraDtf2d("UTC", y, mo, d, h, mi, sec, &out.jd1, &out.jd2);
  if (j < 0) {
    static const char* why[] = {"",         "bad year",   "bad month", "bad day",
                                "bad hour", "bad minute", "bad second"};
    return bad_time(text, -j <= 6 ? why[-j] : "rejected by eraDtf2d");
  }
  return out;
}

std::string format_utc(const UtcJd& utc) {
  int ymdf[3];
  int hmsf[4];
  if (eraD2dtf("UTC", 3, utc.jd1, utc.jd2, &ymdf[0], &ymdf[1], &ymdf[2], hmsf) < 0)
    return "invalid";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", ymdf[0], ymdf[1], ymdf[2],
                hmsf[0], hmsf[1], hmsf[2], hmsf[3]);
  return buf;
}

double standard_pressure_hpa(double height_m) {
  return 1013.25 * std::pow(1.0 - 2.25577e-5 * height_m, 5.25588);
}

Result<ObservedPlace> observed_place(const Star& star, const UtcJd& utc, const Site& site,
                                     const Weather& weather, const EarthOrientation& eop) {
  if (std::abs(site.latitude_rad) > std::numbers::pi / 2 || site.height_m < -1000 ||
      site.height_m > 10000)
    return Status(StatusCode::kInvalidInput,
                  "site latitude must be within ±90° and height within −1000..10000 m");
  const double phpa =
      weather.pressure_hpa < 0 ? standard_pressure_hpa(site.height_m) : weather.pressure_hpa;
  ObservedPlace p;
  const int j =
      eraAtco13(star.ra_rad, star.dec_rad, star.pm_ra_rad_per_year, star.pm_dec_rad_per_year,
                star.parallax_arcsec, star.radial_velocity_km_s, utc.jd1, utc.jd2, eop.dut1_s,
                site.longitude_rad, site.latitude_rad, site.height_m, eop.xp_rad, eop.yp_rad, phpa,
                weather.temperature_c, weather.relative_humidity, weather.wavelength_um, &p.az_rad,
                &p.zenith_rad, &p.ha_rad, &p.dec_rad, &p.ra_rad, &p.eo_rad);
  if (j < 0) return Status(StatusCode::kInvalidInput, "eraAtco13 rejected the date");
  p.ha_rad = std::remainder(p.ha_rad, 2 * std::numbers::pi);
  if (p.ha_rad <= -std::numbers::pi) p.ha_rad += 2 * std::numbers::pi;
  return p;
}

Result<Star> icrs_from_observed(double ha_rad, double dec_rad, const UtcJd& utc, const Site& site,
                                const Weather& weather, const EarthOrientation& eop) {
  const double phpa =
      weather.pressure_hpa < 0 ? standard_pressure_hpa(site.height_m) : weather.pressure_hpa;
  Star s;
  const int j = eraAtoc13("H", ha_rad, dec_rad, utc.jd1, utc.jd2, eop.dut1_s, site.longitude_rad,
                          site.latitude_rad, site.height_m, eop.xp_rad, eop.yp_rad, phpa,
                          weather.temperature_c, weather.relative_humidity, weather.wavelength_um,
                          &s.ra_rad, &s.dec_rad);
  if (j < 0) return Status(StatusCode::kInvalidInput, "eraAtoc13 rejected the date");
  return s;
}

}  // namespace plumb::astro
