// A plate-solved image as an astrometric reference: where the telescope pointed (ICRS), when,
// and from where, read from the FITS header that a plate solver wrote (astrometry.net's .new
// and .wcs, ASTAP, PlateSolve, ...). The observed (τ, δ) then follows from
// astro::observed_place; `plumb pointing refs` does that (docs/plate-solving.md).
//
//   Result<SolvedImage> s = read_solved_image("m31.new", {});
//   s->centre.ra_rad, s->centre.dec_rad      // ICRS, at the image centre (or ReadOptions::axis)
//   s->mid_utc                               // DATE-OBS + EXPTIME/2
//   s->site                                  // from SITELAT/SITELONG, OBSGEO-*, LAT-OBS/LONG-OBS
//
// The keywords read, in order of preference:
//   - time: DATE-AVG (mid-exposure), else DATE-OBS (or DATE-BEG) taken as the start of the
//     exposure plus half of EXPTIME (or EXPOSURE); a date-only DATE-OBS takes the time from
//     TIME-OBS, UT or UTC; else MJD-AVG, else MJD-OBS (+ EXPTIME/2). TIMESYS must be UTC
//     (or absent). Without an exposure time the start is used, and `epoch` says so.
//   - site: OBSGEO-B/L[/H] (geodetic, degrees, east positive), OBSGEO-X/Y/Z (geocentric
//     metres), SITELAT/SITELONG, LAT-OBS/LONG-OBS; numbers or sexagesimal strings
//     ('+47 55 01.2', '47:55:01.2'); a longitude is east positive unless its comment says
//     west. The height: OBSGEO-H, SITEELEV, ALT-OBS; 0 m when none is given (`site_source`
//     says so: only refraction's pressure depends on it).
//   - the image size: NAXIS1/NAXIS2, or IMAGEW/IMAGEH (astrometry.net's .wcs has no data).
//
// Errors (kInvalidInput) name the file, the keyword and what to do.
#pragma once

#include <optional>
#include <string>

#include "astro/observed.h"
#include "core/status.h"
#include "fits/wcs.h"

namespace plumb::fits {

struct ReadOptions {
  // The pixel on the optical axis (FITS, 1-based); default: the centre of the image,
  // ((NAXIS1 + 1)/2, (NAXIS2 + 1)/2).
  std::optional<double> axis_x, axis_y;
};

struct SolvedImage {
  std::string path;
  double pixel_x = 0, pixel_y = 0;  // the pixel whose sky position is `centre` (FITS, 1-based)
  int width = 0, height = 0;        // pixels
  SkyPosition centre;               // ICRS
  double scale_arcsec_per_px = 0;   // at that pixel (informational)
  std::string ctype, frame;         // the WCS's projection and reference frame
  bool distortion = false;          // SIP, TPV, ... applied

  astro::UtcJd mid_utc;    // the epoch of the reference: the middle of the exposure
  double exposure_s = -1;  // EXPTIME/EXPOSURE; < 0 when the header has none
  std::string epoch;       // how mid_utc was found, e.g. "DATE-OBS + EXPTIME/2"

  std::optional<astro::Site> site;  // absent when the header has none
  std::string site_source;          // e.g. "SITELAT/SITELONG, height SITEELEV"

  std::string pierside;  // PIERSIDE as written (EAST/WEST), informational; "" if absent
};

Result<SolvedImage> read_solved_image(const std::string& path, const ReadOptions& options);

// From a header already read (what read_solved_image does after read_header).
Result<SolvedImage> solved_image_from_header(const Header& header, const ReadOptions& options);

}  // namespace plumb::fits
