// Plate-solved references: speed of reading one, and one real astrometry.net solve.
//
// 1. Time per image of `plumb pointing refs`' work (fits::read_solved_image and
//    astro::observed_place) on a TAN-SIP header written through cfitsio.
// 2. A synthetic star field rendered at a known pointing from catalogue stars (the stars of
//    the installed astrometry.net index, listed by its query-starkd), solved by Debian's
//    solve-field; the solved centre, read by fits::read_solved_image, against the truth.
//    Needs the Debian packages astrometry.net and astrometry-data-tycho2-10-19 (22 MB
//    download, 37 MB installed: fields of 1°-33°); without them it says so and skips.
// Exit status 1 when the solved centre misses the truth by more than 0.25 px (6").
#include <fitsio.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "astro/observed.h"
#include "core/units.h"
#include "fits/solved_image.h"
#include "fits/test_fits.h"

namespace {

namespace fs = std::filesystem;
namespace t = plumb::fits::test;
using plumb::units::kArcsec;
using plumb::units::kDeg;

const t::Cards kCamera = {{"DATE-OBS", t::quoted("2026-12-12T21:03:04.5")},
                          {"EXPTIME", "30."},
                          {"SITELAT", "47.917"},
                          {"SITELONG", "19.894"},
                          {"SITEELEV", "940"}};

t::Cards with(t::Cards a, const t::Cards& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

// Part 1: microseconds per image over `n` reads of one file.
double time_per_image_ms(const std::string& path, int n) {
  const plumb::astro::Site site{19.894 * kDeg, 47.917 * kDeg, 940};
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < n; ++i) {
    plumb::Result<plumb::fits::SolvedImage> s = plumb::fits::read_solved_image(path, {});
    if (!s.ok()) {
      std::fprintf(stderr, "%s\n", s.status().message().c_str());
      std::exit(1);
    }
    plumb::astro::Star star{s->centre.ra_rad, s->centre.dec_rad};
    if (!plumb::astro::observed_place(star, s->mid_utc, site, {}).ok()) std::exit(1);
  }
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
             .count() /
         n;
}

std::string run(const std::string& cmd, int* status) {
  std::string out;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  if (!p) {
    *status = -1;
    return out;
  }
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  *status = pclose(p);
  return out;
}

bool on_path(const std::string& tool) {
  int status = 0;
  run("command -v " + tool + " >/dev/null", &status);
  return status == 0;
}

std::vector<std::string> index_files() {
  std::vector<std::string> found;
  for (const char* dir : {"/usr/share/astrometry", "/usr/local/share/astrometry"}) {
    std::error_code ec;
    if (!fs::is_directory(dir, ec)) continue;
    for (const auto& e : fs::recursive_directory_iterator(dir, ec)) {
      const std::string name = e.path().filename().string();
      if (name.rfind("index-", 0) == 0 && e.path().extension() == ".fits")
        found.push_back(e.path().string());
    }
  }
  return found;
}

int skip(const std::string& why) {
  std::printf(
      "solve-field: SKIPPED: %s. Install the Debian packages astrometry.net and "
      "astrometry-data-tycho2-10-19 (the Tycho-2 index for fields of 60'-2000': 21.7 MB; with "
      "their dependencies 37 MB of archives, 122 MB installed) to run it.\n",
      why.c_str());
  return 0;
}

// Part 2.
int solve_field_bench() {
  if (!on_path("solve-field")) return skip("solve-field is not installed");
  if (!on_path("query-starkd")) return skip("query-starkd (astrometry.net) is not installed");
  const std::vector<std::string> indexes = index_files();
  if (indexes.empty()) return skip("no astrometry.net index files in /usr/share/astrometry");

  // The truth: a 6° x 4.5° field on the Pleiades, 24"/px, rotated 12°, east left.
  const double ra0 = 56.75, dec0 = 24.12, scale = 24.0 / 3600, rot = 12 * t::kD;
  const int width = 900, height = 675;
  t::TanWcs w{};
  w.crpix1 = 0.5 * (width + 1);
  w.crpix2 = 0.5 * (height + 1);
  w.crval1 = ra0;
  w.crval2 = dec0;
  w.cd[0][0] = -scale * std::cos(rot);
  w.cd[0][1] = scale * std::sin(rot);
  w.cd[1][0] = scale * std::sin(rot);
  w.cd[1][1] = scale * std::cos(rot);

  // Catalogue stars: every index's stars within 4.5° of the centre, as a FITS table (RA, DEC
  // in degrees; query-starkd's text output has only 6 digits).
  const fs::path dir =
      fs::temp_directory_path() / ("plumb-plate-solve-" + std::to_string(getpid()));
  fs::create_directories(dir);
  std::vector<t::SkyDeg> stars;
  for (const std::string& index : indexes) {
    const std::string rdls = (dir / "stars.rdls").string();
    fs::remove(rdls);
    int status = 0;
    run("query-starkd -r " + t::number(ra0) + " -d " + t::number(dec0) + " -R 4.5 -o " + rdls +
            " " + index,
        &status);
    if (status != 0) continue;
    fitsfile* f = nullptr;
    int fs_status = 0, hdutype = 0, ra_col = 0, dec_col = 0;
    long rows = 0;
    fits_open_diskfile(&f, rdls.c_str(), READONLY, &fs_status);
    fits_movabs_hdu(f, 2, &hdutype, &fs_status);
    fits_get_colnum(f, CASEINSEN, const_cast<char*>("RA"), &ra_col, &fs_status);
    fits_get_colnum(f, CASEINSEN, const_cast<char*>("DEC"), &dec_col, &fs_status);
    fits_get_num_rows(f, &rows, &fs_status);
    std::vector<double> ra(static_cast<size_t>(rows)), dec(static_cast<size_t>(rows));
    if (rows > 0) {
      fits_read_col(f, TDOUBLE, ra_col, 1, 1, rows, nullptr, ra.data(), nullptr, &fs_status);
      fits_read_col(f, TDOUBLE, dec_col, 1, 1, rows, nullptr, dec.data(), nullptr, &fs_status);
    }
    int close_status = 0;
    if (f) fits_close_file(f, &close_status);
    if (fs_status) continue;
    for (long i = 0; i < rows; ++i) stars.push_back({ra[i], dec[i]});
  }
  if (stars.size() < 20) {
    fs::remove_all(dir);
    return skip("query-starkd listed " + std::to_string(stars.size()) +
                " stars near the field (need 20)");
  }

  // Render: Gaussian stars (σ = 1.3 px) on a background with Gaussian noise.
  std::vector<float> image(static_cast<size_t>(width) * height, 0.0f);
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 8.0);
  std::uniform_real_distribution<double> flux(2000.0, 20000.0);
  const double det = w.cd[0][0] * w.cd[1][1] - w.cd[0][1] * w.cd[1][0];
  int drawn = 0;
  for (const t::SkyDeg& s : stars) {
    double xi, eta;
    t::gnomonic(ra0, dec0, s.ra_deg, s.dec_deg, &xi, &eta);
    const double x = w.crpix1 + (w.cd[1][1] * xi - w.cd[0][1] * eta) / det;
    const double y = w.crpix2 + (-w.cd[1][0] * xi + w.cd[0][0] * eta) / det;
    if (x < 5 || y < 5 || x > width - 5 || y > height - 5) continue;
    const double f = flux(rng), sigma = 1.3;
    for (int j = static_cast<int>(y) - 6; j <= static_cast<int>(y) + 6; ++j)
      for (int i = static_cast<int>(x) - 6; i <= static_cast<int>(x) + 6; ++i) {
        if (i < 1 || j < 1 || i > width || j > height) continue;
        const double r2 = (i - x) * (i - x) + (j - y) * (j - y);  // FITS pixel (i, j) centre
        image[static_cast<size_t>(j - 1) * width + (i - 1)] += static_cast<float>(
            f / (2 * t::kPi * sigma * sigma) * std::exp(-r2 / (2 * sigma * sigma)));
      }
    ++drawn;
  }
  for (float& p : image) p += static_cast<float>(200.0 + noise(rng));

