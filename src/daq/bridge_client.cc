#include "daq/bridge_client.h"

#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstring>

namespace plumb::daq {
namespace {

using Clock = std::chrono::steady_clock;

int remaining_ms(Clock::time_point deadline) {
  auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
  return ms < 0 ? 0 : static_cast<int>(ms) + 1;
}

bool wait_fd(int fd, short events, Clock::time_point deadline) {
  for (;;) {
    pollfd p{fd, events, 0};
    int r = ::poll(&p, 1, remaining_ms(deadline));
    if (r > 0) return true;
    if (r < 0 && errno == EINTR) continue;
    return false;
  }
}

}  // namespace

Result<std::pair<std::string, uint16_t>> split_host_port(const std::string& s) {
  const std::string forms = "use HOST:PORT, e.g. 127.0.0.1:7430 or [::1]:7430";
  std::string host;
  std::string port;
  if (!s.empty() && s[0] == '[') {
    size_t close = s.find(']');
    if (close == std::string::npos || close + 1 >= s.size() || s[close + 1] != ':') {
      return Status(StatusCode::kInvalidInput, "address '" + s + "': " + forms);
    }
    host = s.substr(1, close - 1);
    port = s.substr(close + 2);
  } else {
    size_t colon = s.rfind(':');
    if (colon == std::string::npos || colon == 0) {
      return Status(StatusCode::kInvalidInput, "address '" + s + "' has no port; " + forms);
    }
    host = s.substr(0, colon);
    port = s.substr(colon + 1);
  }
  unsigned value = 0;
  auto [end, ec] = std::from_chars(port.data(), port.data() + port.size(), value);
  if (ec != std::errc() || end != port.data() + port.size() || value > 65535) {
    return Status(StatusCode::kInvalidInput,
                  "address '" + s + "': port '" + port + "' is not a number 0..65535; " + forms);
  }
  return std::make_pair(host, static_cast<uint16_t>(value));
}

Result<std::unique_ptr<BridgeClient>> BridgeClient::connect(
    const std::string& host_port, std::string token, std::chrono::milliseconds connect_timeout) {
  auto hp = split_host_port(host_port);
  if (!hp.ok()) return hp.status();
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  std::string port = std::to_string(hp->second);
  if (int rc = ::getaddrinfo(hp->first.c_str(), port.c_str(), &hints, &found); rc != 0) {
    return Status(StatusCode::kUnavailable,
                  "cannot resolve '" + hp->first + "': " + gai_strerror(rc));
  }
  auto deadline = Clock::now() + connect_timeout;
  std::string why = "no address";
  for (addrinfo* a = found; a; a = a->ai_next) {
    int fd = ::socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
    if (fd < 0) continue;
    int rc = ::connect(fd, a->ai_addr, a->ai_addrlen);
    if (rc != 0 && errno == EINPROGRESS && wait_fd(fd, POLLOUT, deadline)) {
      int err = 0;
      socklen_t len = sizeof err;
      ::getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len);
      rc = err == 0 ? 0 : -1;
      errno = err == 0 ? 0 : err;
    } else if (rc != 0 && errno == EINPROGRESS) {
      errno = ETIMEDOUT;
    }
    if (rc == 0) {
      int one = 1;
      ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
      ::freeaddrinfo(found);
      return std::unique_ptr<BridgeClient>(new BridgeClient(fd, host_port, std::move(token)));
    }
    why = std::strerror(errno);
    ::close(fd);
  }
  ::freeaddrinfo(found);
  return Status(StatusCode::kUnavailable, "cannot connect to the bridge at " + host_port + ": " +
                                              why + "; is `plumb bridge` running there?");
}

BridgeClient::BridgeClient(int fd, std::string address, std::string token)
    : fd_(fd), address_(std::move(address)), token_(std::move(token)) {}

BridgeClient::~BridgeClient() { ::close(fd_); }

