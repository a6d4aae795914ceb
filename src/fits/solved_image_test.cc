// read_solved_image on FITS files written here through cfitsio, against expectations computed
// independently of wcslib and ERFA: the gnomonic and SIP formulas (test_fits.h), Julian dates
// by Fliegel & Van Flandern's integer formula, WGS-84 written out.
#include "fits/solved_image.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "core/units.h"
#include "fits/test_fits.h"

namespace plumb::fits {
namespace {

using test::Cards;
using test::number;
using test::quoted;
using test::SkyDeg;
using test::TanWcs;

std::string scratch(const std::string& name) {
  const std::filesystem::path d = std::filesystem::path(PLUMB_BINARY_DIR) / "test-scratch" / "fits";
  std::filesystem::create_directories(d);
  return (d / name).string();
}

// A TAN WCS whose image centre pixel (cx, cy) sees (ra, dec) exactly, with the tangent point
// `offset_deg` away (so that the centre is far from CRPIX and the projection matters), a
// 20"/px scale, the image rotated by 30° and flipped as a camera behind a mirror would be.
TanWcs tan_through(double ra, double dec, double cx, double cy, double offset_deg) {
  TanWcs w{};
  const double s = 20.0 / 3600, rot = 30 * test::kD;
  w.cd[0][0] = -s * std::cos(rot);
  w.cd[0][1] = s * std::sin(rot);
  w.cd[1][0] = s * std::sin(rot);
  w.cd[1][1] = s * std::cos(rot);
  w.crval1 = std::fmod(ra + offset_deg / std::max(0.05, std::cos(dec * test::kD)) + 360, 360);
  w.crval2 = dec > 0 ? dec - 0.7 * offset_deg : dec + 0.7 * offset_deg;
  double xi, eta;
  test::gnomonic(w.crval1, w.crval2, ra, dec, &xi, &eta);
  const double det = w.cd[0][0] * w.cd[1][1] - w.cd[0][1] * w.cd[1][0];
  const double u = (w.cd[1][1] * xi - w.cd[0][1] * eta) / det;
  const double v = (-w.cd[1][0] * xi + w.cd[0][0] * eta) / det;
  w.crpix1 = cx - u;
  w.crpix2 = cy - v;
  return w;
}

Cards with(Cards a, const Cards& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

const Cards kCamera = {{"DATE-OBS", quoted("2026-12-12T21:03:04.5")},
                       {"EXPTIME", "30."},
                       {"SITELAT", "47.917"},
                       {"SITELONG", "19.894"},
                       {"SITEELEV", "940"}};

double sky_error_arcsec(const SolvedImage& s, const SkyDeg& truth) {
  return test::separation_arcsec({s.centre.ra_rad / units::kDeg, s.centre.dec_rad / units::kDeg},
                                 truth);
}

TEST(SolvedImage, TanCentreIsTheGnomonicTruth) {
  const SkyDeg fields[] = {{83.82, -5.39}, {0.004, 41.27}, {359.996, -12.5},
                           {201.3, 88.9},  {120.0, -89.2}, {266.4, -29.0}};
  double worst = 0;
  for (const SkyDeg& f : fields) {
    const TanWcs w = tan_through(f.ra_deg, f.dec_deg, 32.5, 24.5, 6.0);
    const std::string path = scratch("tan.fits");
    ASSERT_EQ(test::write_fits(path, 64, 48, with(test::tan_cards(w), kCamera)), "");
    Result<SolvedImage> s = read_solved_image(path, {});
    ASSERT_TRUE(s.ok()) << s.status().message();
    EXPECT_EQ(s->pixel_x, 32.5);
    EXPECT_EQ(s->pixel_y, 24.5);
    EXPECT_EQ(s->ctype, "RA---TAN,DEC--TAN");
    EXPECT_EQ(s->frame, "ICRS");
    EXPECT_FALSE(s->distortion);
    const double err = sky_error_arcsec(s.value(), f);
    EXPECT_LT(err, 1e-4) << f.ra_deg << " " << f.dec_deg;
    worst = std::max(worst, err);
    // 6° from the tangent point the pixel scale shrinks by cos²: about 20"·cos²(6°) = 19.8".
    EXPECT_NEAR(s->scale_arcsec_per_px, 20.0, 0.4);
  }
  std::printf("TAN: worst centre error against the gnomonic truth %.2e arcsec\n", worst);
}

TEST(SolvedImage, TanSipCentreAndCornersFollowTheSipPolynomial) {
  TanWcs w = tan_through(10.68, 41.27, 2000.5, 1500.5, 0.3);
  // Barrel-like terms: 1e-6 px⁻¹ at u = 2000 moves a corner by several pixels (> 60").
  w.sip_a = {
      {{2, 0}, 1.1e-6}, {{0, 2}, -4.0e-7}, {{1, 1}, 2.5e-7}, {{3, 0}, -3.0e-10}, {{1, 2}, 2.0e-10}};
  w.sip_b = {
      {{2, 0}, 3.0e-7}, {{0, 2}, 9.0e-7}, {{1, 1}, -5.0e-7}, {{0, 3}, 2.0e-10}, {{2, 1}, -1.5e-10}};
  const std::string path = scratch("sip.wcs");
  // astrometry.net's .wcs: no data, IMAGEW/IMAGEH give the size.
  ASSERT_EQ(test::write_fits(
                path, 0, 0,
                with(test::tan_cards(w), with(kCamera, {{"IMAGEW", "4000"}, {"IMAGEH", "3000"}}))),
            "");
  Result<SolvedImage> s = read_solved_image(path, {});
  ASSERT_TRUE(s.ok()) << s.status().message();
  EXPECT_TRUE(s->distortion);
  EXPECT_EQ(s->ctype, "RA---TAN-SIP,DEC--TAN-SIP");
  EXPECT_EQ(s->pixel_x, 2000.5);
  const double centre_err = sky_error_arcsec(s.value(), test::tan_pixel_to_sky(w, 2000.5, 1500.5));
  EXPECT_LT(centre_err, 1e-4);

  Result<Header> h = read_header(path);
  ASSERT_TRUE(h.ok());
  Result<CelestialWcs> wcs = CelestialWcs::from_header(h.value());
  ASSERT_TRUE(wcs.ok()) << wcs.status().message();
  TanWcs linear = w;
  linear.sip_a.clear();
  linear.sip_b.clear();
  double worst = 0;
  for (const auto& [x, y] : {std::pair{1.0, 1.0},
                             {4000.0, 1.0},
                             {1.0, 3000.0},
                             {4000.0, 3000.0},
                             {2000.5, 1500.5},
                             {123.4, 2876.5}}) {
    Result<SkyPosition> p = wcs->pixel_to_sky(x, y);
    ASSERT_TRUE(p.ok());
    const SkyDeg got{p->ra_rad / units::kDeg, p->dec_rad / units::kDeg};
    const double err = test::separation_arcsec(got, test::tan_pixel_to_sky(w, x, y));
    worst = std::max(worst, err);
    EXPECT_LT(err, 1e-4) << x << "," << y;
    if (x == 1.0 && y == 1.0) {  // the distortion is there to be applied: a corner moves > 60"
      EXPECT_GT(test::separation_arcsec(got, test::tan_pixel_to_sky(linear, x, y)), 60.0);
    }
  }
  std::printf("TAN-SIP: centre error %.2e arcsec, worst over corners %.2e arcsec\n", centre_err,
              worst);
}

TEST(SolvedImage, TheOpticalAxisPixelMayBeGiven) {
  const TanWcs w = tan_through(150.0, 2.2, 40.0, 10.0, 1.0);
  const std::string path = scratch("axis.fits");
  ASSERT_EQ(test::write_fits(path, 64, 48, with(test::tan_cards(w), kCamera)), "");
  ReadOptions o;
  o.axis_x = 40.0;
  o.axis_y = 10.0;
  Result<SolvedImage> s = read_solved_image(path, o);
  ASSERT_TRUE(s.ok()) << s.status().message();
  EXPECT_LT(sky_error_arcsec(s.value(), {150.0, 2.2}), 1e-4);
}

// ASTAP, PinPoint and older software write CDELTi and CROTA2 (the AIPS convention): the CD
// matrix is CDELT1·cos ρ, −CDELT2·sin ρ; CDELT1·sin ρ, CDELT2·cos ρ.
TEST(SolvedImage, CdeltAndCrota2AreTheSameWcs) {
  TanWcs w = tan_through(83.82, -5.39, 32.5, 24.5, 1.0);
  const double cdelt1 = -3.0 / 3600, cdelt2 = 3.0 / 3600, rho = 17.0;
  const double c = std::cos(rho * test::kD), sn = std::sin(rho * test::kD);
  w.cd[0][0] = cdelt1 * c;
  w.cd[0][1] = -cdelt2 * sn;
  w.cd[1][0] = cdelt1 * sn;
  w.cd[1][1] = cdelt2 * c;
  const std::string path = scratch("crota.fits");
  const Cards cards = {{"CTYPE1", quoted("RA---TAN")},
                       {"CTYPE2", quoted("DEC--TAN")},
                       {"CRPIX1", number(w.crpix1)},
                       {"CRPIX2", number(w.crpix2)},
                       {"CRVAL1", number(w.crval1)},
                       {"CRVAL2", number(w.crval2)},
                       {"CDELT1", number(cdelt1)},
                       {"CDELT2", number(cdelt2)},
                       {"CROTA1", number(rho)},
                       {"CROTA2", number(rho)},
                       {"PLTSOLVD", "T"}};
  ASSERT_EQ(test::write_fits(path, 64, 48, with(cards, kCamera)), "");
  Result<SolvedImage> s = read_solved_image(path, {});
  ASSERT_TRUE(s.ok()) << s.status().message();
  const double err = sky_error_arcsec(s.value(), test::tan_pixel_to_sky(w, s->pixel_x, s->pixel_y));
  EXPECT_LT(err, 1e-4);
  EXPECT_NEAR(s->scale_arcsec_per_px, 3.0, 0.01);
}

// A tile-compressed image (fpack's .fz): the data and its keywords are in the first extension.
TEST(SolvedImage, TileCompressedImagesAreRead) {
  const TanWcs w = tan_through(10.68, 41.27, 32.5, 24.5, 0.8);
  const std::string path = scratch("field.fits.fz");
  std::remove(path.c_str());
  fitsfile* f = nullptr;
  int status = 0;
  fits_create_file(&f, ("!" + path + "[compress R]").c_str(), &status);
  long axes[2] = {64, 48};
  fits_create_img(f, SHORT_IMG, 2, axes, &status);
  for (const auto& [key, value] : with(test::tan_cards(w), kCamera)) {
    char card[FLEN_CARD];
    std::snprintf(card, sizeof card, "%-8s= %s", key.c_str(), value.c_str());
    fits_write_record(f, card, &status);
  }
  std::vector<short> pixels(64 * 48, 100);
  fits_write_img(f, TSHORT, 1, static_cast<LONGLONG>(pixels.size()), pixels.data(), &status);
  fits_close_file(f, &status);
  ASSERT_EQ(status, 0);
  Result<Header> h = read_header(path);
  ASSERT_TRUE(h.ok()) << h.status().message();
  EXPECT_EQ(h->hdu, 2);
  Result<SolvedImage> s = read_solved_image(path, {});
  ASSERT_TRUE(s.ok()) << s.status().message();
  EXPECT_EQ(s->width, 64);
  EXPECT_EQ(s->pixel_y, 24.5);
  EXPECT_LT(sky_error_arcsec(s.value(), {10.68, 41.27}), 1e-4);
}

// Julian date by Fliegel & Van Flandern (1968), minus 2451545, in seconds.
double seconds_since_j2000(int y, int m, int d, int hh, int mm, double ss) {
  const long jdn = (1461L * (y + 4800 + (m - 14) / 12)) / 4 +
                   (367L * (m - 2 - 12 * ((m - 14) / 12))) / 12 -
                   (3L * ((y + 4900 + (m - 14) / 12) / 100)) / 4 + d - 32075;
  return (static_cast<double>(jdn - 2451545) - 0.5) * 86400.0 + hh * 3600.0 + mm * 60.0 + ss;
}
double seconds_since_j2000(const astro::UtcJd& t) {
  return ((t.jd1 - 2451545.0) + t.jd2) * 86400.0;
}

struct TimeCase {
  Cards cards;
  double expected_s;  // seconds since J2000.0 (JD 2451545.0) of the middle of the exposure
  std::string epoch;
};

TEST(SolvedImage, TheEpochIsTheMiddleOfTheExposure) {
  const TanWcs w = tan_through(83.8, -5.4, 32.5, 24.5, 0.5);
  const double t0 = seconds_since_j2000(2026, 12, 12, 21, 3, 4);
  const std::vector<TimeCase> cases = {
      {{{"DATE-OBS", quoted("2026-12-12T21:03:04")}, {"EXPTIME", "30"}},
       t0 + 15,
       "DATE-OBS + EXPTIME/2"},
      {{{"DATE-OBS", quoted("2026-12-12T21:03:04.123456")}, {"EXPOSURE", "2.5"}},
       t0 + 0.123456 + 1.25,
       "DATE-OBS + EXPOSURE/2"},
      {{{"DATE-OBS", quoted("2026-12-12")}, {"TIME-OBS", quoted("21:03:04.5")}, {"EXPTIME", "1"}},
       t0 + 1.0,
       "DATE-OBS/TIME-OBS + EXPTIME/2"},
      {{{"DATE-OBS", quoted("2026-12-12T21:03:04")}},
       t0,
       "DATE-OBS (no EXPTIME: the start of the exposure is used)"},
      {{{"DATE-OBS", quoted("2026-12-12T21:03:04")},
        {"DATE-AVG", quoted("2026-12-12T21:03:20.25")},
        {"EXPTIME", "30"}},
       t0 + 16.25,
       "DATE-AVG"},
      {{{"MJD-OBS", "61386.876"}, {"EXPTIME", "60"}, {"TIMESYS", quoted("UTC")}},
       (61386.876 + 2400000.5 - 2451545.0) * 86400 + 30,
       "MJD-OBS + EXPTIME/2"},
  };
  for (const TimeCase& c : cases) {
    const std::string path = scratch("time.fits");
    ASSERT_EQ(test::write_fits(path, 64, 48,
                               with(test::tan_cards(w),
                                    with(c.cards, {{"SITELAT", "47.9"}, {"SITELONG", "19.9"}}))),
              "");
    Result<SolvedImage> s = read_solved_image(path, {});
    ASSERT_TRUE(s.ok()) << s.status().message();
    EXPECT_NEAR(seconds_since_j2000(s->mid_utc), c.expected_s, 2e-5) << c.epoch;
    EXPECT_EQ(s->epoch, c.epoch);
  }
}

Status read_with(const Cards& cards, const std::string& name = "bad.fits") {
  const TanWcs w = tan_through(83.8, -5.4, 32.5, 24.5, 0.5);
  const std::string path = scratch(name);
  EXPECT_EQ(test::write_fits(path, 64, 48, with(test::tan_cards(w), cards)), "");
  Result<SolvedImage> s = read_solved_image(path, {});
  return s.ok() ? Status::Ok() : s.status();
}

void expect_error(const Status& s, const std::vector<std::string>& parts) {
  ASSERT_FALSE(s.ok());
  for (const std::string& p : parts)
    EXPECT_NE(s.message().find(p), std::string::npos) << "'" << p << "' not in: " << s.message();
}

TEST(SolvedImage, BadTimesAreRefusedNamingTheKeyword) {
  expect_error(read_with({{"SITELAT", "47.9"}, {"SITELONG", "19.9"}}),
               {"bad.fits", "no DATE-OBS", "add DATE-OBS"});
  expect_error(read_with({{"DATE-OBS", quoted("12/12/26")}}),
               {"bad.fits", "DATE-OBS = '12/12/26'", "DD/MM/YY"});
  expect_error(read_with({{"DATE-OBS", quoted("2026-12-12")}}),
               {"DATE-OBS = '2026-12-12'", "no TIME-OBS"});
  expect_error(read_with({{"DATE-OBS", quoted("2026-13-12T21:03:04")}}), {"DATE-OBS", "bad month"});
  expect_error(read_with({{"DATE-OBS", quoted("2026-12-12T21:03:04")}, {"TIMESYS", quoted("TT")}}),
               {"TIMESYS = 'TT'", "only UTC"});
  expect_error(read_with({{"DATE-OBS", quoted("2026-12-12T21:03:04")}, {"EXPTIME", "-3"}}),
               {"EXPTIME = -3"});
  expect_error(
      read_with({{"DATE-OBS", quoted("2026-12-12T21:03:04")}, {"EXPTIME", quoted("long")}}),
      {"EXPTIME = 'long' is not a number"});
}

TEST(SolvedImage, TheSiteComesFromTheUsualKeywords) {
  struct SiteCase {
    Cards cards;
    double lon, lat, height;
    std::string source;
  };
  // OBSGEO-X/Y/Z of (19.894 E, 47.917 N, 940 m) by the WGS-84 formulas.
  const double a = 6378137.0, f = 1 / 298.257223563, e2 = f * (2 - f);
  const double lat = 47.917 * test::kD, lon = 19.894 * test::kD;
  const double n = a / std::sqrt(1 - e2 * std::sin(lat) * std::sin(lat));
  const std::vector<SiteCase> cases = {
      {{{"SITELAT", "47.917"}, {"SITELONG", "19.894"}, {"SITEELEV", "940"}},
       19.894,
       47.917,
       940,
       "SITELAT/SITELONG, height SITEELEV"},
      {{{"SITELAT", quoted("+47 55 01.2")}, {"SITELONG", quoted("-70:44:11")}},
       -(70 + 44 / 60.0 + 11 / 3600.0),
       47 + 55 / 60.0 + 1.2 / 3600,
       0,
       "SITELAT/SITELONG, no height keyword (0 m)"},
      {{{"SITELAT", quoted("+31:40:51.4")},
        {"SITELONG", quoted("+110:52:39.0") + " / LONGITUDE, DEGREES WEST"}},
       -(110 + 52 / 60.0 + 39 / 3600.0),
       31 + 40 / 60.0 + 51.4 / 3600,
       0,
       "SITELAT/SITELONG (longitude west positive, from its comment), no height keyword (0 m)"},
      {{{"OBSGEO-B", "-30.2407"}, {"OBSGEO-L", "289.2634"}, {"OBSGEO-H", "2715"}},
       289.2634 - 360,
       -30.2407,
       2715,
       "OBSGEO-B/OBSGEO-L, height OBSGEO-H"},
      {{{"OBSGEO-X", number((n + 940) * std::cos(lat) * std::cos(lon))},
        {"OBSGEO-Y", number((n + 940) * std::cos(lat) * std::sin(lon))},
        {"OBSGEO-Z", number((n * (1 - e2) + 940) * std::sin(lat))}},
       19.894,
       47.917,
       940,
       "OBSGEO-X/Y/Z"},
      {{{"LAT-OBS", "19.8207"}, {"LONG-OBS", "-155.4681"}, {"ALT-OBS", "4205"}},
       -155.4681,
       19.8207,
       4205,
       "LAT-OBS/LONG-OBS, height ALT-OBS"},
  };
  for (const SiteCase& c : cases) {
    const TanWcs w = tan_through(83.8, -5.4, 32.5, 24.5, 0.5);
    const std::string path = scratch("site.fits");
    ASSERT_EQ(test::write_fits(path, 64, 48,
                               with(test::tan_cards(w),
                                    with(c.cards, {{"DATE-OBS", quoted("2026-12-12T21:03:04")}}))),
              "");
    Result<SolvedImage> s = read_solved_image(path, {});
    ASSERT_TRUE(s.ok()) << s.status().message();
    ASSERT_TRUE(s->site.has_value()) << c.source;
    EXPECT_NEAR(s->site->longitude_rad / units::kDeg, c.lon, 1e-9) << c.source;
    EXPECT_NEAR(s->site->latitude_rad / units::kDeg, c.lat, 1e-9) << c.source;
    EXPECT_NEAR(s->site->height_m, c.height, 1e-4) << c.source;
    EXPECT_EQ(s->site_source, c.source);
  }
  // No site at all: read, without one (the command line asks for --lat/--lon then).
  Status none = read_with({{"DATE-OBS", quoted("2026-12-12T21:03:04")}}, "nosite.fits");
  EXPECT_TRUE(none.ok()) << none.message();
  expect_error(read_with({{"DATE-OBS", quoted("2026-12-12T21:03:04")}, {"SITELAT", "47.9"}}),
               {"bad.fits", "has SITELAT but not SITELONG", "--lat and --lon"});
  expect_error(
      read_with(
          {{"DATE-OBS", quoted("2026-12-12T21:03:04")}, {"SITELAT", "97.9"}, {"SITELONG", "19"}}),
      {"SITELAT/SITELONG = 97.9, 19"});
  expect_error(read_with({{"DATE-OBS", quoted("2026-12-12T21:03:04")},
                          {"SITELAT", quoted("north")},
                          {"SITELONG", "19"}}),
               {"SITELAT = 'north' is not an angle"});
}

TEST(SolvedImage, UnsolvedAndDamagedFilesAreRefusedNamingTheFile) {
  const std::string unsolved = scratch("unsolved.fits");
  ASSERT_EQ(test::write_fits(unsolved, 64, 48, kCamera), "");
  Result<SolvedImage> s = read_solved_image(unsolved, {});
  expect_error(s.status(),
               {"unsolved.fits", "no celestial WCS", "not plate-solved", "solve-field"});

  // A linear (pixel) WCS is not a celestial one.
  ASSERT_EQ(
      test::write_fits(unsolved, 64, 48,
                       with(kCamera, {{"CTYPE1", quoted("LINEAR")}, {"CTYPE2", quoted("LINEAR")}})),
      "");
  expect_error(read_solved_image(unsolved, {}).status(), {"CTYPE1 = 'LINEAR'", "not plate-solved"});

  const TanWcs w = tan_through(83.8, -5.4, 32.5, 24.5, 0.5);
  expect_error(read_with(with(kCamera, {{"PLTSOLVD", "F"}})), {"PLTSOLVD = F", "solver failed"});
  expect_error(read_with(with(kCamera, {{"RADESYS", quoted("FK4")}, {"EQUINOX", "1950."}})),
               {"RADESYS = 'FK4'", "EQUINOX = 1950", "J2000"});
  expect_error(read_with(with(kCamera, {{"EQUINOX", "2026.95"}})), {"'FK5', EQUINOX = 2026.95"});
  EXPECT_TRUE(read_with(with(kCamera, {{"RADESYS", quoted("FK5")}, {"EQUINOX", "2000."}})).ok());
  EXPECT_TRUE(read_with(with(kCamera, {{"RADESYS", quoted("ICRS")}})).ok());

  // A .wcs-like file without the camera's keywords says to use the .new file.
  const std::string wcs_only = scratch("field.wcs");
  ASSERT_EQ(test::write_fits(wcs_only, 0, 0,
                             with(test::tan_cards(w), {{"IMAGEW", "64"}, {"IMAGEH", "48"}})),
            "");
  expect_error(read_solved_image(wcs_only, {}).status(), {"field.wcs", "no DATE-OBS", ".new"});
  ASSERT_EQ(test::write_fits(wcs_only, 0, 0, with(test::tan_cards(w), kCamera)), "");
  expect_error(read_solved_image(wcs_only, {}).status(),
               {"no NAXIS1 (nor IMAGEW)", "--axis-pixel"});

  // Not FITS at all, a truncated header, a missing file.
  const std::string junk = scratch("junk.fits");
  std::ofstream(junk) << "this is a JPEG, honestly\n";
  expect_error(read_solved_image(junk, {}).status(), {"junk.fits", "cannot be read as FITS"});
  const std::string cut = scratch("cut.fits");
  {
    const std::string good = scratch("good.fits");
    ASSERT_EQ(test::write_fits(good, 64, 48, with(test::tan_cards(w), kCamera)), "");
    std::ifstream in(good, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::ofstream(cut, std::ios::binary) << bytes.substr(0, 1000);
  }
  expect_error(read_solved_image(cut, {}).status(), {"cut.fits", "FITS"});
  expect_error(read_solved_image(scratch("absent.fits"), {}).status(),
               {"absent.fits", "cannot be read as FITS"});
}

}  // namespace
}  // namespace plumb::fits
