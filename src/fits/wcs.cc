#include "fits/wcs.h"

#include <wcslib/wcs.h>
#include <wcslib/wcserr.h>
#include <wcslib/wcsfix.h>
#include <wcslib/wcshdr.h>
#include <wcslib/wcsmath.h>

#include <array>
#include <cmath>
#include <cstring>
#include <vector>

#include "core/units.h"

namespace plumb::fits {
namespace {

Status bad(const std::string& path, const std::string& what) {
  return Status(StatusCode::kInvalidInput, path + ": " + what);
}

std::string wcslib_message(const wcsprm& w, int code) {
  if (w.err && w.err->msg && w.err->msg[0]) return w.err->msg;
  if (code > 0 && code < 14) return wcs_errmsg[code];
  return "wcslib status " + std::to_string(code);
}

std::string trimmed(const char* s) {
  std::string out(s);
  while (!out.empty() && out.back() == ' ') out.pop_back();
  return out;
}

}  // namespace

Result<CelestialWcs> CelestialWcs::from_header(const Header& header) {
  const std::string& path = header.path;
  const std::string what_to_do =
      "the image is not plate-solved; solve it first (solve-field writes NAME.new with the WCS, "
      "ASTAP's -update writes it into the file) and give the solved file";
  if (const Keyword* solved = header.find("PLTSOLVD"); solved && solved->value == "F")
    return bad(path, "PLTSOLVD = F: the solver failed on this image; " + what_to_do);

  std::string records = header.records;
  const int nkeyrec = static_cast<int>(records.size() / 80);
  int nreject = 0, nwcs = 0;
  wcsprm* all = nullptr;
  wcserr_enable(1);
  const int rc = wcspih(records.data(), nkeyrec, WCSHDR_all, 0, &nreject, &nwcs, &all);
  if (rc != 0) {
    return bad(path, std::string("wcslib could not parse the header (") +
                         (rc > 0 && rc < 6 ? wcshdr_errmsg[rc] : "wcspih failed") + ")");
  }
  std::shared_ptr<wcsprm> holder(all, [nwcs](wcsprm* p) mutable { wcsvfree(&nwcs, &p); });
  wcsprm* w = nullptr;
  for (int i = 0; i < nwcs; ++i)
    if (all[i].alt[0] == ' ' || all[i].alt[0] == '\0') w = &all[i];
  if (!w || w->naxis < 2 || std::strncmp(w->ctype[0], "RA--", 4) != 0 ||
      std::strncmp(w->ctype[1], "DEC-", 4) != 0) {
    std::string found;
    if (w && w->naxis >= 2 && (w->ctype[0][0] != '\0' || w->ctype[1][0] != '\0'))
      found = " (CTYPE1 = '" + trimmed(w->ctype[0]) + "', CTYPE2 = '" + trimmed(w->ctype[1]) + "')";
    return bad(path, "no celestial WCS: no CTYPE1 = 'RA---xxx' and CTYPE2 = 'DEC--xxx'" + found +
                         "; " + what_to_do);
  }

  // Fix non-standard usage that wcslib knows (units 'DEG', old date formats, ...); a header it
  // cannot fix is reported by wcsset below.
  int fix_stat[NWCSFIX];
  wcsfix(1, nullptr, w, fix_stat);

  if (const int s = wcsset(w); s != 0)
    return bad(path, "wcslib rejects the WCS (" + wcslib_message(*w, s) +
                         "); check CTYPEi, CRVALi, CRPIXi, CDi_j / CDELTi");

  CelestialWcs out;
  out.path_ = path;
  out.ctype_ = trimmed(w->ctype[0]) + "," + trimmed(w->ctype[1]);
  out.distortion_ = w->lin.dispre != nullptr || w->lin.disseq != nullptr;

  std::string radesys = trimmed(w->radesys);
  const bool has_equinox = !undefined(w->equinox);
  if (radesys.empty()) radesys = !has_equinox ? "ICRS" : (w->equinox < 1984 ? "FK4" : "FK5");
  if (radesys == "ICRS") {
    out.frame_ = "ICRS";
  } else if (radesys == "FK5" && (!has_equinox || std::abs(w->equinox - 2000) < 1e-6)) {
    out.frame_ = "FK5 J2000";
  } else {
    char eq[32] = "none";
    if (has_equinox) std::snprintf(eq, sizeof eq, "%g", w->equinox);
    return bad(path, "the WCS is in RADESYS = '" + radesys + "', EQUINOX = " + eq +
                         ": only ICRS or FK5 at J2000 are read; re-solve the image in J2000 "
                         "(astrometry.net and ASTAP write J2000 by default)");
  }
  out.wcs_ = std::shared_ptr<wcsprm>(holder, w);
  return out;
}

Result<SkyPosition> CelestialWcs::pixel_to_sky(double x, double y) const {
  wcsprm* w = wcs_.get();
  const size_t n = static_cast<size_t>(w->naxis);
  std::vector<double> pix(n, 1.0), img(n), world(n);
  pix[0] = x;
  pix[1] = y;
  double phi = 0, theta = 0;
  int stat = 0;
  const int s = wcsp2s(w, 1, w->naxis, pix.data(), img.data(), &phi, &theta, world.data(), &stat);
  if (s != 0 || stat != 0 || !std::isfinite(world[w->lng]) || !std::isfinite(world[w->lat])) {
    char where[64];
    std::snprintf(where, sizeof where, "pixel (%.2f, %.2f)", x, y);
    return bad(path_, std::string(where) + " has no sky position (" + wcslib_message(*w, s) +
                          "); give a pixel inside the image");
  }
  SkyPosition p;
  p.ra_rad = std::fmod(world[w->lng] * units::kDeg + 2 * units::kPi, 2 * units::kPi);
  p.dec_rad = world[w->lat] * units::kDeg;
  return p;
}

Result<double> CelestialWcs::scale_rad_per_px(double x, double y) const {
  std::array<std::array<double, 3>, 4> u;
  const double dx[4] = {-0.5, 0.5, 0, 0}, dy[4] = {0, 0, -0.5, 0.5};
  for (int k = 0; k < 4; ++k) {
    Result<SkyPosition> p = pixel_to_sky(x + dx[k], y + dy[k]);
    if (!p.ok()) return p.status();
    u[k] = {std::cos(p->dec_rad) * std::cos(p->ra_rad), std::cos(p->dec_rad) * std::sin(p->ra_rad),
            std::sin(p->dec_rad)};
  }
  double a[3], b[3];
  for (int i = 0; i < 3; ++i) {
    a[i] = u[1][i] - u[0][i];
    b[i] = u[3][i] - u[2][i];
  }
  const double c[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                       a[0] * b[1] - a[1] * b[0]};
  return std::sqrt(std::sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]));
}

}  // namespace plumb::fits
