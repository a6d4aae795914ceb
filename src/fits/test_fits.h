// For the fits tests and benchmarks: FITS files written through cfitsio with chosen keywords,
// and the gnomonic (TAN) and SIP formulas written out independently of wcslib.
//
//   plumb::fits::test::Cards cards = {{"CTYPE1", "'RA---TAN'"}, {"CRVAL1", "10.5"}, ...};
//   write_fits(path, 64, 48, cards);          // a 64 x 48 16-bit image, its header `cards`
//   SkyDeg s = tan_pixel_to_sky(wcs, 32.5, 24.5);
#pragma once

#include <fitsio.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

namespace plumb::fits::test {

// (keyword, value as written after "= ": strings quoted, e.g. "'RA---TAN'").
using Cards = std::vector<std::pair<std::string, std::string>>;

// Writes a FITS file with a width x height 16-bit image (width = 0: no data, NAXIS = 0, as
// astrometry.net's .wcs) and the cards; returns "" or cfitsio's error.
inline std::string write_fits(const std::string& path, long width, long height,
                              const Cards& cards) {
  std::remove(path.c_str());
  fitsfile* f = nullptr;
  int status = 0;
  fits_create_diskfile(&f, path.c_str(), &status);
  long axes[2] = {width, height};
  fits_create_img(f, SHORT_IMG, width > 0 ? 2 : 0, axes, &status);
  for (const auto& [key, value] : cards) {
    char card[FLEN_CARD];
    std::snprintf(card, sizeof card, "%-8s= %s", key.c_str(), value.c_str());
    fits_write_record(f, card, &status);
  }
  if (width > 0) {
    std::vector<short> pixels(static_cast<size_t>(width * height));
    for (size_t i = 0; i < pixels.size(); ++i) pixels[i] = static_cast<short>(100 + i % 7);
    fits_write_img(f, TSHORT, 1, static_cast<LONGLONG>(pixels.size()), pixels.data(), &status);
  }
  fits_close_file(f, &status);
  if (!status) return "";
  char text[FLEN_STATUS];
  fits_get_errstatus(status, text);
  return text;
}

inline std::string number(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}
inline std::string quoted(const std::string& s) { return "'" + s + "'"; }

constexpr double kPi = 3.14159265358979323846;
constexpr double kD = kPi / 180;

struct SkyDeg {
  double ra_deg, dec_deg;
};

// A linear TAN header: reference pixel, reference sky point and the CD matrix (deg/px), and
// optional SIP forward coefficients A_p_q, B_p_q (p + q = 2 or 3) as in Shupe et al. 2005.
struct TanWcs {
  double crpix1, crpix2, crval1, crval2;
  double cd[2][2];
  std::vector<std::pair<std::pair<int, int>, double>> sip_a, sip_b;
};

// Gnomonic forward projection: standard coordinates (ξ, η), degrees, of a sky point about
// the tangent point (ra0, dec0) (Calabretta & Greisen 2002, Eq. 54 with the TAN R_θ).
inline void gnomonic(double ra0, double dec0, double ra, double dec, double* xi, double* eta) {
  const double a = ra * kD - ra0 * kD, d = dec * kD, d0 = dec0 * kD;
  const double cosc = std::sin(d0) * std::sin(d) + std::cos(d0) * std::cos(d) * std::cos(a);
  *xi = std::cos(d) * std::sin(a) / cosc / kD;
  *eta = (std::cos(d0) * std::sin(d) - std::sin(d0) * std::cos(d) * std::cos(a)) / cosc / kD;
}

// Its inverse: the sky point at standard coordinates (ξ, η), degrees.
inline SkyDeg inverse_gnomonic(double ra0, double dec0, double xi, double eta) {
  const double x = xi * kD, y = eta * kD, d0 = dec0 * kD;
  const double rho = std::hypot(x, y), c = std::atan(rho);
  if (rho == 0) return {ra0, dec0};
  const double dec = std::asin(std::cos(c) * std::sin(d0) + y * std::sin(c) * std::cos(d0) / rho);
  const double ra = ra0 * kD + std::atan2(x * std::sin(c), rho * std::cos(d0) * std::cos(c) -
                                                               y * std::sin(d0) * std::sin(c));
  return {std::fmod(ra / kD + 720.0, 360.0), dec / kD};
}

// Pixel → sky by the SIP and TAN formulas (FITS pixels, 1-based).
inline SkyDeg tan_pixel_to_sky(const TanWcs& w, double x, double y) {
  const double u = x - w.crpix1, v = y - w.crpix2;
  double du = 0, dv = 0;
  for (const auto& [pq, c] : w.sip_a) du += c * std::pow(u, pq.first) * std::pow(v, pq.second);
  for (const auto& [pq, c] : w.sip_b) dv += c * std::pow(u, pq.first) * std::pow(v, pq.second);
  const double xi = w.cd[0][0] * (u + du) + w.cd[0][1] * (v + dv);
  const double eta = w.cd[1][0] * (u + du) + w.cd[1][1] * (v + dv);
  return inverse_gnomonic(w.crval1, w.crval2, xi, eta);
}

// The header cards of the WCS.
inline Cards tan_cards(const TanWcs& w) {
  const bool sip = !w.sip_a.empty() || !w.sip_b.empty();
  Cards c = {{"CTYPE1", quoted(sip ? "RA---TAN-SIP" : "RA---TAN")},
             {"CTYPE2", quoted(sip ? "DEC--TAN-SIP" : "DEC--TAN")},
             {"CRPIX1", number(w.crpix1)},
             {"CRPIX2", number(w.crpix2)},
             {"CRVAL1", number(w.crval1)},
             {"CRVAL2", number(w.crval2)},
             {"CD1_1", number(w.cd[0][0])},
             {"CD1_2", number(w.cd[0][1])},
             {"CD2_1", number(w.cd[1][0])},
             {"CD2_2", number(w.cd[1][1])}};
  if (sip) {
    c.push_back({"A_ORDER", "3"});
    c.push_back({"B_ORDER", "3"});
    for (const auto& [pq, v] : w.sip_a)
      c.push_back({"A_" + std::to_string(pq.first) + "_" + std::to_string(pq.second), number(v)});
    for (const auto& [pq, v] : w.sip_b)
      c.push_back({"B_" + std::to_string(pq.first) + "_" + std::to_string(pq.second), number(v)});
  }
  return c;
}

// Angular distance between two sky points, arcseconds (haversine, exact at small angles).
inline double separation_arcsec(const SkyDeg& a, const SkyDeg& b) {
  const double d1 = a.dec_deg * kD, d2 = b.dec_deg * kD, da = (a.ra_deg - b.ra_deg) * kD;
  const double h = std::pow(std::sin((d2 - d1) / 2), 2) +
                   std::cos(d1) * std::cos(d2) * std::pow(std::sin(da / 2), 2);
  return 2 * std::asin(std::sqrt(h)) / kD * 3600;
}

}  // namespace plumb::fits::test