  const std::string field = (dir / "field.fits").string();
  {
    fitsfile* f = nullptr;
    int status = 0;
    fits_create_diskfile(&f, field.c_str(), &status);
    long axes[2] = {width, height};
    fits_create_img(f, FLOAT_IMG, 2, axes, &status);
    for (const auto& [k, v] : kCamera) {
      char card[FLEN_CARD];
      std::snprintf(card, sizeof card, "%-8s= %s", k.c_str(), v.c_str());
      fits_write_record(f, card, &status);
    }
    fits_write_img(f, TFLOAT, 1, static_cast<LONGLONG>(image.size()), image.data(), &status);
    fits_close_file(f, &status);
    if (status) {
      std::fprintf(stderr, "could not write %s (cfitsio status %d)\n", field.c_str(), status);
      return 1;
    }
  }

  int status = 0;
  const auto start = std::chrono::steady_clock::now();
  const std::string log =
      run("solve-field --overwrite --no-plots --no-remove-lines --cpulimit 120 "
          "--scale-units arcsecperpix --scale-low 20 --scale-high 28 --dir " +
              dir.string() + " --new-fits " + (dir / "field.new").string() + " " + field,
          &status);
  const double solve_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (status != 0 || !fs::exists(dir / "field.new")) {
    std::printf("solve-field failed on %d rendered stars (status %d) after %.1f s:\n%s\n", drawn,
                status, solve_s, log.c_str());
    return 1;
  }
  plumb::Result<plumb::fits::SolvedImage> s =
      plumb::fits::read_solved_image((dir / "field.new").string(), {});
  if (!s.ok()) {
    std::printf("%s\n", s.status().message().c_str());
    return 1;
  }
  const t::SkyDeg truth = t::tan_pixel_to_sky(w, s->pixel_x, s->pixel_y);
  const double err =
      t::separation_arcsec({s->centre.ra_rad / kDeg, s->centre.dec_rad / kDeg}, truth);
  std::printf(
      "solve-field: %d catalogue stars rendered (%zu listed), solved in %.1f s (%s%s); centre "
      "(%.6f, %.6f) deg against the truth (%.6f, %.6f): %.2f\" = %.3f px; scale %.3f\"/px "
      "(true 24)\n",
      drawn, stars.size(), solve_s, s->ctype.c_str(), s->distortion ? ", with SIP" : "",
      s->centre.ra_rad / kDeg, s->centre.dec_rad / kDeg, truth.ra_deg, truth.dec_deg, err,
      err / 24.0, s->scale_arcsec_per_px);
  std::printf("refs from the solved .new: %.3f ms per image\n",
              time_per_image_ms((dir / "field.new").string(), 200));
  fs::remove_all(dir);
  if (err > 6.0) {
    std::printf("FAIL: the solved centre misses the truth by more than 0.25 px (6\")\n");
    return 1;
  }
  return 0;
}

}  // namespace