Status BridgeClient::send_request(const ClientRequest& request, Clock::time_point deadline) {
  std::vector<uint8_t> out = encode_request(request);
  size_t done = 0;
  while (done < out.size()) {
    ssize_t n = ::send(fd_, out.data() + done, out.size() - done, MSG_NOSIGNAL);
    if (n < 0 && (errno == EAGAIN || errno == EINTR)) {
      if (!wait_fd(fd_, POLLOUT, deadline)) {
        return Status(StatusCode::kUnavailable,
                      "bridge " + address_ + ": cannot send (connection stalled)");
      }
      continue;
    }
    if (n <= 0) {
      return Status(StatusCode::kUnavailable,
                    "bridge " + address_ + ": connection lost: " + std::strerror(errno));
    }
    done += static_cast<size_t>(n);
  }
  return Status::Ok();
}

Result<BridgeAnswer> BridgeClient::wait_answer(uint32_t id, Clock::time_point deadline,
                                               std::chrono::milliseconds wait) {
  auto lost = [&](const std::string& what) {
    return Status(StatusCode::kUnavailable, "bridge " + address_ + ": " + what);
  };
  auto forget = [&](uint32_t i) {
    outstanding_.erase(std::remove(outstanding_.begin(), outstanding_.end(), i),
                       outstanding_.end());
  };
  if (auto it = early_.find(id); it != early_.end()) {
    BridgeAnswer a = std::move(it->second);
    early_.erase(it);
    return a;
  }
  // Read answers until ours. Answers to other outstanding requests are kept for their await();
  // any other id is a late answer to a call that gave up, and is dropped.
  for (;;) {
    std::vector<uint8_t> buf(4);
    size_t have = 0;
    bool header = true;
    while (true) {
      if (have == buf.size()) {
        if (!header) break;
        Result<uint32_t> n = decode_length(std::span<const uint8_t, 4>(buf.data(), 4));
        if (!n.ok()) return lost(n.status().message());
        header = false;
        buf.assign(n.value(), 0);
        have = 0;
        continue;
      }
      ssize_t n = ::recv(fd_, buf.data() + have, buf.size() - have, 0);
      if (n == 0) return lost("the bridge closed the connection");
      if (n < 0 && (errno == EAGAIN || errno == EINTR)) {
        if (!wait_fd(fd_, POLLIN, deadline)) {
          forget(id);  // its answer, if it ever comes, is dropped
          return lost("no answer within " + std::to_string(wait.count()) + " ms");
        }
        continue;
      }
      if (n < 0) return lost(std::string("connection lost: ") + std::strerror(errno));
      have += static_cast<size_t>(n);
    }
    Result<BridgeAnswer> a = decode_answer(buf);
    if (!a.ok()) return lost(a.status().message());
    if (a->id == id || a->id == 0) {
      forget(id);
      return a;
    }
    if (std::find(outstanding_.begin(), outstanding_.end(), a->id) != outstanding_.end()) {
      forget(a->id);
      early_[a->id] = std::move(a.value());
    }
  }
}

Result<BridgeAnswer> BridgeClient::exchange(const ClientRequest& request,
                                            std::chrono::milliseconds wait) {
  auto deadline = Clock::now() + wait;
  if (Status st = send_request(request, deadline); !st.ok()) return st;
  outstanding_.push_back(request.id);
  return wait_answer(request.id, deadline, wait);
}

ClientRequest BridgeClient::transaction_request(uint8_t node, const std::vector<uint8_t>& frame,
                                                uint16_t timeout_ms) {
  ClientRequest r;
  r.kind = RequestKind::kTransaction;
  r.id = next_id_++;
  if (next_id_ == 0) next_id_ = 1;
  r.token = token_;
  r.node = node;
  r.timeout_ms = timeout_ms;
  r.frame = frame;
  return r;
}

// The bridge answers within its own limit (2 s at most) after queueing behind the other
// clients' transactions (and this client's earlier ones); 10 s is a generous bound on both.
static std::chrono::milliseconds answer_wait(uint16_t timeout_ms) {
  return std::chrono::milliseconds(10000 + timeout_ms);
}

