// The TCP protocol between bridge clients (DAQ, campaign tool, INDI driver) and `plumb bridge`.
//
// Every message, in both directions, is a 4-byte little-endian length followed by that many
// bytes (at most kMaxMessageBytes). All integers are little-endian. docs/bus.md has the same
// layout with a worked example.
//
// Client -> bridge (ClientRequest):
//   u8  version        kBridgeProtocolVersion
//   u8  kind           1 = transaction, 2 = statistics, 3 = held transaction, 4 = release,
//                      5 = withdraw
//   u32 id             chosen by the client, echoed in the answer
//   u8  token_len      then token_len bytes of the shared token (may be 0 on loopback)
//   u8  node           target node address (must equal frame[0])
//   u16 timeout_ms     0 = the bridge's default (the protocol's reply timing at the bus rate)
//   u16 frame_len      then the request frame: addr len cmd seq payload crc (protocol/wire.h)
//
// Bridge -> client (BridgeAnswer):
//   u8  version
//   u8  status         BridgeStatus
//   u32 id             the request's id
//   u16 data_len       then data: the reply frame bytes (kOk), a UTF-8 message (errors), or a
//                      JSON document (statistics)
//
// A multicast request (node 0xFF) gets kOk with no data once it is on the wire. Answers to one
// client come in the order of its requests.
//
// Held transaction (kind 3): the bridge puts the frame on the wire except its last two bytes
// (the CRC) and waits for the client's release (kind 4, same id, node 0, empty frame; never
// answered) before it sends them. A node acts on a frame only once its CRC is in, so the client
// can have the request travel while it is still making the request true, e.g. while it commits
// the bins that the request's cursor acknowledges. A withdraw (kind 5), a client that goes away,
// or a release that does not come within the hold limit (half the nodes' 20 ms frame timeout)
// leaves the frame without its end: no node acts on it (the next address word cuts it off), and
// the held request is answered kWithheld. A release or withdraw for an id that is not held is
// ignored (the hold may have ended already).
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/status.h"

namespace plumb::daq {

inline constexpr uint8_t kBridgeProtocolVersion = 1;
inline constexpr uint32_t kMaxMessageBytes = 4096;

enum class RequestKind : uint8_t {
  kTransaction = 1,
  kStatistics = 2,
  kHeldTransaction = 3,
  kRelease = 4,
  kWithdraw = 5,
};

enum class BridgeStatus : uint8_t {
  kOk = 0,
  kTimeout = 1,     // no complete reply within the timeout
  kCrcError = 2,    // a complete reply whose CRC (or 9th bit) was wrong
  kRefused = 3,     // bad token, or a firmware-upgrade command without --allow-upgrade
  kBusy = 4,        // this client already has the maximum number of requests queued
  kBusError = 5,    // the transport failed (adapter unplugged, simulator gone)
  kBadRequest = 6,  // malformed message, frame not matching node, bad request CRC
  kWithheld = 7,    // a held request's end never went out (withdrawn, or not released in time)
};
const char* bridge_status_name(BridgeStatus s);

struct ClientRequest {
  RequestKind kind = RequestKind::kTransaction;
  uint32_t id = 0;
  std::string token;
  uint8_t node = 0;
  uint16_t timeout_ms = 0;
  std::vector<uint8_t> frame;
};

struct BridgeAnswer {
  BridgeStatus status = BridgeStatus::kOk;
  uint32_t id = 0;
  std::vector<uint8_t> data;
  std::string text() const { return std::string(data.begin(), data.end()); }
};

// Whole messages, length prefix included.
std::vector<uint8_t> encode_request(const ClientRequest& r);
std::vector<uint8_t> encode_answer(const BridgeAnswer& a);
// Bodies (after the length prefix). kInvalidInput naming the byte offset on a malformed body.
Result<ClientRequest> decode_request(std::span<const uint8_t> body);
Result<BridgeAnswer> decode_answer(std::span<const uint8_t> body);

// Reads the 4-byte length prefix; kInvalidInput if it exceeds kMaxMessageBytes or is 0.
Result<uint32_t> decode_length(std::span<const uint8_t, 4> prefix);

}  // namespace plumb::daq
