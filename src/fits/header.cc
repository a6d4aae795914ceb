#include "fits/header.h"

#include <fitsio.h>

#include <cstring>
#include <memory>

namespace plumb::fits {
namespace {

// cfitsio's message for a status and the messages it left on its stack, one sentence.
std::string cfitsio_error(int status) {
  char text[FLEN_STATUS] = {};
  fits_get_errstatus(status, text);
  std::string out = text;
  char msg[FLEN_ERRMSG];
  while (fits_read_errmsg(msg)) {
    std::string m = msg;
    while (!m.empty() && (m.back() == ' ' || m.back() == '\n')) m.pop_back();
    if (!m.empty() && out.find(m) == std::string::npos) out += "; " + m;
  }
  return out;
}

std::string trim(std::string s) {
  const size_t a = s.find_first_not_of(' ');
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(' ');
  return s.substr(a, b - a + 1);
}

// A FITS string value: 'text' with '' for a quote inside; trailing blanks are not significant.
std::string unquote(const char* value) {
  std::string out;
  const char* p = std::strchr(value, '\'');
  if (!p) return trim(value);
  for (++p; *p; ++p) {
    if (*p == '\'') {
      if (p[1] != '\'') break;
      ++p;
    }
    out += *p;
  }
  while (!out.empty() && out.back() == ' ') out.pop_back();
  return out;
}

struct FileCloser {
  void operator()(fitsfile* f) const {
    int status = 0;
    fits_close_file(f, &status);
  }
};

Status bad(const std::string& path, const std::string& what) {
  return Status(StatusCode::kInvalidInput, path + ": " + what);
}

}  // namespace

const Keyword* Header::find(std::string_view name) const {
  for (const Keyword& k : keywords)
    if (k.name == name) return &k;
  return nullptr;
}

Result<Header> read_header(const std::string& path) {
  fits_clear_errmsg();
  fitsfile* raw = nullptr;
  int status = 0;
  if (fits_open_diskfile(&raw, path.c_str(), READONLY, &status))
    return bad(path, "cannot be read as FITS (" + cfitsio_error(status) +
                         "); give a FITS image (.fits, .fit, .fts, solve-field's .new or .wcs)");
  std::unique_ptr<fitsfile, FileCloser> file(raw);

  Header h;
  h.path = path;
  int naxis = 0;
  char ctype1[FLEN_VALUE];
  fits_get_img_dim(raw, &naxis, &status);
  int has_ctype = 0;
  {
    int s = 0;
    fits_read_key(raw, TSTRING, "CTYPE1", ctype1, nullptr, &s);
    has_ctype = s == 0;
    fits_clear_errmsg();  // an absent CTYPE1 is an answer, not an error
  }
  int hdus = 0;
  fits_get_num_hdus(raw, &hdus, &status);
  if (status) return bad(path, "a damaged FITS header (" + cfitsio_error(status) + ")");
  if (naxis == 0 && !has_ctype && hdus > 1) {
    int type = 0;
    if (fits_movabs_hdu(raw, 2, &type, &status) || type != IMAGE_HDU) {
      // Not an image extension: stay with the primary header, whose errors say what is missing.
      status = 0;
      fits_clear_errmsg();
      fits_movabs_hdu(raw, 1, &type, &status);
    } else {
      h.hdu = 2;
    }
  }

  char* text = nullptr;
  int nkeys = 0;
  if (fits_convert_hdr2str(raw, 0, nullptr, 0, &text, &nkeys, &status))
    return bad(path, "a damaged FITS header (" + cfitsio_error(status) + ")");
  std::unique_ptr<char, void (*)(char*)> owned(text, [](char* p) {
    int s = 0;
    fits_free_memory(p, &s);
  });
  h.records.assign(text, std::strlen(text));
  for (int i = 0; i < nkeys; ++i) {
    char card[FLEN_CARD] = {};
    std::memcpy(card, text + 80 * i, 80);
    char name[FLEN_KEYWORD] = {};
    char value[FLEN_VALUE] = {};
    char comment[FLEN_COMMENT] = {};
    int len = 0, s = 0;
    fits_get_keyname(card, name, &len, &s);
    Keyword k;
    k.name = trim(name);
    fits_parse_value(card, value, comment, &s);
    if (s)
      return bad(path, "keyword record " + std::to_string(i + 1) + " ('" + trim(card) +
                           "') is malformed (" + cfitsio_error(s) + ")");
    k.comment = trim(comment);
    if (value[0] != '\0') {
      char type = ' ';
      fits_get_keytype(value, &type, &s);
      if (s) {
        // An unquoted value cfitsio cannot type (e.g. a bare word): keep its text.
        s = 0;
        fits_clear_errmsg();
        k.type = 'C';
        k.value = trim(value);
      } else if (type == 'C') {
        k.type = 'C';
        k.value = unquote(value);
      } else {
        k.type = type;
        k.value = trim(value);
      }
    }
    h.keywords.push_back(std::move(k));
  }
  return h;
}

}  // namespace plumb::fits
