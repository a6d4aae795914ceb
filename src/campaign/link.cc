#include "campaign/link.h"

#include <algorithm>
#include <chrono>
#include <optional>
#include <string>
#include <thread>

namespace plumb::campaign {
namespace {

using Clock = std::chrono::steady_clock;

// The error for the first sensor in `sensors` whose bin `got` still lacks after timeout_s.
Status no_bin_yet(const std::vector<uint8_t>& sensors,
                  const std::vector<std::optional<protocol::Bin>>& got, double timeout_s) {
  for (size_t i = 0; i < sensors.size(); ++i) {
    if (!got[i]) {
      return Status(StatusCode::kUnavailable, "node " + std::to_string(sensors[i]) +
                                                  ": no bin after sync-start within " +
                                                  std::to_string(static_cast<int>(timeout_s)) +
                                                  " s; is it a sensor node and sampling?");
    }
  }
  return Status::Ok();
}

}  // namespace

Result<protocol::ReplyFrame> Link::call(protocol::Request request) {
  Status last;
  ++calls_;
  for (int attempt = 0; attempt <= retries_; ++attempt) {
    // Back off a little more after each failure (a busy host, a node that was away).
    if (attempt > 0) {
      ++retries_done_;
      std::this_thread::sleep_for(std::chrono::milliseconds(20 * attempt));
    }
    request.seq = seq_++;
    auto answer = client_.transact(request.address, request.bytes());
    if (!answer.ok()) {
      last = answer.status();
      continue;
    }
    if (!request.expects_reply() && answer->status == daq::BridgeStatus::kOk) {
      return protocol::ReplyFrame{};
    }
    if (answer->status != daq::BridgeStatus::kOk) {
      // Timeouts, CRC errors and a full queue are worth another attempt; so is a late reply
      // to an earlier attempt (below). A refusal by the bridge or a dead bus is not.
      const std::string what = "node " + std::to_string(request.address) + ": " +
                               protocol::command_name(request.cmd) + ": bridge answered " +
                               std::to_string(static_cast<int>(answer->status)) + " " +
                               answer->text();
      if (answer->status == daq::BridgeStatus::kTimeout ||
          answer->status == daq::BridgeStatus::kCrcError ||
          answer->status == daq::BridgeStatus::kBusy) {
        last = Status(StatusCode::kUnavailable, what);
        continue;
      }
      return Status(StatusCode::kUnavailable, what);
    }
    Result<protocol::ReplyFrame> f = protocol::parse_reply(answer->data);
    if (!f.ok()) {
      last = f.status();
      continue;
    }
    if (f->address == request.address && f->cmd == request.cmd && f->seq != request.seq) {
      last = Status(StatusCode::kUnavailable, "node " + std::to_string(request.address) +
                                                  ": a late reply to an earlier attempt");
      continue;
    }
    if (Status m = protocol::match_reply(request, f.value()); !m.ok()) return m;
    return f;
  }
  return Status(last.code(), last.message() + " (after " + std::to_string(retries_ + 1) +
                                 " attempts; check the bus and the node)");
}

Status Link::sync_start() {
  auto r = call(protocol::make_sync_start(0));
  return r.ok() ? Status::Ok() : r.status();
}

Result<protocol::MotorStatus> Link::motor_status(uint8_t node) {
  auto r = call(protocol::make_motor_status(node, 0));
  if (!r.ok()) return r.status();
  return protocol::parse_motor_status(r.value());
}

Result<protocol::MotorStatus> Link::motor_move(uint8_t node, int32_t target) {
  auto r = call(protocol::make_motor_move(node, 0, target));
  if (!r.ok()) return r.status();
  return protocol::parse_motor_status(r.value());
}

Result<protocol::MotorStatus> Link::motor_home(uint8_t node) {
  auto r = call(protocol::make_motor_home(node, 0));
  if (!r.ok()) return r.status();
  return protocol::parse_motor_status(r.value());
}

Result<protocol::MotorConfig> Link::motor_config(uint8_t node) {
  auto r = call(protocol::make_motor_get_config(node, 0));
  if (!r.ok()) return r.status();
  return protocol::parse_motor_config(r.value());
}

Result<protocol::MotorConfig> Link::motor_configure(uint8_t node, const protocol::MotorConfig& c) {
  auto r = call(protocol::make_motor_configure(node, 0, c));
  if (!r.ok()) return r.status();
  return protocol::parse_motor_config(r.value());
}

Status Link::configure_bins(uint8_t node, uint16_t bin_samples) {
  auto g = call(protocol::make_get_config(node, 0));
  if (!g.ok()) return g.status();
  auto c = protocol::parse_config(g.value());
  if (!c.ok()) return c.status();
  protocol::Config want = c.value();
  if (want.bin_samples == bin_samples) return Status::Ok();
  want.bin_samples = bin_samples;
  auto r = call(protocol::make_configure(node, 0, want, false));
  if (!r.ok()) return r.status();
  auto now = protocol::parse_config(r.value());
  return now.ok() ? Status::Ok() : now.status();
}

Result<protocol::QueueStatus> Link::queue_status(uint8_t node) {
  auto r = call(protocol::make_queue_status(node, 0));
  if (!r.ok()) return r.status();
  return protocol::parse_queue_status(r.value());
}

Result<std::vector<protocol::Bin>> Link::download(uint8_t node, uint16_t cursor) {
  auto r = call(protocol::make_download(node, 0, cursor, protocol::kMaxBinsPerReply));
  if (!r.ok()) return r.status();
  return protocol::parse_download(r.value());
}

Result<protocol::SkyPositionRad> Link::sky_position(uint8_t node) {
  auto r = call(protocol::make_sky_position(node, 0));
  if (!r.ok()) return r.status();
  return protocol::parse_sky_position(r.value());
}

Status Link::home_all(const std::vector<uint8_t>& motors) {
  for (uint8_t m : motors) {
    auto s = motor_status(m);
    if (!s.ok()) return s.status();
    if (!(s->flags & protocol::kMotorHomed)) {
      auto h = motor_home(m);
      if (!h.ok()) return h.status();
    }
  }
  return wait_settled(motors, 600);
}

Status Link::start_moves(const std::vector<uint8_t>& motors, const std::vector<int32_t>& targets) {
  PLUMB_CHECK(motors.size() == targets.size());
  for (size_t i = 0; i < motors.size(); ++i) {
    auto s = motor_move(motors[i], targets[i]);
    if (!s.ok()) return s.status();
  }
  return Status::Ok();
}

Status Link::move_and_settle(const std::vector<uint8_t>& motors,
                             const std::vector<int32_t>& targets, double timeout_s) {
  if (Status s = start_moves(motors, targets); !s.ok()) return s;
  return wait_settled(motors, timeout_s);
}

Status Link::wait_settled(const std::vector<uint8_t>& motors, double timeout_s) {
  return wait_clear(motors, protocol::kMotorMoving | protocol::kMotorSettling, 5000, timeout_s);
}

Status Link::wait_clear(const std::vector<uint8_t>& motors, uint8_t flags, int poll_us,
                        double timeout_s, std::vector<int32_t>* positions) {
  const Clock::time_point t0 = Clock::now();
  if (positions) positions->assign(motors.size(), 0);
  std::vector<size_t> pending(motors.size());
  for (size_t i = 0; i < pending.size(); ++i) pending[i] = i;
  while (true) {
    std::vector<size_t> still;
    for (size_t i : pending) {
      auto s = motor_status(motors[i]);
      if (!s.ok()) return s.status();
      if (positions) (*positions)[i] = s->position;
      if (s->flags & flags) still.push_back(i);
    }
    if (still.empty()) return Status::Ok();
    if (std::chrono::duration<double>(Clock::now() - t0).count() > timeout_s) {
      return Status(StatusCode::kUnavailable,
                    "node " + std::to_string(motors[still.front()]) + ": still moving after " +
                        std::to_string(static_cast<int>(timeout_s)) +
                        " s; check the mechanics and the motor configuration");
    }
    pending = still;
    std::this_thread::sleep_for(std::chrono::microseconds(poll_us));
  }
}

Result<std::vector<protocol::Bin>> Link::read_sync_bins(const std::vector<uint8_t>& sensors,
                                                        std::vector<uint16_t>* cursors, int poll_us,
                                                        double timeout_s) {
  PLUMB_CHECK(!sensors.empty());
  if (cursors->size() != sensors.size()) {
    cursors->assign(sensors.size(), 0);
    for (size_t i = 0; i < sensors.size(); ++i) {
      auto q = queue_status(sensors[i]);
      if (!q.ok()) return q.status();
      (*cursors)[i] = q->next_seq;
      // Release what the queue holds (e.g. the bins of the homing): a full queue would drop
      // the sync bin if this node's first download came late.
      auto d = download(sensors[i], q->next_seq);
      if (!d.ok()) return d.status();
    }
  }
  // After the multicast the line stays quiet for a moment: a request right behind it can
  // reach a node of a loaded simulated bus within its frame gap. The bin takes far longer.
  auto sync = [&]() -> Status {
    Status s = sync_start();
    std::this_thread::sleep_for(std::chrono::microseconds(std::max(poll_us, 2000)));
    return s;
  };
  if (Status s = sync(); !s.ok()) return s;
  std::vector<std::optional<protocol::Bin>> got(sensors.size());
  std::vector<int> unsynced(sensors.size(), 0);  // bins without the flag since the sync-start
  const Clock::time_point t0 = Clock::now();
  bool resynced = false;
  // Every sensor in turn, so that each queue (8 bins) is drained of the move's bins before
  // the sync bin closes: a full queue drops new bins.
  while (true) {
    bool all = true, again_now = false, missed = false;
    for (size_t i = 0; i < sensors.size(); ++i) {
      if (got[i]) continue;
      uint16_t& cursor = (*cursors)[i];
      auto bins = download(sensors[i], cursor);
      if (!bins.ok()) return bins.status();
      for (const protocol::Bin& b : bins.value()) {
        if (protocol::seq_before(b.seq, cursor)) continue;
        // Every bin before the sync bin closed during the move: release it.
        cursor = static_cast<uint16_t>(b.seq + 1);
        if (b.status & protocol::kBinSync) {
          got[i] = b;
          break;
        }
        // Twice as many bins without the flag as the queue holds: most closed after the
        // sync-start, so the node missed it (a multicast has no reply to retry on) or lost
        // the sync bin to a full queue.
        if (++unsynced[i] > 16) missed = true;
      }
      if (!got[i]) all = false;
      // A full reply may hide more bins behind it: ask again at once.
      if (!got[i] && bins->size() == protocol::kMaxBinsPerReply) again_now = true;
    }
    if (all) break;
    if (missed) {
      ++resyncs_;
      resynced = true;
      if (Status s = sync(); !s.ok()) return s;
      std::fill(unsynced.begin(), unsynced.end(), 0);
      continue;
    }
    if (std::chrono::duration<double>(Clock::now() - t0).count() > timeout_s) {
      if (Status s = no_bin_yet(sensors, got, timeout_s); !s.ok()) return s;
    }
    if (!again_now) std::this_thread::sleep_for(std::chrono::microseconds(poll_us));
  }
  // After a repeated sync-start a node may hold a second bin flagged sync, from this pose:
  // the next call must not take it, so it asks for the queue positions again.
  if (resynced) cursors->clear();
  std::vector<protocol::Bin> out;
  for (auto& g : got) out.push_back(*g);
  return out;
}

}  // namespace plumb::campaign
