// The sensor nodes' bins, read through `plumb bridge`.
//
// On each read() the source asks the tube node (and the hour-axis node, if there is one) for
// its latest completed bin with the protocol's ReadLatest command — which, unlike Download,
// acknowledges nothing, so a `plumb daq` logging the same nodes loses no bin — and rebuilds
// the bin's mean and spread exactly from its integer sums (live::bin_from_protocol). The bus
// sits behind NodeReader so that tests drive a fake:
//
//   auto reader = BridgeNodeReader::connect("127.0.0.1:7420", token);   // daq::BridgeClient
//   BridgeSource source(std::move(reader.value()), setup);   // setup: nodes, model, cals
//   Result<SourceBins> b = source.read(now);
//
// Bin times. ReadLatest carries no clock: a bin is stamped with the time it was first read (a
// new seq), which its end precedes by at most a period (the node would have closed the next
// one) and follows the last read that still returned the previous bin. Its t_err_s is the
// width of that bracket, so the live pipeline pairs the tube and hour bins of one poll within
// it.
//
// A tube node that does not answer is an error (no solution); an hour-axis node that does not
// answer leaves the tube sensor alone, and the solver flags the result when that is ambiguous.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "daq/bridge_client.h"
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

class BridgeSource : public PositionSource {
 public:
  // setup.hour_node 0: no hour-axis sensor.
  BridgeSource(std::unique_ptr<NodeReader> reader, live::Setup setup);

  Result<SourceBins> read(double now_unix_s) override;
  std::string describe() const override;
  const live::Setup& setup() const override { return setup_; }

 private:
  // A node's latest bin and when it was read, for the bin times above.
  struct Stamp {
    uint16_t seq = 0;         // the bin read last
    double first_read_s = 0;  // when it was first read
    double t_err_s = 0;       // its bracket's width
    double last_read_s = -1;  // the latest read of it (-1: none yet)
  };
  static live::Bin stamped(const protocol::Bin& bin, int node, double now_unix_s, Stamp& stamp);

  std::unique_ptr<NodeReader> reader_;
  live::Setup setup_;
  Stamp tube_stamp_, hour_stamp_;
};

}  // namespace plumb::indi
