// A small HTTP/1.1 server-side request parser and response writer, for the Alpaca server
// (alpaca/server.h). It takes bytes as they come off a socket and says, for the bytes buffered
// so far, whether they hold a whole request, need more, or are malformed (with the status to
// answer and why). Sizes are bounded, so a client can make the server hold at most
// max_line + max_header_bytes + max_body bytes per connection.
//
//   std::string buffer;                        // bytes read from the connection, appended
//   ParseResult r = parse_request(buffer, limits);
//   if (r.state == ParseState::kComplete) { handle(r.request); buffer.erase(0, r.consumed); }
//   else if (r.state == ParseState::kError) { send(format_response(r.status, ...)); close(); }
//   // kIncomplete: read more (and if r.expects_continue, send "100 Continue" once)
//
// What it accepts (RFC 9112): a request line METHOD SP target SP HTTP/1.x (empty lines before it
// are skipped); lines end in CRLF or a bare LF; header names are tokens followed directly by ':'
// (whitespace before the colon, folded lines and CR without LF are errors); HTTP/1.1 needs
// exactly one Host; a body by Content-Length (one value, digits only) or
// Transfer-Encoding: chunked (both at once is an error; other codings are 501). Keep-alive:
// HTTP/1.1 unless "Connection: close", HTTP/1.0 only with "Connection: keep-alive".
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "core/status.h"

namespace plumb::alpaca {

struct HttpLimits {
  size_t max_line = 4096;           // request line, bytes (431/414 above it)
  size_t max_header_bytes = 16384;  // all header lines together
  size_t max_headers = 64;
  size_t max_body = 65536;  // a decoded body (413 above it)
};

struct HttpRequest {
  std::string method;     // as sent (methods are case-sensitive)
  std::string target;     // the request target as sent, e.g. /api/v1/telescope/0/altitude?a=1
  std::string path;       // target up to '?', still percent-encoded
  std::string query;      // after '?', without it ("" if none)
  int minor_version = 1;  // HTTP/1.minor
  std::vector<std::pair<std::string, std::string>> headers;  // names as sent, values trimmed
  std::string body;                                          // decoded (chunks joined)
  bool keep_alive = true;

  // The first header of this name (ASCII case-insensitive), if any.
  std::optional<std::string> header(std::string_view name) const;
};

enum class ParseState { kIncomplete, kComplete, kError };

struct ParseResult {
  ParseState state = ParseState::kIncomplete;
  size_t consumed = 0;  // kComplete: bytes of the buffer this request took
  HttpRequest request;  // kComplete
  int status = 0;       // kError: the HTTP status to answer (400, 413, 414, 431, 501, 505)
  std::string error;    // kError: why, for the response body
  // kIncomplete with the headers complete and "Expect: 100-continue": the client waits for
  // an interim 100 response before it sends the body.
  bool expects_continue = false;
};

// Parses the request at the start of `buffer`.
ParseResult parse_request(std::string_view buffer, const HttpLimits& limits = {});

// "HTTP/1.1 <status> <reason>" with Content-Type, Content-Length, Server and, when
// !keep_alive, "Connection: close"; `extra_headers` are whole lines without CRLF.
std::string format_response(int status, std::string_view content_type, std::string_view body,
                            bool keep_alive, const std::vector<std::string>& extra_headers = {});

// The reason phrase of a status this server sends ("OK", "Bad Request", ...).
const char* reason_phrase(int status);

// name=value pairs of an application/x-www-form-urlencoded body or a query string, in order,
// '+' as a space and %XX decoded; a piece without '=' has an empty value, empty pieces are
// skipped. kInvalidInput naming the byte offset for a bad %-escape.
Result<std::vector<std::pair<std::string, std::string>>> parse_form(std::string_view text);

// Percent-decodes a path ('+' stays '+'); kInvalidInput for a bad escape.
Result<std::string> percent_decode_path(std::string_view text);

// ASCII case-insensitive equality.
bool iequals(std::string_view a, std::string_view b);

}  // namespace plumb::alpaca
