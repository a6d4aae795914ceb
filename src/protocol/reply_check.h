// Internal to the protocol module (master.cc and motor.cc): building requests and the errors
// for replies that do not fit, one copy for sensor and motor commands alike. Not part of the
// public API; callers outside src/protocol use master.h and motor.h.
//
//   Request r = detail::make_request(address, kCmdIdentify, seq);
//   if (Status s = detail::expect_reply(reply, kCmdIdentify); !s.ok()) return s;
//   if (reply.payload.size() != kIdentifySize)
//     return detail::payload_size_error(reply, kIdentifySize);
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "core/status.h"
#include "protocol/master.h"

namespace plumb::protocol::detail {

Request make_request(uint8_t address, uint8_t cmd, uint8_t seq, std::vector<uint8_t> payload = {});
// "node A: <command> (seq S): ", the start of every message about a reply.
std::string reply_prefix(const ReplyFrame& f);
// kInvalidInput with reply_prefix(f) + what.
Status reply_problem(const ReplyFrame& f, const std::string& what);
// OK when `f` answers `cmd` with status OK; else the Status to return (reply_status()).
Status expect_reply(const ReplyFrame& f, uint8_t cmd);
// The payload after the status byte has the wrong size for the command (`want` bytes).
Status payload_size_error(const ReplyFrame& f, size_t want);

}  // namespace plumb::protocol::detail
