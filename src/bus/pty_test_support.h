// A pseudo-terminal for tests of the serial transport: the transport opens `slave`, the test
// plays the far end (an adapter and the nodes behind it) on `master`.
#pragma once

#include <fcntl.h>
#include <stdlib.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <string>
#include <thread>
#include <vector>

namespace plumb::bus::testing {

struct Pty {
  int master = -1;
  std::string slave;
  Pty() {
    master = posix_openpt(O_RDWR | O_NOCTTY);
    if (master >= 0 && grantpt(master) == 0 && unlockpt(master) == 0) slave = ptsname(master);
  }
  ~Pty() {
    if (master >= 0) close(master);
  }
  Pty(const Pty&) = delete;
  Pty& operator=(const Pty&) = delete;
  // Reads until `want` bytes came or 2 s passed.
  std::vector<uint8_t> read_master(size_t want) {
    std::vector<uint8_t> got;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(2);
    while (got.size() < want && std::chrono::steady_clock::now() < deadline) {
      uint8_t b[64];
      fcntl(master, F_SETFL, O_NONBLOCK);
      ssize_t n = read(master, b, std::min(sizeof b, want - got.size()));
      if (n > 0) {
        got.insert(got.end(), b, b + n);
      } else {
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
    }
    return got;
  }
};

}  // namespace plumb::bus::testing
