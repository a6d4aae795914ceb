#include "indi/bridge_source.h"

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

SensorSample sample_from_bin(const protocol::Bin& bin, const char* role, int node,
                             double time_unix_s) {
  const protocol::BinStats st = protocol::bin_stats(bin);
  SensorSample s;
  s.role = role;
  s.node = node;
  double spread2 = 0;
  for (int k = 0; k < 3; ++k) {
    s.raw_g[k] = st.mean_g[k];
    spread2 += st.stddev_g[k] * st.stddev_g[k];
  }
  s.spread_g = std::sqrt(spread2 / 3);
  s.samples = bin.n;
  s.seq = bin.seq;
  s.temp_lo_c = st.temp_lo_c;
  s.temp_hi_c = st.temp_hi_c;
  s.time_unix_s = time_unix_s;
  return s;
}

BridgeSource::BridgeSource(std::unique_ptr<NodeReader> reader, int tube_node, int hour_node,
                           LiveSolver solver)
    : reader_(std::move(reader)),
      tube_node_(tube_node),
      hour_node_(hour_node),
      solver_(std::move(solver)) {
  PLUMB_CHECK(reader_ != nullptr && tube_node > 0 && hour_node >= 0);
}

Result<LiveSample> BridgeSource::read(double now_unix_s) {
  Result<protocol::Bin> tube = reader_->read_latest(static_cast<uint8_t>(tube_node_));
  if (!tube.ok()) return Status(tube.status().code(), "tube sensor: " + tube.status().message());
  if (tube->n == 0 ||
      protocol::counts_per_g(static_cast<uint8_t>(protocol::bin_status_range(tube->status))) == 0)
    return Status(StatusCode::kInvalidInput,
                  "tube sensor (node " + std::to_string(tube_node_) +
                      "): its latest bin is empty or has an invalid range code; check the "
                      "node's configuration");
  const SensorSample tube_sample = sample_from_bin(tube.value(), "tube", tube_node_, now_unix_s);
  if (hour_node_ == 0) return solver_.solve(tube_sample, nullptr);

  Result<protocol::Bin> hour = reader_->read_latest(static_cast<uint8_t>(hour_node_));
  if (!hour.ok() || hour->n == 0) return solver_.solve(tube_sample, nullptr);
  const SensorSample hour_sample = sample_from_bin(hour.value(), "hour", hour_node_, now_unix_s);
  return solver_.solve(tube_sample, &hour_sample);
}

std::string BridgeSource::describe() const {
  std::string s = reader_->describe() + ", tube node " + std::to_string(tube_node_);
  if (hour_node_ > 0) s += ", hour-axis node " + std::to_string(hour_node_);
  return s;
}

}  // namespace plumb::indi
