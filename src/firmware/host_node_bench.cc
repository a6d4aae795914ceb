// Speed of the host build: how many simulated seconds of a sensor node (800 Hz, 10 bins/s,
// a download every 100 ms) the host runs per second of wall time. `plumb sim` runs one
// HostNode per simulated node, so this bounds how far faster than real time a bus runs.
#include <chrono>
#include <cstdio>

#include "firmware/host_node.h"
#include "protocol/master.h"

int main() {
  using namespace plumb;  // NOLINT
  firmware::HostNodeOptions o;
  o.address = 1;
  uint32_t k = 0;
  o.accel = [&](double) {
    ++k;
    return std::array<int16_t, 3>{static_cast<int16_t>(k % 5), -3, 256};
  };
  firmware::HostNode node(o);
  const double sim_s = 60.0;
  uint16_t cursor = 0;
  uint8_t seq = 0;
  size_t bins = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (double t = 0.1; t <= sim_s; t += 0.1) {
    node.advance_to(t);
    double tw = t;
    for (uint16_t w : protocol::make_download(1, seq++, cursor, 7).words()) {
      tw += node.char_time_s();
      node.advance_to(tw);
      node.receive(w, tw);
    }
    node.advance_to(tw + 0.03);
    std::vector<uint8_t> reply;
    for (const auto& w : node.take_output()) reply.push_back(static_cast<uint8_t>(w.word));
    Result<protocol::ReplyFrame> f = protocol::parse_reply(reply);
    if (!f.ok()) continue;
    Result<std::vector<protocol::Bin>> b = protocol::parse_download(f.value());
    if (b.ok() && !b.value().empty()) {
      bins += b.value().size();
      cursor = static_cast<uint16_t>(b.value().back().seq + 1);
    }
  }
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "host node: %.0f simulated s in %.3f wall s (%.0fx real time), %llu loop passes, "
      "%zu bins downloaded, %llu samples lost\n",
      sim_s, wall_s, sim_s / wall_s, static_cast<unsigned long long>(node.loop_passes()), bins,
      static_cast<unsigned long long>(node.accel()->samples_overwritten()));
  return 0;
}
