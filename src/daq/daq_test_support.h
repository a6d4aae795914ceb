// Test fixture shared by the daq tests and benchmarks: a simulated bus of firmware nodes, a
// bridge in front of it, and the ground truth of every bin the nodes closed. Everything runs
// in this process on a Unix socket and a loopback TCP port.
#pragma once

#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "bus/sim_bus.h"
#include "bus/sim_transport.h"
#include "daq/bridge_server.h"
#include "simnode/sensor_node.h"

namespace plumb::daq::testing {

struct TruthBin {
  protocol::Bin bin;
  double t_sim_s;
  double t_wall_unix;  // when the node closed it, host clock
};

inline double wall_unix() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

inline std::string temp_path(const std::string& tag) {
  static std::atomic<int> counter{0};
  return (std::filesystem::temp_directory_path() /
          ("plumb-daq-" + tag + "-" + std::to_string(getpid()) + "-" + std::to_string(counter++)))
      .string();
}

class SimRig {
 public:
  // All nodes are powered on together, so their bins end at the same instants, unless
  // `power_on_s` gives each node's power-on time (simulated seconds).
  SimRig(std::vector<uint8_t> addresses, bus::SimBusConfig config, BridgeOptions bridge = {},
         uint16_t bin_samples = 80, std::vector<double> power_on_s = {})
      : socket_(temp_path("sim") + ".sock"), speed_(config.speed) {
    std::vector<std::unique_ptr<bus::SimNode>> nodes;
    for (size_t i = 0; i < addresses.size(); ++i) {
      const uint8_t a = addresses[i];
      simnode::RestingNodeOptions o;
      o.address = a;
      o.seed = 1000 + a;
      o.baud = config.baud;
      o.bin_samples = bin_samples;
      if (i < power_on_s.size()) o.power_on_s = power_on_s[i];
      o.on_bin = [this](uint8_t node, const protocol::Bin& b, double t) {
        std::lock_guard<std::mutex> lock(mutex_);
        truth_[node][b.seq] = {b, t, wall_unix()};
      };
      Result<std::unique_ptr<bus::SimNode>> node = simnode::make_resting_node(o);
      PLUMB_CHECK(node.ok());  // the host build cannot fail to start
      nodes.push_back(std::move(node).value());
    }
    bus_ = std::make_unique<bus::SimBus>(config, std::move(nodes));
    sim_thread_ = std::thread([this] { static_cast<void>(bus_->serve(socket_)); });
    // Listening, and the nodes booted (their first thermometer conversions take ~20 ms).
    while (bus_->now_s() < 0.2) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    // A loaded test machine (2 cores shared by parallel builds) delays threads by
    // milliseconds; the bridge's latency margin must cover that.
    if (bridge.timing.margin_s < 0.02) bridge.timing.margin_s = 0.02;
    auto transport = bus::SimTransport::connect(socket_);
    PLUMB_CHECK(transport.ok());
    auto server = BridgeServer::create(std::move(transport.value()), std::move(bridge));
    PLUMB_CHECK(server.ok());
    server_ = std::move(server.value());
    bridge_thread_ = std::thread([this] { server_->run(); });
  }
  ~SimRig() {
    server_->stop();
    bridge_thread_.join();
    server_.reset();
    bus_->stop();
    sim_thread_.join();
  }

  double speed() const { return speed_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(server_->port()); }
  BridgeServer& server() { return *server_; }
  bus::SimBus& bus() { return *bus_; }
  std::map<uint8_t, std::map<uint16_t, TruthBin>> truth() {
    std::lock_guard<std::mutex> lock(mutex_);
    return truth_;
  }

 private:
  std::string socket_;
  double speed_;
  std::unique_ptr<bus::SimBus> bus_;
  std::thread sim_thread_;
  std::unique_ptr<BridgeServer> server_;
  std::thread bridge_thread_;
  std::mutex mutex_;
  std::map<uint8_t, std::map<uint16_t, TruthBin>> truth_;
};

inline bool same_bin(const protocol::Bin& a, const protocol::Bin& b) {
  if (a.seq != b.seq || a.n != b.n || a.temp_lo != b.temp_lo || a.temp_hi != b.temp_hi ||
      a.status != b.status) {
    return false;
  }
  for (int i = 0; i < 3; ++i) {
    if (a.sum[i] != b.sum[i] || a.sumsq[i] != b.sumsq[i]) return false;
  }
  return true;
}

}  // namespace plumb::daq::testing
