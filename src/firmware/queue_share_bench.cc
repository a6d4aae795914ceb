// One node's delivered share of the bus, against the arithmetic of docs/bus.md ("Measured"):
// the paper's node (8-bin queue) and the ATmega328P node (kAtmega328p.queue_bins) under the
// same load, in real time, through the whole acquisition chain as `plumb daq` runs it (the
// host build of the firmware on the simulated bus at 115200 baud, plumb sim's bus on a Unix
// socket, the bridge on a loopback port, one DAQ with its SQLite file).
//
// The reference is the wire's capacity with 7-bin downloads and no idle time: request 9 +
// reply 8 + 7 x 31 = 234 characters per 7 bins, 313.3 bins/s. One node offers 800 bins/s
// (1-sample bins), so its queue is full whenever it is polled. The DAQ asks for half the
// queue it reports, at most 7: the 8-bin queue gives 4 + 4 bins per two transactions
// (2 x 17 + 8 x 31 = 282 characters per 8 bins: 95.0 % of the reference before any time that
// is not on the wire); a queue of 14 or more gives 7 per transaction, the reference itself.
//
// Goals (issue 16): the 328P node >= 95 % with the default storage (sync=normal) and >= 90 %
// with an fsync per commit (--sync full). Exits 1 when one is missed. The 8-bin figures are
// printed beside them, for comparison. Figures depend on the machine's load: run it idle.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "bus/sim_bus.h"
#include "bus/sim_transport.h"
#include "bus/timing_marks.h"
#include "daq/acquisition.h"
#include "daq/bridge_client.h"
#include "daq/bridge_server.h"
#include "daq/storage.h"
#include "firmware/host_node.h"
#include "protocol/wire.h"

namespace plumb {
namespace {

constexpr int kBaud = 115200;
constexpr uint8_t kAddress = 1;

// The host build of the node firmware as a bus node, at rest (counts of about 1 g on z).
class QueueNode final : public bus::SimNode {
 public:
  explicit QueueNode(uint8_t queue_bins) {
    firmware::HostNodeOptions o;
    o.address = kAddress;
    o.baud = kBaud;
    o.queue_bins = queue_bins;
    o.config.bin_samples = 1;  // 800 bins per second: more than twice what the bus carries
    o.accel = [](double t) {
      const int k = static_cast<int>(t * 800) % 5;
      return std::array<int16_t, 3>{static_cast<int16_t>(10 + k), -20, static_cast<int16_t>(255)};
    };
    node_ = std::make_unique<firmware::HostNode>(o);
  }
  uint8_t address() const override { return kAddress; }
  void advance_to(double t_s) override { node_->advance_to(t_s); }
  bool takes_words_early() const override { return true; }
  void on_word(bus::Word w, double end_s) override { node_->receive(w, end_s); }
  std::vector<bus::TimedWord> take_output() override {
    std::vector<bus::TimedWord> out;
    for (const firmware::HostNode::TxWord& w : node_->take_output()) out.push_back({w.t_s, w.word});
    return out;
  }

