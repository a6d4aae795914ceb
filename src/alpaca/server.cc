#include "alpaca/server.h"

#include <array>
#include <asio.hpp>
#include <atomic>
#include <chrono>
#include <deque>

#include "daq/bridge_server.h"

namespace plumb::alpaca {
namespace {

using asio::ip::tcp;
using asio::ip::udp;

// The discovery message (API Reference §5.5): 15 ASCII bytes and a version character
// (1..9 then A..Z); bytes 16..63 are reserved.
constexpr std::string_view kDiscoveryPrefix = "alpacadiscovery";

bool is_discovery(std::string_view datagram) {
  if (datagram.size() < kDiscoveryPrefix.size() + 1 || !datagram.starts_with(kDiscoveryPrefix)) {
    return false;
  }
  const char v = datagram[kDiscoveryPrefix.size()];
  return (v >= '1' && v <= '9') || (v >= 'A' && v <= 'Z');
}

std::optional<std::string> base64_decode(std::string_view in) {
  auto value = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '+') return 62;
    if (c == '/') return 63;
    return -1;
  };
  while (!in.empty() && in.back() == '=') in.remove_suffix(1);
  std::string out;
  uint32_t acc = 0;
  int bits = 0;
  for (char c : in) {
    const int v = value(c);
    if (v < 0) return std::nullopt;
    acc = (acc << 6) | static_cast<uint32_t>(v);
    bits += 6;
    if (bits >= 8) {
      bits -= 8;
      out.push_back(static_cast<char>((acc >> bits) & 0xff));
    }
  }
  return out;
}

}  // namespace

bool authorized(const HttpRequest& request, const std::string& token) {
  if (token.empty()) return true;
  std::optional<std::string> h = request.header("Authorization");
  if (!h) return false;
  std::string_view v = *h;
  const size_t space = v.find(' ');
  if (space == std::string_view::npos) return false;
  const std::string_view scheme = v.substr(0, space);
  std::string_view credentials = v.substr(space + 1);
  while (!credentials.empty() && credentials.front() == ' ') credentials.remove_prefix(1);
  if (iequals(scheme, "Bearer")) return daq::same_token(credentials, token);
  if (iequals(scheme, "Basic")) {
    std::optional<std::string> decoded = base64_decode(credentials);
    if (!decoded) return false;
    const size_t colon = decoded->find(':');
    if (colon == std::string::npos) return false;
    return daq::same_token(std::string_view(*decoded).substr(colon + 1), token);
  }
  return false;
}

struct Server::Impl {
  Handler handler;
  ServerOptions options;
  asio::io_context io;
  tcp::acceptor acceptor{io};
  std::optional<udp::socket> discovery;
  bool discovery_loopback_only = false;
  std::array<char, 1024> datagram{};
  udp::endpoint sender;
  std::atomic<size_t> connections{0};

  void log(const std::string& line) const {
    if (options.log) options.log(line);
  }
  void accept();
  void receive_discovery();
};

namespace {

class Connection : public std::enable_shared_from_this<Connection> {
 public:
  Connection(Server::Impl& server, tcp::socket socket)
      : server_(server), socket_(std::move(socket)), timer_(server.io) {
    asio::error_code ec;
    socket_.set_option(tcp::no_delay(true), ec);
    ++server_.connections;
  }
  ~Connection() { --server_.connections; }

  void start() {
    arm_timer();
    read();
  }

  void refuse(const std::string& why) {
    send(format_response(503, "text/plain; charset=utf-8", why + "\n", false), true);
  }

 private:
  void arm_timer() {
    timer_.expires_after(std::chrono::duration_cast<std::chrono::steady_clock::duration>(
        std::chrono::duration<double>(server_.options.idle_timeout_s)));
    std::weak_ptr<Connection> weak = shared_from_this();
    timer_.async_wait([weak](asio::error_code ec) {
      if (ec) return;
      if (auto self = weak.lock()) self->close();
    });
  }

  void read() {
    auto self = shared_from_this();
    socket_.async_read_some(asio::buffer(chunk_), [self](asio::error_code ec, size_t n) {
      if (ec) return self->close();
      self->buffer_.append(self->chunk_.data(), n);
      self->process();
    });
  }

  // Answers the requests in the buffer one at a time, then reads more.
  void process() {
    ParseResult r = parse_request(buffer_, server_.options.limits);
    if (r.state == ParseState::kIncomplete) {
      if (r.expects_continue && !continued_) {
        continued_ = true;
        auto self = shared_from_this();
        auto interim = std::make_shared<std::string>("HTTP/1.1 100 Continue\r\n\r\n");
        asio::async_write(socket_, asio::buffer(*interim),
                          [self, interim](asio::error_code ec, size_t) {
                            if (ec) return self->close();
                            self->read();
                          });
        return;
      }
      read();
      return;
    }
    if (r.state == ParseState::kError) {
      send(format_response(r.status, "text/plain; charset=utf-8", r.error + "\n", false), true);
      return;
    }
    buffer_.erase(0, r.consumed);
    continued_ = false;
    const HttpRequest& request = r.request;
    std::string response;
    if (!authorized(request, server_.options.token)) {
      response = format_response(
          401, "text/plain; charset=utf-8",
          "this server needs its token: HTTP Basic authentication with the token as the "
          "password (any user name), or 'Authorization: Bearer TOKEN'\n",
          request.keep_alive, {"WWW-Authenticate: Basic realm=\"plumb\""});
    } else {
      HttpResponse answer = server_.handler(request);
      response = format_response(answer.status, answer.content_type,
                                 request.method == "HEAD" ? "" : answer.body, request.keep_alive);
    }
    arm_timer();
    send(std::move(response), !request.keep_alive);
  }

