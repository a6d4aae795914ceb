#include "daq/bridge_protocol.h"

namespace plumb::daq {
namespace {

void put_u16(std::vector<uint8_t>& out, uint16_t v) {
  out.push_back(static_cast<uint8_t>(v));
  out.push_back(static_cast<uint8_t>(v >> 8));
}
void put_u32(std::vector<uint8_t>& out, uint32_t v) {
  put_u16(out, static_cast<uint16_t>(v));
  put_u16(out, static_cast<uint16_t>(v >> 16));
}
// The body with its 4-byte length prefix in front.
std::vector<uint8_t> framed(const std::vector<uint8_t>& body) {
  std::vector<uint8_t> out;
  out.reserve(body.size() + 4);
  put_u32(out, static_cast<uint32_t>(body.size()));
  out.insert(out.end(), body.begin(), body.end());
  return out;
}

// Bounds-checked reading of a message body.
class Reader {
 public:
  explicit Reader(std::span<const uint8_t> b) : b_(b) {}
  bool u8(uint8_t& v) {
    if (pos_ + 1 > b_.size()) return false;
    v = b_[pos_++];
    return true;
  }
  bool u16(uint16_t& v) {
    if (pos_ + 2 > b_.size()) return false;
    v = static_cast<uint16_t>(b_[pos_] | (b_[pos_ + 1] << 8));
    pos_ += 2;
    return true;
  }
  bool u32(uint32_t& v) {
    uint16_t lo, hi;
    if (!u16(lo) || !u16(hi)) return false;
    v = lo | (static_cast<uint32_t>(hi) << 16);
    return true;
  }
  bool bytes(size_t n, std::vector<uint8_t>& out) {
    if (pos_ + n > b_.size()) return false;
    out.assign(b_.begin() + static_cast<std::ptrdiff_t>(pos_),
               b_.begin() + static_cast<std::ptrdiff_t>(pos_ + n));
    pos_ += n;
    return true;
  }
  size_t pos() const { return pos_; }
  bool done() const { return pos_ == b_.size(); }

 private:
  std::span<const uint8_t> b_;
  size_t pos_ = 0;
};

Status malformed(const char* what, size_t offset, const char* field) {
  return Status(StatusCode::kInvalidInput, std::string("malformed bridge ") + what + " at byte " +
                                               std::to_string(offset + 4) + " (" + field +
                                               "); client and bridge disagree on the protocol");
}

}  // namespace

const char* bridge_status_name(BridgeStatus s) {
  switch (s) {
    case BridgeStatus::kOk:
      return "ok";
    case BridgeStatus::kTimeout:
      return "timeout";
    case BridgeStatus::kCrcError:
      return "crc-error";
    case BridgeStatus::kRefused:
      return "refused";
    case BridgeStatus::kBusy:
      return "busy";
    case BridgeStatus::kBusError:
      return "bus-error";
    case BridgeStatus::kBadRequest:
      return "bad-request";
    case BridgeStatus::kWithheld:
      return "withheld";
  }
  return "unknown";
}

std::vector<uint8_t> encode_request(const ClientRequest& r) {
  PLUMB_CHECK(r.token.size() <= 255 && r.frame.size() <= 0xFFFF);
  std::vector<uint8_t> out;
  out.push_back(kBridgeProtocolVersion);
  out.push_back(static_cast<uint8_t>(r.kind));
  put_u32(out, r.id);
  out.push_back(static_cast<uint8_t>(r.token.size()));
  out.insert(out.end(), r.token.begin(), r.token.end());
  out.push_back(r.node);
  put_u16(out, r.timeout_ms);
  put_u16(out, static_cast<uint16_t>(r.frame.size()));
  out.insert(out.end(), r.frame.begin(), r.frame.end());
  return framed(out);
}

std::vector<uint8_t> encode_answer(const BridgeAnswer& a) {
  size_t n = std::min<size_t>(a.data.size(), kMaxMessageBytes - 8);
  std::vector<uint8_t> out;
  out.push_back(kBridgeProtocolVersion);
  out.push_back(static_cast<uint8_t>(a.status));
  put_u32(out, a.id);
  put_u16(out, static_cast<uint16_t>(n));
  out.insert(out.end(), a.data.begin(), a.data.begin() + static_cast<std::ptrdiff_t>(n));
  return framed(out);
}

Result<uint32_t> decode_length(std::span<const uint8_t, 4> p) {
  uint32_t n = p[0] | (p[1] << 8) | (p[2] << 16) | (static_cast<uint32_t>(p[3]) << 24);
  if (n == 0 || n > kMaxMessageBytes) {
    return Status(StatusCode::kInvalidInput,
                  "bridge message length " + std::to_string(n) + " is outside 1.." +
                      std::to_string(kMaxMessageBytes) + "; is the peer a plumb bridge client?");
  }
  return n;
}

Result<ClientRequest> decode_request(std::span<const uint8_t> body) {
  Reader r(body);
  ClientRequest q;
  uint8_t version, kind, token_len;
  uint16_t frame_len;
  std::vector<uint8_t> token;
  if (!r.u8(version)) return malformed("request", r.pos(), "version");
  if (version != kBridgeProtocolVersion) {
    return Status(StatusCode::kInvalidInput,
                  "bridge protocol version " + std::to_string(version) +
                      " is not supported (this bridge speaks version 1)");
  }
  if (!r.u8(kind)) return malformed("request", r.pos(), "kind");
  if (kind < static_cast<uint8_t>(RequestKind::kTransaction) ||
      kind > static_cast<uint8_t>(RequestKind::kWithdraw)) {
    return malformed("request", r.pos() - 1, "unknown kind");
  }
  q.kind = static_cast<RequestKind>(kind);
  if (!r.u32(q.id)) return malformed("request", r.pos(), "id");
  if (!r.u8(token_len) || !r.bytes(token_len, token)) return malformed("request", r.pos(), "token");
  q.token.assign(token.begin(), token.end());
  if (!r.u8(q.node)) return malformed("request", r.pos(), "node");
  if (!r.u16(q.timeout_ms)) return malformed("request", r.pos(), "timeout");
  if (!r.u16(frame_len) || !r.bytes(frame_len, q.frame)) {
    return malformed("request", r.pos(), "frame");
  }
  if (!r.done()) return malformed("request", r.pos(), "trailing bytes");
  return q;
}

Result<BridgeAnswer> decode_answer(std::span<const uint8_t> body) {
  Reader r(body);
  BridgeAnswer a;
  uint8_t version, status;
  uint16_t len;
  if (!r.u8(version) || version != kBridgeProtocolVersion) {
    return malformed("answer", 0, "version");
  }
  if (!r.u8(status) || status > static_cast<uint8_t>(BridgeStatus::kWithheld)) {
    return malformed("answer", 1, "status");
  }
  a.status = static_cast<BridgeStatus>(status);
  if (!r.u32(a.id)) return malformed("answer", r.pos(), "id");
  if (!r.u16(len) || !r.bytes(len, a.data)) return malformed("answer", r.pos(), "data");
  if (!r.done()) return malformed("answer", r.pos(), "trailing bytes");
  return a;
}

}  // namespace plumb::daq
