// `plumb sim`: the simulated bus on a Unix socket, for `plumb bridge --bus sim:SOCKET`. Hosts
// either N sensor nodes at rest (the host build of the firmware, or with --simavr the AVR
// images under simavr), or with --scene a whole scene of campaign/scene.h (rig2, rig1, scope,
// static: motor nodes, sensor nodes, the astrometry node). Either way it writes its ground
// truth to --truth bin by bin, flushed as each bin closes (nodes at rest: io::CsvWriter in
// stream mode; scenes: campaign/truth_file.h). docs/simulator.md, docs/demo.md.
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "bus/sim_bus.h"
#include "campaign/scene.h"
#include "campaign/truth_file.h"
#include "cli/command.h"
#include "core/units.h"
#include "daq/acquisition.h"
#include "fil/sensor_node.h"
#include "io/csv.h"
#include "protocol/master.h"
#include "simnode/sensor_node.h"

namespace plumb::cli {
// A named namespace of its own, not an anonymous one: the command is a unity build
// (src/cli/CMakeLists.txt), in which the files' local names must not meet.
namespace sim_cmd {

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

struct Options {
  std::string socket;
  std::string nodes = "1";
  int baud = 115200;
  double speed = 1.0;
  double pace_lead_s = 0;  // > 0: master-paced time (bus/sim_bus.h), simulated seconds
  int bin_samples = 80;
  uint64_t seed = 1;
  double corrupt = 0;
  double drop = 0;
  std::vector<std::string> vanish;
  uint64_t fault_seed = 1;
  std::string truth;
  double duration_s = 0;
  // --scene
  std::string scene;
  std::string motors;
  std::string sensors;
  int astrometry = 30;
  uint64_t units_seed = 7;
  double latitude_deg = 47.5;
  std::vector<double> tube_lever_m = {0.3, 0, 0};
  std::vector<double> hour_lever_m = {0.1, 0, 0};
  bool no_kinematics = false;
  bool interlock_stop = false;
  // --simavr
  std::string simavr_dir;
};

// SimBus::serve replaces a stale socket file; refuse to take over a live one or a file that
// is not a socket.
void check_socket_path(const std::string& path) {
  struct stat st {};
  if (::lstat(path.c_str(), &st) != 0) return;  // nothing there
  if (!S_ISSOCK(st.st_mode)) {
    throw CommandError("--socket " + path +
                       ": a file that is not a socket is in the way; remove it or give another "
                       "path");
  }
  sockaddr_un addr{};
  if (path.size() >= sizeof addr.sun_path) return;  // serve() reports it
  addr.sun_family = AF_UNIX;
  std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return;
  const bool live = ::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0;
  ::close(fd);
  if (live) {
    throw CommandError("--socket " + path +
                       ": another simulator is serving on it; stop that one or give another "
                       "path");
  }
}

Eigen::RowVector3d lever(const std::vector<double>& v, const char* flag) {
  if (v.size() != 3 || !std::isfinite(v[0]) || !std::isfinite(v[1]) || !std::isfinite(v[2]) ||
      Eigen::RowVector3d(v[0], v[1], v[2]).norm() > 100) {
    throw CommandError(std::string(flag) + ": give X Y Z in metres (each finite, |r| <= 100 m)");
  }
  return {v[0], v[1], v[2]};
}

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
  if (o.speed <= 0) throw CommandError("--speed must be > 0 (1 = real time)");
  if (!(o.pace_lead_s >= 0) || !std::isfinite(o.pace_lead_s)) {
    throw CommandError(
        "--pace-lead must be a number of simulated seconds >= 0 (0, the default, is real time; "
        "e.g. 0.3 holds the simulated world once the master has been silent for 0.3 s)");
  }
  if (o.corrupt < 0 || o.corrupt > 1 || o.drop < 0 || o.drop > 1) {
    throw CommandError("--corrupt and --drop are probabilities in [0, 1]");
  }
  if (o.bin_samples < 1 || o.bin_samples > protocol::kMaxBinSamples) {
    throw CommandError("--bin-samples must be 1.." + std::to_string(protocol::kMaxBinSamples));
  }
  bus::SimBusConfig config;
  config.baud = o.baud;
  config.speed = o.speed;
  config.pace_lead_s = o.pace_lead_s;
  config.faults.corrupt_word_rate = o.corrupt;
  config.faults.drop_reply_rate = o.drop;
  config.faults.seed = o.fault_seed;
  for (const std::string& v : o.vanish) config.faults.vanish.push_back(parse_vanish(v));

