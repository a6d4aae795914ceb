#include "daq/bridge_server.h"

#include <asio.hpp>
#include <chrono>
#include <deque>
#include <map>
#include <nlohmann/json.hpp>
#include <thread>

#include "bus/timing_marks.h"
#include "protocol/frame.h"
#include "protocol/master.h"

namespace plumb::daq {

using asio::ip::tcp;

bool is_loopback_host(const std::string& host) {
  if (host == "localhost") return true;
  asio::error_code ec;
  asio::ip::address a = asio::ip::make_address(host, ec);
  return !ec && a.is_loopback();
}

bool same_token(std::string_view given, std::string_view expected) {
  if (given.size() != expected.size()) return false;
  unsigned diff = 0;
  for (size_t i = 0; i < given.size(); ++i) {
    diff |= static_cast<unsigned char>(given[i]) ^ static_cast<unsigned char>(expected[i]);
  }
  return diff == 0;
}

namespace {

BridgeAnswer text_answer(BridgeStatus status, uint32_t id, const std::string& text) {
  BridgeAnswer a;
  a.status = status;
  a.id = id;
  a.data.assign(text.begin(), text.end());
  return a;
}

}  // namespace

struct BridgeServer::Impl {
  std::unique_ptr<bus::Transport> transport;
  BridgeOptions options;
  TransactionEngine engine;
  BusScheduler scheduler;
  asio::io_context io;
  tcp::acceptor acceptor;
  std::atomic<size_t> sessions{0};
  std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now();

  Impl(std::unique_ptr<bus::Transport> t, BridgeOptions o)
      : transport(std::move(t)),
        options(std::move(o)),
        engine(*transport, options.timing),
        scheduler(engine, options.max_queue_per_client),
        acceptor(io) {}

  void log(const std::string& line) const {
    if (options.log) options.log(line);
  }

  void accept();
  std::string stats() const;
};

namespace {

class Session : public std::enable_shared_from_this<Session> {
 public:
  Session(BridgeServer::Impl& server, tcp::socket socket)
      : server_(server), socket_(std::move(socket)) {
    asio::error_code ec;
    auto ep = socket_.remote_endpoint(ec);
    peer_ = ec ? "?" : ep.address().to_string() + ":" + std::to_string(ep.port());
    socket_.set_option(tcp::no_delay(true), ec);
  }

  void start() {
    client_ = server_.scheduler.add_client();
    ++server_.sessions;
    server_.log("client " + peer_ + " connected");
    read_header();
  }

  void refuse_and_close(const std::string& why) {
    send(text_answer(BridgeStatus::kRefused, 0, why));
    closing_ = true;
  }

  void send(BridgeAnswer a) {
    if (closed_) return;
    outbox_.push_back(encode_answer(a));
    if (outbox_.size() > 64) {  // the client does not read its answers
      close("client " + peer_ + " does not read its answers; disconnected");
      return;
    }
    if (outbox_.size() == 1) write_next();
  }

 private:
  void read_header() {
    auto self = shared_from_this();
    asio::async_read(socket_, asio::buffer(header_), [self](asio::error_code ec, size_t) {
      if (ec) return self->close("client " + self->peer_ + " disconnected");
      Result<uint32_t> n = decode_length(self->header_);
      if (!n.ok()) {
        self->send(text_answer(BridgeStatus::kBadRequest, 0, n.status().message()));
        self->closing_ = true;
        return;
      }
      self->body_.resize(n.value());
      asio::async_read(self->socket_, asio::buffer(self->body_),
                       [self](asio::error_code ec2, size_t) {
                         if (ec2) return self->close("client " + self->peer_ + " disconnected");
                         self->handle();
                         if (!self->closing_) self->read_header();
                       });
    });
  }

