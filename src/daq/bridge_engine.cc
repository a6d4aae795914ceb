#include "daq/bridge_engine.h"

#include <algorithm>
#include <cstdio>
#include <thread>

#include "bus/timing_marks.h"
#include "protocol/master.h"

namespace plumb::daq {
namespace {

using Clock = bus::Clock;

Clock::duration seconds(double s) {
  return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
}

BridgeAnswer answer(BridgeStatus status, std::string text) {
  BridgeAnswer a;
  a.status = status;
  a.data.assign(text.begin(), text.end());
  return a;
}

std::string ms_text(double s) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f ms", s * 1e3);
  return buf;
}

}  // namespace

void TailGate::release() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (state_ == State::kHeld) state_ = State::kReleased;
  cv_.notify_all();
}

void TailGate::withdraw() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (state_ == State::kHeld) state_ = State::kWithdrawn;
  cv_.notify_all();
}

bool TailGate::wait(bus::Clock::time_point until) {
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait_until(lock, until, [&] { return state_ != State::kHeld; });
  if (state_ == State::kHeld) state_ = State::kWithdrawn;  // too late: it must never go out
  return state_ == State::kReleased;
}

TransactionEngine::TransactionEngine(bus::Transport& transport, EngineTiming timing)
    : transport_(transport), timing_(timing) {}

std::map<uint8_t, NodeCounters> TransactionEngine::counters() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return counters_;
}

void TransactionEngine::count_refused(uint8_t node) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++counters_[node].refused;
}

void TransactionEngine::wait_quiet() {
  const double char_s = protocol::char_time_s(transport_.baud()) / transport_.speed();
  const auto quiet = seconds(3 * char_s + 0.5e-3);
  const auto give_up = Clock::now() + seconds(0.05 + 30 * char_s);
  std::vector<bus::Word> junk;
  while (Clock::now() < give_up) {
    junk.clear();
    auto n = transport_.receive(junk, std::min(give_up, Clock::now() + quiet));
    if (!n.ok() || n.value() == 0) break;
  }
  transport_.discard_input();
}

