// libFuzzer target for the frame receiver (node side) and the reply parser (master side).
// Built and run by `make fuzz-frames` (mk/firmware.mk) with clang -fsanitize=fuzzer,address,
// undefined. Invariants checked on every input:
// - the receiver hands over only frames that pass check_frame(), are addressed to the node or
//   multicast, and fit the buffer;
// - parse_reply() and the typed decoders never read out of bounds, and accept only frames
//   whose CRC and length are right.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <vector>

#include "protocol/frame.h"
#include "protocol/master.h"

using namespace plumb::protocol;  // NOLINT

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // Node side: each input byte pair is (flags, byte): bit 0 of flags is the 9th bit, bits 1..7
  // the ticks since the previous word.
  constexpr uint8_t kMax = 8;
  uint8_t buf[kFrameOverhead + kMax];
  FrameReceiver rx;
  rx.init(buf, kMax, 3, 22, 2304);
  uint16_t t = 0;
  for (size_t i = 0; i + 1 < size; i += 2) {
    t = static_cast<uint16_t>(t + (data[i] >> 1) * 4);
    rx.push(static_cast<uint16_t>(((data[i] & 1) << 8) | data[i + 1]), t);
    if (rx.poll(static_cast<uint16_t>(t + 22))) {
      if (!check_frame(buf, frame_size(rx.frame_len()))) std::abort();
      if (rx.frame_len() > kMax) std::abort();
      if (rx.frame_address() != 3 && rx.frame_address() != kAddressMulticast) std::abort();
      rx.release();
    }
  }
  // Master side: the whole input as a reply.
  plumb::Result<ReplyFrame> f = parse_reply({data, size});
  if (f.ok()) {
    if (!check_frame(data, size)) std::abort();
    (void)parse_identify(f.value());
    (void)parse_config(f.value());
    (void)parse_read_latest(f.value());
    (void)parse_queue_status(f.value());
    (void)parse_download(f.value());
    (void)parse_counters(f.value());
    (void)parse_boot_crc(f.value());
  }
  return 0;
}
