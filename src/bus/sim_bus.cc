#include "bus/sim_bus.h"

#include <fcntl.h>
#include <poll.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <deque>

#include "bus/posix_io.h"
#include "bus/sim_transport.h"
#include "bus/timing_marks.h"

namespace plumb::bus {
namespace {

// Waits on up to three fds (negative ones ignored) until one is readable or `timeout_ns`.
// Returns a bit per fd that is readable (or has an error or hang-up): 1 a, 2 b, 4 c.
unsigned wait_any(int a, int b, int c, int64_t timeout_ns) {
  pollfd p[3] = {{a, POLLIN, 0}, {b, POLLIN, 0}, {c, POLLIN, 0}};
  if (timeout_ns < 0) timeout_ns = 0;
  timespec ts{static_cast<time_t>(timeout_ns / 1000000000),
              static_cast<long>(timeout_ns % 1000000000)};
  if (::ppoll(p, 3, &ts, nullptr) < 0) return 7;  // EINTR: look at everything
  unsigned ready = 0;
  for (int i = 0; i < 3; ++i) {
    if (p[i].revents & (POLLIN | POLLERR | POLLHUP)) ready |= 1u << i;
  }
  return ready;
}

void send_all(int fd, const void* data, size_t size) {
  const auto* p = static_cast<const uint8_t*>(data);
  size_t done = 0;
  while (done < size) {
    ssize_t n = ::send(fd, p + done, size - done, MSG_NOSIGNAL);
    if (n < 0 && (errno == EAGAIN || errno == EINTR)) {
      pollfd q{fd, POLLOUT, 0};
      ::poll(&q, 1, 10);
      continue;
    }
    if (n <= 0) return;  // the master went away; the read side notices
    done += static_cast<size_t>(n);
  }
}

}  // namespace

SimBus::SimBus(SimBusConfig config, std::vector<std::unique_ptr<SimNode>> nodes)
    : config_(std::move(config)), nodes_(std::move(nodes)), rng_(config_.faults.seed) {
  PLUMB_CHECK(config_.baud > 0 && config_.speed > 0);
  PLUMB_CHECK(::pipe2(stop_pipe_, O_CLOEXEC | O_NONBLOCK) == 0);
}

SimBus::~SimBus() {
  ::close(stop_pipe_[0]);
  ::close(stop_pipe_[1]);
}

void SimBus::stop() {
  stop_ = true;
  char c = 1;
  [[maybe_unused]] ssize_t n = ::write(stop_pipe_[1], &c, 1);
}

double SimBus::unheld_s() const {
  int64_t start = start_ns_.load();
  if (start == 0) return 0;
  return static_cast<double>(timing::steady_ns() - start - paused_ns_.load()) * 1e-9 *
         config_.speed;
}

double SimBus::now_s() const {
  // In master-paced time another thread may look between two of the bus thread's steps.
  return config_.pace_lead_s > 0 ? std::min(unheld_s(), limit_s_.load()) : unheld_s();
}

double SimBus::clock_s() {
  double t = unheld_s();
  if (config_.pace_lead_s > 0) {
    const double cap = pace_limit_s();
    limit_s_ = cap;
    if (t > cap) {
      paused_ns_ += static_cast<int64_t>(std::ceil((t - cap) / config_.speed * 1e9));
      t = std::min(unheld_s(), cap);
    }
  }
  return t;
}

SimBusCounters SimBus::counters() const {
  std::lock_guard<std::mutex> lock(counters_mutex_);
  SimBusCounters c = counters_;
  c.paused_s = static_cast<double>(paused_ns_.load()) * 1e-9;
  return c;
}

bool SimBus::vanished(uint8_t address, double t_s) const {
  for (const SimVanish& v : config_.faults.vanish) {
    if (v.address == address && t_s >= v.start_s && t_s < v.start_s + v.duration_s) return true;
  }
  return false;
}

void SimBus::step_nodes(double t_s) {
  if (t_s < last_step_s_) return;
  for (auto& node : nodes_) node->advance_to(t_s);
  last_step_s_ = t_s;
}

Word SimBus::maybe_corrupt(Word w) {
  if (config_.faults.corrupt_word_rate <= 0) return w;
  std::uniform_real_distribution<double> u(0, 1);
  if (u(rng_) >= config_.faults.corrupt_word_rate) return w;
  std::uniform_int_distribution<int> bit(0, 8);
  std::lock_guard<std::mutex> lock(counters_mutex_);
  ++counters_.corrupted_words;
  return static_cast<Word>(w ^ (1u << bit(rng_)));
}

Status SimBus::serve(const std::string& socket_path) {
  sockaddr_un addr{};
  if (socket_path.size() >= sizeof addr.sun_path) {
    return Status(StatusCode::kInvalidInput, "socket path too long: " + socket_path);
  }
  int lfd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
  if (lfd < 0) return Status(StatusCode::kUnavailable, "socket: " + errno_text());
  addr.sun_family = AF_UNIX;
  std::memcpy(addr.sun_path, socket_path.c_str(), socket_path.size() + 1);
  ::unlink(socket_path.c_str());
  if (::bind(lfd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 || ::listen(lfd, 4) != 0) {
    std::string why = errno_text();
    ::close(lfd);
    return Status(StatusCode::kUnavailable, "cannot listen on " + socket_path + ": " + why);
  }
  // The loop sleeps until the next word's stop bit (95 us at 115200 baud); Linux's default
  // timer slack (50 us) would make every such wake-up late by up to half a character.
  ::prctl(PR_SET_TIMERSLACK, 1UL, 0UL, 0UL, 0UL);
  start_ns_ = timing::steady_ns();
  const auto step_ns = static_cast<int64_t>(config_.node_step_s / config_.speed * 1e9);
  while (!stop_) {
    const double t = clock_s();
    step_nodes(t);
    // Held master-paced time has nothing to step: wait for a master (5 ms at a time).
    wait_any(lfd, stop_pipe_[0], -1, held(t) ? 5'000'000 : step_ns);
    int fd = ::accept4(lfd, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
    if (fd < 0) continue;
    {
      std::lock_guard<std::mutex> lock(counters_mutex_);
      ++counters_.master_connections;
    }
    std::string hello = format_sim_hello({config_.baud, config_.speed}) + "\n";
    send_all(fd, hello.data(), hello.size());
    // Serve this master; reject others while it is connected.
    run_connection(fd, lfd);
    ::close(fd);
  }
  ::close(lfd);
  ::unlink(socket_path.c_str());
  return Status::Ok();
}

void SimBus::run_connection(int fd, int listen_fd) {
  const double word_s = word_time_s(config_.baud);
  std::deque<PendingWord> to_nodes;   // master words on their way to the nodes
  std::deque<PendingWord> to_master;  // node words on their way to the master
  struct NodeState {
    bool replying = false;  // the node has started a reply since it last heard a word
    bool dropping = false;  // ... and that reply is being lost
  };
  std::vector<NodeState> state(nodes_.size());
  double last_activity_s = -1;  // end of the last word on the wire
  int odd = -1;
  // Timing marks (when enabled): the first reply word since the last request word, on the
  // wire and on the socket.
  bool first_on_wire = true, first_out = true;
  std::vector<uint8_t> out;
  uint8_t buf[2048];
  // What the last wait saw readable: the master's socket (1), the listening socket (2). Each
  // skipped read or accept is a system call saved per character time while the bus is busy.
  unsigned ready = 3;
  for (;;) {
    double t = clock_s();
    // Words from the master: they take the wire in arrival order.
    for (; ready & 1;) {
      ssize_t n = ::read(fd, buf, sizeof buf);
      if (n == 0) return;  // the master disconnected
      if (n < 0) {
        if (errno == EAGAIN || errno == EINTR) break;
        return;
      }
      for (ssize_t i = 0; i < n; ++i) {
        if (odd < 0) {
          odd = buf[i];
          continue;
        }
        Word w = static_cast<Word>((odd | (buf[i] << 8)) & kWordMask);
        odd = -1;
        last_master_s_ = t;
        double start = std::max(t, wire_free_s_);
        wire_free_s_ = start + word_s;
        to_nodes.push_back({maybe_corrupt(w), wire_free_s_});
        for (size_t k = 0; k < nodes_.size(); ++k) {
          if (nodes_[k]->takes_words_early() && !vanished(nodes_[k]->address(), wire_free_s_)) {
            nodes_[k]->on_word(to_nodes.back().word, wire_free_s_);
          }
        }
        if (timing::enabled()) {
          timing::mark_at(timing::kRequestWireEnd, to_steady_ns(wire_free_s_));
          first_on_wire = true;
          first_out = true;
        }
        std::lock_guard<std::mutex> lock(counters_mutex_);
        ++counters_.words_from_master;
      }
    }
    // Deliver the words that have finished crossing the wire.
    while (!to_nodes.empty() && to_nodes.front().end_s <= t) {
      PendingWord pw = to_nodes.front();
      to_nodes.pop_front();
      step_nodes(pw.end_s);
      last_activity_s = pw.end_s;
      timing::mark(timing::kRequestDelivered);
      for (size_t k = 0; k < nodes_.size(); ++k) {
        if (vanished(nodes_[k]->address(), pw.end_s)) {
          std::lock_guard<std::mutex> lock(counters_mutex_);
          ++counters_.words_missed_while_vanished;
          continue;
        }
        if (!nodes_[k]->takes_words_early()) nodes_[k]->on_word(pw.word, pw.end_s);
        state[k].replying = false;
      }
    }
    step_nodes(t);
    // Words from the nodes.
    for (size_t k = 0; k < nodes_.size(); ++k) {
      for (const TimedWord& tw : nodes_[k]->take_output()) {
        if (!state[k].replying) {
          state[k].replying = true;
          std::uniform_real_distribution<double> u(0, 1);
          state[k].dropping =
              config_.faults.drop_reply_rate > 0 && u(rng_) < config_.faults.drop_reply_rate;
          if (state[k].dropping) {
            std::lock_guard<std::mutex> lock(counters_mutex_);
            ++counters_.dropped_replies;
          }
        }
        if (state[k].dropping || vanished(nodes_[k]->address(), tw.end_s)) continue;
        wire_free_s_ = std::max(tw.end_s, wire_free_s_ + word_s);
        last_activity_s = wire_free_s_;
        to_master.push_back({maybe_corrupt(tw.word), wire_free_s_});
        if (timing::enabled() && first_on_wire) {
          first_on_wire = false;
          timing::mark_at(timing::kReplyWireStart, to_steady_ns(wire_free_s_ - word_s));
        }
        if (timing::enabled()) timing::mark_at(timing::kReplyWireEnd, to_steady_ns(wire_free_s_));
      }
    }
    out.clear();
    while (!to_master.empty() && to_master.front().end_s <= t) {
      Word w = to_master.front().word;
      to_master.pop_front();
      out.push_back(static_cast<uint8_t>(w & 0xFF));
      out.push_back(static_cast<uint8_t>(w >> 8));
    }
    if (!out.empty()) {
      send_all(fd, out.data(), out.size());
      if (first_out) {
        timing::mark(timing::kReplyFirstSent);
        first_out = false;
      }
      timing::mark(timing::kReplyLastSent);
      std::lock_guard<std::mutex> lock(counters_mutex_);
      counters_.words_to_master += out.size() / 2;
    }
    // Another master knocking: the bus has one master.
    int other =
        (ready & 2) ? ::accept4(listen_fd, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK) : -1;
    if (other >= 0) {
      static const char kBusy[] = "plumb-sim busy\n";
      send_all(other, kBusy, sizeof kBusy - 1);
      ::close(other);
    }
    if (stop_) return;
    // While the bus is busy, step the nodes every character time so that a reply leaves
    // when the firmware sends it, not at the next coarse step.
    const bool busy = t - last_activity_s < 0.02;
    double next = t + (busy ? word_s : config_.node_step_s);
    if (!to_nodes.empty()) next = std::min(next, to_nodes.front().end_s);
    if (!to_master.empty()) next = std::min(next, to_master.front().end_s);
    // Held master-paced time moves again only with the master's next word: wait for it (5 ms
    // at a time, to see the listening socket and stop()).
    auto wait_ns = held(t) ? int64_t{5'000'000}
                           : static_cast<int64_t>((next - unheld_s()) / config_.speed * 1e9);
    ready = wait_ns > 0 ? wait_any(fd, listen_fd, stop_pipe_[0], wait_ns) : 3u;
  }
}

}  // namespace plumb::bus
