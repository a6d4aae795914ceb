// The Alpaca server over real sockets on loopback: HTTP keep-alive, pipelining, malformed
// requests, the token, UDP discovery; and the whole chain against a simulated bridge in one
// process (simulated sensor nodes on a bus::SimBus, bus::SimTransport, daq::BridgeServer,
// indi::BridgeSource, the live pipeline through LiveSky, the HTTP server), its position checked
// against the simulated telescope's truth and IsSafe against the true altitude of a slew.
#include "alpaca/server.h"

#include <arpa/inet.h>
#include <libnova/sidereal_time.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "alpaca/api.h"
#include "alpaca/live_sky.h"
#include "alpaca/schema_test_support.h"
#include "bus/sim_bus.h"
#include "bus/sim_transport.h"
#include "core/units.h"
#include "daq/bridge_server.h"
#include "indi/bridge_source.h"
#include "sim/sensor.h"
#include "sim/telescope.h"
#include "simnode/sensor_node.h"

namespace plumb::alpaca {
namespace {

using namespace std::chrono_literals;
using nlohmann::json;
using units::kArcsec;
using units::kDeg;

double now_unix_s() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// A blocking HTTP/1.1 client on one loopback connection.
class Client {
 public:
  explicit Client(uint16_t port) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    timeval tv{5, 0};
    ::setsockopt(fd_, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  }
  ~Client() { ::close(fd_); }
  bool connected() const { return connected_; }

  void send_raw(const std::string& bytes) {
    ASSERT_EQ(::send(fd_, bytes.data(), bytes.size(), MSG_NOSIGNAL),
              static_cast<ssize_t>(bytes.size()));
  }

  struct Response {
    int status = 0;
    std::string head;
    std::string body;
  };
  // Reads one response (by its Content-Length); status 0 if the connection closed first.
  Response read_response() {
    Response r;
    for (;;) {
      const size_t end = buffer_.find("\r\n\r\n");
      if (end != std::string::npos) {
        r.head = buffer_.substr(0, end + 2);
        const size_t cl = r.head.find("Content-Length: ");
        const size_t length = cl == std::string::npos ? 0 : std::stoul(r.head.substr(cl + 16));
        if (buffer_.size() >= end + 4 + length) {
          r.status = std::stoi(r.head.substr(9, 3));
          r.body = buffer_.substr(end + 4, length);
          buffer_.erase(0, end + 4 + length);
          return r;
        }
      }
      char chunk[4096];
      const ssize_t n = ::recv(fd_, chunk, sizeof chunk, 0);
      if (n <= 0) return r;
      buffer_.append(chunk, static_cast<size_t>(n));
    }
  }
  // True when the server has closed the connection (a read returns end of file).
  bool closed_by_server() {
    char c;
    return buffer_.empty() && ::recv(fd_, &c, 1, 0) == 0;
  }

  Response get(const std::string& target, const std::string& extra_headers = "") {
    send_raw("GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1\r\n" + extra_headers + "\r\n");
    return read_response();
  }
  Response put(const std::string& target, const std::string& form) {
    send_raw("PUT " + target +
             " HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/x-www-form-urlencoded\r\n"
             "Content-Length: " +
             std::to_string(form.size()) + "\r\n\r\n" + form);
    return read_response();
  }