  void handle() {
    Result<ClientRequest> r = decode_request(body_);
    if (!r.ok()) {
      send(text_answer(BridgeStatus::kBadRequest, 0, r.status().message()));
      closing_ = true;  // framing is lost: nothing after this can be trusted
      return;
    }
    ClientRequest& q = r.value();
    const BridgeOptions& o = server_.options;
    if (!o.token.empty() && !same_token(q.token, o.token)) {
      server_.log("client " + peer_ + ": refused a request with a wrong token");
      server_.engine.count_refused(q.node);
      return send(text_answer(BridgeStatus::kRefused, q.id,
                              "wrong or missing token: this bridge requires the shared token "
                              "(plumb ... --token-file FILE)"));
    }
    if (q.kind == RequestKind::kStatistics) {
      return send(text_answer(BridgeStatus::kOk, q.id, server_.stats()));
    }
    if (q.kind == RequestKind::kRelease || q.kind == RequestKind::kWithdraw) {
      // Never answered; an id that is not held (any more) is ignored.
      auto it = held_.find(q.id);
      if (it == held_.end()) return;
      if (q.kind == RequestKind::kRelease) {
        it->second->release();
      } else {
        it->second->withdraw();
      }
      held_.erase(it);
      return;
    }
    const std::vector<uint8_t>& f = q.frame;
    std::string problem;
    if (f.size() < protocol::kFrameOverhead || f.size() != protocol::frame_size(f[1])) {
      problem = "request frame of " + std::to_string(f.size()) +
                " bytes does not match its length byte (len + 6)";
    } else if (f[0] != q.node) {
      problem = "request frame is addressed to " + std::to_string(f[0]) + ", not to node " +
                std::to_string(q.node);
    } else if (q.node == protocol::kAddressReserved) {
      problem = "address 0 is reserved, never a node";
    } else if (!protocol::check_frame(f.data(), f.size())) {
      problem = "request frame has a wrong CRC; build it with protocol::Request";
    }
    if (!problem.empty()) {
      server_.engine.count_refused(q.node);
      return send(text_answer(BridgeStatus::kBadRequest, q.id, problem));
    }
    if (protocol::is_upgrade_command(f[2]) && !o.allow_upgrade) {
      server_.engine.count_refused(q.node);
      server_.log("client " + peer_ + ": refused " + protocol::command_name(f[2]) + " to node " +
                  std::to_string(q.node));
      return send(text_answer(BridgeStatus::kRefused, q.id,
                              std::string("firmware-upgrade command ") +
                                  protocol::command_name(f[2]) +
                                  " refused: start the bridge with --allow-upgrade"));
    }
    BusScheduler::Job job;
    job.id = q.id;
    job.frame = std::move(q.frame);
    job.timeout = std::chrono::milliseconds(q.timeout_ms);
    const bool held = q.kind == RequestKind::kHeldTransaction;
    if (held) {
      if (held_.count(q.id)) {
        return send(text_answer(BridgeStatus::kBadRequest, q.id,
                                "request id " + std::to_string(q.id) + " is already held"));
      }
      job.gate = std::make_shared<TailGate>();
    }
    std::weak_ptr<Session> weak = shared_from_this();
    asio::io_context& io = server_.io;
    job.done = [weak, &io, held](BridgeAnswer a) {
      asio::post(io, [weak, held, a = std::move(a)]() mutable {
        bus::timing::mark(bus::timing::kBridgePosted);
        if (auto s = weak.lock()) {
          if (held) s->held_.erase(a.id);
          s->send(std::move(a));
        }
      });
    };
    uint32_t id = job.id;
    std::shared_ptr<TailGate> gate = job.gate;
    if (server_.scheduler.submit(client_, job)) {
      if (gate) held_[id] = std::move(gate);
    } else {
      send(text_answer(BridgeStatus::kBusy, id,
                       "this client already has " + std::to_string(o.max_queue_per_client) +
                           " requests queued; wait for their answers"));
    }
  }

  void write_next() {
    auto self = shared_from_this();
    asio::async_write(socket_, asio::buffer(outbox_.front()), [self](asio::error_code ec, size_t) {
      if (ec) return self->close("client " + self->peer_ + " disconnected");
      self->outbox_.pop_front();
      if (!self->outbox_.empty()) return self->write_next();
      if (self->closing_) self->close("closed the connection to client " + self->peer_);
    });
  }

  void close(const std::string& why) {
    if (closed_) return;
    closed_ = true;
    server_.scheduler.remove_client(client_);
    for (auto& [id, gate] : held_) gate->withdraw();  // its bins may not be safe: never send it
    held_.clear();
    --server_.sessions;
    asio::error_code ec;
    socket_.shutdown(tcp::socket::shutdown_both, ec);
    socket_.close(ec);
    server_.log(why);
  }

