// End-to-end tests of `plumb pointing fit | solve | horizon` on synthetic files. The readings
// are made here from Eq. 45 (the ideal mount, independent of src/mount) turned by fixed sensor
// attitudes, with a small deterministic perturbation standing in for noise.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <vector>

#include "cli/test_support.h"
#include "core/units.h"
#include "io/csv.h"

namespace {

using plumb::units::kDeg;
using plumb::units::kPi;
constexpr double kLat = 47.9;

using Vec = std::array<double, 3>;
using Mat = std::array<Vec, 3>;

// Row vector times matrix.
Vec mul(const Vec& v, const Mat& m) {
  Vec r{0, 0, 0};
  for (int j = 0; j < 3; ++j)
    for (int k = 0; k < 3; ++k) r[j] += v[k] * m[k][j];
  return r;
}

// A fixed rotation: about x by 0.4, then about z by 1.1 (row-vector convention).
Mat attitude(double ax, double az) {
  const double c1 = std::cos(ax), s1 = std::sin(ax), c2 = std::cos(az), s2 = std::sin(az);
  const Mat rx{{{1, 0, 0}, {0, c1, s1}, {0, -s1, c1}}};
  const Mat rz{{{c2, s2, 0}, {-s2, c2, 0}, {0, 0, 1}}};
  Mat m{};
  for (int i = 0; i < 3; ++i) m[i] = mul(rx[i], rz);
  return m;
}

const Mat kTube = attitude(0.4, 1.1);
const Mat kHour = attitude(-0.2, 0.3);

// Eq. 45 and the hour-axis reading (cos φ cos τ, cos φ sin τ, sin φ).
Vec tube(double tau, double delta) {
  const double p = kLat * kDeg;
  const Vec u{std::cos(p) * std::cos(tau) * std::cos(delta) + std::sin(p) * std::sin(delta),
              std::cos(p) * std::sin(tau),
              -std::cos(p) * std::cos(tau) * std::sin(delta) + std::sin(p) * std::cos(delta)};
  return mul(u, kTube);
}
Vec hour(double tau) {
  const double p = kLat * kDeg;
  return mul(Vec{std::cos(p) * std::cos(tau), std::cos(p) * std::sin(tau), std::sin(p)}, kHour);
}

double wiggle(int k, int axis) { return 2e-5 * std::sin(12.9898 * k + 78.233 * axis); }

std::string dir() {
  static std::string d = [] {
    std::string path = std::string(PLUMB_BINARY_DIR) + "/pointing_cmd_test";
    std::system(("mkdir -p " + path).c_str());
    return path;
  }();
  return d;
}

void write(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

std::string slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

// Runs plumb with `args`; returns the exit status, stdout+stderr in *out.
int plumb(const std::string& args, std::string* out) {
  return plumb::cli::test::run_plumb(args, out);
}

std::string obs_csv(bool with_hour) {
  std::string s = std::string("ha_deg,dec_deg,ax,ay,az") + (with_hour ? ",hx,hy,hz" : "") + "\n";
  int k = 0;
  for (double ha : {-75.0, -40.0, -10.0, 20.0, 55.0, 80.0})
    for (double dec : {-20.0, 15.0, 50.0, 130.0}) {
      const Vec a = tube(ha * kDeg, dec * kDeg);
      char line[400];
      std::snprintf(line, sizeof line, "%.6f,%.6f,%.9f,%.9f,%.9f", ha, dec, a[0] + wiggle(k, 0),
                    a[1] + wiggle(k, 1), a[2] + wiggle(k, 2));
      s += line;
      if (with_hour) {
        const Vec h = hour(ha * kDeg);
        std::snprintf(line, sizeof line, ",%.9f,%.9f,%.9f", h[0] + wiggle(k, 3),
                      h[1] + wiggle(k, 4), h[2] + wiggle(k, 5));
        s += line;
      }
      s += "\n";
      ++k;
    }
  return s;
}

TEST(PointingCmd, FitThenSolveRecoversHeldOutPositions) {
  write(dir() + "/obs.csv", obs_csv(true));
  std::string out;
  ASSERT_EQ(plumb("pointing fit --latitude 47.9 --obs " + dir() + "/obs.csv --out " + dir() +
                      "/model.json",
                  &out),
            0)
      << out;
  EXPECT_NE(out.find("local vertical"), std::string::npos) << out;
  EXPECT_NE(out.find("residual: RMS"), std::string::npos);
  EXPECT_NE(slurp(dir() + "/model.json").find("\"plumb-mount-model\""), std::string::npos);

  // Held-out positions, both sides of the pier, with a passed-through column.
  std::string in = "id,ax,ay,az,hx,hy,hz\n";
  const double truth[][2] = {{-60, 30}, {5, -10}, {35, 70}, {-25, 140}, {70, 10}};
  for (int k = 0; k < 5; ++k) {
    const Vec a = tube(truth[k][0] * kDeg, truth[k][1] * kDeg), h = hour(truth[k][0] * kDeg);
    char line[300];
    std::snprintf(line, sizeof line, "p%d,%.9f,%.9f,%.9f,%.9f,%.9f,%.9f\n", k, a[0], a[1], a[2],
                  h[0], h[1], h[2]);
    in += line;
  }
  write(dir() + "/in.csv", in);
  ASSERT_EQ(plumb("pointing solve --model " + dir() + "/model.json --in " + dir() +
                      "/in.csv --out " + dir() + "/solved.csv",
                  &out),
            0)
      << out;
  // Its comment comes before the header, so CSV tools that take line 2 as a row read it.
  EXPECT_EQ(slurp(dir() + "/solved.csv").rfind("# plumb pointing solve --model ", 0), 0u);
  EXPECT_EQ(plumb::cli::test::comment_after_header(dir() + "/solved.csv"), "");
  plumb::io::CsvTable t = plumb::io::read_csv(dir() + "/solved.csv");
  ASSERT_EQ(t.rows(), 5u);
  const size_t ha = t.require("ha_deg"), dec = t.require("dec_deg"), flag = t.require("flag"),
               id = t.require("id"), sigma = t.require("sigma_arcsec");
  t.require("alt_deg");
  for (size_t r = 0; r < 5; ++r) {
    EXPECT_EQ(t.text(r, id), "p" + std::to_string(r));
    EXPECT_EQ(t.text(r, flag), "ok");
    EXPECT_NEAR(t.number(r, ha), truth[r][0], 0.01) << r;
    EXPECT_NEAR(t.number(r, dec), truth[r][1], 0.01) << r;
    EXPECT_GT(t.number(r, sigma), 0);
  }
}

TEST(PointingCmd, TubeOnlyIsAmbiguousWithoutAHint) {
  write(dir() + "/obs_tube.csv", obs_csv(false));
  std::string out;
  ASSERT_EQ(plumb("pointing fit --latitude 47.9 --obs " + dir() + "/obs_tube.csv --out " + dir() +
                      "/model_tube.json",
                  &out),
            0)
      << out;
  const Vec a = tube(30 * kDeg, 20 * kDeg);
  char text[300];
  std::snprintf(text, sizeof text, "ax,ay,az,ha_hint_deg\n%.9f,%.9f,%.9f,25\n", a[0], a[1], a[2]);
  write(dir() + "/hint.csv", text);
  std::snprintf(text, sizeof text, "ax,ay,az\n%.9f,%.9f,%.9f\n", a[0], a[1], a[2]);
  write(dir() + "/nohint.csv", text);
  ASSERT_EQ(plumb("pointing solve --model " + dir() + "/model_tube.json --in " + dir() +
                      "/nohint.csv --out " + dir() + "/nohint_out.csv",
                  &out),
            0);
  plumb::io::CsvTable t = plumb::io::read_csv(dir() + "/nohint_out.csv");
  EXPECT_EQ(t.text(0, t.require("flag")), "ambiguous");
  ASSERT_EQ(plumb("pointing solve --model " + dir() + "/model_tube.json --in " + dir() +
                      "/hint.csv --out " + dir() + "/hint_out.csv",
                  &out),
            0);
  t = plumb::io::read_csv(dir() + "/hint_out.csv");
  EXPECT_EQ(t.text(0, t.require("flag")), "ok");
  EXPECT_NEAR(t.number(0, t.require("ha_deg")), 30, 0.01);
  EXPECT_NEAR(t.number(0, t.require("dec_deg")), 20, 0.01);
}

TEST(PointingCmd, HorizonWithHysteresis) {
  write(dir() + "/obs_h.csv", obs_csv(true));
  std::string out;
  ASSERT_EQ(plumb("pointing fit --latitude 47.9 --obs " + dir() + "/obs_h.csv --out " + dir() +
                      "/model_h.json",
                  &out),
            0);
  // Going down through the horizon on the meridian's west side and back up: altitudes from
  // sin h = sin φ sin δ + cos φ cos δ cos τ at δ = 0.
  std::string in = "ax,ay,az\n";
  for (double ha : {60.0, 75.0, 85.0, 75.0, 70.0, 60.0}) {
    const Vec a = tube(ha * kDeg, 0);
    char line[200];
    std::snprintf(line, sizeof line, "%.9f,%.9f,%.9f\n", a[0], a[1], a[2]);
    in += line;
  }
  write(dir() + "/track.csv", in);
  ASSERT_EQ(plumb("pointing horizon --model " + dir() + "/model_h.json --in " + dir() +
                      "/track.csv --limit 8 --hysteresis 2 --out " + dir() + "/track_out.csv",
                  &out),
            0)
      << out;
  EXPECT_EQ(slurp(dir() + "/track_out.csv").rfind("# limit 8 deg", 0), 0u);
  EXPECT_EQ(plumb::cli::test::comment_after_header(dir() + "/track_out.csv"), "");
  plumb::io::CsvTable t = plumb::io::read_csv(dir() + "/track_out.csv");
  const size_t alt = t.require("alt_deg"), v = t.require("violated");
  const double expected_alt_75 = std::asin(std::cos(kLat * kDeg) * std::cos(75 * kDeg)) / kDeg;
  EXPECT_NEAR(t.number(1, alt), expected_alt_75, 0.01);     // ≈ 10.0°
  const char* expected[] = {"0", "0", "1", "1", "0", "0"};  // 75° back up: 10.0 < 8 + 2 + 3σ
  for (size_t r = 0; r < 6; ++r)
    EXPECT_EQ(t.text(r, v), expected[r]) << r << " " << t.number(r, alt);
}

// --cal / --cal-hour: the readings are raw (counts with an offset) and are calibrated first.
// The calibration here is a pure pre-scale, (raw − offset)/scale, so the calibrated readings
// are exactly those of obs_csv and the fitted model must solve the calibrated test rows.
TEST(PointingCmd, FitCalibratesRawReadings) {
  const std::string cal =
      "{\"format\": \"plumb-calibration\", \"version\": 1, \"prescale\": {\"offset\": [3, -2, 5], "
      "\"scale\": [256, 256, 256]}, \"tables\": null, \"thermal\": null, \"affine\": {\"A\": "
      "{\"xx\": 0, \"yy\": 0, \"zz\": 0, \"xy\": 0, \"xz\": 0, \"yz\": 0}, \"d\": [0, 0, 0]}}";
  write(dir() + "/cal.json", cal);
  std::string raw = "ha_deg,dec_deg,ax,ay,az,hx,hy,hz\n";
  for (double ha : {-70.0, -30.0, 10.0, 45.0, 75.0})
    for (double dec : {-15.0, 25.0, 60.0, 120.0}) {
      const Vec a = tube(ha * kDeg, dec * kDeg), h = hour(ha * kDeg);
      char line[400];
      std::snprintf(line, sizeof line, "%g,%g,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f\n", ha, dec,
                    256 * a[0] + 3, 256 * a[1] - 2, 256 * a[2] + 5, 256 * h[0] + 3, 256 * h[1] - 2,
                    256 * h[2] + 5);
      raw += line;
    }
  write(dir() + "/raw_obs.csv", raw);
  std::string out;
  ASSERT_EQ(
      plumb("pointing fit --latitude 47.9 --obs " + dir() + "/raw_obs.csv --cal " + dir() +
                "/cal.json --cal-hour " + dir() + "/cal.json --out " + dir() + "/model_cal.json",
            &out),
      0)
      << out;
  const Vec a = tube(-50 * kDeg, 40 * kDeg), h = hour(-50 * kDeg);
  char text[300];
  std::snprintf(text, sizeof text, "ax,ay,az,hx,hy,hz\n%.9f,%.9f,%.9f,%.9f,%.9f,%.9f\n", a[0], a[1],
                a[2], h[0], h[1], h[2]);
  write(dir() + "/cal_in.csv", text);
  ASSERT_EQ(plumb("pointing solve --model " + dir() + "/model_cal.json --in " + dir() +
                      "/cal_in.csv --out " + dir() + "/cal_out.csv",
                  &out),
            0)
      << out;
  plumb::io::CsvTable t = plumb::io::read_csv(dir() + "/cal_out.csv");
  EXPECT_EQ(t.text(0, t.require("flag")), "ok");
  EXPECT_NEAR(t.number(0, t.require("ha_deg")), -50, 1e-3);
  EXPECT_NEAR(t.number(0, t.require("dec_deg")), 40, 1e-3);
  // Without --cal the same raw file is refused, naming the first row.
  EXPECT_EQ(plumb("pointing fit --latitude 47.9 --obs " + dir() + "/raw_obs.csv --out " + dir() +
                      "/x.json",
                  &out),
            1);
  EXPECT_NE(out.find("raw_obs.csv:2"), std::string::npos) << out;
  EXPECT_NE(out.find("--cal"), std::string::npos) << out;
}

// References from astrometry: the simulator turns the true mechanical angles into J2000 places
// and UTCs (eraAtoc13), the fit turns them back (eraAtco13); held-out readings then solve to the
// simulator's truth within the reported uncertainty.
TEST(PointingCmd, AstrometricReferencesEndToEnd) {
  std::string out;
  const std::string site = "--site 19.894,47.9,940";
  ASSERT_EQ(plumb("pointing simulate --kind obs --count 30 --seed 5 " + site + " --out " + dir() +
                      "/astro_obs.csv",
                  &out),
            0)
      << out;
  EXPECT_EQ(plumb::cli::test::comment_after_header(dir() + "/astro_obs.csv"), "");
  plumb::io::CsvTable obs = plumb::io::read_csv(dir() + "/astro_obs.csv");
  obs.require("ra_j2000_deg");
  obs.require("utc");
  ASSERT_EQ(plumb("pointing fit --latitude 47.9 --obs " + dir() + "/astro_obs.csv " + site +
                      " --out " + dir() + "/astro_model.json",
                  &out),
            0)
      << out;
  ASSERT_EQ(plumb("pointing simulate --kind readings --count 300 --seed 6 --noise-g 2e-4 --out " +
                      dir() + "/astro_rd.csv",
                  &out),
            0);
  ASSERT_EQ(plumb("pointing solve --model " + dir() + "/astro_model.json --noise-g 2e-4 --in " +
                      dir() + "/astro_rd.csv --out " + dir() + "/astro_solved.csv",
                  &out),
            0)
      << out;
  plumb::io::CsvTable t = plumb::io::read_csv(dir() + "/astro_solved.csv");
  const size_t ha = t.require("ha_deg"), dec = t.require("dec_deg"), th = t.require("true_ha_deg"),
               td = t.require("true_dec_deg"), sg = t.require("sigma_arcsec"),
               flag = t.require("flag");
  double e2 = 0, s2 = 0;
  int n = 0;
  for (size_t r = 0; r < t.rows(); ++r) {
    if (t.text(r, flag) != "ok") continue;
    double dh = std::remainder(t.number(r, ha) - t.number(r, th), 360.0);
    dh *= std::cos(t.number(r, td) * kDeg);
    const double dd = std::remainder(t.number(r, dec) - t.number(r, td), 360.0);
    e2 += (dh * dh + dd * dd) * 3600 * 3600;
    s2 += t.number(r, sg) * t.number(r, sg);
    ++n;
  }
  ASSERT_GT(n, 290);
  // The fitted model adds its own error to the reading noise: within 1.3 × the predicted σ.
  EXPECT_LT(std::sqrt(e2 / n), 1.3 * std::sqrt(s2 / n));
  EXPECT_GT(std::sqrt(e2 / n), 0.7 * std::sqrt(s2 / n));
}

TEST(PointingCmd, BadInputNamesFileAndLine) {
  std::string out;
  write(dir() + "/nocol.csv", "ha_deg,dec_deg,ax,ay\n1,2,0,0\n");
  EXPECT_EQ(
      plumb("pointing fit --latitude 47.9 --obs " + dir() + "/nocol.csv --out " + dir() + "/x.json",
            &out),
      1);
  EXPECT_NE(out.find("nocol.csv"), std::string::npos) << out;
  EXPECT_NE(out.find("az"), std::string::npos) << out;

  std::string text = obs_csv(false);
  text.replace(text.find("\n", text.find("\n") + 1) + 1, 3, "nan");  // row 2's ha_deg
  write(dir() + "/nan.csv", text);
  EXPECT_EQ(
      plumb("pointing fit --latitude 47.9 --obs " + dir() + "/nan.csv --out " + dir() + "/x.json",
            &out),
      1);
  EXPECT_NE(out.find("nan.csv:3"), std::string::npos) << out;

  write(dir() + "/raw.csv", "ha_deg,dec_deg,ax,ay,az\n0,0,100,200,300\n");
  EXPECT_EQ(
      plumb("pointing fit --latitude 47.9 --obs " + dir() + "/raw.csv --out " + dir() + "/x.json",
            &out),
      1);
  EXPECT_NE(out.find("raw.csv:2"), std::string::npos) << out;

  write(dir() + "/astro.csv", "ra_j2000_deg,dec_j2000_deg,utc,ax,ay,az\n10,20,yesterday,0,0,1\n");
  EXPECT_EQ(plumb("pointing fit --latitude 47.9 --obs " + dir() +
                      "/astro.csv --site 19,47.9,900 "
                      "--out " +
                      dir() + "/x.json",
                  &out),
            1);
  EXPECT_NE(out.find("astro.csv:2"), std::string::npos) << out;
  EXPECT_NE(out.find("utc"), std::string::npos) << out;
  EXPECT_EQ(
      plumb("pointing fit --latitude 47.9 --obs " + dir() + "/astro.csv --out " + dir() + "/x.json",
            &out),
      1);
  EXPECT_NE(out.find("--site"), std::string::npos) << out;

  write(dir() + "/bad_model.json", "{\"format\": \"plumb-mount-model\", \"version\": 7}");
  write(dir() + "/one.csv", "ax,ay,az\n0,0,1\n");
  EXPECT_EQ(plumb("pointing solve --model " + dir() + "/bad_model.json --in " + dir() +
                      "/one.csv --out " + dir() + "/o.csv",
                  &out),
            1);
  EXPECT_NE(out.find("bad_model.json"), std::string::npos) << out;
  EXPECT_NE(out.find("version"), std::string::npos) << out;
  // Nothing was written.
  EXPECT_EQ(slurp(dir() + "/o.csv"), "");
}

}  // namespace

namespace {

// ---- plumb pointing refs: references from plate-solved FITS images ----
//
// The FITS files are written here byte by byte (FITS Standard 4.0, Sec. 3-4: 80-character
// header records in 2880-byte blocks, then big-endian 16-bit pixels), independently of the
// cfitsio that plumb reads them with; their WCS is a TAN projection written from the gnomonic
// formulas, with the image centre far from the reference pixel.

namespace refs {

using Cards = std::vector<std::pair<std::string, std::string>>;

std::string card(const std::string& key, const std::string& value) {
  char b[81];
  // Fixed format: a string starts in column 11, a number ends in column 30.
  if (!value.empty() && value[0] == '\'')
    std::snprintf(b, sizeof b, "%-8s= %-70s", key.c_str(), value.c_str());
  else
    std::snprintf(b, sizeof b, "%-8s= %20s%50s", key.c_str(), value.c_str(), "");
  return std::string(b, 80);
}

void write_fits(const std::string& path, int width, int height, const Cards& cards) {
  std::string h = card("SIMPLE", "T") + card("BITPIX", "16") + card("NAXIS", "2") +
                  card("NAXIS1", std::to_string(width)) + card("NAXIS2", std::to_string(height));
  for (const auto& [k, v] : cards) h += card(k, v);
  h += std::string("END") + std::string(77, ' ');
  h.resize((h.size() + 2879) / 2880 * 2880, ' ');
  std::string data(static_cast<size_t>(width) * height * 2, '\0');
  for (size_t i = 1; i < data.size(); i += 2) data[i] = static_cast<char>(50 + (i / 2) % 13);
  data.resize((data.size() + 2879) / 2880 * 2880, '\0');
  std::ofstream(path, std::ios::binary) << h << data;
}

std::string num(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%.15g", v);
  return b;
}
std::string str(const std::string& s) { return "'" + s + "'"; }

// A TAN WCS that puts (ra, dec) at the centre of a 96 x 64 image, the tangent point 2° away
// in declination (gnomonic projection, Calabretta & Greisen 2002 Sec. 5.1.3), 15"/px,
// rotated 20°, east to the left.
Cards tan_wcs(double ra, double dec) {
  const double dec0 = dec > 0 ? dec - 2 : dec + 2, ra0 = ra;
  const double a = (ra - ra0) * kDeg, d = dec * kDeg, d0 = dec0 * kDeg;
  const double cosc = std::sin(d0) * std::sin(d) + std::cos(d0) * std::cos(d) * std::cos(a);
  const double xi = std::cos(d) * std::sin(a) / cosc / kDeg;
  const double eta =
      (std::cos(d0) * std::sin(d) - std::sin(d0) * std::cos(d) * std::cos(a)) / cosc / kDeg;
  const double s = 15.0 / 3600, r = 20 * kDeg;
  const double cd[2][2] = {{-s * std::cos(r), s * std::sin(r)}, {s * std::sin(r), s * std::cos(r)}};
  const double det = cd[0][0] * cd[1][1] - cd[0][1] * cd[1][0];
  const double u = (cd[1][1] * xi - cd[0][1] * eta) / det;
  const double v = (-cd[1][0] * xi + cd[0][0] * eta) / det;
  return {{"CTYPE1", str("RA---TAN")}, {"CTYPE2", str("DEC--TAN")}, {"CRPIX1", num(48.5 - u)},
          {"CRPIX2", num(32.5 - v)},   {"CRVAL1", num(ra0)},        {"CRVAL2", num(dec0)},
          {"CD1_1", num(cd[0][0])},    {"CD1_2", num(cd[0][1])},    {"CD2_1", num(cd[1][0])},
          {"CD2_2", num(cd[1][1])},    {"RADESYS", str("ICRS")}};
}

// "2026-12-12T19:02:00.000Z" minus `s` seconds (within the day), as DATE-OBS writes it.
std::string earlier(const std::string& utc, double s) {
  int h, m;
  double sec;
  std::sscanf(utc.c_str() + 11, "%d:%d:%lf", &h, &m, &sec);
  const double t = h * 3600 + m * 60 + sec - s;
  char b[40];
  std::snprintf(b, sizeof b, "%sT%02d:%02d:%06.3f", utc.substr(0, 10).c_str(),
                static_cast<int>(t / 3600), static_cast<int>(std::fmod(t, 3600) / 60),
                std::fmod(t, 60));
  return b;
}

std::filesystem::path scratch(const std::string& name) {
  return plumb::cli::test::scratch("pointing_refs", name);
}

}  // namespace refs

// Round trip: simulated astrometric references (J2000 centre + UTC) become solved FITS images;
// `refs` reads them back (centre to 1e-6", epoch to the millisecond), and its refs.csv, with
// the same sensor readings, fits the same mount model as the J2000 references converted by
// `fit` itself.
TEST(PointingRefs, FitsImagesGiveTheSameReferencesAsTheirJ2000Places) {
  const std::filesystem::path d = refs::scratch("roundtrip");
  std::string out;
  const std::string site = "--site 19.894,47.9,940";
  ASSERT_EQ(plumb("pointing simulate --kind obs --count 16 --seed 9 " + site + " --out " +
                      (d / "sim.csv").string(),
                  &out),
            0)
      << out;
  plumb::io::CsvTable sim = plumb::io::read_csv((d / "sim.csv").string());
  const size_t c_ra = sim.require("ra_j2000_deg"), c_dec = sim.require("dec_j2000_deg"),
               c_utc = sim.require("utc");
  std::string files;
  for (size_t r = 0; r < sim.rows(); ++r) {
    refs::Cards c = refs::tan_wcs(sim.number(r, c_ra), sim.number(r, c_dec));
    const double exptime = r % 2 ? 30 : 7.5;
    c.push_back({"DATE-OBS", refs::str(refs::earlier(sim.text(r, c_utc), exptime / 2))});
    c.push_back({"EXPTIME", refs::num(exptime)});
    c.push_back({"SITELAT", refs::str("+47 54 00")});
    c.push_back({"SITELONG", "19.894"});
    c.push_back({"SITEELEV", "940"});
    const std::string f = (d / ("img" + std::to_string(r) + ".fits")).string();
    refs::write_fits(f, 96, 64, c);
    files += " " + f;
  }
  ASSERT_EQ(plumb("pointing refs --fits" + files + " --out " + (d / "refs.csv").string(), &out), 0)
      << out;
  EXPECT_NE(out.find("DATE-OBS + EXPTIME/2"), std::string::npos) << out;
  EXPECT_NE(out.find("ms per image"), std::string::npos) << out;
  EXPECT_EQ(plumb::cli::test::comment_after_header((d / "refs.csv").string()), "");
  plumb::io::CsvTable got = plumb::io::read_csv((d / "refs.csv").string());
  ASSERT_EQ(got.rows(), sim.rows());
  double worst = 0;
  for (size_t r = 0; r < sim.rows(); ++r) {
    const double dra =
        std::remainder(got.number(r, got.require("ra_j2000_deg")) - sim.number(r, c_ra), 360.0) *
        std::cos(sim.number(r, c_dec) * kDeg);
    const double ddec = got.number(r, got.require("dec_j2000_deg")) - sim.number(r, c_dec);
    worst = std::max(worst, std::hypot(dra, ddec) * 3600);
    EXPECT_EQ(got.text(r, got.require("utc")), sim.text(r, c_utc));
    EXPECT_NEAR(got.number(r, got.require("site_lat_deg")), 47.9, 1e-12);
    EXPECT_NEAR(got.number(r, got.require("pixel_x")), 48.5, 0);
    EXPECT_NEAR(got.number(r, got.require("scale_arcsec")), 15.0 * std::pow(std::cos(2 * kDeg), 2),
                0.05);
  }
  std::printf("refs round trip: worst centre error %.2e arcsec over %zu images\n", worst,
              sim.rows());
  EXPECT_LT(worst, 1e-6);

  // refs.csv + the readings (same rows) is a fit input; no --site needed.
  std::string obs = "ha_deg,dec_deg,utc,pier,ax,ay,az,hx,hy,hz\n";
  for (size_t r = 0; r < sim.rows(); ++r) {
    obs += got.text(r, got.require("ha_deg")) + "," + got.text(r, got.require("dec_deg")) + "," +
           got.text(r, got.require("utc")) + "," + sim.text(r, sim.require("pier"));
    for (const char* c : {"ax", "ay", "az", "hx", "hy", "hz"})
      obs += "," + sim.text(r, sim.require(c));
    obs += "\n";
  }
  write((d / "obs.csv").string(), obs);
  ASSERT_EQ(plumb("pointing fit --latitude 47.9 --obs " + (d / "obs.csv").string() + " --out " +
                      (d / "from_refs.json").string(),
                  &out),
            0)
      << out;
  ASSERT_EQ(plumb("pointing fit --latitude 47.9 --obs " + (d / "sim.csv").string() + " " + site +
                      " --out " + (d / "from_j2000.json").string(),
                  &out),
            0)
      << out;
  const auto a = nlohmann::json::parse(slurp((d / "from_refs.json").string()));
  const auto b = nlohmann::json::parse(slurp((d / "from_j2000.json").string()));
  int compared = 0;
  for (const auto& [name, term] : b["terms"].items()) {
    // The epochs agree to 1 ms (15 mas of hour angle): the terms to well below 0.01".
    EXPECT_NEAR(a["terms"][name]["value_rad"].get<double>(), term["value_rad"].get<double>(),
                0.01 * plumb::units::kArcsec)
        << name;
    ++compared;
  }
  EXPECT_GE(compared, 6);
}

TEST(PointingRefs, BadImagesFailTheRunOrAreSkippedOnRequest) {
  const std::filesystem::path d = refs::scratch("bad");
  refs::Cards camera = {{"DATE-OBS", refs::str("2026-12-12T21:03:04.25")},
                        {"EXPTIME", "10"},
                        {"SITELAT", "47.9"},
                        {"SITELONG", "19.894"}};
  refs::Cards good = refs::tan_wcs(83.82, 22.01);
  good.insert(good.end(), camera.begin(), camera.end());
  refs::write_fits((d / "good.fits").string(), 96, 64, good);
  refs::write_fits((d / "unsolved.fits").string(), 96, 64, camera);
  refs::Cards nodate = refs::tan_wcs(83.82, 22.01);
  nodate.push_back({"SITELAT", "47.9"});
  nodate.push_back({"SITELONG", "19.894"});
  refs::write_fits((d / "nodate.fits").string(), 96, 64, nodate);
  write((d / "corrupt.fits").string(), "SIMPLE  =                    T / but then nothing\n");
  refs::Cards nosite = refs::tan_wcs(83.82, 22.01);
  nosite.push_back({"DATE-OBS", refs::str("2026-12-12T21:03:04")});
  refs::write_fits((d / "nosite.fits").string(), 96, 64, nosite);

  const std::string out_csv = (d / "refs.csv").string();
  write(out_csv, "previous,content\n");
  struct Case {
    std::string file;
    std::vector<std::string> says;
  };
  const std::vector<Case> cases = {
      {"unsolved.fits", {"unsolved.fits", "no celestial WCS", "not plate-solved"}},
      {"nodate.fits", {"nodate.fits", "no DATE-OBS", "add DATE-OBS"}},
      {"corrupt.fits", {"corrupt.fits", "cannot be read as FITS"}},
      {"nosite.fits", {"nosite.fits", "no site", "--lat and --lon"}},
  };
  std::string out;
  for (const Case& c : cases) {
    EXPECT_EQ(plumb("pointing refs --fits " + (d / "good.fits").string() + " " +
                        (d / c.file).string() + " --out " + out_csv,
                    &out),
              1)
        << out;
    for (const std::string& s : c.says)
      EXPECT_NE(out.find(s), std::string::npos) << s << "\n" << out;
    EXPECT_NE(out.find("nothing written; --skip-bad"), std::string::npos) << out;
    EXPECT_EQ(slurp(out_csv), "previous,content\n");  // untouched: no partial refs.csv
  }
  // With --skip-bad the good image is written and the others are listed.
  std::string all;
  for (const char* f : {"unsolved.fits", "good.fits", "nodate.fits", "corrupt.fits", "nosite.fits"})
    all += " " + (d / f).string();
  ASSERT_EQ(plumb("pointing refs --skip-bad --fits" + all + " --out " + out_csv, &out), 0) << out;
  EXPECT_NE(out.find("1 reference(s) written"), std::string::npos) << out;
  EXPECT_NE(out.find("4 skipped"), std::string::npos) << out;
  plumb::io::CsvTable t = plumb::io::read_csv(out_csv);
  ASSERT_EQ(t.rows(), 1u);
  EXPECT_EQ(t.text(0, t.require("file")), (d / "good.fits").string());
  EXPECT_EQ(t.text(0, t.require("utc")), "2026-12-12T21:03:09.250Z");
  EXPECT_NEAR(t.number(0, t.require("ra_j2000_deg")), 83.82, 1e-9);
  EXPECT_NE(slurp(out_csv).find("# skipped: " + (d / "nodate.fits").string()), std::string::npos);
  // Only bad images: nothing to write.
  EXPECT_EQ(plumb("pointing refs --skip-bad --fits " + (d / "unsolved.fits").string() + " --out " +
                      (d / "none.csv").string(),
                  &out),
            1);
  EXPECT_NE(out.find("none of the 1 images could be used"), std::string::npos) << out;
  EXPECT_FALSE(std::filesystem::exists(d / "none.csv"));

  // --lat/--lon supply a missing site (and override the header's).
  ASSERT_EQ(plumb("pointing refs --lat -30.24 --lon -70.74 --height 2200 --fits " +
                      (d / "nosite.fits").string() + " --out " + out_csv,
                  &out),
            0)
      << out;
  t = plumb::io::read_csv(out_csv);
  EXPECT_NEAR(t.number(0, t.require("site_lat_deg")), -30.24, 1e-12);
  EXPECT_NEAR(t.number(0, t.require("site_lon_deg")), -70.74, 1e-12);
  EXPECT_NEAR(t.number(0, t.require("site_height_m")), 2200, 1e-9);
  EXPECT_EQ(t.text(0, t.require("exptime_s")), "");
  EXPECT_EQ(
      plumb("pointing refs --lat 10 --fits " + (d / "good.fits").string() + " --out " + out_csv,
            &out),
      1);
  EXPECT_NE(out.find("give both --lat and --lon"), std::string::npos) << out;
  EXPECT_EQ(plumb("pointing refs --axis-pixel 3 --fits " + (d / "good.fits").string() + " --out " +
                      out_csv,
                  &out),
            1);
  EXPECT_NE(out.find("--axis-pixel '3'"), std::string::npos) << out;
}

}  // namespace
