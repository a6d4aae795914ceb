#include "protocol/frame.h"

#include "protocol/crc16.h"

// On the AVR the receiver's members are reached through `this` (2-byte displacement loads);
// inlined or cloned for a global object they become 4-byte absolute loads, which costs the
// bootloader more flash than its 2 KiB section has.
#ifdef __AVR__
#define PLUMB_OUT_OF_LINE __attribute__((noinline, noclone))
#else
#define PLUMB_OUT_OF_LINE
#endif

namespace plumb {
namespace protocol {

size_t encode_frame(uint8_t addr, uint8_t cmd, uint8_t seq, const uint8_t* payload, uint8_t len,
                    uint8_t* out) {
  out[0] = addr;
  out[1] = len;
  out[2] = cmd;
  out[3] = seq;
  for (uint8_t i = 0; i < len; ++i) out[kHeaderSize + i] = payload[i];
  const size_t body = size_t{kHeaderSize} + len;
  put_u16(out + body, crc16(out, body));
  return body + kCrcSize;
}

bool check_frame(const uint8_t* bytes, size_t n) {
  if (n < kFrameOverhead || n != frame_size(bytes[1])) return false;
  return crc16(bytes, n - kCrcSize) == get_u16(bytes + n - kCrcSize);
}

PLUMB_OUT_OF_LINE void FrameReceiver::init(uint8_t* buffer, uint8_t max_payload, uint8_t address,
                                           uint16_t commit_gap, uint16_t timeout) {
  buf_ = buffer;
  max_payload_ = max_payload;
  address_ = address;
  commit_gap_ = commit_gap;
  timeout_ = timeout;
  state_ = kIdle;
  pos_ = 0;
  crc_ = 0;
  last_ = 0;
  counters = RxCounters{};
}

PLUMB_OUT_OF_LINE void FrameReceiver::start_frame(uint8_t addr) {
  if (addr != address_ && addr != kAddressMulticast) {
    state_ = kSkip;
    return;
  }
  buf_[0] = addr;
  pos_ = 1;
  crc_ = crc16_update(kCrcInit, addr);
  state_ = kFill;
}

PLUMB_OUT_OF_LINE void FrameReceiver::push(uint16_t word, uint16_t now) {
  last_ = now;
  const uint8_t byte = static_cast<uint8_t>(word);
  if (word & kAddressFlag) {
    const bool for_us = byte == address_ || byte == kAddressMulticast;
    switch (state_) {
      case kFill:
        ++counters.short_frames;
        start_frame(byte);
        return;
      case kComplete:
        // The frame was complete and nothing followed it but a new frame: it stands.
        ++counters.frames_ok;
        if (for_us) ++counters.rx_overruns;
        state_ = kReadySkip;
        return;
      case kReady:
      case kReadySkip:
        if (for_us) ++counters.rx_overruns;
        state_ = kReadySkip;
        return;
      default:
        start_frame(byte);
        return;
    }
  }
  switch (state_) {
    case kFill:
      break;
    case kComplete:
      ++counters.long_frames;
      state_ = kSkip;
      return;
    default:
      return;  // not ours, or a stray byte outside any frame
  }
  if (pos_ == 1 && byte > max_payload_) {
    ++counters.long_frames;
    state_ = kSkip;
    return;
  }
  buf_[pos_++] = byte;
  const uint8_t body = static_cast<uint8_t>(kHeaderSize + buf_[1]);
  if (pos_ <= body) {
    crc_ = crc16_update(crc_, byte);
    return;
  }
  if (pos_ < body + kCrcSize) return;
  if (get_u16(buf_ + body) == crc_) {
    state_ = kComplete;
  } else {
    ++counters.crc_errors;
    state_ = kSkip;
  }
}

PLUMB_OUT_OF_LINE bool FrameReceiver::poll(uint16_t now) {
  const uint16_t quiet = static_cast<uint16_t>(now - last_);
  switch (state_) {
    case kFill:
      if (quiet > timeout_) {
        ++counters.short_frames;
        state_ = kIdle;
      }
      return false;
    case kComplete:
      if (quiet < commit_gap_) return false;
      ++counters.frames_ok;
      state_ = kReady;
      return true;
    case kReady:
    case kReadySkip:
      return true;
    default:
      return false;
  }
}

PLUMB_OUT_OF_LINE bool FrameReceiver::ready_within(uint16_t now, uint16_t ticks,
                                                   uint16_t char_ticks) const {
  const uint16_t quiet = static_cast<uint16_t>(now - last_);
  uint16_t left;
  if (state_ == kComplete) {
    left = commit_gap_;
  } else if (state_ == kFill && pos_ >= 2 && quiet <= 2 * char_ticks) {
    const uint8_t bytes = static_cast<uint8_t>(frame_size(buf_[1]) - pos_);
    left = static_cast<uint16_t>(bytes * char_ticks + commit_gap_);
  } else {
    return false;
  }
  return left <= quiet || static_cast<uint16_t>(left - quiet) <= ticks;
}

void FrameReceiver::release() {
  if (state_ == kReady) state_ = kIdle;
  if (state_ == kReadySkip) state_ = kSkip;
}

}  // namespace protocol
}  // namespace plumb
