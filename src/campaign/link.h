// Request/reply with the nodes of a campaign through the bridge (daq::BridgeClient): the
// sequence numbers, the retries of transient failures (timeouts, CRC errors, a busy bridge,
// a late reply to an earlier attempt), the motor commands and the waits built on them (home,
// move, settle), and the read of the first bin every sensor closed after a sync-start.
//
// The campaign loop (campaign/runner.h), the slew session (campaign/slew.h) and `plumb motor`
// talk to the nodes through it; it knows nothing of plans or files.
//
//   Link link(client);                                   // a daq::BridgeClient
//   if (Status s = link.home_all({21, 22}); !s.ok()) return s;
//   if (Status s = link.move_and_settle({21, 22}, {800, -400}); !s.ok()) return s;
//   std::vector<uint16_t> cursors;                       // kept from one read to the next
//   auto bins = link.read_sync_bins({11, 12}, &cursors, 1000);
#pragma once

#include <cstdint>
#include <vector>

#include "core/status.h"
#include "daq/bridge_client.h"
#include "protocol/master.h"
#include "protocol/motor.h"

namespace plumb::campaign {

class Link {
 public:
  explicit Link(daq::BridgeClient& client, int retries = 6) : client_(client), retries_(retries) {}

  Result<protocol::ReplyFrame> call(protocol::Request request);
  Status sync_start();
  Result<protocol::MotorStatus> motor_status(uint8_t node);
  Result<protocol::MotorStatus> motor_move(uint8_t node, int32_t target);
  Result<protocol::MotorStatus> motor_home(uint8_t node);
  Result<protocol::MotorConfig> motor_config(uint8_t node);
  Result<protocol::MotorConfig> motor_configure(uint8_t node, const protocol::MotorConfig& c);
  Status configure_bins(uint8_t node, uint16_t bin_samples);
  Result<protocol::QueueStatus> queue_status(uint8_t node);
  Result<std::vector<protocol::Bin>> download(uint8_t node, uint16_t cursor);
  Result<protocol::SkyPositionRad> sky_position(uint8_t node);

  // Homes every motor that is not homed yet and waits until all are at rest.
  Status home_all(const std::vector<uint8_t>& motors);
  // Sends every motor its target (motor-move), without waiting.
  Status start_moves(const std::vector<uint8_t>& motors, const std::vector<int32_t>& targets);
  // Starts every motor towards its target, then waits until none is moving or settling.
  Status move_and_settle(const std::vector<uint8_t>& motors, const std::vector<int32_t>& targets,
                         double timeout_s = 600);
  // Polls motor-status until none of `motors` is moving or settling.
  Status wait_settled(const std::vector<uint8_t>& motors, double timeout_s);
  // Polls motor-status every `poll_us` (real microseconds) until no motor shows any of
  // `flags`; kUnavailable naming a motor still showing them after `timeout_s`. `positions`,
  // if given, gets each motor's last reported position.
  Status wait_clear(const std::vector<uint8_t>& motors, uint8_t flags, int poll_us,
                    double timeout_s, std::vector<int32_t>* positions = nullptr);
  // Sync-start, then the first complete bin after it from each sensor (in that order), with
  // the download cursors kept by the caller (one per sensor; empty: asked with queue-status
  // first). It polls every sensor in turn, every `poll_us` (real microseconds), until each
  // sync bin has closed, releasing the bins of the move on the way (download of cursor =
  // their seq + 1). On return `cursors` point past the bins returned, so the next call needs
  // no queue-status. A node that missed the sync-start (its bins keep coming without the
  // flag) gets it again.
  Result<std::vector<protocol::Bin>> read_sync_bins(const std::vector<uint8_t>& sensors,
                                                    std::vector<uint16_t>* cursors, int poll_us,
                                                    double timeout_s = 60);

  // Requests sent and attempts repeated (timeouts, CRC errors, late replies) since the start.
  uint64_t calls() const { return calls_; }
  uint64_t retries() const { return retries_done_; }
  // Sync-starts repeated by read_sync_bins because a node had missed one.
  uint64_t resyncs() const { return resyncs_; }

 private:
  daq::BridgeClient& client_;
  int retries_;
  uint8_t seq_ = 1;
  uint64_t calls_ = 0;
  uint64_t retries_done_ = 0;
  uint64_t resyncs_ = 0;
};

}  // namespace plumb::campaign
