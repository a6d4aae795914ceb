#include "alpaca/http.h"

#include <algorithm>
#include <cstdint>

namespace plumb::alpaca {
namespace {

char lower(char c) { return c >= 'A' && c <= 'Z' ? static_cast<char>(c - 'A' + 'a') : c; }

// RFC 9110 tchar.
bool is_tchar(char c) {
  if ((c >= '0' && c <= '9') || (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z')) return true;
  return std::string_view("!#$%&'*+-.^_`|~").find(c) != std::string_view::npos;
}

bool is_token(std::string_view s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), is_tchar);
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

ParseResult error(int status, std::string why) {
  ParseResult r;
  r.state = ParseState::kError;
  r.status = status;
  r.error = std::move(why);
  return r;
}

// The line that starts at `pos`: [pos, end of its text) and the offset after its LF; nullopt
// when no LF has arrived yet. A CR is allowed only right before the LF.
struct Line {
  std::string_view text;
  size_t next = 0;
  bool bad_cr = false;
};
std::optional<Line> line_at(std::string_view buffer, size_t pos) {
  const size_t nl = buffer.find('\n', pos);
  if (nl == std::string_view::npos) return std::nullopt;
  Line l;
  l.text = buffer.substr(pos, nl - pos);
  if (!l.text.empty() && l.text.back() == '\r') l.text.remove_suffix(1);
  l.bad_cr = l.text.find('\r') != std::string_view::npos;
  l.next = nl + 1;
  return l;
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// Decodes %XX (and '+' as a space when `plus_is_space`); `offset` is where `text` starts in
// the caller's input, for the message.
Result<std::string> decode(std::string_view text, bool plus_is_space, size_t offset) {
  std::string out;
  out.reserve(text.size());
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (c == '%') {
      const int hi = i + 1 < text.size() ? hex_value(text[i + 1]) : -1;
      const int lo = i + 2 < text.size() ? hex_value(text[i + 2]) : -1;
      if (hi < 0 || lo < 0) {
        return Status(StatusCode::kInvalidInput,
                      "bad %-escape at byte " + std::to_string(offset + i) +
                          " (a '%' must be followed by two hexadecimal digits)");
      }
      out.push_back(static_cast<char>(hi * 16 + lo));
      i += 2;
    } else if (c == '+' && plus_is_space) {
      out.push_back(' ');
    } else {
      out.push_back(c);
    }
  }
  return out;
}

// Decodes a chunked body that starts at `pos`. On success `consumed` is the offset after the
// last chunk's trailers.
ParseResult decode_chunked(std::string_view buffer, size_t pos, const HttpLimits& limits,
                           HttpRequest request) {
  std::string body;
  for (;;) {
    std::optional<Line> size_line = line_at(buffer, pos);
    if (!size_line) {
      if (buffer.size() - pos > limits.max_line) return error(400, "chunk size line too long");
      return {};
    }
    if (size_line->bad_cr) return error(400, "CR without LF in a chunk size line");
    std::string_view digits = size_line->text.substr(0, size_line->text.find(';'));
    digits = trim(digits);
    if (digits.empty() || digits.size() > 8)
      return error(400, "bad chunk size '" + std::string(digits) + "'");
    uint64_t size = 0;
    for (char c : digits) {
      const int v = hex_value(c);
      if (v < 0) return error(400, "bad chunk size '" + std::string(digits) + "'");
      size = size * 16 + static_cast<uint64_t>(v);
    }
    pos = size_line->next;
    if (size == 0) {
      // Trailer fields, ignored, up to the empty line.
      size_t trailer_bytes = 0;
      for (;;) {
        std::optional<Line> t = line_at(buffer, pos);
        if (!t) {
          if (buffer.size() - pos > limits.max_header_bytes) {
            return error(431, "chunked trailers too large");
          }
          return {};
        }
        trailer_bytes += t->next - pos;
        if (trailer_bytes > limits.max_header_bytes) {
          return error(431, "chunked trailers too large");
        }
        pos = t->next;
        if (t->text.empty()) break;
      }
      ParseResult r;
      r.state = ParseState::kComplete;
      r.consumed = pos;
      request.body = std::move(body);
      r.request = std::move(request);
      return r;
    }
    if (body.size() + size > limits.max_body) {
      return error(413, "request body larger than " + std::to_string(limits.max_body) + " bytes");
    }
    if (buffer.size() - pos < size + 1) return {};
    body.append(buffer.substr(pos, size));
    pos += size;
    if (buffer[pos] == '\n') {
      pos += 1;
    } else if (buffer[pos] == '\r') {
      if (buffer.size() - pos < 2) return {};
      if (buffer[pos + 1] != '\n') return error(400, "chunk data not followed by CRLF");
      pos += 2;
    } else {
      return error(400, "chunk data not followed by CRLF");
    }
  }
}

}  // namespace

bool iequals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    if (lower(a[i]) != lower(b[i])) return false;
  }
  return true;
}

std::optional<std::string> HttpRequest::header(std::string_view name) const {
  for (const auto& [n, v] : headers) {
    if (iequals(n, name)) return v;
  }
  return std::nullopt;
}

