// Transport: the master's end of the 9-bit bus, whatever carries it.
//
// Two implementations: SerialTransport (a real UART, usually a USB-RS485 adapter, with the 9th
// bit carried as mark/space parity) and SimTransport (a socket to `plumb sim`, which hosts
// simulated nodes). The bridge runs one transaction at a time over a Transport:
//
//   auto t = open_transport("sim:/tmp/plumb-sim.sock");   // or "serial:/dev/ttyUSB0:115200"
//   if (!t.ok()) ... t.status().message() says why
//   t.value()->send(words);                                 // address word + data words
//   std::vector<Word> in;
//   t.value()->receive(in, deadline);                       // whatever arrived by the deadline
//
// A Transport is used from one thread at a time. It never interprets frames; the bridge does.
#pragma once

#include <chrono>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "bus/word.h"
#include "core/status.h"

namespace plumb::bus {

using Clock = std::chrono::steady_clock;

class Transport {
 public:
  virtual ~Transport() = default;

  // Queues `words` for the wire in order. Returns when the driver has them (they may still be
  // on their way). kUnavailable if the port or the simulator connection is gone.
  virtual Status send(std::span<const Word> words) = 0;

  // Appends the words received so far to `out`, waiting until at least one arrives or until
  // `deadline`. Returns the number appended (0 at the deadline), or kUnavailable.
  virtual Result<size_t> receive(std::vector<Word>& out, Clock::time_point deadline) = 0;

  // Drops whatever has been received and not read (the tail of a late or broken reply).
  virtual void discard_input() = 0;

  // Baud rate of the bus, bits per second (wire time of replies is derived from it).
  virtual int baud() const = 0;

  // Simulated seconds per real second: 1 for real hardware; the simulator's speed factor for
  // the simulated bus. Protocol times (reply delay, wire time) shrink by this factor.
  virtual double speed() const { return 1.0; }

  // "serial:/dev/ttyUSB0:115200", "sim:/tmp/x.sock": for logs.
  virtual std::string describe() const = 0;
};

// Opens a transport from its command-line spelling:
//   serial:DEVICE[:BAUD]   a serial port (BAUD defaults to 115200)
//   sim:SOCKET             the Unix socket of a running `plumb sim`
// kInvalidInput for a malformed spec (the message shows the accepted forms), kUnavailable if
// the device or socket cannot be opened.
Result<std::unique_ptr<Transport>> open_transport(std::string_view spec);

}  // namespace plumb::bus
