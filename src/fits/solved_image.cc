#include "fits/solved_image.h"

#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string_view>

#include "astro/geodetic.h"
#include "core/units.h"

namespace plumb::fits {
namespace {

using units::kDeg;

Status bad(const std::string& path, const std::string& what) {
  return Status(StatusCode::kInvalidInput, path + ": " + what);
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// The whole text as a finite number, or nullopt.
std::optional<double> to_number(const std::string& text) {
  if (text.empty()) return std::nullopt;
  std::string t = text;
  for (char& c : t)
    if (c == 'D' || c == 'd') c = 'E';  // FITS allows a Fortran exponent
  char* end = nullptr;
  const double v = std::strtod(t.c_str(), &end);
  while (end && *end == ' ') ++end;
  if (!end || *end != '\0' || !std::isfinite(v)) return std::nullopt;
  return v;
}

// Degrees from a number or a sexagesimal string: "+47 55 01.2", "-70:44:11", "47 55.02".
std::optional<double> to_degrees(const std::string& text) {
  if (auto v = to_number(text)) return v;
  std::string t = text;
  for (char& c : t)
    if (c == ':') c = ' ';
  const size_t first = t.find_first_not_of(' ');
  if (first == std::string::npos) return std::nullopt;
  const bool negative = t[first] == '-';
  double parts[3] = {0, 0, 0};
  int n = 0, used = 0;
  const char* p = t.c_str() + first + (t[first] == '-' || t[first] == '+');
  while (n < 3 && std::sscanf(p, "%lf%n", &parts[n], &used) == 1) {
    if (!std::isfinite(parts[n]) || parts[n] < 0) return std::nullopt;
    p += used;
    ++n;
  }
  while (*p == ' ') ++p;
  if (n < 2 || *p != '\0' || parts[1] >= 60 || parts[2] >= 60) return std::nullopt;
  const double v = parts[0] + parts[1] / 60 + parts[2] / 3600;
  return negative ? -v : v;
}

class Reader {
 public:
  Reader(const Header& h) : h_(h) {}

  const Keyword* find(const char* name) const { return h_.find(name); }

  // A number, or kInvalidInput naming the keyword and its text.
  Result<double> number(const Keyword& k, const char* unit) const {
    if (auto v = to_number(k.value)) return *v;
    return bad(h_.path,
               k.name + " = '" + k.value + "' is not a number (" + unit + "); correct the header");
  }
  Result<double> degrees(const Keyword& k) const {
    if (auto v = to_degrees(k.value)) return *v;
    return bad(h_.path, k.name + " = '" + k.value +
                            "' is not an angle (degrees, e.g. 47.9167 or '+47 55 00')");
  }

 private:
  const Header& h_;
};

// "YYYY-MM-DD[Thh:mm:ss[.s...]]" → its date and time parts; the old "DD/MM/YY" is refused.
Result<astro::UtcJd> parse_fits_time(const Header& h, const Keyword& date, const Keyword* time) {
  const std::string& v = date.value;
  auto refuse = [&](const std::string& why) {
    return bad(h.path, date.name + " = '" + v + "': " + why +
                           "; write the UTC as YYYY-MM-DDThh:mm:ss[.sss], e.g. "
                           "2026-12-12T21:03:04.5");
  };
  if (v.find('/') != std::string::npos)
    return refuse("the old DD/MM/YY form is ambiguous about the century and has no time");
  std::string iso = v;
  if (v.size() == 10) {  // a date alone: the time is in another keyword
    if (!time)
      return refuse("a date without a time, and no TIME-OBS, UT or UTC keyword gives the time");
    iso += "T" + time->value;
  }
  Result<astro::UtcJd> t = astro::parse_utc(iso);
  if (!t.ok())
    return refuse(time && v.size() == 10
                      ? "with " + time->name + " = '" + time->value + "': " + t.status().message()
                      : t.status().message());
  return t;
}

Status read_epoch(const Header& h, const Reader& r, SolvedImage* s) {
  if (const Keyword* ts = r.find("TIMESYS"); ts && !ts->value.empty()) {
    const std::string v = ts->value;
    if (v != "UTC" && v != "UT")
      return bad(h.path, "TIMESYS = '" + v +
                             "': only UTC times are read (the FITS default); give DATE-OBS in "
                             "UTC and TIMESYS = 'UTC'");
  }
  const Keyword* exptime = r.find("EXPTIME");
  if (!exptime) exptime = r.find("EXPOSURE");
  if (exptime) {
    Result<double> e = r.number(*exptime, "seconds");
    if (!e.ok()) return e.status();
    if (e.value() < 0 || e.value() > 86400)
      return bad(h.path, exptime->name + " = " + exptime->value +
                             " s is not an exposure time (0..86400 s)");
    s->exposure_s = e.value();
  }
  const double half_day = s->exposure_s > 0 ? 0.5 * s->exposure_s / 86400.0 : 0.0;
  const std::string plus_half =
      exptime ? " + " + exptime->name + "/2" : " (no EXPTIME: the start of the exposure is used)";

  const Keyword* time = r.find("TIME-OBS");
  if (!time) time = r.find("UT");
  if (!time) time = r.find("UTC");
  if (const Keyword* avg = r.find("DATE-AVG")) {
    Result<astro::UtcJd> t = parse_fits_time(h, *avg, nullptr);
    if (!t.ok()) return t.status();
    s->mid_utc = t.value();
    s->epoch = "DATE-AVG";
    return Status::Ok();
  }
  const Keyword* start = r.find("DATE-OBS");
  if (!start) start = r.find("DATE-BEG");
  if (start) {
    Result<astro::UtcJd> t = parse_fits_time(h, *start, time);
    if (!t.ok()) return t.status();
    s->mid_utc = t.value();
    s->mid_utc.jd2 += half_day;
    s->epoch = start->name + (start->value.size() == 10 ? "/" + time->name : "") + plus_half;
    return Status::Ok();
  }
  for (const char* name : {"MJD-AVG", "MJD-OBS"}) {
    const Keyword* mjd = r.find(name);
    if (!mjd) continue;
    Result<double> m = r.number(*mjd, "modified Julian date, UTC");
    if (!m.ok()) return m.status();
    if (m.value() < 15020 || m.value() > 88069)  // 1900 .. 2100
      return bad(h.path, mjd->name + " = " + mjd->value + " is not a date between 1900 and 2100");
    s->mid_utc = {2400000.5, m.value()};
    const bool is_avg = std::string_view(name) == "MJD-AVG";
    if (!is_avg) s->mid_utc.jd2 += half_day;
    s->epoch = is_avg ? "MJD-AVG" : "MJD-OBS" + plus_half;
    return Status::Ok();
  }
  std::string hint =
      "add DATE-OBS = 'YYYY-MM-DDThh:mm:ss.s' (UTC at the start of the exposure) and "
      "EXPTIME (s) to the header, as the capture software writes them";
  if (!r.find("NAXIS1") && r.find("IMAGEW"))
    hint =
        "this is a WCS-only file (astrometry.net's .wcs keeps no camera keywords): give "
        "solve-field's .new file, which has the image's own header and the WCS";
  return bad(h.path,
             "no DATE-OBS (nor DATE-AVG, DATE-BEG, MJD-OBS): the time of the exposure "
             "is unknown; " +
                 hint);
}

// A longitude is east positive unless the keyword's comment says west.
bool comment_says_west(const Keyword& k) {
  const std::string c = lower(k.comment);
  return c.find("west") != std::string::npos && c.find("east") == std::string::npos;
}

Status read_site(const Header& h, const Reader& r, SolvedImage* s) {
  std::optional<astro::Site> site;
  std::string source;
  auto pair = [&](const char* lat_name, const char* lon_name) -> Status {
    const Keyword* lat = r.find(lat_name);
    const Keyword* lon = r.find(lon_name);
    if (!lat && !lon) return Status::Ok();
    if (!lat || !lon)
      return bad(h.path, std::string("has ") + (lat ? lat_name : lon_name) + " but not " +
                             (lat ? lon_name : lat_name) +
                             "; give both, or the site with --lat and --lon");
    Result<double> la = r.degrees(*lat), lo = r.degrees(*lon);
    if (!la.ok()) return la.status();
    if (!lo.ok()) return lo.status();
    if (std::abs(la.value()) > 90 || std::abs(lo.value()) > 360)
      return bad(h.path, std::string(lat_name) + "/" + lon_name + " = " + lat->value + ", " +
                             lon->value + " are not a latitude within ±90° and a longitude");
    double east = lo.value();
    if (comment_says_west(*lon)) east = -east;
    site = astro::Site{std::remainder(east, 360.0) * kDeg, la.value() * kDeg, 0};
    source = std::string(lat_name) + "/" + lon_name +
             (comment_says_west(*lon) ? " (longitude west positive, from its comment)" : "");
    return Status::Ok();
  };
  Status st = pair("OBSGEO-B", "OBSGEO-L");
  if (!st.ok()) return st;
  if (!site) {
    const Keyword* x = r.find("OBSGEO-X");
    const Keyword* y = r.find("OBSGEO-Y");
    const Keyword* z = r.find("OBSGEO-Z");
    if (x || y || z) {
      if (!(x && y && z))
        return bad(h.path, "has some of OBSGEO-X, OBSGEO-Y, OBSGEO-Z but not all three");
      Result<double> xv = r.number(*x, "metres"), yv = r.number(*y, "metres"),
                     zv = r.number(*z, "metres");
      if (!xv.ok()) return xv.status();
      if (!yv.ok()) return yv.status();
      if (!zv.ok()) return zv.status();
      Result<astro::Site> g = astro::site_from_geocentric(xv.value(), yv.value(), zv.value());
      if (!g.ok()) return bad(h.path, "OBSGEO-X/Y/Z: " + g.status().message());
      s->site = g.value();
      s->site_source = "OBSGEO-X/Y/Z";
      return Status::Ok();
    }
  }
  if (!site && !(st = pair("SITELAT", "SITELONG")).ok()) return st;
  if (!site && !(st = pair("LAT-OBS", "LONG-OBS")).ok()) return st;
  if (!site) return Status::Ok();
  const Keyword* height = nullptr;
  for (const char* name : {"OBSGEO-H", "SITEELEV", "ALT-OBS"})
    if (!height) height = r.find(name);
  if (height) {
    Result<double> hv = r.number(*height, "metres");
    if (!hv.ok()) return hv.status();
    site->height_m = hv.value();
    source += ", height " + height->name;
  } else {
    source += ", no height keyword (0 m)";
  }
  s->site = site;
  s->site_source = source;
  return Status::Ok();
}

Result<int> axis_length(const Header& h, const Reader& r, const char* naxis, const char* imagew) {
  const Keyword* k = r.find(naxis);
  if (!k) k = r.find(imagew);
  if (!k)
    return bad(h.path, std::string("no ") + naxis + " (nor " + imagew +
                           "): the image size is unknown, so is its centre; give the pixel with "
                           "--axis-pixel X,Y");
  Result<double> v = r.number(*k, "pixels");
  if (!v.ok()) return v.status();
  if (v.value() < 1 || v.value() > 1e6 || v.value() != std::floor(v.value()))
    return bad(h.path, k->name + " = " + k->value + " is not an image size in pixels");
  return static_cast<int>(v.value());
}

}  // namespace

Result<SolvedImage> solved_image_from_header(const Header& h, const ReadOptions& options) {
  const Reader r(h);
  Result<CelestialWcs> wcs = CelestialWcs::from_header(h);
  if (!wcs.ok()) return wcs.status();
  SolvedImage s;
  s.path = h.path;
  s.ctype = wcs->ctype();
  s.frame = wcs->frame();
  s.distortion = wcs->has_distortion();
  if (options.axis_x && options.axis_y) {
    s.pixel_x = *options.axis_x;
    s.pixel_y = *options.axis_y;
  } else {
    Result<int> w = axis_length(h, r, "NAXIS1", "IMAGEW");
    if (!w.ok()) return w.status();
    Result<int> ht = axis_length(h, r, "NAXIS2", "IMAGEH");
    if (!ht.ok()) return ht.status();
    s.width = w.value();
    s.height = ht.value();
    s.pixel_x = 0.5 * (s.width + 1);
    s.pixel_y = 0.5 * (s.height + 1);
  }
  Result<SkyPosition> c = wcs->pixel_to_sky(s.pixel_x, s.pixel_y);
  if (!c.ok()) return c.status();
  s.centre = c.value();
  Result<double> scale = wcs->scale_rad_per_px(s.pixel_x, s.pixel_y);
  if (!scale.ok()) return scale.status();
  s.scale_arcsec_per_px = scale.value() / units::kArcsec;
  if (Status st = read_epoch(h, r, &s); !st.ok()) return st;
  if (Status st = read_site(h, r, &s); !st.ok()) return st;
  if (const Keyword* p = r.find("PIERSIDE")) s.pierside = p->value;
  return s;
}

Result<SolvedImage> read_solved_image(const std::string& path, const ReadOptions& options) {
  Result<Header> h = read_header(path);
  if (!h.ok()) return h.status();
  return solved_image_from_header(h.value(), options);
}

}  // namespace plumb::fits
