// The celestial WCS of a solved image, pixel → sky, through wcslib (Calabretta & Greisen 2002,
// FITS WCS Paper II), including the distortions wcslib applies: SIP (astrometry.net's
// TAN-SIP, Shupe et al. 2005), TPV (SCAMP), DSS.
//
//   Result<CelestialWcs> w = CelestialWcs::from_header(header);
//   Result<SkyPosition> p = w->pixel_to_sky(1024.5, 768.5);   // FITS pixels, 1-based
//   p->ra_rad, p->dec_rad                                      // ICRS
//
// Only the primary WCS (no alternate letter) is used. The reference frame must be ICRS or FK5
// at equinox J2000 (FK5 J2000 is taken as ICRS: they differ by < 0.03″, Feissel & Mignard
// 1998). Following the FITS standard's defaults: no RADESYS and no EQUINOX is ICRS; EQUINOX
// without RADESYS is FK4 before 1984, else FK5. Other frames (FK4, an equinox of date, GAPPT)
// are refused, naming the keywords.
//
// Not thread-safe: wcslib keeps its working state in the object; copies share it.
#pragma once

#include <memory>
#include <string>

#include "core/status.h"
#include "fits/header.h"

struct wcsprm;

namespace plumb::fits {

struct SkyPosition {
  double ra_rad = 0;   // right ascension, radians, [0, 2π)
  double dec_rad = 0;  // declination, radians, north positive
};

class CelestialWcs {
 public:
  // kInvalidInput naming the file when the header has no celestial WCS (an unsolved image),
  // wcslib cannot set it up, or its frame is not ICRS / FK5 J2000.
  static Result<CelestialWcs> from_header(const Header& header);

  // The sky position of FITS pixel (x, y): 1-based, the centre of the first pixel is (1, 1).
  // kInvalidInput if wcslib finds it outside the projection's domain.
  Result<SkyPosition> pixel_to_sky(double x, double y) const;

  // The local scale at (x, y), radians per pixel: the square root of the area of one pixel on
  // the sky (from the pixel's neighbours ±0.5 px). Informational (refs.csv's scale_arcsec).
  Result<double> scale_rad_per_px(double x, double y) const;

  const std::string& ctype() const { return ctype_; }  // "RA---TAN-SIP,DEC--TAN-SIP"
  const std::string& frame() const { return frame_; }  // "ICRS" or "FK5 J2000"
  bool has_distortion() const { return distortion_; }  // SIP, TPV, ... applied by wcslib

 private:
  std::shared_ptr<wcsprm> wcs_;
  std::string path_;
  std::string ctype_;
  std::string frame_;
  bool distortion_ = false;
};

}  // namespace plumb::fits
