// Small POSIX helpers shared by the transports and the simulated bus (internal to bus).
#pragma once

#include <chrono>
#include <string>

#include "bus/transport.h"

namespace plumb::bus {

// Waits until `fd` is readable or `deadline` passes (sub-millisecond resolution, ppoll).
// Returns true if readable (or hung up: the next read tells which).
bool wait_readable(int fd, Clock::time_point deadline);

// strerror(errno) as a string.
std::string errno_text();

}  // namespace plumb::bus