BridgeAnswer TransactionEngine::execute(std::span<const uint8_t> frame,
                                        std::chrono::milliseconds timeout, TailGate* gate) {
  PLUMB_CHECK(frame.size() >= protocol::kFrameOverhead);
  const uint8_t node = frame[0];
  const double speed = transport_.speed();
  const double char_s = protocol::char_time_s(transport_.baud()) / speed;
  const double request_wire_s = static_cast<double>(frame.size()) * char_s;

  std::vector<bus::Word> words(frame.begin(), frame.end());
  words[0] = bus::address_word(node);
  transport_.discard_input();
  const auto t0 = Clock::now();
  auto tr = t0;  // when the request was complete on the transport: the reply's deadlines
  bus::timing::mark(bus::timing::kBridgeStart);
  const std::span<const bus::Word> all(words);
  const size_t head = gate ? words.size() - protocol::kCrcSize : words.size();
  Status sent = transport_.send(all.first(head));
  bool released = true;
  if (gate && sent.ok()) {
    released = gate->wait(Clock::now() + seconds(timing_.hold_limit_s / speed));
    if (released) {
      sent = transport_.send(all.subspan(head));
      tr = Clock::now();
    }
  }
  bus::timing::mark(bus::timing::kBridgeSent);
  auto finish = [&](BridgeAnswer a) {
    std::lock_guard<std::mutex> lock(mutex_);
    NodeCounters& c = counters_[node];
    ++c.transactions;
    c.bus_seconds += std::chrono::duration<double>(Clock::now() - t0).count();
    switch (a.status) {
      case BridgeStatus::kOk:
        ++c.ok;
        c.reply_bytes += a.data.size();
        break;
      case BridgeStatus::kTimeout:
        ++c.timeouts;
        break;
      case BridgeStatus::kCrcError:
        ++c.crc_errors;
        break;
      default:
        break;
    }
    return a;
  };
  if (!sent.ok()) return finish(answer(BridgeStatus::kBusError, sent.message()));
  if (gate) {
    std::lock_guard<std::mutex> lock(mutex_);
    ++counters_[node].held;
    if (!released) ++counters_[node].withheld;
  }
  if (!released) {
    // The frame stays without its CRC: no node acts on it, and the next address word on the
    // line cuts it off.
    return finish(
        answer(BridgeStatus::kWithheld,
               "node " + std::to_string(node) + ": held request withdrawn or not released within " +
                   ms_text(timing_.hold_limit_s) + " of bus time; the node did not act on it"));
  }

  if (node == protocol::kAddressMulticast) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      ++counters_[node].multicasts;
    }
    std::this_thread::sleep_until(
        tr + seconds(request_wire_s + protocol::kMulticastSettleUs * 1e-6 / speed));
    return finish(BridgeAnswer{});
  }

  const auto hard = timeout.count() > 0
                        ? tr + std::min<Clock::duration>(timeout, seconds(timing_.max_timeout_s))
                        : tr + seconds(timing_.max_timeout_s);
  auto deadline = std::min(
      hard, tr + seconds(request_wire_s + protocol::max_reply_delay_us(frame[2]) * 1e-6 / speed +
                         timing_.margin_s));
  protocol::ReplyAssembler reply;
  bool ninth_bit_error = false;
  uint64_t stale = 0;
  std::vector<bus::Word> got;
  std::vector<bus::Word> rest;  // words after a skipped stale frame
  auto answers_this = [&](const std::vector<uint8_t>& b) {
    return b.size() >= protocol::kFrameOverhead && b[0] == node &&
           b[2] == (frame[2] | protocol::kReplyFlag) && b[3] == frame[3];
  };
  while (!reply.complete()) {
    got.swap(rest);
    rest.clear();
    if (got.empty()) {
      Result<size_t> n = transport_.receive(got, deadline);
      if (!n.ok()) return finish(answer(BridgeStatus::kBusError, n.status().message()));
      if (n.value() == 0) break;
    }
    for (size_t i = 0; i < got.size(); ++i) {
      if (bus::is_address(got[i])) ninth_bit_error = true;
      if (reply.add(bus::word_byte(got[i]))) {
        rest.assign(got.begin() + static_cast<std::ptrdiff_t>(i) + 1, got.end());
        break;
      }
    }
    if (reply.complete() && !ninth_bit_error && !answers_this(reply.bytes()) &&
        protocol::check_frame(reply.bytes().data(), reply.bytes().size())) {
      // A late reply to an earlier request: skip it and wait for ours.
      ++stale;
      reply = protocol::ReplyAssembler{};
      deadline = std::min(
          hard, Clock::now() + seconds(protocol::max_reply_delay_us(frame[2]) * 1e-6 / speed +
                                       timing_.margin_s));
      continue;
    }
    rest.clear();
    deadline = std::min(hard, Clock::now() + seconds(2 * char_s + timing_.margin_s));
  }
  if (stale > 0) {
    std::lock_guard<std::mutex> lock(mutex_);
    counters_[node].stale_replies += stale;
  }
  bus::timing::mark(bus::timing::kBridgeComplete);
  const double waited_s = std::chrono::duration<double>(Clock::now() - tr).count();
  const std::string who = "node " + std::to_string(node) + ": ";
  if (!reply.complete()) {
    wait_quiet();
    if (reply.bytes().empty()) {
      return finish(answer(BridgeStatus::kTimeout,
                           who + "no reply within " + ms_text(waited_s) +
                               (stale ? " (only late replies to earlier requests)" : "") +
                               "; is the node powered, addressed " + std::to_string(node) +
                               " and on the bus?"));
    }
    return finish(answer(BridgeStatus::kTimeout, who + "reply cut off after " +
                                                     std::to_string(reply.bytes().size()) +
                                                     " bytes (" + ms_text(waited_s) + ")"));
  }
  // Words after the complete frame (an overlong or corrupted reply) are drained by wait_quiet
  // only when something went wrong; a good frame leaves nothing behind.
  const std::vector<uint8_t>& bytes = reply.bytes();
  if (ninth_bit_error || !protocol::check_frame(bytes.data(), bytes.size())) {
    wait_quiet();
    return finish(answer(
        BridgeStatus::kCrcError,
        who + (ninth_bit_error ? "reply had a word with the 9th bit set" : "reply failed its CRC") +
            " (" + std::to_string(bytes.size()) + " bytes)"));
  }
  BridgeAnswer ok;
  ok.data = bytes;
  return finish(std::move(ok));
}

BusScheduler::BusScheduler(TransactionEngine& engine, size_t max_queue_per_client)
    : engine_(engine), max_queue_(max_queue_per_client) {}

BusScheduler::~BusScheduler() { stop(); }

uint64_t BusScheduler::add_client() {
  std::lock_guard<std::mutex> lock(mutex_);
  uint64_t id = next_client_++;
  queues_[id];
  return id;
}

void BusScheduler::remove_client(uint64_t client) {
  std::lock_guard<std::mutex> lock(mutex_);
  queues_.erase(client);
  ready_.erase(std::remove(ready_.begin(), ready_.end(), client), ready_.end());
}

bool BusScheduler::submit(uint64_t client, Job& job) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = queues_.find(client);
  if (it == queues_.end() || it->second.size() >= max_queue_) return false;
  if (it->second.empty()) ready_.push_back(client);
  it->second.push_back(std::move(job));
  cv_.notify_one();
  return true;
}

size_t BusScheduler::clients() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return queues_.size();
}

void BusScheduler::run() {
  for (;;) {
    Job job;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      cv_.wait(lock, [&] { return stop_ || !ready_.empty(); });
      if (stop_) return;
      uint64_t client = ready_.front();
      ready_.pop_front();
      auto& q = queues_[client];
      job = std::move(q.front());
      q.pop_front();
      if (!q.empty()) ready_.push_back(client);  // its next job waits for the others' turn
    }
    BridgeAnswer a = engine_.execute(job.frame, job.timeout, job.gate.get());
    a.id = job.id;
    job.done(std::move(a));
  }
}

void BusScheduler::stop() {
  std::lock_guard<std::mutex> lock(mutex_);
  stop_ = true;
  cv_.notify_all();
}

}  // namespace plumb::daq
