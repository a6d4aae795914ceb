#include "protocol/reply_check.h"

#include <cstdio>

namespace plumb::protocol::detail {

Request make_request(uint8_t address, uint8_t cmd, uint8_t seq, std::vector<uint8_t> payload) {
  Request r;
  r.address = address;
  r.cmd = cmd;
  r.seq = seq;
  r.payload = std::move(payload);
  return r;
}

std::string reply_prefix(const ReplyFrame& f) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "node %u: %s (seq %u): ", f.address, command_name(f.cmd), f.seq);
  return buf;
}

Status reply_problem(const ReplyFrame& f, const std::string& what) {
  return Status(StatusCode::kInvalidInput, reply_prefix(f) + what);
}

Status expect_reply(const ReplyFrame& f, uint8_t cmd) {
  if (f.cmd != cmd)
    return reply_problem(f, std::string("expected a reply to ") + command_name(cmd));
  return reply_status(f);
}

Status payload_size_error(const ReplyFrame& f, size_t want) {
  return reply_problem(f, "payload has " + std::to_string(f.payload.size()) +
                              " bytes after the status, expected " + std::to_string(want) +
                              "; node firmware and host disagree on the protocol version");
}

}  // namespace plumb::protocol::detail
