#include "fil/bus_master.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace plumb::fil {

uint64_t SimavrMaster::cycles(double us) const {
  return static_cast<uint64_t>(std::ceil(us * node_.frequency_hz() / 1e6));
}

double SimavrMaster::micros(uint64_t c) const { return c * 1e6 / node_.frequency_hz(); }

void SimavrMaster::wait_us(double us) { node_.run_cycles(cycles(us)); }

Result<protocol::ReplyFrame> SimavrMaster::transact(const protocol::Request& request,
                                                    ReplyTiming* timing) {
  PLUMB_CHECK(request.expects_reply());
  node_.take_output();
  node_.send(request.words());
  node_.run_until([&] { return node_.send_done(); }, cycles(1e6));
  // The line to the node is idle once the last word's stop bit has gone out.
  uint64_t request_end = node_.line_to_node_idle_cycle();
  node_.run_until([&] { return node_.cycle() >= request_end; }, cycles(1e5));

  protocol::ReplyAssembler assembler;
  size_t seen = 0;
  uint64_t word = node_.word_cycles();
  // The reply must begin within kMaxReplyDelayUs and continue without long gaps; allow a
  // generous margin here and check the promise separately through `timing`.
  uint64_t timeout = reply_timeout_us_ > 0
                         ? cycles(reply_timeout_us_)
                         : cycles(protocol::max_reply_delay_us(request.cmd)) + 4 * word;
  uint64_t deadline = request_end + timeout;
  bool done = node_.run_until(
      [&] {
        const auto& out = node_.output();
        while (seen < out.size()) {
          assembler.add(static_cast<uint8_t>(out[seen].word));
          deadline = out[seen].end_cycle + timeout;
          ++seen;
        }
        return assembler.complete() || node_.cycle() > deadline;
      },
      (deadline > node_.cycle() ? deadline - node_.cycle() : 0) + 1000 * word);
  std::vector<UartWord> out = node_.take_output();
  if (!done || !assembler.complete()) {
    return Status(StatusCode::kUnavailable, "node " + std::to_string(request.address) + ": " +
                                                protocol::command_name(request.cmd) +
                                                ": no complete reply (" +
                                                std::to_string(out.size()) + " bytes received)");
  }
  for (const UartWord& w : out) {
    if (w.word & protocol::kAddressFlag) {
      return Status(StatusCode::kInvalidInput,
                    "node " + std::to_string(request.address) +
                        ": a reply word has the 9th bit set; replies must have it clear");
    }
  }
  if (timing != nullptr) {
    timing->request_end_cycle = request_end;
    timing->reply_end_cycle = out.back().end_cycle;
    uint64_t first_start = out.front().end_cycle - word;
    timing->reply_delay_us = first_start > request_end ? micros(first_start - request_end) : 0;
    timing->max_word_gap_us = 0;
    for (size_t i = 1; i < out.size(); ++i) {
      uint64_t gap = out[i].end_cycle - out[i - 1].end_cycle - word;
      timing->max_word_gap_us = std::max(timing->max_word_gap_us, micros(gap));
    }
  }
  Result<protocol::ReplyFrame> reply = protocol::parse_reply(assembler.bytes());
  if (!reply.ok()) return reply.status();
  Status match = protocol::match_reply(request, reply.value());
  if (!match.ok()) return match;
  return reply;
}

std::vector<uint16_t> SimavrMaster::send_raw(const std::vector<uint16_t>& words, double quiet_us) {
  node_.take_output();
  node_.send(words);
  node_.run_until([&] { return node_.send_done(); }, cycles(1e6));
  uint64_t quiet = cycles(quiet_us);
  uint64_t last = node_.line_to_node_idle_cycle();
  size_t seen = 0;
  node_.run_until(
      [&] {
        if (node_.output().size() > seen) {
          seen = node_.output().size();
          last = node_.output().back().end_cycle;
        }
        return node_.cycle() > last + quiet;
      },
      cycles(2e6));
  std::vector<uint16_t> result;
  for (const UartWord& w : node_.take_output()) result.push_back(w.word);
  return result;
}

Status SimavrMaster::multicast(const protocol::Request& request) {
  PLUMB_CHECK(!request.expects_reply());
  std::vector<uint16_t> echo = send_raw(request.words(), protocol::kMulticastSettleUs);
  if (!echo.empty()) {
    return Status(StatusCode::kInvalidInput,
                  std::string(protocol::command_name(request.cmd)) + ": multicast answered with " +
                      std::to_string(echo.size()) + " bytes; nodes must stay silent");
  }
  return Status::Ok();
}

}  // namespace plumb::fil
