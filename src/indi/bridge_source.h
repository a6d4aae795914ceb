// The live solution from real sensor nodes, read through `plumb bridge`.
//
// On each read() the source asks the tube node (and the hour-axis node, if there is one) for
// its latest completed bin with the protocol's ReadLatest command — which, unlike Download,
// acknowledges nothing, so a `plumb daq` logging the same nodes loses no bin — rebuilds the
// bin's mean and spread exactly from its integer sums (protocol::bin_stats), and hands both to
// the LiveSolver. The bus sits behind NodeReader so that tests drive a fake:
//
//   auto reader = BridgeNodeReader::connect("127.0.0.1:7420", token);   // daq::BridgeClient
//   BridgeSource source(std::move(reader.value()), /*tube=*/1, /*hour=*/2, std::move(solver));
//   Result<LiveSample> s = source.read(now);
//
// A tube node that does not answer is an error (no solution); an hour-axis node that does not
// answer leaves the tube sensor alone, and the solver flags the result when that is ambiguous.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "daq/bridge_client.h"
#include "indi/live_solver.h"
#include "indi/source.h"
#include "protocol/wire.h"

namespace plumb::indi {

class NodeReader {
 public:
  virtual ~NodeReader() = default;
  // The node's latest completed bin, or why not ("node 3: ReadLatest: no reply ...").
  virtual Result<protocol::Bin> read_latest(uint8_t node) = 0;
  virtual std::string describe() const = 0;
};

// A request that fails is followed by a probe of the bridge itself (its statistics); when that
// fails too, the connection is dropped and the next read connects again (500 ms timeout), so a
// bridge that restarts on the same address is picked up without reconnecting the driver.
class BridgeNodeReader : public NodeReader {
 public:
  // "HOST:PORT"; token only for a bridge that listens beyond loopback.
  static Result<std::unique_ptr<BridgeNodeReader>> connect(const std::string& host_port,
                                                           const std::string& token);
  Result<protocol::Bin> read_latest(uint8_t node) override;
  std::string describe() const override;

 private:
  BridgeNodeReader(std::unique_ptr<daq::BridgeClient> client, std::string host_port,
                   std::string token);
  std::unique_ptr<daq::BridgeClient> client_;  // null while disconnected
  std::string host_port_;
  std::string token_;
  uint8_t seq_ = 0;
};

// One bin as a SensorSample (raw mean and spread in g at the node's nominal scale, the two
// thermometers, its seq); calibrated_g is left for the LiveSolver.
SensorSample sample_from_bin(const protocol::Bin& bin, const char* role, int node,
                             double time_unix_s);

class BridgeSource : public PositionSource {
 public:
  // hour_node 0: no hour-axis sensor.
  BridgeSource(std::unique_ptr<NodeReader> reader, int tube_node, int hour_node, LiveSolver solver);

  Result<LiveSample> read(double now_unix_s) override;
  std::string describe() const override;
  const LiveSolver* live_solver() const override { return &solver_; }

 private:
  std::unique_ptr<NodeReader> reader_;
  int tube_node_;
  int hour_node_;
  LiveSolver solver_;
};

}  // namespace plumb::indi
