// The Alpaca server's sockets (standalone Asio, one thread): HTTP/1.1 on a TCP port with
// keep-alive, and the Alpaca discovery responder on a UDP port (API Reference §5: a datagram
// that starts with "alpacadiscovery" and a version character is answered, to its sender, with
// {"AlpacaPort": <the HTTP port>}).
//
//   auto server = Server::create([&](const HttpRequest& r) { return api.handle(r); }, options);
//   std::thread t([&] { server.value()->run(); });   // until stop()
//   server.value()->port(); server.value()->discovery_port();
//
// Binding follows `plumb bridge`: loopback by default; any other address needs a token, which
// every HTTP request must then carry, as HTTP Basic authentication (any user name, the token as
// the password: what ASCOM clients send) or "Authorization: Bearer <token>"; without it the
// answer is 401. The discovery socket listens on all interfaces (a broadcast reaches no
// socket bound to one address), but a server bound to loopback answers only datagrams from
// loopback, so that it never advertises a port the network cannot reach.
//
// Each connection holds at most one request's bytes (HttpLimits), is closed after
// idle_timeout_s without a complete request, and after a malformed one (with its 4xx); beyond
// max_connections new connections are closed at once.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "alpaca/api.h"
#include "alpaca/http.h"
#include "core/status.h"

namespace plumb::alpaca {

struct ServerOptions {
  std::string host = "127.0.0.1";
  uint16_t port = 11111;       // 0: the kernel picks one (see Server::port)
  int discovery_port = 32227;  // UDP; 0: the kernel picks one; -1: no discovery
  std::string token;           // required of clients when non-empty; must be set beyond loopback
  size_t max_connections = 32;
  double idle_timeout_s = 60;
  HttpLimits limits;
  std::function<void(const std::string&)> log;
};

using Handler = std::function<HttpResponse(const HttpRequest&)>;

class Server {
 public:
  // Binds both sockets. kInvalidInput for a non-loopback host without a token; kUnavailable
  // if an address cannot be bound (the message names it).
  static Result<std::unique_ptr<Server>> create(Handler handler, ServerOptions options);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  uint16_t port() const;
  int discovery_port() const;  // -1 without discovery
  // Serves until stop() (from any thread).
  void run();
  void stop();

  struct Impl;  // server.cc (public only so that its connections can name it)

 private:
  explicit Server(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// Whether an HTTP request carries `token` (Basic password or Bearer); compared in constant time.
bool authorized(const HttpRequest& request, const std::string& token);

}  // namespace plumb::alpaca
