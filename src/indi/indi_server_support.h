// Test support for running indi_plumb under a real indiserver (plumb_indi_test only): a server
// on a free loopback port with a private HOME, INDICONFIG and local socket, read and driven
// with indi_getprop / indi_setprop as any INDI client would; a raw XML listener that records
// every message and property update with its arrival time; child processes in their own
// process group, killed on destruction.
#pragma once

#include <arpa/inet.h>
#include <fcntl.h>
#include <libnova/julian_day.h>
#include <libnova/sidereal_time.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <mutex>
#include <numbers>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "core/status.h"
#include "core/units.h"

namespace plumb::indi::test {

namespace fs = std::filesystem;
using plumb::units::kDeg;
using plumb::units::kPi;
constexpr double kLatitudeDeg = 47.9;
constexpr double kLongitudeDeg = 19.0;

inline int free_port() {
  const int s = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t len = sizeof(a);
  if (bind(s, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0 ||
      getsockname(s, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
    close(s);
    return -1;
  }
  close(s);
  return ntohs(a.sin_port);
}

inline bool port_open(int port) {
  const int s = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = htons(port);
  const bool ok = connect(s, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0;
  close(s);
  return ok;
}

// Runs a command line, returns its standard output; the exit status goes to *status.
inline std::string run(const std::string& command, int* status) {
  std::string out;
  FILE* p = popen(command.c_str(), "r");
  if (p == nullptr) {
    *status = -1;
    return out;
  }
  char buf[4096];
  size_t n = 0;
  while ((n = fread(buf, 1, sizeof(buf), p)) > 0) out.append(buf, n);
  *status = pclose(p);
  return out;
}

inline std::string quote(const std::string& s) { return "'" + s + "'"; }

// One indiserver with indi_plumb (and optionally other drivers), in its own process group.
class IndiServer {
 public:
  explicit IndiServer(const fs::path& home, std::vector<std::string> extra_drivers = {})
      : home_(home) {
    fs::create_directories(home_);
    port_ = free_port();
    const std::string log = (home_ / "indiserver.log").string();
    pid_ = fork();
    if (pid_ == 0) {
      setpgid(0, 0);
      setenv("HOME", home_.c_str(), 1);
      setenv("INDICONFIG", (home_ / "Plumb_config.xml").c_str(), 1);
      const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      dup2(fd, 1);
      dup2(fd, 2);
      const std::string port = std::to_string(port_);
      // -u: a private local socket; the default /tmp/indiserver is shared by every server.
      const std::string local_socket = (home_ / "indiserver.sock").string();
      std::vector<std::string> args = {"indiserver", "-p",         port,
                                       "-u",         local_socket, INDI_PLUMB_EXE};
      for (auto& d : extra_drivers) args.push_back(d);
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execvp("indiserver", argv.data());
      _exit(127);
    }
    setpgid(pid_, pid_);
    for (int i = 0; i < 100 && !port_open(port_); ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }

  ~IndiServer() {
    if (pid_ <= 0) return;
    kill(-pid_, SIGTERM);
    for (int i = 0; i < 40; ++i) {
      if (waitpid(pid_, nullptr, WNOHANG) == pid_) {
        kill(-pid_, SIGKILL);  // the drivers, if any outlived the server
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    kill(-pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }

  bool up() const { return pid_ > 0 && port_open(port_); }
  std::string log() const {
    std::ifstream f(home_ / "indiserver.log");
    std::stringstream ss;
    ss << f.rdbuf();
    return ss.str();
  }

  // "device.property.element" → value for each query that answered.
  std::map<std::string, std::string> get(const std::vector<std::string>& queries,
                                         double timeout_s = 3) {
    std::string cmd = "indi_getprop -p " + std::to_string(port_) + " -t " +
                      std::to_string(int(std::ceil(timeout_s)));
    for (auto& q : queries) cmd += " " + quote(q);
    int status = 0;
    std::istringstream out(run(cmd + " 2>/dev/null", &status));
    std::map<std::string, std::string> values;
    for (std::string line; std::getline(out, line);) {
      const size_t eq = line.find('=');
      if (eq != std::string::npos) values[line.substr(0, eq)] = line.substr(eq + 1);
    }
    return values;
  }
  std::string get1(const std::string& query) {
    auto v = get({query});
    return v.count(query) ? v[query] : "";
  }
  double number(const std::string& query) {
    const std::string s = get1(query);
    return s.empty() ? NAN : std::strtod(s.c_str(), nullptr);
  }

  bool set(const std::string& spec) {
    int status = 0;
    run("indi_setprop -p " + std::to_string(port_) + " " + quote(spec) + " 2>&1", &status);
    return status == 0;
  }

  // Polls `pred` every 100 ms until it holds or `timeout_s` passes.
  static bool wait_for(const std::function<bool()>& pred, double timeout_s) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < end) {
      if (pred()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return pred();
  }

  int port() const { return port_; }

 private:
  fs::path home_;
  int port_ = -1;
  pid_t pid_ = -1;
};

// A private HOME in /tmp (short paths: it holds Unix sockets, limited to 107 bytes), removed
// when the test passed (kept for a look when it failed: the logs and the driver's config).
class TestHome {
 public:
  explicit TestHome(const std::string& name) {
    std::string pattern = "/tmp/plumb_indi_" + name + "_XXXXXX";
    PLUMB_CHECK(mkdtemp(pattern.data()) != nullptr);
    path_ = pattern;
  }
  ~TestHome() {
    if (!::testing::Test::HasFailure()) fs::remove_all(path_);
  }
  operator const fs::path&() const { return path_; }
  fs::path operator/(const char* leaf) const { return path_ / leaf; }

 private:
  fs::path path_;
};

// Brings the driver up in simulation mode at the test site, connected.
inline void connect_simulated(IndiServer& server) {
  ASSERT_TRUE(server.up()) << server.log();
  ASSERT_TRUE(server.set("Plumb.SIMULATION.ENABLE=On"));
  ASSERT_TRUE(server.set("Plumb.POLLING_PERIOD.PERIOD_MS=200"));  // keeps the tests short
  ASSERT_TRUE(server.set("Plumb.CONNECTION.CONNECT=On"));
  ASSERT_TRUE(
      IndiServer::wait_for([&] { return server.get1("Plumb.CONNECTION.CONNECT") == "On"; }, 5))
      << server.log();
  ASSERT_TRUE(server.set("Plumb.GEOGRAPHIC_COORD.LAT;LONG;ELEV=" + std::to_string(kLatitudeDeg) +
                         ";" + std::to_string(kLongitudeDeg) + ";300"));
}

// Moves the simulated mount and waits for the move to end (PLUMB_SIM_TARGET back to Ok).
inline void move_to(IndiServer& server, double ha_h, double dec_deg, bool flip = false) {
  char spec[200];
  std::snprintf(spec, sizeof spec, "Plumb.PLUMB_SIM_TARGET.HA;DEC;FLIP;RATE=%.6f;%.6f;%d;60", ha_h,
                dec_deg, flip ? 1 : 0);
  ASSERT_TRUE(server.set(spec));
  ASSERT_TRUE(IndiServer::wait_for(
      [&] { return server.get1("Plumb.PLUMB_SIM_TARGET._STATE") == "Ok"; }, 10));
  // Two more poll periods so every property carries the final position.
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
}

inline double unix_from_indi_timestamp(const std::string& ts) {
  std::tm tm{};
  if (strptime(ts.c_str(), "%Y-%m-%dT%H:%M:%S", &tm) == nullptr) return NAN;
  return double(timegm(&tm));
}

// Local apparent sidereal time by libnova (a second implementation beside the driver's ERFA).
inline double lst_hours_libnova(double unix_s) {
  const double jd = 2440587.5 + unix_s / 86400.0;
  return std::fmod(ln_get_apparent_sidereal_time(jd) + kLongitudeDeg / 15.0 + 48.0, 24.0);
}

// A process of ours in its own process group, stopped (SIGTERM, then SIGKILL) on destruction.
class Child {
 public:
  Child(std::vector<std::string> args, const fs::path& log) {
    pid_ = fork();
    if (pid_ == 0) {
      setpgid(0, 0);
      const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      dup2(fd, 1);
      dup2(fd, 2);
      std::vector<char*> argv;
      for (auto& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(argv[0], argv.data());
      _exit(127);
    }
    setpgid(pid_, pid_);
  }
  ~Child() { stop(); }
  // SIGTERM and wait (up to 3 s, then SIGKILL). True if it exited by itself with status 0.
  bool stop() {
    if (pid_ <= 0) return false;
    kill(-pid_, SIGTERM);
    int status = 0;
    for (int i = 0; i < 60; ++i) {
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return WIFEXITED(status) && WEXITSTATUS(status) == 0;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    kill(-pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
    pid_ = -1;
    return false;
  }

 private:
  pid_t pid_ = -1;
};

inline std::string read_all(const fs::path& p) {
  std::ifstream f(p);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

// One top-level element of the INDI XML stream, as it arrived.
struct XmlEvent {
  double t_s = 0;     // steady clock, seconds since the listener started
  double unix_s = 0;  // system clock at arrival, seconds since the Unix epoch
  std::string tag;    // setNumberVector, defSwitchVector, message, delProperty, ...
  std::string device, name, state, message;
  std::map<std::string, std::string> members;  // member name → its text, trimmed

  bool is(const std::string& dev, const std::string& prop) const {
    return device == dev && name == prop;
  }
  double number(const std::string& member) const {
    auto it = members.find(member);
    return it == members.end() ? NAN : std::strtod(it->second.c_str(), nullptr);
  }
};

// A raw INDI client: connects to the server, asks for every property (getProperties), and
// records every element it is sent with its arrival time, on a thread of its own. The clock is
// the test's: two events' times differ by what the server's routing and both ends took.
class XmlListener {
 public:
  explicit XmlListener(int port) : start_(std::chrono::steady_clock::now()) {
    fd_ = socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = htons(port);
    if (connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0) {
      close(fd_);
      fd_ = -1;
      return;
    }
    const std::string hello = "<getProperties version=\"1.7\"/>\n";
    if (write(fd_, hello.data(), hello.size()) != ssize_t(hello.size())) return;
    reader_ = std::thread([this] { loop(); });
  }
  ~XmlListener() {
    stop_ = true;
    if (reader_.joinable()) reader_.join();
    if (fd_ >= 0) close(fd_);
  }
  bool ok() const { return fd_ >= 0; }

  double now() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  }
  std::vector<XmlEvent> events() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return events_;
  }
  // Polls `pred` over the events every 20 ms until it holds or `timeout_s` passes.
  bool wait_for(const std::function<bool(const std::vector<XmlEvent>&)>& pred,
                double timeout_s) const {
    const double end = now() + timeout_s;
    while (now() < end) {
      if (pred(events())) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return pred(events());
  }
  // The text of every INDI message from `device` (standalone or with a property update).
  std::vector<std::string> messages(const std::string& device) const {
    std::vector<std::string> out;
    for (const XmlEvent& e : events())
      if (e.device == device && !e.message.empty()) out.push_back(e.message);
    return out;
  }

 private:
  void loop() {
    std::string buffer;
    char chunk[65536];
    while (!stop_) {
      pollfd p{fd_, POLLIN, 0};
      if (poll(&p, 1, 50) <= 0) continue;
      const ssize_t n = read(fd_, chunk, sizeof chunk);
      if (n <= 0) return;
      buffer.append(chunk, size_t(n));
      parse(buffer);
    }
  }

  // XML's five predefined entities, as INDI escapes them.
  static std::string unescape(const std::string& text) {
    static const std::pair<const char*, char> entities[] = {
        {"&apos;", '\''}, {"&quot;", '"'}, {"&lt;", '<'}, {"&gt;", '>'}, {"&amp;", '&'}};
    std::string out;
    for (size_t i = 0; i < text.size();) {
      bool replaced = false;
      for (const auto& [entity, c] : entities) {
        const size_t n = std::char_traits<char>::length(entity);
        if (text.compare(i, n, entity) == 0) {
          out += c;
          i += n;
          replaced = true;
          break;
        }
      }
      if (!replaced) out += text[i++];
    }
    return out;
  }

  // Takes every complete top-level element off the front of `buffer`.
  void parse(std::string& buffer) {
    static const std::regex attr(R"re((\w+)="([^"]*)")re");
    static const std::regex member(R"re(<one\w+\s+name="([^"]*)"[^>]*>([^<]*)</one\w+>)re");
    size_t pos = 0;
    while (true) {
      const size_t lt = buffer.find('<', pos);
      if (lt == std::string::npos) break;
      const size_t gt = buffer.find('>', lt);
      if (gt == std::string::npos) break;
      size_t name_end = lt + 1;
      while (name_end < gt && std::isalpha(static_cast<unsigned char>(buffer[name_end])))
        ++name_end;
      const std::string tag = buffer.substr(lt + 1, name_end - lt - 1);
      size_t end = std::string::npos;
      if (buffer[gt - 1] == '/' || buffer[lt + 1] == '?') {
        end = gt + 1;
      } else {
        const size_t close_at = buffer.find("</" + tag + ">", gt);
        if (close_at == std::string::npos) break;
        end = close_at + tag.size() + 3;
      }
      XmlEvent e;
      e.t_s = now();
      e.unix_s = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch())
                     .count();
      e.tag = tag;
      const std::string open = buffer.substr(lt, gt - lt);
      for (std::sregex_iterator it(open.begin(), open.end(), attr), last; it != last; ++it) {
        const std::string key = (*it)[1], value = unescape((*it)[2]);
        if (key == "device") e.device = value;
        if (key == "name") e.name = value;
        if (key == "state") e.state = value;
        if (key == "message") e.message = value;
      }
      const std::string body = buffer.substr(gt + 1, end - gt - 1);
      for (std::sregex_iterator it(body.begin(), body.end(), member), last; it != last; ++it) {
        std::string text = (*it)[2];
        const size_t a = text.find_first_not_of(" \t\r\n"), b = text.find_last_not_of(" \t\r\n");
        e.members[(*it)[1]] = a == std::string::npos ? "" : unescape(text.substr(a, b - a + 1));
      }
      if (!tag.empty()) {
        std::lock_guard<std::mutex> lock(mutex_);
        events_.push_back(std::move(e));
      }
      pos = end;
    }
    buffer.erase(0, pos);
  }

  std::chrono::steady_clock::time_point start_;
  int fd_ = -1;
  std::atomic<bool> stop_{false};
  std::thread reader_;
  mutable std::mutex mutex_;
  std::vector<XmlEvent> events_;
};

}  // namespace plumb::indi::test
