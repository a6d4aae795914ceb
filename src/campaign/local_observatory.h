// LocalObservatory: a scene on a simulated bus behind a bridge, all in this process — the
// `--sim SCENE` mode of `plumb campaign` and `plumb pointing campaign`, the demo and the
// end-to-end test. It is the same stack as the separate processes `plumb sim` + `plumb bridge`:
// a bus::SimBus serving the scene's nodes on a Unix socket, a bus::SimTransport connected to
// it, a daq::BridgeServer on an ephemeral loopback port, and a daq::BridgeClient talking TCP to
// it. Only the process boundaries are missing.
//
//   SceneOptions s;  s.kind = "rig2";  s.motors = {21, 22};  s.sensors = {11, 12};
//   auto obs = LocalObservatory::start(s, 50.0);   // simulated time 50× real time
//   Link link(obs.value()->client());
//   obs.value()->scene().truth(11, seq);            // ground truth of a bin
#pragma once

#include <memory>
#include <string>
#include <thread>

#include "bus/sim_bus.h"
#include "campaign/scene.h"
#include "core/status.h"
#include "daq/bridge_client.h"
#include "daq/bridge_server.h"

namespace plumb::campaign {

class LocalObservatory {
 public:
  // speed: simulated seconds per real second (> 0). kInvalidInput for a bad scene,
  // kUnavailable when a socket cannot be set up.
  static Result<std::unique_ptr<LocalObservatory>> start(const SceneOptions& scene, double speed);
  ~LocalObservatory();
  LocalObservatory(const LocalObservatory&) = delete;
  LocalObservatory& operator=(const LocalObservatory&) = delete;

  daq::BridgeClient& client() { return *client_; }
  Scene& scene() { return *scene_; }
  // "127.0.0.1:PORT" of the bridge, for more clients.
  std::string bridge_address() const;
  double sim_time_s() const { return bus_->now_s(); }

 private:
  LocalObservatory() = default;

  std::unique_ptr<Scene> scene_;
  std::string socket_;
  std::unique_ptr<bus::SimBus> bus_;
  std::thread bus_thread_;
  std::unique_ptr<daq::BridgeServer> server_;
  std::thread server_thread_;
  std::unique_ptr<daq::BridgeClient> client_;
};

}  // namespace plumb::campaign