 private:
  std::unique_ptr<firmware::HostNode> node_;
};

std::string temp_path(const std::string& tag) {
  return (std::filesystem::temp_directory_path() /
          ("plumb-queue-share-" + tag + "-" + std::to_string(::getpid())))
      .string();
}

double wall_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double reference_bins_per_s() {
  const double chars = protocol::frame_size(protocol::kDownloadRequestSize) +
                       protocol::frame_size(protocol::download_reply_size(7));
  return 7.0 / (chars * 11.0 / kBaud);
}

// Bins per second stored by one DAQ over `window_s` after a 1 s warm-up. With `overlap` off
// each request waits for the previous commit (AcquisitionOptions::overlap_commit), one
// transaction at a time, as the timing marks need.
double delivered_bins_per_s(uint8_t queue_bins, bool sync_full, double window_s,
                            bool overlap = true) {
  const std::string socket = temp_path("sim") + ".sock";
  std::vector<std::unique_ptr<bus::SimNode>> nodes;
  nodes.push_back(std::make_unique<QueueNode>(queue_bins));
  bus::SimBusConfig config;
  config.baud = kBaud;
  config.speed = 1.0;
  bus::SimBus sim(config, std::move(nodes));
  std::thread sim_thread([&] { static_cast<void>(sim.serve(socket)); });
  while (sim.now_s() < 0.2) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  auto transport = bus::SimTransport::connect(socket);
  PLUMB_CHECK(transport.ok());
  daq::BridgeOptions bridge;
  bridge.timing.margin_s = 0.02;  // as the daq benchmarks: a loaded machine delays threads
  auto server = daq::BridgeServer::create(std::move(transport.value()), std::move(bridge));
  PLUMB_CHECK(server.ok());
  std::thread bridge_thread([&] { server.value()->run(); });

  const std::string db_path = temp_path("db") + ".db";
  std::atomic<bool> stop{false};
  std::atomic<uint64_t> counted{0};
  const double warmup_s = 1.0;
  const double t0 = wall_s();
  std::thread daq_thread([&] {
    auto client = daq::BridgeClient::connect("127.0.0.1:" + std::to_string(server.value()->port()));
    auto db = daq::Storage::open(db_path, {.synchronous_full = sync_full});
    PLUMB_CHECK(client.ok() && db.ok());
    daq::AcquisitionOptions o;
    o.nodes = {kAddress};
    o.overlap_commit = overlap;
    o.on_bin = [&](const daq::StoredBin&) {
      const double t = wall_s() - t0;
      if (t >= warmup_s && t <= warmup_s + window_s) ++counted;
    };
    daq::Acquisition a(*client.value(), *db.value(), o);
    static_cast<void>(a.run([&] { return stop.load(); }));
  });
  std::this_thread::sleep_for(std::chrono::duration<double>(warmup_s + window_s + 0.2));
  stop = true;
  daq_thread.join();
  server.value()->stop();
  bridge_thread.join();
  server.value().reset();
  sim.stop();
  sim_thread.join();
  for (const char* suffix : {"", "-wal", "-shm"}) std::filesystem::remove(db_path + suffix);
  return static_cast<double>(counted.load()) / window_s;
}

}  // namespace
}  // namespace plumb

int main() {
  using namespace plumb;
  const double ref = reference_bins_per_s();
  std::printf(
      "queue_share_bench: one node (800 bins/s offered), one DAQ, 115200 baud, real time; "
      "reference %.1f bins/s (7-bin downloads, no idle time)\n",
      ref);
  struct Case {
    uint8_t queue_bins;
    bool sync_full;
    double goal_pct;  // 0: no goal (the paper's node, for comparison)
  };
  const uint8_t deep = firmware::kAtmega328p.queue_bins;
  const Case cases[] = {{8, false, 0}, {deep, false, 95}, {8, true, 0}, {deep, true, 90}};
  bool ok = true;
  for (const Case& c : cases) {
    const uint8_t per_reply = std::min<int>(7, std::max(1, c.queue_bins / 2));
    // A full queue of at least 2 k bins gives k new bins per transaction of 9 + 8 + 31 k
    // characters; the reference is 7 bins per 234.
    const double wire_pct = 100.0 * (per_reply / (17.0 + 31.0 * per_reply)) / (7.0 / 234.0);
    const double got = delivered_bins_per_s(c.queue_bins, c.sync_full, 4.0);
    const double pct = 100.0 * got / ref;
    const bool pass = c.goal_pct == 0 || pct >= c.goal_pct;
    ok = ok && pass;
    std::printf(
        "  queue %2d bins (%d per reply), sync=%-6s: %6.1f bins/s = %5.1f%% (wire alone "
        "%5.1f%%)%s\n",
        c.queue_bins, per_reply, c.sync_full ? "full" : "normal", got, pct, wire_pct,
        c.goal_pct == 0 ? ""
        : pass          ? "  [goal met]"
                        : "  [GOAL MISSED]");
    if (c.goal_pct != 0) std::printf("    goal >= %.0f%%\n", c.goal_pct);
  }
  // Where the time of a 7-bin transaction goes, one at a time (no overlap): its wire time is
  // request 9 + reply 225 characters = 22.34 ms; the rest is what the share loses.
  bus::timing::reset();
  bus::timing::enable(true);
  const double got = delivered_bins_per_s(deep, false, 3.0, /*overlap=*/false);
  bus::timing::enable(false);
  const bus::timing::Breakdown b = bus::timing::breakdown();
  const double wire_ms = 234 * 11.0 / kBaud * 1e3;
  std::printf(
      "  queue %2d bins, sync=normal, no overlap: %5.1f%%; per transaction (mean of %lld) "
      "request sent -> bins stored %.2f ms, of which %.2f ms off the wire\n",
      deep, 100.0 * got / ref, static_cast<long long>(b.transactions), b.send_to_stored_ms,
      b.send_to_stored_ms - wire_ms);
  return ok ? 0 : 1;
}