Result<BridgeAnswer> BridgeClient::transact(uint8_t node, const std::vector<uint8_t>& frame,
                                            uint16_t timeout_ms) {
  Result<BridgeAnswer> a =
      exchange(transaction_request(node, frame, timeout_ms), answer_wait(timeout_ms));
  last_status_ = a.ok() ? a->status : BridgeStatus::kBusError;
  return a;
}

Result<protocol::ReplyFrame> BridgeClient::check_answer(const protocol::Request& request,
                                                        Result<BridgeAnswer> a) {
  last_status_ = a.ok() ? a->status : BridgeStatus::kBusError;
  const std::string what =
      "node " + std::to_string(request.address) + ": " + protocol::command_name(request.cmd) + ": ";
  if (!a.ok()) return Status(StatusCode::kUnavailable, what + a.status().message());
  switch (a->status) {
    case BridgeStatus::kOk:
      break;
    case BridgeStatus::kTimeout:
    case BridgeStatus::kCrcError:
    case BridgeStatus::kBusy:
    case BridgeStatus::kBusError:
    case BridgeStatus::kWithheld:
      return Status(StatusCode::kUnavailable,
                    what + bridge_status_name(a->status) + ": " + a->text());
    case BridgeStatus::kRefused:
    case BridgeStatus::kBadRequest:
      return Status(StatusCode::kInvalidInput,
                    what + bridge_status_name(a->status) + ": " + a->text());
  }
  if (!request.expects_reply()) return protocol::ReplyFrame{};
  Result<protocol::ReplyFrame> f = protocol::parse_reply(a->data);
  if (!f.ok()) return Status(StatusCode::kUnavailable, what + f.status().message());
  if (Status m = protocol::match_reply(request, f.value()); !m.ok()) {
    return Status(StatusCode::kInvalidInput, what + m.message());
  }
  return f;
}

Result<protocol::ReplyFrame> BridgeClient::call(const protocol::Request& request,
                                                uint16_t timeout_ms) {
  return check_answer(request, transact(request.address, request.bytes(), timeout_ms));
}

Result<uint32_t> BridgeClient::submit(const protocol::Request& request, uint16_t timeout_ms,
                                      Submit how) {
  ClientRequest r = transaction_request(request.address, request.bytes(), timeout_ms);
  if (how == Submit::kHeld) r.kind = RequestKind::kHeldTransaction;
  if (Status st = send_request(r, Clock::now() + answer_wait(timeout_ms)); !st.ok()) {
    last_status_ = BridgeStatus::kBusError;
    return st;
  }
  outstanding_.push_back(r.id);
  return r.id;
}

Status BridgeClient::end_hold(uint32_t id, RequestKind kind) {
  ClientRequest r;
  r.kind = kind;
  r.id = id;
  r.token = token_;
  Status st = send_request(r, Clock::now() + std::chrono::milliseconds(5000));
  if (!st.ok()) last_status_ = BridgeStatus::kBusError;
  return st;
}

Status BridgeClient::release(uint32_t id) { return end_hold(id, RequestKind::kRelease); }

Status BridgeClient::withdraw(uint32_t id) { return end_hold(id, RequestKind::kWithdraw); }

Result<protocol::ReplyFrame> BridgeClient::await(uint32_t id, const protocol::Request& request,
                                                 uint16_t timeout_ms) {
  const auto wait = answer_wait(timeout_ms);
  return check_answer(request, wait_answer(id, Clock::now() + wait, wait));
}

Result<std::string> BridgeClient::statistics() {
  ClientRequest r;
  r.kind = RequestKind::kStatistics;
  r.id = next_id_++;
  r.token = token_;
  Result<BridgeAnswer> a = exchange(r, std::chrono::milliseconds(5000));
  if (!a.ok()) return a.status();
  if (a->status != BridgeStatus::kOk) {
    return Status(StatusCode::kInvalidInput,
                  std::string("statistics: ") + bridge_status_name(a->status) + ": " + a->text());
  }
  return a->text();
}

}  // namespace plumb::daq
