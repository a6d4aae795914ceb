// BridgeClient: the client side of the bridge's TCP protocol (bridge_protocol.h).
//
// Shared by `plumb daq`, the campaign tool and the INDI driver. call() and transact() send one
// request and block until its answer (with a deadline). A client may also keep several
// requests in flight (the bridge queues up to --queue per client and answers them in order):
// submit() sends one and returns its id, await() collects that answer; answers that arrive for
// other outstanding ids are kept until they are awaited. This lets the DAQ put node k+1's
// request in the bridge's queue while node k's reply is still on the wire or being stored, so
// the bus never idles between the two. Open several clients for independent work (the bridge
// serves clients round-robin).
//
//   auto c = BridgeClient::connect("127.0.0.1:7430", token);
//   Result<protocol::ReplyFrame> r = c.value()->call(protocol::make_identify(3, seq));
//   if (!r.ok()) ... r.status().message(): "node 3: Identify: no reply within 7.0 ms; ..."
//
//   Result<uint32_t> a = c.value()->submit(protocol::make_download(1, s1, cursor1, 4));
//   Result<uint32_t> b = c.value()->submit(protocol::make_download(2, s2, cursor2, 4));
//   Result<protocol::ReplyFrame> ra = c.value()->await(a.value(), request1);   // in any order
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/status.h"
#include "daq/bridge_protocol.h"
#include "protocol/master.h"

namespace plumb::daq {

class BridgeClient {
 public:
  // "HOST:PORT" (IPv4, IPv6 in brackets, or a name). kInvalidInput for a malformed address,
  // kUnavailable if nothing answers within `connect_timeout`.
  static Result<std::unique_ptr<BridgeClient>> connect(
      const std::string& host_port, std::string token = "",
      std::chrono::milliseconds connect_timeout = std::chrono::milliseconds(3000));
  ~BridgeClient();

  // Sends one request frame to `node` and waits for the bridge's answer (any status). The
  // bridge applies `timeout_ms` (0 = its default); this call waits that long plus a grace
  // period for queueing. kUnavailable if the connection breaks or the answer does not come.
  Result<BridgeAnswer> transact(uint8_t node, const std::vector<uint8_t>& frame,
                                uint16_t timeout_ms = 0);

  // The whole exchange for a protocol request: kOk with the parsed reply that matches it, or a
  // Status whose message names the node and the command and says what went wrong
  // (timeout, CRC error, refusal, a reply to another request).
  // StatusCode: kUnavailable for timeouts, CRC errors and connection trouble (worth a
  // retry), kInvalidInput for refusals and mismatches.
  Result<protocol::ReplyFrame> call(const protocol::Request& request, uint16_t timeout_ms = 0);

  // Sends a transaction request without waiting for its answer; its id for await().
  // kUnavailable if the connection breaks. The caller must await() every id it submits.
  // kHeld: the bridge sends the frame without its CRC and waits for release(id) (or
  // withdraw(id)) before it sends the rest; the node acts only on a complete frame, so the
  // request may travel while the caller commits what it acknowledges. A hold not released
  // within the bridge's limit (10 ms of bus time) is answered kWithheld (await: kUnavailable).
  enum class Submit { kNow, kHeld };
  Result<uint32_t> submit(const protocol::Request& request, uint16_t timeout_ms = 0,
                          Submit how = Submit::kNow);
  // Lets a held request's CRC go out; or makes sure it never does. Not answered by the bridge.
  Status release(uint32_t id);
  Status withdraw(uint32_t id);
  // The answer to a submitted request, checked as by call() (`request` is the one submitted
  // under `id`). Sets last_status(). Waits as long as call() would.
  Result<protocol::ReplyFrame> await(uint32_t id, const protocol::Request& request,
                                     uint16_t timeout_ms = 0);

  // The bridge's status for the last call() or transact() (kBusError when the connection
  // failed): lets a caller tell a corrupted reply (the node is alive) from silence.
  BridgeStatus last_status() const { return last_status_; }

  // The bridge's counters as JSON text.
  Result<std::string> statistics();

  const std::string& address() const { return address_; }

 private:
  BridgeClient(int fd, std::string address, std::string token);
  Result<BridgeAnswer> exchange(const ClientRequest& request, std::chrono::milliseconds wait);
  Status send_request(const ClientRequest& request, std::chrono::steady_clock::time_point deadline);
  // Reads answers until the one for `id`; answers for other outstanding ids are kept.
  Result<BridgeAnswer> wait_answer(uint32_t id, std::chrono::steady_clock::time_point deadline,
                                   std::chrono::milliseconds wait);
  Status end_hold(uint32_t id, RequestKind kind);
  ClientRequest transaction_request(uint8_t node, const std::vector<uint8_t>& frame,
                                    uint16_t timeout_ms);
  Result<protocol::ReplyFrame> check_answer(const protocol::Request& request,
                                            Result<BridgeAnswer> a);

  int fd_;
  std::string address_;
  std::string token_;
  uint32_t next_id_ = 1;
  BridgeStatus last_status_ = BridgeStatus::kOk;
  std::vector<uint32_t> outstanding_;       // submitted, answer not yet read
  std::map<uint32_t, BridgeAnswer> early_;  // read before they were awaited
};

// Splits "HOST:PORT" / "[V6]:PORT". kInvalidInput with the accepted forms otherwise.
Result<std::pair<std::string, uint16_t>> split_host_port(const std::string& host_port);

}  // namespace plumb::daq