 private:
  int fd_ = -1;
  bool connected_ = false;
  std::string buffer_;
};

// One discovery datagram to 127.0.0.1:port; the reply, or "" after `wait`.
std::string discover(int port, const std::string& message, std::chrono::milliseconds wait) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  timeval tv{0, static_cast<suseconds_t>(wait.count() * 1000)};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::sendto(fd, message.data(), message.size(), 0, reinterpret_cast<sockaddr*>(&a), sizeof a);
  char buf[512];
  const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
  ::close(fd);
  return n > 0 ? std::string(buf, static_cast<size_t>(n)) : std::string();
}

class FixedSky : public Sky {
 public:
  SkyState state() override {
    SkyState s;
    s.position_ok = true;
    s.error_number = 0;
    s.error.clear();
    s.alt_deg = 42;
    s.safe = true;
    return s;
  }
  Status set_site(const SiteDeg&) override { return Status::Ok(); }
};

// A server on a free port, served on its own thread.
struct Running {
  Running(Sky& sky, ServerOptions o) : api(sky, {}) {
    o.port = 0;
    auto s = Server::create([this](const HttpRequest& r) { return api.handle(r); }, o);
    if (!s.ok()) {
      ADD_FAILURE() << s.status().message();
      return;
    }
    server = std::move(s).value();
    thread = std::thread([this] { server->run(); });
  }
  ~Running() {
    if (server) server->stop();
    if (thread.joinable()) thread.join();
  }
  Api api;
  std::unique_ptr<Server> server;
  std::thread thread;
};

TEST(AlpacaServer, KeepAlivePipeliningAndMalformedRequests) {
  FixedSky sky;
  ServerOptions o;
  o.discovery_port = -1;
  Running r(sky, o);
  ASSERT_TRUE(r.server);
  Client c(r.server->port());
  ASSERT_TRUE(c.connected());
  // Two requests, one connection.
  Client::Response a = c.get("/api/v1/telescope/0/name?ClientTransactionID=1");
  ASSERT_EQ(a.status, 200) << a.head;
  EXPECT_NE(a.head.find("Content-Type: application/json"), std::string::npos);
  EXPECT_EQ(json::parse(a.body)["ClientTransactionID"], 1);
  EXPECT_EQ(c.put("/api/v1/telescope/0/connected", "Connected=true&ClientTransactionID=2").status,
            200);
  // Two requests in one write: two answers, in order.
  c.send_raw(
      "GET /api/v1/telescope/0/altitude?ClientTransactionID=3 HTTP/1.1\r\nHost: h\r\n\r\n"
      "GET /api/v1/telescope/0/altitude?ClientTransactionID=4 HTTP/1.1\r\nHost: h\r\n\r\n");
  Client::Response p3 = c.read_response(), p4 = c.read_response();
  ASSERT_EQ(p3.status, 200);
  ASSERT_EQ(p4.status, 200);
  EXPECT_EQ(json::parse(p3.body)["ClientTransactionID"], 3);
  EXPECT_EQ(json::parse(p4.body)["ClientTransactionID"], 4);
  EXPECT_EQ(json::parse(p4.body)["Value"], 42);
  // An Alpaca-level 400 keeps the connection; a malformed request closes it after its 400.
  Client::Response bad_path = c.get("/api/v1/telescope/7/name");
  EXPECT_EQ(bad_path.status, 400);
  EXPECT_NE(bad_path.body.find("no telescope number '7'"), std::string::npos) << bad_path.body;
  EXPECT_EQ(c.get("/management/apiversions").status, 200);
  c.send_raw("GET / HTTP/1.1\r\nHost : x\r\n\r\n");
  Client::Response malformed = c.read_response();
  EXPECT_EQ(malformed.status, 400);
  EXPECT_NE(malformed.body.find("bad header name"), std::string::npos) << malformed.body;
  EXPECT_NE(malformed.head.find("Connection: close"), std::string::npos);
  EXPECT_TRUE(c.closed_by_server());
  // Connection: close is honoured.
  Client d(r.server->port());
  d.send_raw("GET /management/apiversions HTTP/1.1\r\nHost: h\r\nConnection: close\r\n\r\n");
  EXPECT_EQ(d.read_response().status, 200);
  EXPECT_TRUE(d.closed_by_server());
  // A body sent after "Expect: 100-continue" gets the interim response first.
  Client e(r.server->port());
  e.send_raw(
      "PUT /api/v1/telescope/0/connected HTTP/1.1\r\nHost: h\r\nExpect: 100-continue\r\n"
      "Content-Length: 14\r\n\r\n");
  EXPECT_EQ(e.read_response().status, 100);
  e.send_raw("Connected=true");
  EXPECT_EQ(e.read_response().status, 200);
}

TEST(AlpacaServer, ATokenIsRequiredWhenSetAndBeyondLoopback) {
  FixedSky sky;
  ServerOptions wide;
  wide.host = "0.0.0.0";
  wide.discovery_port = -1;
  auto refused = Server::create([](const HttpRequest&) { return HttpResponse{}; }, wide);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("needs a shared token"), std::string::npos);

