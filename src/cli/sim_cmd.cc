// `plumb sim`: the simulated bus, N firmware nodes on the sensor physics, on a Unix socket.
#include <csignal>
#include <cstdio>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "bus/firmware_node.h"
#include "bus/sim_bus.h"
#include "cli/command.h"
#include "daq/acquisition.h"
#include "io/csv.h"

namespace plumb::cli {
namespace {

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

struct Options {
  std::string socket;
  std::string nodes = "1";
  int baud = 115200;
  double speed = 1.0;
  int bin_samples = 80;
  uint64_t seed = 1;
  double corrupt = 0;
  double drop = 0;
  std::vector<std::string> vanish;
  uint64_t fault_seed = 1;
  std::string truth;
  double duration_s = 0;
};

bus::SimVanish parse_vanish(const std::string& text) {
  bus::SimVanish v;
  int node = 0;
  int used = 0;
  if (std::sscanf(text.c_str(), "%d:%lf:%lf%n", &node, &v.start_s, &v.duration_s, &used) != 3 ||
      static_cast<size_t>(used) != text.size() || node < 1 || node > 239 || v.start_s < 0 ||
      v.duration_s <= 0) {
    throw CommandError("--vanish '" + text +
                       "': expected NODE:START_S:DURATION_S, e.g. 2:10:5 (node 2 leaves the bus "
                       "at 10 s of simulated time for 5 s)");
  }
  v.address = static_cast<uint8_t>(node);
  return v;
}

int run(const Options& o) {
  auto nodes = daq::parse_node_list(o.nodes);
  if (!nodes.ok()) throw CommandError(nodes.status().message());
  if (o.speed <= 0) throw CommandError("--speed must be > 0 (1 = real time)");
  if (o.corrupt < 0 || o.corrupt > 1 || o.drop < 0 || o.drop > 1) {
    throw CommandError("--corrupt and --drop are probabilities in [0, 1]");
  }
  if (o.bin_samples < 1 || o.bin_samples > protocol::kMaxBinSamples) {
    throw CommandError("--bin-samples must be 1.." + std::to_string(protocol::kMaxBinSamples));
  }
  bus::SimBusConfig config;
  config.baud = o.baud;
  config.speed = o.speed;
  config.faults.corrupt_word_rate = o.corrupt;
  config.faults.drop_reply_rate = o.drop;
  config.faults.seed = o.fault_seed;
  for (const std::string& v : o.vanish) config.faults.vanish.push_back(parse_vanish(v));

  std::unique_ptr<io::CsvWriter> truth;
  std::mutex truth_mutex;
  if (!o.truth.empty()) {
    truth = std::make_unique<io::CsvWriter>(
        o.truth, std::vector<std::string>{"node", "seq", "n", "sum_x", "sum_y", "sum_z", "sumsq_x",
                                          "sumsq_y", "sumsq_z", "temp_lo_raw", "temp_hi_raw",
                                          "status", "t_sim_s"});
    truth->comment("every bin the simulated nodes closed (plumb sim --truth)");
  }
  std::vector<std::unique_ptr<bus::SimNode>> sim_nodes;
  for (uint8_t a : nodes.value()) {
    bus::FirmwareNodeOptions fo;
    fo.address = a;
    fo.seed = o.seed * 1000 + a;
    fo.baud = o.baud;
    fo.bin_samples = static_cast<uint16_t>(o.bin_samples);
    if (truth) {
      fo.on_bin = [&truth, &truth_mutex](uint8_t node, const protocol::Bin& b, double t) {
        std::lock_guard<std::mutex> lock(truth_mutex);
        truth->row({std::to_string(node), std::to_string(b.seq), std::to_string(b.n),
                    std::to_string(b.sum[0]), std::to_string(b.sum[1]), std::to_string(b.sum[2]),
                    std::to_string(b.sumsq[0]), std::to_string(b.sumsq[1]),
                    std::to_string(b.sumsq[2]), std::to_string(b.temp_lo),
                    std::to_string(b.temp_hi), std::to_string(b.status), io::format_number(t)});
      };
    }
    sim_nodes.push_back(bus::make_firmware_node(fo));
  }
  bus::SimBus bus(config, std::move(sim_nodes));
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  Status served;
  std::thread server([&] { served = bus.serve(o.socket); });
  std::fprintf(stderr, "plumb sim: %zu nodes (%s) on %s, %d baud, speed %g\n", nodes.value().size(),
               o.nodes.c_str(), o.socket.c_str(), o.baud, o.speed);
  while (!g_stop && (o.duration_s <= 0 || bus.now_s() < o.duration_s)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  bus.stop();
  server.join();
  if (!served.ok()) throw CommandError(served.message());
  bus::SimBusCounters c = bus.counters();
  std::fprintf(stderr,
               "plumb sim: %.1f s simulated; words from master %llu, to master %llu, corrupted "
               "%llu, dropped replies %llu\n",
               bus.now_s(), static_cast<unsigned long long>(c.words_from_master),
               static_cast<unsigned long long>(c.words_to_master),
               static_cast<unsigned long long>(c.corrupted_words),
               static_cast<unsigned long long>(c.dropped_replies));
  if (truth) truth->commit();
  return 0;
}

const bool registered = register_command(
    "sim", "simulated bus: firmware nodes on the sensor physics, served on a Unix socket",
    [](CLI::App& app) {
      auto o = std::make_shared<Options>();
      app.add_option("--socket", o->socket,
                     "Unix socket to serve the bus on (for plumb bridge "
                     "--bus sim:SOCKET)")
          ->required();
      app.add_option("--nodes", o->nodes, "node addresses, e.g. 1,2 or 1-8")->capture_default_str();
      app.add_option("--baud", o->baud, "bus bit rate")->capture_default_str();
      app.add_option("--speed", o->speed, "simulated seconds per real second")
          ->capture_default_str();
      app.add_option("--bin-samples", o->bin_samples, "samples per bin at 800 Hz (80 = 10 Hz)")
          ->capture_default_str();
      app.add_option("--seed", o->seed, "sensor units, attitudes and noise")->capture_default_str();
      app.add_option("--corrupt", o->corrupt, "probability that a word on the wire is corrupted")
          ->capture_default_str();
      app.add_option("--drop", o->drop, "probability that a node's reply is lost")
          ->capture_default_str();
      app.add_option("--vanish", o->vanish,
                     "NODE:START_S:DURATION_S: the node leaves the bus for a while (repeatable)");
      app.add_option("--fault-seed", o->fault_seed, "seed of the fault generator")
          ->capture_default_str();
      app.add_option("--truth", o->truth, "CSV of every bin the nodes closed, written at exit");
      app.add_option("--duration", o->duration_s,
                     "stop after this many simulated seconds (default: run until SIGINT/SIGTERM)");
      return [o] { return run(*o); };
    });

}  // namespace
}  // namespace plumb::cli
