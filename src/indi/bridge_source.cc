#include "indi/bridge_source.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "protocol/master.h"

namespace plumb::indi {

Result<std::unique_ptr<BridgeNodeReader>> BridgeNodeReader::connect(const std::string& host_port,
                                                                    const std::string& token) {
  Result<std::unique_ptr<daq::BridgeClient>> c = daq::BridgeClient::connect(host_port, token);
  if (!c.ok()) return c.status();
  return std::unique_ptr<BridgeNodeReader>(
      new BridgeNodeReader(std::move(c).value(), host_port, token));
}

BridgeNodeReader::BridgeNodeReader(std::unique_ptr<daq::BridgeClient> client, std::string host_port,
                                   std::string token)
    : client_(std::move(client)), host_port_(std::move(host_port)), token_(std::move(token)) {}

Result<protocol::Bin> BridgeNodeReader::read_latest(uint8_t node) {
  if (!client_) {
    Result<std::unique_ptr<daq::BridgeClient>> c =
        daq::BridgeClient::connect(host_port_, token_, std::chrono::milliseconds(500));
    if (!c.ok()) return Status(c.status().code(), "bridge: " + c.status().message());
    client_ = std::move(c).value();
  }
  Result<protocol::ReplyFrame> reply = client_->call(protocol::make_read_latest(node, seq_++));
  if (!reply.ok()) {
    if (!client_->statistics().ok()) client_.reset();  // the bridge itself is gone
    return reply.status();
  }
  return protocol::parse_read_latest(reply.value());
}

std::string BridgeNodeReader::describe() const { return "bridge " + host_port_; }

BridgeSource::BridgeSource(std::unique_ptr<NodeReader> reader, live::Setup setup)
    : reader_(std::move(reader)), setup_(std::move(setup)) {
  PLUMB_CHECK(reader_ != nullptr && setup_.tube_node > 0 && setup_.hour_node >= 0);
}

live::Bin BridgeSource::stamped(const protocol::Bin& bin, int node, double now_unix_s,
                                Stamp& stamp) {
  live::Bin b = live::bin_from_protocol(bin, node, now_unix_s, 0, now_unix_s);
  if (stamp.last_read_s < 0 || bin.seq != stamp.seq) {
    // A new bin: it ended at most a period before now, and after the last read that still
    // returned its predecessor.
    double lo = now_unix_s - b.period_s;
    if (stamp.last_read_s >= 0 && static_cast<uint16_t>(bin.seq - stamp.seq) == 1)
      lo = std::max(lo, stamp.last_read_s);
    stamp.seq = bin.seq;
    stamp.first_read_s = now_unix_s;
    stamp.t_err_s = std::max(0.0, now_unix_s - lo);
  }
  stamp.last_read_s = now_unix_s;
  b.t_s = stamp.first_read_s;
  b.t_err_s = stamp.t_err_s;
  return b;
}

Result<SourceBins> BridgeSource::read(double now_unix_s) {
  const int tube_node = setup_.tube_node, hour_node = setup_.hour_node;
  Result<protocol::Bin> tube = reader_->read_latest(static_cast<uint8_t>(tube_node));
  if (!tube.ok()) return Status(tube.status().code(), "tube sensor: " + tube.status().message());
  if (tube->n == 0 ||
      protocol::counts_per_g(static_cast<uint8_t>(protocol::bin_status_range(tube->status))) == 0)
    return Status(StatusCode::kInvalidInput,
                  "tube sensor (node " + std::to_string(tube_node) +
                      "): its latest bin is empty or has an invalid range code; check the "
                      "node's configuration");
  SourceBins out;
  out.tube = stamped(tube.value(), tube_node, now_unix_s, tube_stamp_);
  if (hour_node == 0) return out;
  Result<protocol::Bin> hour = reader_->read_latest(static_cast<uint8_t>(hour_node));
  if (hour.ok() && hour->n > 0)
    out.hour = stamped(hour.value(), hour_node, now_unix_s, hour_stamp_);
  return out;
}

std::string BridgeSource::describe() const {
  std::string s = reader_->describe() + ", tube node " + std::to_string(setup_.tube_node);
  if (setup_.hour_node > 0) s += ", hour-axis node " + std::to_string(setup_.hour_node);
  return s;
}

}  // namespace plumb::indi