int main() {
  const fs::path dir = fs::temp_directory_path() / ("plumb-refs-bench-" + std::to_string(getpid()));
  fs::create_directories(dir);
  t::TanWcs w{};
  w.crpix1 = 2011.3;
  w.crpix2 = 1497.8;
  w.crval1 = 83.82;
  w.crval2 = -5.39;
  w.cd[0][0] = -1.2 / 3600;
  w.cd[1][1] = 1.2 / 3600;
  w.sip_a = {{{2, 0}, 1e-7}, {{0, 2}, -2e-7}};
  w.sip_b = {{{1, 1}, 1.5e-7}};
  const std::string wcs = (dir / "field.wcs").string();
  const std::string big = (dir / "field.fits").string();
  if (!t::write_fits(wcs, 0, 0,
                     with(t::tan_cards(w), with(kCamera, {{"IMAGEW", "4000"}, {"IMAGEH", "3000"}})))
           .empty() ||
      !t::write_fits(big, 1024, 768, with(t::tan_cards(w), kCamera)).empty()) {
    std::fprintf(stderr, "could not write the test images in %s\n", dir.string().c_str());
    return 1;
  }
  std::printf("refs, TAN-SIP header only (.wcs): %.3f ms per image\n", time_per_image_ms(wcs, 500));
  std::printf("refs, 1024x768 16-bit image with TAN-SIP: %.3f ms per image\n",
              time_per_image_ms(big, 500));
  fs::remove_all(dir);
  return solve_field_bench();
}