  BridgeServer::Impl& server_;
  tcp::socket socket_;
  std::string peer_;
  uint64_t client_ = 0;
  std::map<uint32_t, std::shared_ptr<TailGate>> held_;  // held requests not yet released
  std::array<uint8_t, 4> header_{};
  std::vector<uint8_t> body_;
  std::deque<std::vector<uint8_t>> outbox_;
  bool closing_ = false;
  bool closed_ = false;
};

}  // namespace

void BridgeServer::Impl::accept() {
  acceptor.async_accept([this](asio::error_code ec, tcp::socket socket) {
    if (ec) {
      if (ec != asio::error::operation_aborted) accept();
      return;
    }
    auto session = std::make_shared<Session>(*this, std::move(socket));
    session->start();
    if (sessions.load() > options.max_clients) {
      session->refuse_and_close("the bridge already serves " + std::to_string(options.max_clients) +
                                " clients; try again later");
    }
    accept();
  });
}

std::string BridgeServer::Impl::stats() const {
  nlohmann::json j;
  j["transport"] = transport->describe();
  j["baud"] = transport->baud();
  j["speed"] = transport->speed();
  j["clients"] = sessions.load();
  j["uptime_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  NodeCounters total;
  nlohmann::json nodes = nlohmann::json::object();
  for (const auto& [node, c] : engine.counters()) {
    nodes[std::to_string(node)] = {{"transactions", c.transactions},
                                   {"ok", c.ok},
                                   {"timeouts", c.timeouts},
                                   {"crc_errors", c.crc_errors},
                                   {"refused", c.refused},
                                   {"multicasts", c.multicasts},
                                   {"reply_bytes", c.reply_bytes},
                                   {"bus_s", c.bus_seconds},
                                   {"stale_replies", c.stale_replies},
                                   {"held", c.held},
                                   {"withheld", c.withheld}};
    total.transactions += c.transactions;
    total.ok += c.ok;
    total.timeouts += c.timeouts;
    total.crc_errors += c.crc_errors;
    total.refused += c.refused;
  }
  j["nodes"] = nodes;
  j["total"] = {{"transactions", total.transactions},
                {"ok", total.ok},
                {"timeouts", total.timeouts},
                {"crc_errors", total.crc_errors},
                {"refused", total.refused}};
  return j.dump();
}

Result<std::unique_ptr<BridgeServer>> BridgeServer::create(
    std::unique_ptr<bus::Transport> transport, BridgeOptions options) {
  if (!is_loopback_host(options.listen_host) && options.token.empty()) {
    return Status(StatusCode::kInvalidInput,
                  "listening on " + options.listen_host +
                      " (not loopback) needs a shared token: give --token-file FILE or set "
                      "PLUMB_BRIDGE_TOKEN");
  }
  auto impl = std::make_unique<Impl>(std::move(transport), std::move(options));
  asio::error_code ec;
  std::string host =
      impl->options.listen_host == "localhost" ? "127.0.0.1" : impl->options.listen_host;
  asio::ip::address addr = asio::ip::make_address(host, ec);
  if (ec) {
    return Status(StatusCode::kInvalidInput,
                  "'" + impl->options.listen_host + "' is not an IP address to listen on");
  }
  tcp::endpoint ep(addr, impl->options.port);
  impl->acceptor.open(ep.protocol(), ec);
  if (!ec) impl->acceptor.set_option(tcp::acceptor::reuse_address(true), ec);
  if (!ec) impl->acceptor.bind(ep, ec);
  if (!ec) impl->acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) {
    return Status(StatusCode::kUnavailable, "cannot listen on " + host + ":" +
                                                std::to_string(impl->options.port) + ": " +
                                                ec.message());
  }
  return std::unique_ptr<BridgeServer>(new BridgeServer(std::move(impl)));
}

BridgeServer::BridgeServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
BridgeServer::~BridgeServer() { stop(); }

uint16_t BridgeServer::port() const { return impl_->acceptor.local_endpoint().port(); }

void BridgeServer::run() {
  impl_->log("bridge on " + impl_->options.listen_host + ":" + std::to_string(port()) + ", bus " +
             impl_->transport->describe() +
             (impl_->options.token.empty() ? "" : ", token required") +
             (impl_->options.allow_upgrade ? ", firmware upgrades allowed" : ""));
  std::thread bus([this] { impl_->scheduler.run(); });
  impl_->accept();
  auto guard = asio::make_work_guard(impl_->io);
  impl_->io.run();
  impl_->scheduler.stop();
  bus.join();
}

void BridgeServer::stop() {
  impl_->scheduler.stop();
  impl_->io.stop();
}

std::string BridgeServer::statistics_json() const { return impl_->stats(); }

}  // namespace plumb::daq