  ServerOptions o;
  o.discovery_port = -1;
  o.token = "s3cret";
  Running r(sky, o);
  ASSERT_TRUE(r.server);
  Client c(r.server->port());
  Client::Response none = c.get("/management/apiversions");
  EXPECT_EQ(none.status, 401);
  EXPECT_NE(none.head.find("WWW-Authenticate: Basic"), std::string::npos);
  // "nina:s3cret" and "x:wrong" in base64.
  EXPECT_EQ(c.get("/management/apiversions", "Authorization: Basic bmluYTpzM2NyZXQ=\r\n").status,
            200);
  EXPECT_EQ(c.get("/management/apiversions", "Authorization: Basic eDp3cm9uZw==\r\n").status, 401);
  EXPECT_EQ(c.get("/management/apiversions", "Authorization: Bearer s3cret\r\n").status, 200);
  EXPECT_EQ(c.get("/management/apiversions", "Authorization: Bearer s3cre\r\n").status, 401);
}

TEST(AlpacaServer, AnswersDiscoveryWithItsPort) {
  FixedSky sky;
  ServerOptions o;
  o.discovery_port = 0;
  Running r(sky, o);
  ASSERT_TRUE(r.server);
  const int dport = r.server->discovery_port();
  ASSERT_GT(dport, 0);
  std::vector<double> rtt_ms;
  for (int i = 0; i < 20; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    const std::string reply = discover(dport, "alpacadiscovery1", 2000ms);
    rtt_ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    ASSERT_FALSE(reply.empty()) << "no reply to discovery " << i;
    EXPECT_EQ(json::parse(reply)["AlpacaPort"], r.server->port());
  }
  // Reserved bytes after the version are allowed; other messages are not answered.
  EXPECT_FALSE(discover(dport, "alpacadiscovery1" + std::string(48, ' '), 2000ms).empty());
  EXPECT_EQ(discover(dport, "alpacadiscoveryx", 200ms), "");
  EXPECT_EQ(discover(dport, "alpaca", 200ms), "");
  std::sort(rtt_ms.begin(), rtt_ms.end());
  std::printf("[ measured ] discovery round trip on loopback: median %.3f ms, max %.3f ms (20)\n",
              rtt_ms[rtt_ms.size() / 2], rtt_ms.back());
}

// ---- the whole chain against a simulated bridge ----

// The mount's true mechanical pose as a function of bus time: at rest, or a slew at a constant
// rate in hour angle.
class Pose {
 public:
  Pose(double tau, double delta) : tau0_(tau), delta_(delta) {}
  void slew(double t0_s, double rate_rad_s, double tau_end) {
    std::lock_guard<std::mutex> lock(m_);
    tau0_ = at_locked(t0_s).first;
    t0_ = t0_s;
    rate_ = rate_rad_s;
    end_ = tau_end;
  }
  std::pair<double, double> at(double t_s) const {
    std::lock_guard<std::mutex> lock(m_);
    return at_locked(t_s);
  }

 private:
  std::pair<double, double> at_locked(double t_s) const {
    if (rate_ == 0 || t_s <= t0_) return {tau0_, delta_};
    return {std::min(end_, tau0_ + rate_ * (t_s - t0_)), delta_};
  }
  mutable std::mutex m_;
  double tau0_, delta_;
  double t0_ = 0, rate_ = 0, end_ = 0;
};