  void send(std::string bytes, bool then_close) {
    auto self = shared_from_this();
    auto out = std::make_shared<std::string>(std::move(bytes));
    asio::async_write(socket_, asio::buffer(*out),
                      [self, out, then_close](asio::error_code ec, size_t) {
                        if (ec || then_close) return self->close();
                        self->process();
                      });
  }

  void close() {
    asio::error_code ec;
    timer_.cancel();
    socket_.shutdown(tcp::socket::shutdown_both, ec);
    socket_.close(ec);
  }

  Server::Impl& server_;
  tcp::socket socket_;
  asio::steady_timer timer_;
  std::array<char, 4096> chunk_{};
  std::string buffer_;
  bool continued_ = false;
};

}  // namespace

void Server::Impl::accept() {
  acceptor.async_accept([this](asio::error_code ec, tcp::socket socket) {
    if (ec) {
      if (ec != asio::error::operation_aborted) accept();
      return;
    }
    auto c = std::make_shared<Connection>(*this, std::move(socket));
    if (connections.load() > options.max_connections) {
      c->refuse("this server already has " + std::to_string(options.max_connections) +
                " connections; try again later");
    } else {
      c->start();
    }
    accept();
  });
}

void Server::Impl::receive_discovery() {
  discovery->async_receive_from(
      asio::buffer(datagram), sender, [this](asio::error_code ec, size_t n) {
        if (ec == asio::error::operation_aborted) return;
        if (!ec && is_discovery(std::string_view(datagram.data(), n)) &&
            (!discovery_loopback_only || sender.address().is_loopback())) {
          auto reply = std::make_shared<std::string>(
              "{\"AlpacaPort\":" + std::to_string(acceptor.local_endpoint().port()) + "}");
          discovery->async_send_to(asio::buffer(*reply), sender,
                                   [reply](asio::error_code, size_t) {});
        }
        receive_discovery();
      });
}

Result<std::unique_ptr<Server>> Server::create(Handler handler, ServerOptions options) {
  const bool loopback = daq::is_loopback_host(options.host);
  if (!loopback && options.token.empty()) {
    return Status(StatusCode::kInvalidInput,
                  "listening on " + options.host +
                      " (not loopback) needs a shared token: give --token-file FILE or set "
                      "PLUMB_BRIDGE_TOKEN");
  }
  auto impl = std::make_unique<Impl>();
  impl->handler = std::move(handler);
  impl->options = std::move(options);
  const std::string host = impl->options.host == "localhost" ? "127.0.0.1" : impl->options.host;
  asio::error_code ec;
  const asio::ip::address addr = asio::ip::make_address(host, ec);
  if (ec) {
    return Status(StatusCode::kInvalidInput,
                  "'" + impl->options.host + "' is not an IP address to listen on");
  }
  const tcp::endpoint ep(addr, impl->options.port);
  impl->acceptor.open(ep.protocol(), ec);
  if (!ec) impl->acceptor.set_option(tcp::acceptor::reuse_address(true), ec);
  if (!ec) impl->acceptor.bind(ep, ec);
  if (!ec) impl->acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) {
    return Status(StatusCode::kUnavailable, "cannot listen on " + host + ":" +
                                                std::to_string(impl->options.port) + ": " +
                                                ec.message());
  }
  if (impl->options.discovery_port >= 0) {
    if (impl->options.discovery_port > 65535) {
      return Status(StatusCode::kInvalidInput, "the discovery port must be 0..65535");
    }
    const udp::endpoint any(addr.is_v6() ? asio::ip::address(asio::ip::address_v6::any())
                                         : asio::ip::address(asio::ip::address_v4::any()),
                            static_cast<uint16_t>(impl->options.discovery_port));
    impl->discovery.emplace(impl->io);
    impl->discovery->open(any.protocol(), ec);
    if (!ec) impl->discovery->set_option(udp::socket::reuse_address(true), ec);
    if (!ec) impl->discovery->bind(any, ec);
    if (ec) {
      return Status(StatusCode::kUnavailable,
                    "cannot listen for Alpaca discovery on UDP port " +
                        std::to_string(impl->options.discovery_port) + ": " + ec.message() +
                        " (choose another with --discovery-port, or -1 for none)");
    }
    impl->discovery_loopback_only = loopback;
  }
  return std::unique_ptr<Server>(new Server(std::move(impl)));
}

Server::Server(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Server::~Server() { stop(); }

uint16_t Server::port() const { return impl_->acceptor.local_endpoint().port(); }

int Server::discovery_port() const {
  return impl_->discovery ? impl_->discovery->local_endpoint().port() : -1;
}

void Server::run() {
  impl_->accept();
  if (impl_->discovery) impl_->receive_discovery();
  auto guard = asio::make_work_guard(impl_->io);
  impl_->io.run();
}

void Server::stop() { impl_->io.stop(); }

}  // namespace plumb::alpaca
