// `plumb alpaca` as a process: it refuses a non-loopback address without a token before it
// touches anything, and with --simulate it serves the devices on the port it was given.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <string>

#include "cli/process_test_support.h"

namespace {

using namespace std::chrono_literals;
using plumb::cli::test::Child;
using plumb::cli::test::slurp;
using plumb::cli::test::wait_for_text;

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("plumb-alpaca-cli-" + std::to_string(::getpid()) + "-" + name))
      .string();
}

// One GET on a new loopback connection; the whole response ("" if none).
std::string http_get(int port, const std::string& target) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  timeval tv{5, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string out;
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) {
    const std::string req = "GET " + target + " HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n";
    ::send(fd, req.data(), req.size(), MSG_NOSIGNAL);
    char buf[4096];
    for (ssize_t n; (n = ::recv(fd, buf, sizeof buf, 0)) > 0;) out.append(buf, size_t(n));
  }
  ::close(fd);
  return out;
}

TEST(AlpacaCommand, RefusesANetworkAddressWithoutAToken) {
  const std::string log = temp_path("refuse.log");
  ::unsetenv("PLUMB_BRIDGE_TOKEN");
  Child c({PLUMB_EXE, "alpaca", "--simulate", "--longitude-deg", "19", "--listen", "0.0.0.0:0"},
          log);
  EXPECT_EQ(c.wait(10s), 1);
  EXPECT_NE(slurp(log).find("(not loopback) needs a shared token"), std::string::npos)
      << slurp(log);
  std::filesystem::remove(log);
}

TEST(AlpacaCommand, SimulatedTelescopeIsServed) {
  const std::string log = temp_path("serve.log"), port_file = temp_path("port");
  Child c({PLUMB_EXE, "alpaca", "--simulate", "--longitude-deg", "19", "--listen", "127.0.0.1:0",
           "--port-file", port_file, "--discovery-port", "-1"},
          log);
  ASSERT_TRUE(wait_for_text(log, "serving http://127.0.0.1:", 10s)) << slurp(log);
  const int port = std::stoi(slurp(port_file));
  EXPECT_NE(http_get(port, "/management/apiversions").find("\"Value\":[1]"), std::string::npos);
  // Before connecting, IsSafe is false (unknown is unsafe).
  EXPECT_NE(http_get(port, "/api/v1/safetymonitor/0/issafe").find("\"Value\":false"),
            std::string::npos);
  EXPECT_NE(http_get(port, "/api/v1/telescope/0/altitude").find("\"ErrorNumber\":1031"),
            std::string::npos);
  c.signal(SIGTERM);
  EXPECT_EQ(c.wait(10s), 0) << slurp(log);
  std::filesystem::remove(log);
  std::filesystem::remove(port_file);
}

}  // namespace