// Where the true mount points, from the simulator's own kinematics (sim::telescope_frames),
// as altitude, azimuth (north through east), hour angle (west positive) and declination.
struct TruePlace {
  double alt, az, ha, dec;
};
TruePlace true_place(const mount::MountModel& m, double tau, double delta) {
  const Eigen::Vector3d q = sim::telescope_frames(m, tau, delta).optical.col(0);  // x0 S, y0 E
  const double phi = m.latitude_rad;
  const Eigen::Vector3d pole(-std::cos(phi), 0, std::sin(phi));
  const Eigen::Vector3d equator_south(std::sin(phi), 0, std::cos(phi));
  const Eigen::Vector3d west(0, -1, 0);
  TruePlace p;
  p.alt = std::asin(q.z());
  p.az = std::atan2(q.y(), -q.x());
  if (p.az < 0) p.az += 2 * units::kPi;
  p.dec = std::asin(q.dot(pole));
  p.ha = std::atan2(q.dot(west), q.dot(equator_south));
  return p;
}

// Local apparent sidereal time by libnova (a second method beside ERFA's), radians; UT1 = UTC.
double libnova_last_rad(double unix_s, double longitude_rad) {
  const double jd = unix_s / 86400.0 + 2440587.5;
  return std::fmod(ln_get_apparent_sidereal_time(jd) * 15 * kDeg + longitude_rad + 4 * units::kPi,
                   2 * units::kPi);
}

double wrap_pi(double a) { return std::remainder(a, 2 * units::kPi); }

