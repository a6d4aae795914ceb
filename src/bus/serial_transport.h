// SerialTransport: the 9-bit bus on a real UART (termios), usually a USB-RS485 adapter.
//
// The 9th bit rides in the parity position. Address words go out with mark parity, data words
// with space parity (CMSPAR); the port is switched between the two with tcsetattr(TCSADRAIN),
// which waits until the previous characters have left. Input is read with space parity, INPCK
// and PARMRK: a character whose 9th bit is 1 fails the parity check and reaches us as the
// three bytes FF 00 c, a genuine FF data byte as FF FF (ParmrkDecoder undoes this). Framing
// errors are marked the same way, so they surface as words with the wrong 9th bit and fail
// the frame check upstream.
//
// RS485 direction: TIOCSRS485 (RTS high while sending) is requested when `rs485` is set; many
// drivers refuse it (the adapter switches direction itself, as FTDI and CH340 RS485 boards do)
// and then `notes()` says so. USB-UART limits (latency timer, CMSPAR support, turnaround) are
// in docs/bus.md.
//
// Without hardware the transport runs on a pseudo-terminal: ptys ignore parity, so tests there
// check framing (byte order, FF escaping, timeouts); the 9-bit logic is tested on the
// simulated bus and in ParmrkDecoder's unit tests.
#pragma once

#include <cstdint>
#include <deque>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "bus/transport.h"

namespace plumb::bus {

// Turns the PARMRK byte stream of a port in space parity into 9-bit words. Stateful across
// reads: an escape may be split between two reads.
class ParmrkDecoder {
 public:
  void feed(std::span<const uint8_t> bytes, std::vector<Word>& out);
  // True while an escape sequence is incomplete.
  bool pending() const { return state_ != State::kPlain; }
  void reset() { state_ = State::kPlain; }

 private:
  enum class State { kPlain, kAfterFF, kAfterFF00 };
  State state_ = State::kPlain;
};

struct SerialOptions {
  int baud = 115200;  // one of the standard termios rates, 1200 ... 4000000
  bool rs485 = true;  // ask the driver for RS485 direction control (TIOCSRS485)
  // The adapter hears its own transmission (half-duplex boards whose receiver stays on): every
  // byte sent comes back before the reply. receive() then checks the echo against what was
  // sent and drops it; a difference is a collision on the bus (another master, a node talking
  // out of turn, noise) and fails the transaction with the byte that differs. Only the 8 data
  // bits are compared (ptys, where this is tested, drop the 9th).
  bool echo = false;
};

class SerialTransport final : public Transport {
 public:
  // Opens and configures `device` (raw mode, 8 data bits, CMSPAR, PARMRK). kInvalidInput for a
  // baud rate termios does not offer; kUnavailable if the device cannot be opened/configured.
  static Result<std::unique_ptr<SerialTransport>> open(const std::string& device,
                                                       SerialOptions options);
  ~SerialTransport() override;

  Status send(std::span<const Word> words) override;
  Result<size_t> receive(std::vector<Word>& out, Clock::time_point deadline) override;
  void discard_input() override;
  int baud() const override { return options_.baud; }
  std::string describe() const override;

  // Whether the driver accepted TIOCSRS485.
  bool rs485_enabled() const { return rs485_enabled_; }
  // What the driver did not support, for the log ("" if everything was accepted).
  const std::string& notes() const { return notes_; }
  int fd() const { return fd_; }

 private:
  SerialTransport(int fd, std::string device, SerialOptions options);
  Status set_parity(bool mark);
  // Checks words[from..] against the pending echo and removes the echoed ones.
  Status strip_echo(std::vector<Word>& words, size_t from);

  int fd_;
  std::string device_;
  SerialOptions options_;
  bool mark_ = false;  // current parity of the port: true = mark (address), false = space
  bool rs485_enabled_ = false;
  std::string notes_;
  ParmrkDecoder decoder_;
  std::deque<uint8_t> echo_;  // bytes sent whose echo has not come back yet (options_.echo)
  size_t echo_index_ = 0;     // bytes of the current echo already checked, for the message
};

}  // namespace plumb::bus
