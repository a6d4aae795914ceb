// The header of a FITS image as plate solvers leave it, read through cfitsio.
//
// A solved image's header holds everything `plumb pointing refs` needs: the WCS (for wcslib),
// DATE-OBS and EXPTIME, the site. read_header opens the file (a plain path: cfitsio's extended
// file-name syntax is not interpreted, so a name with brackets is just a name) and returns the
// header of the image:
//   - the primary HDU;
//   - or, when the primary HDU has no data and no WCS and the file has a second image HDU (a
//     tile-compressed .fz file), that one, its keywords as of the uncompressed image.
//
//   Result<Header> h = read_header("m31.new");
//   const Keyword* k = h->find("DATE-OBS");      // nullptr when absent
//   k->value                                     // "2026-12-12T21:03:04.5" (quotes removed)
//
// Errors (kInvalidInput) name the file and say what cfitsio found: not a FITS file, a
// truncated header, no such file.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"

namespace plumb::fits {

struct Keyword {
  std::string name;     // upper case, as in the file ("DATE-OBS")
  std::string value;    // a string's text without its quotes or trailing blanks; else as written
  std::string comment;  // the text after '/', trimmed
  // cfitsio's type of the value: 'C' string, 'L' logical, 'I' integer, 'F' floating point,
  // 'X' complex; ' ' for a record without a value (COMMENT, HISTORY, blank).
  char type = ' ';
};

struct Header {
  std::string path;  // the file, for messages
  int hdu = 1;       // 1-based HDU the header came from
  std::vector<Keyword> keywords;
  // Every keyrecord, 80 characters each, without END: the input of wcslib's wcspih.
  std::string records;

  // The first keyword named `name` (exact, upper case), or nullptr.
  const Keyword* find(std::string_view name) const;
};

Result<Header> read_header(const std::string& path);

}  // namespace plumb::fits