TEST(AlpacaEndToEnd, SimulatedBridgePositionAgainstTruthAndIsSafeAcrossTheLimit) {
  const sim::TelescopeConfig tc = sim::paper_telescope();
  mount::MountModel model = tc.truth;
  model.noise_g = 2e-5;  // the bins' white noise dominates σ
  const sim::Telescope scope(tc, 1);
  const double longitude = 19.05 * kDeg;
  const double limit = 10 * kDeg;
  // At rest at τ = 76°, δ = 5° (13° up, west), later slewed west through the limit.
  Pose pose(76 * kDeg, 5 * kDeg);

  std::vector<std::unique_ptr<bus::SimNode>> nodes;
  for (int k = 0; k < 2; ++k) {
    simnode::SensorNodeOptions n;
    n.address = static_cast<uint8_t>(11 + k);
    n.unit = sim::ideal_profile();  // readings in g: identity calibrations
    n.noise_seed = 5 + static_cast<uint64_t>(k);
    n.force_g = [&scope, &pose, k](double t_s) {
      const auto [tau, delta] = pose.at(t_s);
      return k == 0 ? scope.true_tube_gravity(tau, delta) : scope.true_hour_gravity(tau);
    };
    n.temp_c = [](double) { return 20.0; };
    auto node = simnode::make_sensor_node(std::move(n));
    ASSERT_TRUE(node.ok()) << node.status().message();
    nodes.push_back(std::move(node).value());
  }
  bus::SimBusConfig cfg;  // real time: the bridge source stamps bins with the system clock
  bus::SimBus bus(cfg, std::move(nodes));
  const std::string socket = (std::filesystem::temp_directory_path() /
                              ("plumb-alpaca-" + std::to_string(::getpid()) + ".sock"))
                                 .string();
  std::thread bus_thread([&] { static_cast<void>(bus.serve(socket)); });
  for (int i = 0; i < 5000 && !bus.listening(); ++i) std::this_thread::sleep_for(1ms);
  auto transport = bus::SimTransport::connect(socket);
  ASSERT_TRUE(transport.ok()) << transport.status().message();
  daq::BridgeOptions bo;
  bo.port = 0;
  bo.timing.margin_s = 0.02;
  auto bridge = daq::BridgeServer::create(std::move(transport).value(), bo);
  ASSERT_TRUE(bridge.ok()) << bridge.status().message();
  std::thread bridge_thread([&] { bridge.value()->run(); });
  auto reader =
      indi::BridgeNodeReader::connect("127.0.0.1:" + std::to_string(bridge.value()->port()), "");
  ASSERT_TRUE(reader.ok()) << reader.status().message();
  auto source = std::make_unique<indi::BridgeSource>(
      std::move(reader).value(), live::Setup{.model = model,
                                             .tube_node = 11,
                                             .hour_node = 12,
                                             .tube_cal = sensor::Calibration(),
                                             .hour_cal = sensor::Calibration()});
  indi::DriverConfig config;
  config.site = {model.latitude_rad, longitude, 0};
  config.horizon_limit_rad = limit;
  config.average_window_s = 0;  // RA/Dec of the newest bin, at the poll instant
  LiveSkyOptions lo;
  lo.poll_period_s = 0.1;
  lo.stale_s = 2;
  LiveSky sky(std::move(source), config, lo);
  ASSERT_TRUE(sky.start().ok());
  ServerOptions so;
  so.discovery_port = 0;
  Running served(sky, so);
  ASSERT_TRUE(served.server);
  const uint16_t port = served.server->port();

  Client c(port);
  ASSERT_TRUE(c.connected());
  for (const char* dev : {"telescope", "safetymonitor"}) {
    ASSERT_EQ(c.put(std::string("/api/v1/") + dev + "/0/connected", "Connected=true").status, 200);
  }
  auto value = [&](const std::string& member, int* error = nullptr) {
    Client::Response r = c.get("/api/v1/" + member + "?ClientTransactionID=1");
    EXPECT_EQ(r.status, 200) << member;
    json j = json::parse(r.body);
    if (error) *error = j["ErrorNumber"];
    return j.contains("Value") ? j["Value"] : json();
  };
  // Wait for a usable position.
  int error = -1;
  for (int i = 0; i < 100 && error != 0; ++i) {
    value("telescope/0/rightascension", &error);
    if (error != 0) std::this_thread::sleep_for(50ms);
  }
  ASSERT_EQ(error, 0) << "no position after 5 s: " << sky.state().error;
  EXPECT_EQ(value("safetymonitor/0/issafe"), true) << sky.state().safety;

  // At rest: RA, Dec, Alt, Az against the truth, within 5σ of the pipeline's own σ for that bin
  // (plus 10″ for what the two sidereal times and the conversions may differ by).
  const TruePlace truth = true_place(model, 76 * kDeg, 5 * kDeg);
  double worst_ratio = 0, sum2 = 0, sigma_sum = 0;
  const int samples = 20;
  for (int i = 0; i < samples; ++i) {
    const double t = now_unix_s();
    const double ra = value("telescope/0/rightascension").get<double>() * units::kHourAngle;
    const double dec = value("telescope/0/declination").get<double>() * kDeg;
    const double alt = value("telescope/0/altitude").get<double>() * kDeg;
    const double az = value("telescope/0/azimuth").get<double>() * kDeg;
    const std::optional<indi::Snapshot> snap = sky.snapshot();
    ASSERT_TRUE(snap && snap->ok);
    const double sigma = snap->sample.sigma_rad;
    const double bound = 5 * sigma + 10 * kArcsec;
    const double true_ra = libnova_last_rad(t, longitude) - truth.ha;
    const double e_radec = std::hypot(wrap_pi(ra - true_ra) * std::cos(truth.dec), dec - truth.dec);
    const double e_altaz =
        std::hypot(wrap_pi(az - truth.az) * std::cos(truth.alt), alt - truth.alt);
    EXPECT_LT(e_radec, bound) << "RA/Dec error " << e_radec / kArcsec << "″, σ " << sigma / kArcsec
                              << "″";
    EXPECT_LT(e_altaz, bound) << "Alt/Az error " << e_altaz / kArcsec << "″, σ " << sigma / kArcsec
                              << "″";
    worst_ratio = std::max(worst_ratio, std::max(e_radec, e_altaz) / sigma);
    sum2 += e_radec * e_radec;
    sigma_sum += sigma;
    std::this_thread::sleep_for(100ms);
  }
  EXPECT_EQ(value("telescope/0/sideofpier"), 0);  // τ = 76°: east of the pier, looking west
  std::printf(
      "[ measured ] position through a simulated bridge, %d polls at rest: RA/Dec error "
      "RMS %.1f\" (mean per-bin sigma %.1f\"), worst %.2f sigma\n",
      samples, std::sqrt(sum2 / samples) / kArcsec, sigma_sum / samples / kArcsec, worst_ratio);

  // Request latency on a keep-alive connection.
  std::vector<double> ms;
  for (int i = 0; i < 200; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    Client::Response r = c.get("/api/v1/telescope/0/rightascension?ClientTransactionID=9");
    ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    ASSERT_EQ(r.status, 200);
  }
  std::sort(ms.begin(), ms.end());
  std::printf(
      "[ measured ] GET rightascension latency (200, keep-alive): median %.3f ms, 95%% "
      "%.3f ms, max %.3f ms\n",
      ms[100], ms[190], ms.back());

  // Slew west at 3°/s through the limit: IsSafe must not turn false while the true altitude is
  // more than 0.3° above the limit (the switch's 3σ and noise), and must have turned false
  // before it is 3° below.
  const double rate = 3 * kDeg;
  const double t0 = bus.now_s();
  pose.slew(t0, rate, 100 * kDeg);
  auto true_alt_at = [&](double t) {
    const auto [tau, delta] = pose.at(t);
    return scope.true_altitude(tau, delta);
  };
  double flip_bus_s = -1;
  while (bus.now_s() < t0 + 25) {
    const double t_request = bus.now_s();
    if (!value("safetymonitor/0/issafe").get<bool>()) {
      flip_bus_s = t_request;
      break;
    }
    std::this_thread::sleep_for(20ms);
  }
  ASSERT_GT(flip_bus_s, 0) << "IsSafe never turned false: " << sky.state().safety;
  // The true crossing, by bisection on the pose.
  double lo_s = t0, hi_s = t0 + 25;
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo_s + hi_s);
    (true_alt_at(mid) > limit ? lo_s : hi_s) = mid;
  }
  const double crossing_s = lo_s;
  const double alt_at_flip = true_alt_at(flip_bus_s);
  EXPECT_GT(alt_at_flip, limit - 3 * kDeg)
      << "tripped late: " << (flip_bus_s - crossing_s) << " s after the crossing";
  EXPECT_LT(alt_at_flip, limit + 0.3 * kDeg) << "tripped early, at " << alt_at_flip / kDeg << "°";
  const double alt_rate = (true_alt_at(crossing_s - 0.05) - true_alt_at(crossing_s + 0.05)) / 0.1;
  std::printf(
      "[ measured ] IsSafe false %.0f ms after the true altitude crossed %.1f deg "
      "(altitude falling %.2f deg/s; true altitude then %.2f deg)\n",
      (flip_bus_s - crossing_s) * 1e3, limit / kDeg, alt_rate / kDeg, alt_at_flip / kDeg);
  // Below the limit it stays unsafe; the position is still shown.
  std::this_thread::sleep_for(300ms);
  EXPECT_EQ(value("safetymonitor/0/issafe"), false);
  json alt_now = value("telescope/0/altitude", &error);
  EXPECT_EQ(error, 0);

  // The bridge stops: no position (an error, never an old value) and unsafe.
  bridge.value()->stop();
  bridge_thread.join();
  bridge.value().reset();  // closes its sockets, as a bridge process that ends
  bool unsafe_and_no_position = false;
  for (int i = 0; i < 100 && !unsafe_and_no_position; ++i) {
    value("telescope/0/rightascension", &error);
    unsafe_and_no_position = (error == kNoPosition || error == kStalePosition) &&
                             value("safetymonitor/0/issafe") == false;
    if (!unsafe_and_no_position) std::this_thread::sleep_for(50ms);
  }
  EXPECT_TRUE(unsafe_and_no_position) << sky.state().error;
  sky.stop();
  bus.stop();
  bus_thread.join();
}

}  // namespace
}  // namespace plumb::alpaca