  check_socket_path(o.socket);
  std::unique_ptr<io::CsvWriter> truth;
  std::mutex truth_mutex;
  std::unique_ptr<campaign::Scene> scene;  // outlives the bus (declared before it)
  std::unique_ptr<campaign::TruthWriter> scene_truth;
  std::vector<std::unique_ptr<bus::SimNode>> sim_nodes;
  std::string what;
  if (!o.scene.empty()) {
    if (!o.simavr_dir.empty()) {
      throw CommandError(
          "--simavr hosts sensor nodes at rest only; it does not combine with "
          "--scene (the scenes run the host build of the firmware)");
    }
    auto list = [](const std::string& text, const char* flag) {
      if (text.empty()) return std::vector<uint8_t>{};
      auto r = daq::parse_node_list(text);
      if (!r.ok()) throw CommandError(std::string(flag) + ": " + r.status().message());
      return r.value();
    };
    campaign::SceneOptions so;
    so.kind = o.scene;
    so.motors = list(o.motors, "--motors");
    so.sensors = list(o.sensors, "--sensors");
    if (o.astrometry < 1 || o.astrometry > 239) throw CommandError("--astrometry: 1..239");
    so.astrometry = static_cast<uint8_t>(o.astrometry);
    so.seed = o.seed;
    so.units_seed = o.units_seed;
    so.baud = o.baud;
    so.bin_samples = static_cast<uint16_t>(o.bin_samples);
    if (!(std::fabs(o.latitude_deg) < 90)) throw CommandError("--latitude: -90 < deg < 90");
    so.latitude_rad = o.latitude_deg * units::kDeg;
    so.tube_lever_m = lever(o.tube_lever_m, "--tube-lever");
    so.hour_lever_m = lever(o.hour_lever_m, "--hour-lever");
    so.kinematics = !o.no_kinematics;
    so.interlock_stop = o.interlock_stop;
    auto made = campaign::make_scene(so);
    if (!made.ok()) throw CommandError("--scene: " + made.status().message());
    scene = std::move(made).value();
    what = "scene " + o.scene + " (motors " + (o.motors.empty() ? "-" : o.motors) + ", sensors " +
           o.sensors + (o.scene == "scope" ? ", astrometry " + std::to_string(o.astrometry) : "") +
           ", seed " + std::to_string(o.seed) + ", units-seed " + std::to_string(o.units_seed) +
           ")";
    if (!o.truth.empty()) {
      auto w = campaign::TruthWriter::create(o.truth, what, scene->scope_model());
      if (!w.ok()) throw CommandError("--truth: " + w.status().message());
      scene_truth = std::move(w).value();
      campaign::TruthWriter* tw = scene_truth.get();
      scene->set_truth_sink(
          [tw](uint8_t a, uint16_t seq, const campaign::BinTruth& t) { tw->write(a, seq, t); });
    }
    if (o.interlock_stop) {
      scene->set_interlock_sink([](const campaign::InterlockEvent& e) {
        std::fprintf(stderr,
                     "plumb sim: interlock pin %s at %.4f s (%s): true ha %.5f dec %.5f alt "
                     "%.5f deg, rates %.4f %.4f deg/s; reason %s\n",
                     e.go ? "go" : "stop", e.t_s, e.armed ? "armed" : "not armed yet",
                     e.ha_rad / units::kDeg, e.dec_rad / units::kDeg, e.alt_rad / units::kDeg,
                     e.ha_rate_rad_s / units::kDeg, e.dec_rate_rad_s / units::kDeg,
                     protocol::interlock_reason_name(e.reason));
      });
    }
    sim_nodes = scene->take_nodes();
  } else {
    auto nodes = daq::parse_node_list(o.nodes);
    if (!nodes.ok()) throw CommandError(nodes.status().message());
    if (!o.truth.empty()) {
      // Streamed: every row is on disk as its bin closes, so a killed simulator keeps it.
      truth = std::make_unique<io::CsvWriter>(
          o.truth,
          std::vector<std::string>{"node", "seq", "n", "sum_x", "sum_y", "sum_z", "sumsq_x",
                                   "sumsq_y", "sumsq_z", "temp_lo_raw", "temp_hi_raw", "status",
                                   "t_sim_s"},
          std::vector<std::string>{"every bin the simulated nodes closed (plumb sim --truth)"},
          io::CsvWriteMode::kStream);
    }
    std::optional<fil::FirmwareImages> images;
    if (!o.simavr_dir.empty()) {
      if (truth) throw CommandError("--truth is not available with --simavr");
      auto found = fil::find_firmware_images({o.simavr_dir});
      if (!found.ok()) throw CommandError("--simavr: " + found.status().message());
      images = found.value();
    }
    for (uint8_t a : nodes.value()) {
      simnode::RestingNodeOptions ro;
      ro.address = a;
      ro.seed = o.seed * 1000 + a;
      ro.baud = o.baud;
      ro.bin_samples = static_cast<uint16_t>(o.bin_samples);
      ro.simavr_images = images;
      if (truth) {
        ro.on_bin = [&truth, &truth_mutex](uint8_t node, const protocol::Bin& b, double t) {
          std::lock_guard<std::mutex> lock(truth_mutex);
          truth->row({std::to_string(node), std::to_string(b.seq), std::to_string(b.n),
                      std::to_string(b.sum[0]), std::to_string(b.sum[1]), std::to_string(b.sum[2]),
                      std::to_string(b.sumsq[0]), std::to_string(b.sumsq[1]),
                      std::to_string(b.sumsq[2]), std::to_string(b.temp_lo),
                      std::to_string(b.temp_hi), std::to_string(b.status), io::format_number(t)});
        };
      }
      auto node = simnode::make_resting_node(ro);
      if (!node.ok()) throw CommandError("--simavr: " + node.status().message());
      sim_nodes.push_back(std::move(node).value());
    }
    what = std::to_string(nodes.value().size()) + " nodes (" + o.nodes + ")" +
           (images ? " under simavr" : "");
  }
  bus::SimBus bus(config, std::move(sim_nodes));
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  Status served;
  std::atomic<bool> serve_ended{false};
  std::thread server([&] {
    served = bus.serve(o.socket);
    serve_ended = true;
  });
  while (!serve_ended && !bus.listening())
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  if (!serve_ended) {
    char paced[64] = "";
    if (o.pace_lead_s > 0)
      std::snprintf(paced, sizeof paced, ", master-paced (lead %g s)", o.pace_lead_s);
    std::fprintf(stderr, "plumb sim: serving %s on %s, %d baud, speed %g%s\n", what.c_str(),
                 o.socket.c_str(), o.baud, o.speed, paced);
  }
  while (!g_stop && !serve_ended && (o.duration_s <= 0 || bus.now_s() < o.duration_s)) {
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
  if (scene_truth) {
    std::fprintf(
        stderr, "plumb sim: %zu truth rows in %s%s\n", scene_truth->rows(), o.truth.c_str(),
        scene_truth->failures()
            ? (" (" + std::to_string(scene_truth->failures()) + " FAILED to write)").c_str()
            : "");
  }
  if (truth) truth->commit();
  return 0;
}

const bool registered = register_command(
    "sim", "simulated bus on a Unix socket: sensor nodes at rest, or a scene (--scene)",
    [](CLI::App& app) {
      auto o = std::make_shared<Options>();
      app.add_option("--socket", o->socket,
                     "Unix socket to serve the bus on (for plumb bridge "
                     "--bus sim:SOCKET)")
          ->required();
      app.add_option("--nodes", o->nodes, "nodes at rest: addresses, e.g. 1,2 or 1-8")
          ->capture_default_str();
      app.add_option("--baud", o->baud, "bus bit rate")->capture_default_str();
      app.add_option("--speed", o->speed, "simulated seconds per real second")
          ->capture_default_str();
      app.add_option("--pace-lead", o->pace_lead_s,
                     "master-paced time: simulated time runs at most this many simulated seconds "
                     "past the master's last word, so a starved master stops the world instead "
                     "of losing bins (for tests and loaded machines; 0 = real time, as hardware)")
          ->capture_default_str();
      app.add_option("--bin-samples", o->bin_samples, "samples per bin at 800 Hz (80 = 10 Hz)")
          ->capture_default_str();
      app.add_option("--seed", o->seed, "sensor units, attitudes and noise")->capture_default_str();
      app.add_option("--corrupt", o->corrupt, "probability that a word on the wire is corrupted")
          ->capture_default_str();
      app.add_option("--drop", o->drop, "probability that a node's reply is lost")
          ->capture_default_str();
      app.add_option("--vanish", o->vanish,
                     "NODE:START_S:DURATION_S: the node leaves the bus at START_S for "
                     "DURATION_S, both in simulated seconds since the simulator started serving "
                     "(real seconds times --speed); repeatable");
      app.add_option("--fault-seed", o->fault_seed, "seed of the fault generator")
          ->capture_default_str();
      app.add_option("--truth", o->truth,
                     "ground truth CSV, created afresh and written and flushed bin by bin as "
                     "each bin closes (a killed simulator keeps every row so far): with nodes "
                     "at rest every bin the nodes closed, with --scene the scene's truth "
                     "(docs/formats.md)");
      app.add_option("--scene", o->scene,
                     "host a scene instead of nodes at rest: rig2, rig1, scope or static "
                     "(docs/simulator.md)");
      app.add_option("--motors", o->motors, "--scene: motor nodes, e.g. 21,22");
      app.add_option("--sensors", o->sensors, "--scene: sensor nodes, e.g. 11,12");
      app.add_option("--astrometry", o->astrometry, "--scene scope: the astrometry node")
          ->capture_default_str();
      app.add_option("--units-seed", o->units_seed,
                     "--scene: seed of the sensor units (the same address is the same unit in "
                     "every scene)")
          ->capture_default_str();
      app.add_option("--latitude", o->latitude_deg, "--scene scope: site latitude, degrees")
          ->capture_default_str();
      app.add_option("--tube-lever", o->tube_lever_m,
                     "--scene scope: tube sensor position X Y Z, metres, optical frame")
          ->expected(3)
          ->capture_default_str();
      app.add_option("--hour-lever", o->hour_lever_m,
                     "--scene scope: hour-axis sensor position X Y Z, metres, hour-axis frame")
          ->expected(3)
          ->capture_default_str();
      app.add_flag("--no-kinematics", o->no_kinematics,
                   "--scene scope: gravity only (no centripetal/tangential acceleration)");
      app.add_flag("--interlock-stop", o->interlock_stop,
                   "--scene scope: wire the tube node's interlock pin to the motors' stop input "
                   "(armed once the pin first reads go; pin changes logged; docs/interlock.md)");
      app.add_option("--simavr", o->simavr_dir,
                     "nodes at rest: run the AVR images in this directory under simavr "
                     "(node-atmega8.elf, boot-atmega8.elf from make firmware)");
      app.add_option("--duration", o->duration_s,
                     "stop after this many simulated seconds (default: run until SIGINT/SIGTERM)");
      return [o] { return run(*o); };
    });

}  // namespace sim_cmd
}  // namespace plumb::cli
