// The bus master's side of a firmware-in-the-loop run: requests in, checked replies out.
//
// SimavrMaster drives one SimavrNode the way the bridge drives a real node: it puts a
// request's 9-bit words on the wire, runs the simulation until the reply frame is complete
// (or the protocol's reply timeout passes), and checks the reply with the protocol's master
// side (parse_reply, match_reply). It also measures what the protocol promises about timing
// (docs/protocol.md): the delay from the end of the request's last word to the start of the
// reply's first word (at most max_reply_delay_us(cmd)) and the longest gap between reply words
// (at most one character time).
//
//   SimavrMaster master(*node);
//   Result<protocol::ReplyFrame> r = master.transact(protocol::make_identify(5, master.seq()));
//   Result<protocol::IdentifyReply> id = protocol::parse_identify(*r);
#pragma once

#include <cstdint>
#include <vector>

#include "core/status.h"
#include "fil/simavr_node.h"
#include "protocol/master.h"

namespace plumb::fil {

struct ReplyTiming {
  double reply_delay_us = 0;   // end of the request's last word -> start of the reply
  double max_word_gap_us = 0;  // longest idle time between two reply words
  uint64_t request_end_cycle = 0;
  uint64_t reply_end_cycle = 0;
};

class SimavrMaster {
 public:
  explicit SimavrMaster(SimavrNode& node) : node_(node) {}

  // A fresh sequence number (0, 1, 2, ... mod 256).
  uint8_t seq() { return seq_++; }

  // How long transact() waits for the first reply word after the request and between reply
  // words. Default (0): the protocol's max_reply_delay_us(cmd) plus four character times.
  void set_reply_timeout_us(double us) { reply_timeout_us_ = us; }

  // Sends a unicast request and returns the node's reply, checked against the request.
  // kUnavailable when no complete reply arrives within the protocol's timeout (the message
  // says how many bytes did arrive); kInvalidInput for a malformed or mismatched reply.
  Result<protocol::ReplyFrame> transact(const protocol::Request& request,
                                        ReplyTiming* timing = nullptr);
  // Sends 9-bit words (e.g. a deliberately corrupted frame) and returns whatever the node sent
  // back until the line had been quiet for `quiet_us` after the words ended.
  std::vector<uint16_t> send_raw(const std::vector<uint16_t>& words, double quiet_us);
  // Sends a multicast request and waits the protocol's settle time; the node must stay
  // silent: kInvalidInput if it sends anything.
  Status multicast(const protocol::Request& request);

  // Runs the node for `us` microseconds of simulated time.
  void wait_us(double us);

 private:
  uint64_t cycles(double us) const;
  double micros(uint64_t cycles) const;

  SimavrNode& node_;
  uint8_t seq_ = 0;
  double reply_timeout_us_ = 0;  // 0: the protocol's default
};

}  // namespace plumb::fil
