// Frames on the 9-bit bus: encoding, checking, and the receiver state machine of a node.
//
// Layout (wire.h): addr len cmd seq payload[len] crc_lo crc_hi. encode_frame() writes one;
// check_frame() validates a complete byte sequence (the master uses it on replies).
//
// FrameReceiver is the node's side: it is fed every 9-bit word the UART receives, with a
// timestamp in ticks of a free-running 16-bit counter, and hands over a frame only when it is
// well-formed, addressed to this node (or multicast), and the line has stayed quiet for
// `commit_gap` ticks after its last byte. The quiet gap is what makes an overlong frame (more
// bytes than len says) detectable before the node acts on it. Frames for other nodes are
// skipped silently; frames for this node that are short (cut off by the next address word or
// by `timeout` ticks of silence), long, or fail the CRC are dropped and counted, never handed
// over. While a frame is pending (poll() returned true and release() was not called yet) a
// further frame for this node is dropped and counted as an overrun.
//
// Freestanding (AVR and host). Not thread-safe: on the AVR push() runs in the receive
// interrupt, so the main loop calls poll() and release() with interrupts disabled.
#pragma once

#include <stddef.h>
#include <stdint.h>

#include "protocol/wire.h"

namespace plumb {
namespace protocol {

// Writes the frame (len + 6 bytes) to `out` and returns its size. `addr` is the destination
// in a request and the source in a reply; `payload` may be null when len == 0.
size_t encode_frame(uint8_t addr, uint8_t cmd, uint8_t seq, const uint8_t* payload, uint8_t len,
                    uint8_t* out);

// True when `bytes` (n of them, addr first) is exactly one frame: n == len + 6 and the CRC
// matches.
bool check_frame(const uint8_t* bytes, size_t n);

struct RxCounters {
  uint16_t frames_ok;
  uint16_t crc_errors;
  uint16_t short_frames;
  uint16_t long_frames;
  uint16_t rx_overruns;
};

class FrameReceiver {
 public:
  // Call init() before anything else.
  // `buffer` holds a whole frame: at least frame_size(max_payload) bytes, owned by the caller.
  // `address`: this node's address (multicast is always accepted as well). Ticks: any unit;
  // the firmware uses 1/115200 s. commit_gap: quiet ticks after a complete frame before it is
  // handed over; timeout: silence that cuts off a frame being received.
  void init(uint8_t* buffer, uint8_t max_payload, uint8_t address, uint16_t commit_gap,
            uint16_t timeout);
  void set_address(uint8_t address) { address_ = address; }
  uint8_t address() const { return address_; }

  // One received word (bit 8 = address flag) at time `now`.
  void push(uint16_t word, uint16_t now);
  // True while a well-formed frame for this node is pending. Call it often: it also applies
  // the commit gap and the timeout.
  bool poll(uint16_t now);
  // Gives the pending frame's buffer back; the next frame may be received.
  void release();
  // True while a frame is partly received or complete but not yet handed over: the line is
  // busy, the node must not start a transmission.
  bool busy() const { return state_ == kFill || state_ == kComplete; }
  // True when poll() will hand over a frame for this node within `ticks` of `now`, if the rest
  // of it follows back to back at `char_ticks` per character: it is complete and only its quiet
  // gap is left, or its length is known and its bytes are still arriving (a line quiet for more
  // than two characters is not waited for: its frame may take up to `timeout`). The node uses
  // this to hold an I2C transaction that would otherwise delay its reply.
  bool ready_within(uint16_t now, uint16_t ticks, uint16_t char_ticks) const;

  // The pending frame (valid while poll() returns true).
  uint8_t frame_address() const { return buf_[0]; }
  uint8_t frame_len() const { return buf_[1]; }
  uint8_t frame_cmd() const { return buf_[2]; }
  uint8_t frame_seq() const { return buf_[3]; }
  const uint8_t* frame_payload() const { return buf_ + kHeaderSize; }
  bool frame_is_multicast() const { return buf_[0] == kAddressMulticast; }

  RxCounters counters;

 private:
  enum State : uint8_t {
    kIdle,       // waiting for an address word
    kSkip,       // ignoring data words until the next address word
    kFill,       // collecting a frame for this node
    kComplete,   // all len + 6 bytes in, CRC good, waiting for the quiet gap
    kReady,      // handed over
    kReadySkip,  // handed over, and ignoring the words that follow
  };
  void start_frame(uint8_t addr);

  // No default member initializers: the firmware's Node stays trivially constructible (zeroed
  // .bss, no start-up constructor). init() sets every member.
  uint8_t* buf_;
  uint8_t max_payload_;
  uint8_t address_;
  uint8_t state_;
  uint8_t pos_;
  uint16_t crc_;
  uint16_t last_;
  uint16_t commit_gap_;
  uint16_t timeout_;
};

}  // namespace protocol
}  // namespace plumb
