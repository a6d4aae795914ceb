// SimTransport: the 9-bit bus carried over a Unix socket to `plumb sim`.
//
// The socket protocol (docs/bus.md, "Simulated bus"): on connecting, the simulator sends one
// text line, "plumb-sim 1 baud=<bits/s> speed=<factor>\n", then both directions carry a plain
// stream of 9-bit words, each as two bytes little-endian (bits 9-15 zero). The simulator
// delivers words at the times the wire would: 11 bit times per word at the configured baud
// rate, divided by the speed factor (speed 1 = real time). Only one master may be connected;
// a second connection gets the line "plumb-sim busy\n" and is closed.
#pragma once

#include <memory>
#include <string>

#include "bus/transport.h"

namespace plumb::bus {

struct SimHello {
  int baud = 0;
  double speed = 1.0;
};

// Parses the greeting line (without the newline); kInvalidInput if it is not one.
Result<SimHello> parse_sim_hello(const std::string& line);
std::string format_sim_hello(const SimHello& hello);

class SimTransport final : public Transport {
 public:
  // Connects to the simulator's socket and reads its greeting (waiting up to 2 s).
  static Result<std::unique_ptr<SimTransport>> connect(const std::string& socket_path);
  ~SimTransport() override;

  Status send(std::span<const Word> words) override;
  Result<size_t> receive(std::vector<Word>& out, Clock::time_point deadline) override;
  void discard_input() override;
  int baud() const override { return hello_.baud; }
  std::string describe() const override { return "sim:" + path_; }
  double speed() const override { return hello_.speed; }

 private:
  SimTransport(int fd, std::string path, SimHello hello);

  int fd_;
  std::string path_;
  SimHello hello_;
  int odd_byte_ = -1;  // first byte of a word split between two reads
};

}  // namespace plumb::bus
