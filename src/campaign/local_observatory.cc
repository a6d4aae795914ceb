#include "campaign/local_observatory.h"

#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>

#include "bus/sim_transport.h"

namespace plumb::campaign {

Result<std::unique_ptr<LocalObservatory>> LocalObservatory::start(const SceneOptions& scene,
                                                                  double speed) {
  if (!(speed > 0)) return Status(StatusCode::kInvalidInput, "speed must be > 0");
  auto made = make_scene(scene);
  if (!made.ok()) return made.status();
  std::unique_ptr<LocalObservatory> o(new LocalObservatory());
  o->scene_ = std::move(made.value());
  static std::atomic<int> counter{0};
  o->socket_ =
      (std::filesystem::temp_directory_path() /
       ("plumb-campaign-" + std::to_string(getpid()) + "-" + std::to_string(counter++) + ".sock"))
          .string();
  bus::SimBusConfig cfg;
  cfg.baud = scene.baud;
  cfg.speed = speed;
  o->bus_ = std::make_unique<bus::SimBus>(cfg, o->scene_->take_nodes());
  LocalObservatory* raw = o.get();
  o->bus_thread_ = std::thread([raw] { static_cast<void>(raw->bus_->serve(raw->socket_)); });
  for (int i = 0; i < 5000 && !raw->bus_->listening(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  auto transport = bus::SimTransport::connect(o->socket_);
  if (!transport.ok()) return transport.status();
  daq::BridgeOptions bo;
  // Simulated time runs faster than real time on a machine that may be busy: allow the
  // host's scheduling latency, which the protocol's own deadlines (divided by the speed
  // factor) do not cover.
  bo.timing.margin_s = 0.02;
  auto server = daq::BridgeServer::create(std::move(transport.value()), bo);
  if (!server.ok()) return server.status();
  o->server_ = std::move(server.value());
  o->server_thread_ = std::thread([raw] { raw->server_->run(); });
  auto client = daq::BridgeClient::connect(o->bridge_address());
  if (!client.ok()) return client.status();
  o->client_ = std::move(client.value());
  return o;
}

std::string LocalObservatory::bridge_address() const {
  return "127.0.0.1:" + std::to_string(server_->port());
}

LocalObservatory::~LocalObservatory() {
  client_.reset();
  if (server_) {
    server_->stop();
    if (server_thread_.joinable()) server_thread_.join();
    server_.reset();
  }
  if (bus_) {
    bus_->stop();
    if (bus_thread_.joinable()) bus_thread_.join();
  }
  std::error_code ec;
  std::filesystem::remove(socket_, ec);
}

}  // namespace plumb::campaign
