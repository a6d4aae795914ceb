// The HTTP/1.1 request parser byte by byte: well-formed requests, every split point, bodies by
// length and by chunks, keep-alive, and each kind of malformed input with its status.
#include "alpaca/http.h"

#include <gtest/gtest.h>

#include <string>

namespace plumb::alpaca {
namespace {

const std::string kGet =
    "GET /api/v1/telescope/0/altitude?ClientID=1&ClientTransactionID=7 HTTP/1.1\r\n"
    "Host: 127.0.0.1:11111\r\n"
    "Accept: application/json\r\n"
    "\r\n";

TEST(HttpParser, ParsesAGetRequest) {
  ParseResult r = parse_request(kGet);
  ASSERT_EQ(r.state, ParseState::kComplete) << r.error;
  EXPECT_EQ(r.consumed, kGet.size());
  EXPECT_EQ(r.request.method, "GET");
  EXPECT_EQ(r.request.path, "/api/v1/telescope/0/altitude");
  EXPECT_EQ(r.request.query, "ClientID=1&ClientTransactionID=7");
  EXPECT_EQ(r.request.minor_version, 1);
  EXPECT_TRUE(r.request.keep_alive);
  EXPECT_EQ(r.request.header("host"), "127.0.0.1:11111");
  EXPECT_EQ(r.request.header("ACCEPT"), "application/json");
  EXPECT_FALSE(r.request.header("Content-Length"));
  EXPECT_EQ(r.request.body, "");
}

// However the bytes arrive, every prefix is incomplete and the whole is the same request.
TEST(HttpParser, EveryPrefixIsIncomplete) {
  const std::string put =
      "PUT /api/v1/telescope/0/connected HTTP/1.1\r\nHost: h\r\n"
      "Content-Type: application/x-www-form-urlencoded\r\nContent-Length: 35\r\n\r\n"
      "Connected=true&ClientTransactionID=3";
  ASSERT_EQ(put.size() - put.find("\r\n\r\n") - 4, 36u);  // one byte more than declared
  for (size_t n = 0; n < put.size() - 1; ++n) {
    ParseResult r = parse_request(std::string_view(put).substr(0, n));
    EXPECT_EQ(r.state, ParseState::kIncomplete) << "prefix of " << n << " bytes";
  }
  ParseResult r = parse_request(put);
  ASSERT_EQ(r.state, ParseState::kComplete);
  EXPECT_EQ(r.request.body, "Connected=true&ClientTransactionID=");
  EXPECT_EQ(r.consumed, put.size() - 1);  // the last byte belongs to the next request
}

TEST(HttpParser, PipelinedRequestsAreTakenOneAtATime) {
  const std::string two = kGet + kGet;
  ParseResult first = parse_request(two);
  ASSERT_EQ(first.state, ParseState::kComplete);
  ParseResult second = parse_request(std::string_view(two).substr(first.consumed));
  ASSERT_EQ(second.state, ParseState::kComplete);
  EXPECT_EQ(first.consumed + second.consumed, two.size());
}

TEST(HttpParser, BareLineFeedsAndLeadingEmptyLinesAreAccepted) {
  ParseResult r = parse_request("\r\n\nGET / HTTP/1.1\nHost: x\n\n");
  ASSERT_EQ(r.state, ParseState::kComplete) << r.error;
  EXPECT_EQ(r.request.path, "/");
}

TEST(HttpParser, KeepAliveFollowsTheVersionAndConnectionHeader) {
  EXPECT_FALSE(
      parse_request("GET / HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").request.keep_alive);
  EXPECT_FALSE(parse_request("GET / HTTP/1.1\r\nHost: x\r\nConnection: Upgrade, CLOSE\r\n\r\n")
                   .request.keep_alive);
  EXPECT_FALSE(parse_request("GET / HTTP/1.0\r\n\r\n").request.keep_alive);
  ParseResult ten = parse_request("GET / HTTP/1.0\r\nConnection: keep-alive\r\n\r\n");
  ASSERT_EQ(ten.state, ParseState::kComplete);  // HTTP/1.0 needs no Host
  EXPECT_TRUE(ten.request.keep_alive);
  EXPECT_EQ(ten.request.minor_version, 0);
}

TEST(HttpParser, ChunkedBodiesAreJoined) {
  const std::string req =
      "PUT /x HTTP/1.1\r\nHost: h\r\nTransfer-Encoding: chunked\r\n\r\n"
      "a;ext=1\r\nConnected=\r\n4\r\ntrue\r\n0\r\nTrailer: t\r\n\r\n";
  ParseResult r = parse_request(req);
  ASSERT_EQ(r.state, ParseState::kComplete) << r.error;
  EXPECT_EQ(r.request.body, "Connected=true");
  EXPECT_EQ(r.consumed, req.size());
  for (size_t n = 0; n < req.size(); ++n) {
    EXPECT_EQ(parse_request(std::string_view(req).substr(0, n)).state, ParseState::kIncomplete)
        << n;
  }
}

TEST(HttpParser, AbsoluteFormTargetsGiveTheirPath) {
  ParseResult r = parse_request(
      "GET http://host:1/management/apiversions?x=1 HTTP/1.1\r\n"
      "Host: host:1\r\n\r\n");
  ASSERT_EQ(r.state, ParseState::kComplete) << r.error;
  EXPECT_EQ(r.request.path, "/management/apiversions");
  EXPECT_EQ(r.request.query, "x=1");
}

TEST(HttpParser, ExpectContinueIsReportedBeforeTheBody) {
  ParseResult r = parse_request(
      "PUT /x HTTP/1.1\r\nHost: h\r\nExpect: 100-continue\r\nContent-Length: 4\r\n\r\n");
  EXPECT_EQ(r.state, ParseState::kIncomplete);
  EXPECT_TRUE(r.expects_continue);
}

struct Bad {
  const char* bytes;
  int status;
  const char* says;
};

TEST(HttpParser, MalformedRequestsGetTheirStatusAndReason) {
  const Bad cases[] = {
      {"GET /\r\nHost: x\r\n\r\n", 400, "METHOD SP TARGET SP HTTP/1.1"},
      {"GET  / HTTP/1.1\r\nHost: x\r\n\r\n", 400, "METHOD SP TARGET"},
      {"G(T / HTTP/1.1\r\nHost: x\r\n\r\n", 400, "bad method"},
      {"GET / HTTP/2.0\r\nHost: x\r\n\r\n", 505, "not supported"},
      {"GET / HTTQ/1.1\r\nHost: x\r\n\r\n", 400, "bad HTTP version"},
      {"GET relative HTTP/1.1\r\nHost: x\r\n\r\n", 400, "starting with '/'"},
      {"GET / HTTP/1.1\r\n\r\n", 400, "needs a Host"},
      {"GET / HTTP/1.1\r\nHost: a\r\nHost: b\r\n\r\n", 400, "more than one Host"},
      {"GET / HTTP/1.1\r\nHost : x\r\n\r\n", 400, "bad header name"},
      {"GET / HTTP/1.1\r\nHost: x\r\n folded\r\n\r\n", 400, "obs-fold"},
      {"GET / HTTP/1.1\r\nHost: x\r\nNoColon\r\n\r\n", 400, "without ':'"},
      {"GET / HTTP/1.1\r\nHost: x\rY\r\n\r\n", 400, "CR without LF"},
      {"PUT / HTTP/1.1\r\nHost: x\r\nContent-Length: -1\r\n\r\n", 400, "bad Content-Length"},
      {"PUT / HTTP/1.1\r\nHost: x\r\nContent-Length: 1\r\nContent-Length: 2\r\n\r\nab", 400,
       "disagree"},
      {"PUT / HTTP/1.1\r\nHost: x\r\nContent-Length: 1\r\nTransfer-Encoding: chunked\r\n\r\n", 400,
       "both Content-Length and Transfer-Encoding"},
      {"PUT / HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: gzip\r\n\r\n", 501, "only chunked"},
      {"PUT / HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\nzz\r\n", 400,
       "bad chunk size"},
      {"PUT / HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n2\r\nabX", 400,
       "not followed by CRLF"},
      {"PUT / HTTP/1.1\r\nHost: x\r\nContent-Length: 999999999\r\n\r\n", 413, "larger than"},
  };
  for (const Bad& c : cases) {
    ParseResult r = parse_request(c.bytes);
    ASSERT_EQ(r.state, ParseState::kError) << c.bytes;
    EXPECT_EQ(r.status, c.status) << c.bytes;
    EXPECT_NE(r.error.find(c.says), std::string::npos) << c.bytes << " -> " << r.error;
  }
}

TEST(HttpParser, SizesAreBounded) {
  HttpLimits small;
  small.max_line = 64;
  small.max_header_bytes = 128;
  small.max_headers = 3;
  small.max_body = 8;
  // A request line that never ends is refused once it passes the limit, before its LF.
  EXPECT_EQ(parse_request("GET /" + std::string(100, 'a'), small).status, 414);
  EXPECT_EQ(parse_request("GET /" + std::string(40, 'a'), small).state, ParseState::kIncomplete);
  // Headers without an end, and too many of them.
  EXPECT_EQ(parse_request("GET / HTTP/1.1\r\nX: " + std::string(200, 'b'), small).status, 431);
  EXPECT_EQ(
      parse_request("GET / HTTP/1.1\r\nHost: x\r\nA: 1\r\nB: 2\r\nC: 3\r\n\r\n", small).status,
      431);
  // A body over the limit, by length and by chunks.
  EXPECT_EQ(parse_request("PUT / HTTP/1.1\r\nHost: x\r\nContent-Length: 9\r\n\r\n", small).status,
            413);
  EXPECT_EQ(parse_request("PUT / HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n\r\n"
                          "5\r\n12345\r\n5\r\n",
                          small)
                .status,
            413);
  EXPECT_EQ(
      parse_request("PUT / HTTP/1.1\r\nHost: x\r\nContent-Length: 8\r\n\r\n12345678", small).state,
      ParseState::kComplete);
}

TEST(HttpResponse, FormatsStatusHeadersAndBody) {
  EXPECT_EQ(format_response(200, "application/json", "{}", true),
            "HTTP/1.1 200 OK\r\nServer: plumb-alpaca\r\nContent-Type: application/json\r\n"
            "Content-Length: 2\r\n\r\n{}");
  EXPECT_EQ(format_response(400, "text/plain", "no\n", false, {"X-A: 1"}),
            "HTTP/1.1 400 Bad Request\r\nServer: plumb-alpaca\r\nContent-Type: text/plain\r\n"
            "Content-Length: 3\r\nConnection: close\r\nX-A: 1\r\n\r\nno\n");
}

TEST(FormDecoding, DecodesPairsPlusAndEscapes) {
  auto f = parse_form("A=1&b=x+y%2Bz&&c&d=%7e");
  ASSERT_TRUE(f.ok());
  const std::vector<std::pair<std::string, std::string>> want = {
      {"A", "1"}, {"b", "x y+z"}, {"c", ""}, {"d", "~"}};
  EXPECT_EQ(f.value(), want);
  auto bad = parse_form("ok=1&x=%G1");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("byte 7"), std::string::npos) << bad.status().message();
  EXPECT_FALSE(parse_form("x=%4").ok());
  EXPECT_EQ(percent_decode_path("/a%2fb+c").value(), "/a/b+c");
}

}  // namespace
}  // namespace plumb::alpaca