ParseResult parse_request(std::string_view buffer, const HttpLimits& limits) {
  size_t pos = 0;
  // Empty lines before the request line are skipped (RFC 9112 §2.2).
  for (;;) {
    if (buffer.substr(pos).starts_with("\r\n")) {
      pos += 2;
    } else if (buffer.substr(pos).starts_with("\n")) {
      pos += 1;
    } else {
      break;
    }
    if (pos > limits.max_line) return error(400, "too many empty lines before the request");
  }
  std::optional<Line> request_line = line_at(buffer, pos);
  if (!request_line) {
    if (buffer.size() - pos > limits.max_line) {
      return error(414, "request line longer than " + std::to_string(limits.max_line) + " bytes");
    }
    return {};
  }
  if (request_line->text.size() > limits.max_line) {
    return error(414, "request line longer than " + std::to_string(limits.max_line) + " bytes");
  }
  if (request_line->bad_cr) return error(400, "CR without LF in the request line");

  HttpRequest request;
  {
    const std::string_view line = request_line->text;
    const size_t sp1 = line.find(' ');
    const size_t sp2 = sp1 == std::string_view::npos ? sp1 : line.find(' ', sp1 + 1);
    if (sp2 == std::string_view::npos || line.find(' ', sp2 + 1) != std::string_view::npos) {
      return error(400, "the request line must be METHOD SP TARGET SP HTTP/1.1");
    }
    const std::string_view method = line.substr(0, sp1);
    const std::string_view target = line.substr(sp1 + 1, sp2 - sp1 - 1);
    const std::string_view version = line.substr(sp2 + 1);
    if (!is_token(method)) return error(400, "bad method '" + std::string(method) + "'");
    if (target.empty() || std::any_of(target.begin(), target.end(), [](char c) {
          return static_cast<unsigned char>(c) <= 0x20 || c == 0x7f;
        })) {
      return error(400, "bad request target");
    }
    if (version.size() != 8 || !version.starts_with("HTTP/") || version[6] != '.' ||
        version[5] < '0' || version[5] > '9' || version[7] < '0' || version[7] > '9') {
      return error(400, "bad HTTP version '" + std::string(version) + "'");
    }
    if (version[5] != '1') {
      return error(505, "HTTP version " + std::string(version.substr(5)) +
                            " is not supported (HTTP/1.0 and HTTP/1.1 are)");
    }
    request.method = std::string(method);
    request.minor_version = version[7] == '0' ? 0 : 1;  // 1.x above 1 is read as 1.1
    request.target = std::string(target);
    std::string_view path_query = target;
    if (target.front() != '/') {
      // Absolute form (RFC 9112 §3.2.2): scheme://authority[/path][?query].
      const size_t scheme_end = target.find("://");
      if (scheme_end == std::string_view::npos ||
          !(iequals(target.substr(0, scheme_end), "http") ||
            iequals(target.substr(0, scheme_end), "https"))) {
        return error(400, "the request target must be a path starting with '/'");
      }
      const size_t path_start = target.find_first_of("/?", scheme_end + 3);
      path_query =
          path_start == std::string_view::npos ? std::string_view("/") : target.substr(path_start);
    }
    const size_t q = path_query.find('?');
    request.path = std::string(path_query.substr(0, q));
    if (request.path.empty()) request.path = "/";
    request.query = q == std::string_view::npos ? "" : std::string(path_query.substr(q + 1));
  }

  // Header fields, up to the empty line.
  pos = request_line->next;
  const size_t headers_start = pos;
  for (;;) {
    std::optional<Line> l = line_at(buffer, pos);
    if (!l) {
      if (buffer.size() - headers_start > limits.max_header_bytes) {
        return error(
            431, "header fields larger than " + std::to_string(limits.max_header_bytes) + " bytes");
      }
      return {};
    }
    if (l->next - headers_start > limits.max_header_bytes) {
      return error(
          431, "header fields larger than " + std::to_string(limits.max_header_bytes) + " bytes");
    }
    pos = l->next;
    if (l->text.empty()) break;
    if (l->bad_cr) return error(400, "CR without LF in a header line");
    if (l->text.front() == ' ' || l->text.front() == '\t') {
      return error(400, "folded header lines (obs-fold) are not accepted");
    }
    const size_t colon = l->text.find(':');
    if (colon == std::string_view::npos) return error(400, "a header line without ':'");
    const std::string_view name = l->text.substr(0, colon);
    if (!is_token(name)) {
      return error(400, "bad header name '" + std::string(name) +
                            "' (no whitespace is allowed before the ':')");
    }
    const std::string_view value = trim(l->text.substr(colon + 1));
    if (std::any_of(value.begin(), value.end(), [](char c) {
          const auto u = static_cast<unsigned char>(c);
          return (u < 0x20 && c != '\t') || u == 0x7f;
        })) {
      return error(400, "a control character in header " + std::string(name));
    }
    if (request.headers.size() == limits.max_headers) {
      return error(431, "more than " + std::to_string(limits.max_headers) + " header fields");
    }
    request.headers.emplace_back(std::string(name), std::string(value));
  }
  const size_t body_start = pos;

  size_t hosts = 0;
  std::vector<std::string> lengths;
  std::optional<std::string> transfer_encoding;
  bool close = false, keep_alive_token = false, expects_continue = false;
  for (const auto& [name, value] : request.headers) {
    if (iequals(name, "Host")) ++hosts;
    if (iequals(name, "Content-Length")) lengths.push_back(value);
    if (iequals(name, "Transfer-Encoding")) {
      if (transfer_encoding) return error(400, "more than one Transfer-Encoding header");
      transfer_encoding = value;
    }
    if (iequals(name, "Expect") && iequals(value, "100-continue")) expects_continue = true;
    if (iequals(name, "Connection")) {
      std::string_view rest = value;
      while (!rest.empty()) {
        const size_t comma = rest.find(',');
        const std::string_view option = trim(rest.substr(0, comma));
        close |= iequals(option, "close");
        keep_alive_token |= iequals(option, "keep-alive");
        rest = comma == std::string_view::npos ? std::string_view() : rest.substr(comma + 1);
      }
    }
  }
  if (request.minor_version == 1 && hosts != 1) {
    return error(
        400, hosts == 0 ? "an HTTP/1.1 request needs a Host header" : "more than one Host header");
  }
  request.keep_alive = !close && (request.minor_version == 1 || keep_alive_token);

  if (transfer_encoding) {
    if (!lengths.empty()) {
      return error(400, "both Content-Length and Transfer-Encoding: send one of them");
    }
    if (request.minor_version == 0) return error(400, "Transfer-Encoding in an HTTP/1.0 request");
    if (!iequals(trim(*transfer_encoding), "chunked")) {
      return error(
          501, "Transfer-Encoding '" + *transfer_encoding + "' is not supported (only chunked is)");
    }
    ParseResult r = decode_chunked(buffer, body_start, limits, std::move(request));
    if (r.state == ParseState::kIncomplete) r.expects_continue = expects_continue;
    return r;
  }

  uint64_t length = 0;
  for (const std::string& text : lengths) {
    if (text.empty() || text.size() > 18 ||
        !std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; })) {
      return error(400, "bad Content-Length '" + text + "' (digits only)");
    }
    if (text != lengths.front()) return error(400, "Content-Length headers that disagree");
    length = std::stoull(text);
  }
  if (length > limits.max_body) {
    return error(413, "request body larger than " + std::to_string(limits.max_body) + " bytes");
  }
  if (buffer.size() - body_start < length) {
    ParseResult r;
    r.expects_continue = expects_continue;
    return r;
  }
  request.body = std::string(buffer.substr(body_start, length));
  ParseResult r;
  r.state = ParseState::kComplete;
  r.consumed = body_start + length;
  r.request = std::move(request);
  return r;
}

