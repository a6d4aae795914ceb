#include "bus/sim_transport.h"

#include <fcntl.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

#include "bus/posix_io.h"

namespace plumb::bus {

Result<SimHello> parse_sim_hello(const std::string& line) {
  SimHello h;
  int version = 0;
  int consumed = 0;
  if (std::sscanf(line.c_str(), "plumb-sim %d baud=%d speed=%lf%n", &version, &h.baud, &h.speed,
                  &consumed) != 3 ||
      static_cast<size_t>(consumed) != line.size()) {
    return Status(StatusCode::kInvalidInput,
                  "not a plumb-sim greeting: '" + line + "'; is the socket a `plumb sim`?");
  }
  if (version != 1) {
    return Status(StatusCode::kInvalidInput,
                  "plumb-sim protocol version " + std::to_string(version) +
                      " is not supported (this bridge speaks version 1)");
  }
  if (h.baud <= 0 || !(h.speed > 0)) {
    return Status(StatusCode::kInvalidInput, "plumb-sim greeting has a bad baud or speed: " + line);
  }
  return h;
}

std::string format_sim_hello(const SimHello& hello) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "plumb-sim 1 baud=%d speed=%g", hello.baud, hello.speed);
  return buf;
}

Result<std::unique_ptr<SimTransport>> SimTransport::connect(const std::string& socket_path) {
  sockaddr_un addr{};
  if (socket_path.size() >= sizeof addr.sun_path) {
    return Status(StatusCode::kInvalidInput, "socket path too long: " + socket_path);
  }
  int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return Status(StatusCode::kUnavailable, "socket: " + errno_text());
  addr.sun_family = AF_UNIX;
  std::memcpy(addr.sun_path, socket_path.c_str(), socket_path.size() + 1);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    std::string why = errno_text();
    ::close(fd);
    return Status(StatusCode::kUnavailable, "cannot connect to simulator socket " + socket_path +
                                                ": " + why + "; is `plumb sim` running?");
  }
  std::string line;
  auto deadline = Clock::now() + std::chrono::seconds(2);
  for (;;) {
    if (!wait_readable(fd, deadline)) {
      ::close(fd);
      return Status(StatusCode::kUnavailable, socket_path + ": no greeting from the simulator");
    }
    char c;
    ssize_t n = ::read(fd, &c, 1);
    if (n <= 0) {
      ::close(fd);
      return Status(StatusCode::kUnavailable, socket_path + ": simulator closed the connection" +
                                                  (line.empty() ? "" : " (" + line + ")"));
    }
    if (c == '\n') break;
    line.push_back(c);
    if (line.size() > 200) break;
  }
  if (line == "plumb-sim busy") {
    ::close(fd);
    return Status(StatusCode::kUnavailable,
                  socket_path + ": the simulator already has a bus master connected");
  }
  Result<SimHello> hello = parse_sim_hello(line);
  if (!hello.ok()) {
    ::close(fd);
    return hello.status();
  }
  ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) | O_NONBLOCK);
  return std::unique_ptr<SimTransport>(new SimTransport(fd, socket_path, hello.value()));
}

SimTransport::SimTransport(int fd, std::string path, SimHello hello)
    : fd_(fd), path_(std::move(path)), hello_(hello) {}

SimTransport::~SimTransport() { ::close(fd_); }

Status SimTransport::send(std::span<const Word> words) {
  std::vector<uint8_t> bytes;
  bytes.reserve(words.size() * 2);
  for (Word w : words) {
    bytes.push_back(static_cast<uint8_t>(w & 0xFF));
    bytes.push_back(static_cast<uint8_t>((w >> 8) & 0x01));
  }
  size_t done = 0;
  while (done < bytes.size()) {
    ssize_t n = ::send(fd_, bytes.data() + done, bytes.size() - done, MSG_NOSIGNAL);
    if (n < 0 && (errno == EAGAIN || errno == EINTR)) {
      wait_readable(fd_, Clock::now() + std::chrono::milliseconds(1));
      continue;
    }
    if (n < 0) {
      return Status(StatusCode::kUnavailable,
                    path_ + ": lost the simulator (" + errno_text() + "); restart `plumb sim`");
    }
    done += static_cast<size_t>(n);
  }
  return Status::Ok();
}

Result<size_t> SimTransport::receive(std::vector<Word>& out, Clock::time_point deadline) {
  size_t before = out.size();
  uint8_t buf[1024];
  for (;;) {
    ssize_t n = ::read(fd_, buf, sizeof buf);
    if (n == 0) {
      return Status(StatusCode::kUnavailable,
                    path_ + ": the simulator closed the bus; restart `plumb sim`");
    }
    if (n > 0) {
      for (ssize_t i = 0; i < n; ++i) {
        if (odd_byte_ < 0) {
          odd_byte_ = buf[i];
        } else {
          out.push_back(static_cast<Word>((odd_byte_ | (buf[i] << 8)) & kWordMask));
          odd_byte_ = -1;
        }
      }
      if (out.size() > before) return out.size() - before;
      continue;
    }
    if (errno != EAGAIN && errno != EINTR) {
      return Status(StatusCode::kUnavailable, path_ + ": read: " + errno_text());
    }
    if (Clock::now() >= deadline || !wait_readable(fd_, deadline)) return size_t{0};
  }
}

void SimTransport::discard_input() {
  uint8_t buf[1024];
  for (;;) {
    ssize_t n = ::read(fd_, buf, sizeof buf);
    if (n <= 0) break;
    bool odd = ((odd_byte_ >= 0 ? 1 : 0) + n) % 2 == 1;  // keep word alignment
    odd_byte_ = odd ? buf[n - 1] : -1;
  }
}

}  // namespace plumb::bus
