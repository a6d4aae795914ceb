#include "bus/posix_io.h"

#include <poll.h>

#include <cerrno>
#include <cstring>

namespace plumb::bus {

bool wait_readable(int fd, Clock::time_point deadline) {
  for (;;) {
    auto left = deadline - Clock::now();
    if (left <= Clock::duration::zero()) {
      left = Clock::duration::zero();
    }
    auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(left).count();
    timespec ts{static_cast<time_t>(ns / 1000000000), static_cast<long>(ns % 1000000000)};
    pollfd p{fd, POLLIN, 0};
    int r = ::ppoll(&p, 1, &ts, nullptr);
    if (r > 0) return true;
    if (r < 0 && errno == EINTR) continue;
    return false;
  }
}

std::string errno_text() { return std::strerror(errno); }

}  // namespace plumb::bus
