#include "bus/serial_transport.h"

#include "bus/posix_io.h"

#include <fcntl.h>
#include <linux/serial.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <termios.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

namespace plumb::bus {
namespace {

speed_t speed_constant(int baud) {
  switch (baud) {
    case 1200:
      return B1200;
    case 2400:
      return B2400;
    case 4800:
      return B4800;
    case 9600:
      return B9600;
    case 19200:
      return B19200;
    case 38400:
      return B38400;
    case 57600:
      return B57600;
    case 115200:
      return B115200;
    case 230400:
      return B230400;
    case 460800:
      return B460800;
    case 500000:
      return B500000;
    case 921600:
      return B921600;
    case 1000000:
      return B1000000;
    case 2000000:
      return B2000000;
    case 4000000:
      return B4000000;
    default:
      return B0;
  }
}

}  // namespace

void ParmrkDecoder::feed(std::span<const uint8_t> bytes, std::vector<Word>& out) {
  for (uint8_t b : bytes) {
    switch (state_) {
      case State::kPlain:
        if (b == 0xFF) {
          state_ = State::kAfterFF;
        } else {
          out.push_back(data_word(b));
        }
        break;
      case State::kAfterFF:
        if (b == 0xFF) {  // FF FF: a genuine FF data byte
          out.push_back(data_word(0xFF));
          state_ = State::kPlain;
        } else if (b == 0x00) {
          state_ = State::kAfterFF00;
        } else {  // not an escape the line discipline makes; keep both bytes as data
          out.push_back(data_word(0xFF));
          out.push_back(data_word(b));
          state_ = State::kPlain;
        }
        break;
      case State::kAfterFF00:  // FF 00 c: c failed the space-parity check, its 9th bit is 1
        out.push_back(static_cast<Word>(kAddressBit | b));
        state_ = State::kPlain;
        break;
    }
  }
}

Result<std::unique_ptr<SerialTransport>> SerialTransport::open(const std::string& device,
                                                               SerialOptions options) {
  speed_t speed = speed_constant(options.baud);
  if (speed == B0) {
    return Status(StatusCode::kInvalidInput,
                  "baud rate " + std::to_string(options.baud) +
                      " is not a standard termios rate; use one of 9600, 19200, 38400, 57600, "
                      "115200, 230400, 460800, 500000, 921600, 1000000, 2000000");
  }
  int fd = ::open(device.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    return Status(StatusCode::kUnavailable, "cannot open serial port " + device + ": " +
                                                errno_text() +
                                                "; check the device name and its permissions "
                                                "(group dialout)");
  }
  std::unique_ptr<SerialTransport> t(new SerialTransport(fd, device, options));
  termios tio{};
  if (tcgetattr(fd, &tio) != 0) {
    return Status(StatusCode::kUnavailable,
                  device + " is not a serial port (tcgetattr: " + errno_text() + ")");
  }
  cfmakeraw(&tio);
  tio.c_cflag |= CLOCAL | CREAD | CS8 | PARENB | CMSPAR;
  tio.c_cflag &= ~(PARODD | CSTOPB | CRTSCTS);
  tio.c_iflag &= ~(IGNPAR | ISTRIP | IXON | IXOFF | IXANY);
  tio.c_iflag |= INPCK | PARMRK;
  tio.c_cc[VMIN] = 0;
  tio.c_cc[VTIME] = 0;
  cfsetispeed(&tio, speed);
  cfsetospeed(&tio, speed);
  if (tcsetattr(fd, TCSANOW, &tio) != 0) {
    return Status(StatusCode::kUnavailable, "cannot configure " + device + " for " +
                                                std::to_string(options.baud) +
                                                " baud with mark/space parity: " + errno_text());
  }
  termios check{};
  if (tcgetattr(fd, &check) == 0 && (check.c_cflag & (CMSPAR | PARENB)) != (CMSPAR | PARENB)) {
    t->notes_ +=
        "the driver does not keep mark/space parity (PARENB|CMSPAR): the 9th bit is not carried "
        "(expected on a pty; on an adapter, see docs/bus.md); ";
  }
  if (options.rs485) {
    serial_rs485 rs{};
    rs.flags = SER_RS485_ENABLED | SER_RS485_RTS_ON_SEND;
    if (ioctl(fd, TIOCSRS485, &rs) == 0) {
      t->rs485_enabled_ = true;
    } else {
      t->notes_ += "TIOCSRS485 not supported (" + errno_text() +
                   "): the adapter must switch the RS485 direction itself; ";
    }
  }
  tcflush(fd, TCIOFLUSH);
  return t;
}

SerialTransport::SerialTransport(int fd, std::string device, SerialOptions options)
    : fd_(fd), device_(std::move(device)), options_(options) {}

SerialTransport::~SerialTransport() { ::close(fd_); }

std::string SerialTransport::describe() const {
  return "serial:" + device_ + ":" + std::to_string(options_.baud) + (options_.echo ? ":echo" : "");
}

Status SerialTransport::set_parity(bool mark) {
  if (mark == mark_) return Status::Ok();
  termios tio{};
  if (tcgetattr(fd_, &tio) != 0) {
    return Status(StatusCode::kUnavailable, device_ + ": tcgetattr: " + errno_text());
  }
  if (mark) {
    tio.c_cflag |= PARODD;  // with CMSPAR: PARODD = mark, no PARODD = space
  } else {
    tio.c_cflag &= ~PARODD;
  }
  // TCSADRAIN: the characters already written leave with the old parity.
  if (tcsetattr(fd_, TCSADRAIN, &tio) != 0) {
    return Status(StatusCode::kUnavailable, device_ + ": tcsetattr: " + errno_text());
  }
  mark_ = mark;
  return Status::Ok();
}

Status SerialTransport::send(std::span<const Word> words) {
  if (echo_.empty()) echo_index_ = 0;
  size_t i = 0;
  std::vector<uint8_t> run;
  while (i < words.size()) {
    bool mark = is_address(words[i]);
    run.clear();
    while (i < words.size() && is_address(words[i]) == mark) run.push_back(word_byte(words[i++]));
    if (Status s = set_parity(mark); !s.ok()) return s;
    size_t done = 0;
    while (done < run.size()) {
      ssize_t n = ::write(fd_, run.data() + done, run.size() - done);
      if (n < 0 && (errno == EAGAIN || errno == EINTR)) {
        pollfd p{fd_, POLLOUT, 0};
        ::poll(&p, 1, 100);
        continue;
      }
      if (n < 0) {
        return Status(StatusCode::kUnavailable, device_ + ": write: " + errno_text() +
                                                    "; the adapter may have been unplugged");
      }
      if (options_.echo) echo_.insert(echo_.end(), run.begin() + done, run.begin() + done + n);
      done += static_cast<size_t>(n);
    }
  }
  // Back to space parity for the reply, so that input is read as data bytes.
  return set_parity(false);
}

Status SerialTransport::strip_echo(std::vector<Word>& words, size_t from) {
  size_t keep = from;
  for (size_t i = from; i < words.size(); ++i) {
    if (echo_.empty()) {
      words[keep++] = words[i];
      continue;
    }
    const uint8_t sent = echo_.front(), heard = word_byte(words[i]);
    if (sent != heard) {
      char what[160];
      std::snprintf(what, sizeof what,
                    ": echo byte %zu of the request differs (sent 0x%02X, heard 0x%02X): a "
                    "collision on the bus, or an adapter that does not echo (drop ':echo')",
                    echo_index_, sent, heard);
      echo_.clear();
      words.resize(from);
      return Status(StatusCode::kUnavailable, describe() + what);
    }
    echo_.pop_front();
    ++echo_index_;
  }
  words.resize(keep);
  return Status::Ok();
}

Result<size_t> SerialTransport::receive(std::vector<Word>& out, Clock::time_point deadline) {
  size_t before = out.size();
  uint8_t buf[512];
  for (;;) {
    ssize_t n = ::read(fd_, buf, sizeof buf);
    if (n > 0) {
      decoder_.feed(std::span<const uint8_t>(buf, static_cast<size_t>(n)), out);
      if (Status s = strip_echo(out, before); !s.ok()) return s;
      if (out.size() > before) return out.size() - before;
      continue;
    }
    if (n < 0 && errno != EAGAIN && errno != EINTR) {
      return Status(StatusCode::kUnavailable, device_ + ": read: " + errno_text());
    }
    if (Clock::now() >= deadline || !wait_readable(fd_, deadline)) return size_t{0};
  }
}

void SerialTransport::discard_input() {
  tcflush(fd_, TCIFLUSH);
  decoder_.reset();
  echo_.clear();
  echo_index_ = 0;
}

}  // namespace plumb::bus
