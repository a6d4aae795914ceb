// BridgeServer: `plumb bridge`, many TCP clients sharing one bus.
//
// Clients speak the protocol of bridge_protocol.h. Each transaction request is checked (a
// well-formed frame whose CRC is right and whose address is the target node; the token; the
// firmware-upgrade rule), queued in the client's bounded FIFO, and run on the bus by the
// BusScheduler, round-robin between clients; the answer goes back to the client that asked.
// A client that disconnects loses its queued requests and nobody else notices.
//
// Security: the server binds to loopback unless told otherwise; on any other address it
// refuses to start without a shared token, which every request must then carry. Commands that
// change the firmware (protocol::is_upgrade_command: enter-bootloader and the bootloader's
// flash commands) are refused unless `allow_upgrade` is set.
//
//   auto server = BridgeServer::create(std::move(transport), options);   // binds
//   std::thread t([&] { server.value()->run(); });                       // until stop()
//   uint16_t port = server.value()->port();
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "bus/transport.h"
#include "core/status.h"
#include "daq/bridge_engine.h"

namespace plumb::daq {

struct BridgeOptions {
  std::string listen_host = "127.0.0.1";
  uint16_t port = 0;  // 0 = an ephemeral port (see port())
  std::string token;  // required from clients when non-empty; mandatory off loopback
  bool allow_upgrade = false;
  size_t max_clients = 64;
  size_t max_queue_per_client = 8;
  EngineTiming timing;
  // Receives one line per notable event (client connects, failures, refusals). May be empty.
  std::function<void(const std::string&)> log;
};

// True for 127.0.0.0/8, ::1 and "localhost".
bool is_loopback_host(const std::string& host);
// Whether a token a client gave equals the expected one, compared in a time that does not
// depend on where they differ (the length is no secret). Used by every server that takes the
// shared token (the bridge, plumb alpaca).
bool same_token(std::string_view given, std::string_view expected);

class BridgeServer {
 public:
  // Binds the listening socket. kInvalidInput for a non-loopback address without a token;
  // kUnavailable if the address cannot be bound.
  static Result<std::unique_ptr<BridgeServer>> create(std::unique_ptr<bus::Transport> transport,
                                                      BridgeOptions options);
  ~BridgeServer();

  uint16_t port() const;
  // Serves until stop(). Runs the bus on a second thread.
  void run();
  // Thread-safe; run() returns soon after.
  void stop();
  // Counters per node and in total, the transport and the clients, as JSON text.
  std::string statistics_json() const;

  struct Impl;  // internal (bridge_server.cc)

 private:
  explicit BridgeServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace plumb::daq