const char* reason_phrase(int status) {
  switch (status) {
    case 100:
      return "Continue";
    case 200:
      return "OK";
    case 400:
      return "Bad Request";
    case 401:
      return "Unauthorized";
    case 404:
      return "Not Found";
    case 405:
      return "Method Not Allowed";
    case 408:
      return "Request Timeout";
    case 413:
      return "Content Too Large";
    case 414:
      return "URI Too Long";
    case 431:
      return "Request Header Fields Too Large";
    case 500:
      return "Internal Server Error";
    case 501:
      return "Not Implemented";
    case 503:
      return "Service Unavailable";
    case 505:
      return "HTTP Version Not Supported";
    default:
      return "Unknown";
  }
}

std::string format_response(int status, std::string_view content_type, std::string_view body,
                            bool keep_alive, const std::vector<std::string>& extra_headers) {
  std::string out = "HTTP/1.1 " + std::to_string(status) + " " + reason_phrase(status) + "\r\n";
  out += "Server: plumb-alpaca\r\n";
  out += "Content-Type: " + std::string(content_type) + "\r\n";
  out += "Content-Length: " + std::to_string(body.size()) + "\r\n";
  if (!keep_alive) out += "Connection: close\r\n";
  for (const std::string& h : extra_headers) out += h + "\r\n";
  out += "\r\n";
  out += body;
  return out;
}

Result<std::vector<std::pair<std::string, std::string>>> parse_form(std::string_view text) {
  std::vector<std::pair<std::string, std::string>> out;
  size_t start = 0;
  while (start <= text.size()) {
    size_t amp = text.find('&', start);
    if (amp == std::string_view::npos) amp = text.size();
    const std::string_view piece = text.substr(start, amp - start);
    if (!piece.empty()) {
      const size_t eq = piece.find('=');
      Result<std::string> name = decode(piece.substr(0, eq), true, start);
      if (!name.ok()) return name.status();
      std::string value;
      if (eq != std::string_view::npos) {
        Result<std::string> v = decode(piece.substr(eq + 1), true, start + eq + 1);
        if (!v.ok()) return v.status();
        value = std::move(v).value();
      }
      out.emplace_back(std::move(name).value(), std::move(value));
    }
    start = amp + 1;
  }
  return out;
}

Result<std::string> percent_decode_path(std::string_view text) { return decode(text, false, 0); }

}  // namespace plumb::alpaca
