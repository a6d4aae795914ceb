// `plumb daq`: poll nodes through a bridge, store every bin once, print them as they come.
// With --model the tube and hour-axis bins go through the live pipeline (src/live), and a tube
// bin's row is printed once the pipeline has paired it with the hour-axis bin of its time.
#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <ctime>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "cli/bridge_token.h"
#include "cli/command.h"
#include "core/units.h"
#include "daq/acquisition.h"
#include "daq/bridge_client.h"
#include "daq/node_sensors.h"
#include "daq/storage.h"
#include "io/csv.h"
#include "live/node_sensor.h"
#include "live/pipeline.h"
#include "mount/model.h"
#include "protocol/master.h"
#include "sensor/calibration.h"

namespace plumb::cli {
// A named namespace of its own, not an anonymous one: the command is a unity build
// (src/cli/CMakeLists.txt), in which the files' local names must not meet.
namespace daq_cmd {

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

using plumb::units::kArcsec;
using plumb::units::kDeg;

struct Options {
  std::string connect;
  std::string nodes;
  std::string out;
  std::string csv;
  std::vector<std::string> cal;
  std::string model;
  int tube = -1;
  int hour = -1;
  double horizon_deg = 0;
  double average_s = 1.0;
  std::string token_file;
  double duration_s = 0;
  int max_bins = protocol::kMaxBinsPerReply;
  std::string sync = "normal";
  std::string stagger = "auto";
  std::string overlap = "on";
};

std::string iso_time(double t_unix) {
  std::time_t secs = static_cast<std::time_t>(std::floor(t_unix));
  int ms = static_cast<int>(std::lround((t_unix - static_cast<double>(secs)) * 1000));
  if (ms == 1000) {
    ++secs;
    ms = 0;
  }
  char buf[40], out[48];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S", std::gmtime(&secs));
  std::snprintf(out, sizeof out, "%s.%03dZ", buf, ms);
  return out;
}

std::string num(double v, int digits = 6) {
  return std::isfinite(v) ? io::format_number(v, digits) : std::string("nan");
}

int run(const Options& o) {
  auto nodes = daq::parse_node_list(o.nodes);
  if (!nodes.ok()) throw CommandError(nodes.status().message());
  if (o.max_bins < 1 || o.max_bins > protocol::kMaxBinsPerReply) {
    throw CommandError("--max-bins must be 1.." + std::to_string(protocol::kMaxBinsPerReply));
  }
  if (o.sync != "full" && o.sync != "normal") throw CommandError("--sync is 'full' or 'normal'");
  if (o.stagger != "auto" && o.stagger != "on" && o.stagger != "off") {
    throw CommandError("--stagger is 'auto', 'on' or 'off'");
  }
  if (o.overlap != "on" && o.overlap != "off") {
    throw CommandError("--overlap is 'on' or 'off'");
  }
  // Longer windows mistake tracking for motion (live::kMaxAverageWindowS).
  if (!(o.average_s >= 0 && o.average_s <= live::kMaxAverageWindowS)) {
    throw CommandError("--average must be 0 (off) .. 10 seconds");
  }

  std::map<uint8_t, sensor::Calibration> cals;
  std::map<uint8_t, std::string> cal_paths;
  for (const std::string& spec : o.cal) {
    size_t eq = spec.find('=');
    auto node = eq == std::string::npos
                    ? Result<std::vector<uint8_t>>(Status(StatusCode::kInvalidInput, "no '='"))
                    : daq::parse_node_list(spec.substr(0, eq));
    if (!node.ok() || node->size() != 1) {
      throw CommandError("--cal '" + spec + "': expected NODE=cal.json, e.g. 1=unit1.json");
    }
    std::string path = spec.substr(eq + 1);
    auto cal = sensor::parse_calibration_json(io::read_text_file(path));
    if (!cal.ok()) throw io::InputError(path + ": " + cal.status().message());
    cals.emplace(node->front(), std::move(cal.value()));
    cal_paths.emplace(node->front(), path);
  }
  // --model: the live pipeline (src/live) of the tube and hour-axis nodes.
  std::optional<live::Setup> setup;
  if (!o.model.empty()) {
    auto model = mount::parse_model_json(io::read_text_file(o.model));
    if (!model.ok()) throw io::InputError(o.model + ": " + model.status().message());
    live::Setup s;
    s.tube_node = o.tube >= 0 ? o.tube : nodes->front();
    if (model->has_hour_sensor) {
      if (o.hour >= 0) {
        s.hour_node = o.hour;
      } else if (nodes->size() >= 2) {
        s.hour_node = nodes.value()[1] == s.tube_node ? nodes.value()[0] : nodes.value()[1];
      }
    }
    for (int n : {s.tube_node, s.hour_node}) {
      if (n != 0 && !cals.count(static_cast<uint8_t>(n))) {
        throw CommandError("--model needs calibrated readings: give --cal " + std::to_string(n) +
                           "=FILE for node " + std::to_string(n));
      }
    }
    for (int n : {s.tube_node, s.hour_node}) {
      if (n != 0 && std::find(nodes->begin(), nodes->end(), n) == nodes->end()) {
        throw CommandError("--tube/--hour " + std::to_string(n) + " is not one of --nodes " +
                           o.nodes);
      }
    }
    if (s.hour_node == s.tube_node) throw CommandError("--hour must differ from --tube");
    s.model = std::move(model).value();
    s.tube_cal = cals.at(static_cast<uint8_t>(s.tube_node));
    if (s.hour_node != 0) s.hour_cal = cals.at(static_cast<uint8_t>(s.hour_node));
    setup = std::move(s);
  }
  const bool averaging = setup && o.average_s > 0;

  std::vector<std::string> columns = {"time_utc", "node", "seq",  "x_g",       "y_g",      "z_g",
                                      "sx_g",     "sy_g", "sz_g", "temp_lo_c", "temp_hi_c"};
  if (!cals.empty()) columns.insert(columns.end(), {"cal_x_g", "cal_y_g", "cal_z_g"});
  // A calibration with a covered region (plumb calibrate --mount): whether each reading lies
  // inside it; a column only when some calibration has one, as plumb apply writes it.
  bool regions = false;
  for (const auto& [node, cal] : cals) regions |= cal.covered() || !cal.covered_bands().empty();
  if (regions) columns.push_back("covered");
  if (setup) {
    columns.insert(columns.end(),
                   {"ha_deg", "dec_deg", "alt_deg", "horizon", "flag", "sigma_arcsec", "hour_seq"});
  }
  if (averaging) {
    columns.insert(columns.end(), {"avg_bins", "avg_time_utc", "avg_ha_deg", "avg_dec_deg",
                                   "avg_flag", "avg_sigma_arcsec"});
  }
  auto client = daq::BridgeClient::connect(o.connect, read_bridge_token(o.token_file));
  if (!client.ok()) throw CommandError(client.status().message());
  // The part each node reports (its identify), before the first bin: the CSV's '# sensor:'
  // lines, and each calibration checked against its node's part (live/node_sensor.h).
  const std::vector<daq::NodeSensor> parts = daq::identify_sensors(*client.value(), nodes.value());
  for (const daq::NodeSensor& p : parts) {
    if (!p.answered) {
      std::fprintf(stderr,
                   "plumb daq: node %u did not answer identify (%s): its sensor type is unknown\n",
                   p.node, p.error.c_str());
    }
    auto cal = cals.find(p.node);
    if (cal == cals.end()) continue;
    const char* role = setup && p.node == setup->tube_node   ? "tube"
                       : setup && p.node == setup->hour_node ? "hour-axis"
                                                             : "--cal";
    Result<std::string> note = live::check_calibration_sensor(
        p.node, role, sensor::parse_sensor_type(p.sensor).value_or(sensor::SensorType::kUnknown),
        cal->second, cal_paths.at(p.node));
    if (!note.ok()) throw CommandError(note.status().message());
    if (!note->empty()) std::fprintf(stderr, "plumb daq: note: %s\n", note->c_str());
  }
  std::string csv_path = o.csv.empty() && o.out.empty() ? "-" : o.csv;
  std::unique_ptr<io::CsvWriter> csv;
  if (!csv_path.empty()) {
    csv = std::make_unique<io::CsvWriter>(csv_path, columns, daq::sensor_comments(parts));
  }
  auto storage = daq::Storage::open(o.out.empty() ? ":memory:" : o.out,
                                    {.synchronous_full = o.sync == "full"});
  if (!storage.ok()) throw CommandError(storage.status().message());

  // On the simulated bus, node time runs at the simulator's speed.
  double time_scale = 1.0;
  if (auto stats = client.value()->statistics(); stats.ok()) {
    auto j = nlohmann::json::parse(stats.value(), nullptr, false);
    if (j.is_object() && j.contains("speed") && j["speed"].is_number()) time_scale = j["speed"];
  }
  if (!(time_scale > 0)) time_scale = 1.0;
  // The pipeline runs on node time (the bins' estimated ends times the simulator's speed), so
  // that a bin period is n / ODR and --average counts seconds of the nodes' time.
  std::optional<live::Pipeline> pipeline;
  if (setup) {
    pipeline.emplace(*setup, live::Options{.average_window_s = o.average_s,
                                           .horizon = {.limit_rad = o.horizon_deg * kDeg}});
  }
  // Tube rows wait for the pipeline to pair their bin with an hour-axis bin; by seq.
  std::map<int64_t, std::vector<std::string>> tube_rows;
  auto write = [&](const std::vector<std::string>& row) {
    csv->row(row);
    if (csv_path == "-") std::fflush(stdout);
  };
  const size_t pointing_columns = 7 + (averaging ? 6 : 0);
  std::set<int> outside_reported;  // nodes whose first reading outside the region was reported
  auto write_solved = [&](const std::vector<live::Output>& outs) {
    for (const live::Output& out : outs) {
      auto it = tube_rows.find(out.tube.bin.seq);
      if (it == tube_rows.end()) continue;
      std::vector<std::string>& row = it->second;
      const mount::Solution& sol = out.solution;
      row.insert(row.end(), {num(sol.ha_rad / kDeg, 7), num(sol.dec_rad / kDeg, 7),
                             num(out.alt_rad / kDeg, 7), out.below ? "below" : "ok",
                             mount::flag_name(sol.flag), num(sol.sigma_rad / kArcsec, 4),
                             out.hour ? std::to_string(out.hour->bin.seq) : ""});
      if (out.average) {
        // The mean of the last --average seconds of node time, restarted when the mount moves;
        // it describes the mount at the mean time of its bins (avg_time_utc).
        const live::Average& a = *out.average;
        row.insert(row.end(),
                   {std::to_string(a.mean.count), iso_time(a.mean.t_mid_s / time_scale),
                    num(a.solution.ha_rad / kDeg, 7), num(a.solution.dec_rad / kDeg, 7),
                    mount::flag_name(a.solution.flag), num(a.solution.sigma_rad / kArcsec, 4)});
      }
      write(row);
      tube_rows.erase(it);
    }
  };
  daq::AcquisitionOptions ao;
  ao.nodes = nodes.value();
  ao.max_bins = static_cast<uint8_t>(o.max_bins);
  // auto: stagger three or more nodes, never a pointing setup (--model wants the tube and
  // hour sensors' bins simultaneous).
  ao.stagger = o.stagger == "on" || (o.stagger == "auto" && nodes->size() >= 3 && !setup);
  ao.overlap_commit = o.overlap == "on";
  ao.time_scale = time_scale;
  ao.log = [](const std::string& line) { std::fprintf(stderr, "plumb daq: %s\n", line.c_str()); };
  ao.on_bin = [&](const daq::StoredBin& b) {
    if (!csv) return;
    protocol::BinStats s = protocol::bin_stats(b.bin);
    std::vector<std::string> row = {
        iso_time(b.t_unix),    std::to_string(b.node), std::to_string(b.seq), num(s.mean_g[0]),
        num(s.mean_g[1]),      num(s.mean_g[2]),       num(s.stddev_g[0], 3), num(s.stddev_g[1], 3),
        num(s.stddev_g[2], 3), num(s.temp_lo_c, 5),    num(s.temp_hi_c, 5)};
    live::Bin bin =
        live::bin_from_protocol(b.bin, b.node, b.t_unix * time_scale, b.t_half_width_s * time_scale,
                                b.received_unix * time_scale);
    bin.seq = b.seq;  // unwrapped
    if (!cals.empty()) {
      auto it = cals.find(b.node);
      if (it == cals.end()) {
        row.insert(row.end(), {"", "", ""});
        if (regions) row.push_back("");
      } else {
        const live::Reading r = live::calibrate(bin, it->second);
        const Eigen::RowVector3d& a = r.calibrated_g;
        row.insert(row.end(), {num(a[0], 7), num(a[1], 7), num(a[2], 7)});
        if (regions) row.push_back(r.covered ? "1" : "0");
        if (!r.covered && outside_reported.insert(b.node).second)
          std::fprintf(stderr,
                       "plumb daq: node %d: a reading outside its calibration's covered region "
                       "(no calibrating reading was there; the `covered` column is 0 for "
                       "each such bin; docs/calibration.md, \"Self-calibration on the "
                       "mount\")\n",
                       static_cast<int>(b.node));
      }
    }
    if (pipeline && b.node == setup->tube_node && pipeline->takes(bin)) {
      tube_rows[b.seq] = std::move(row);
    } else {
      row.resize(row.size() + (pipeline ? pointing_columns : 0));
      write(row);
    }
    if (pipeline) write_solved(pipeline->add(bin));
  };
  daq::Acquisition acquisition(*client.value(), *storage.value(), ao);
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  std::signal(SIGPIPE, SIG_IGN);
  const auto start = std::chrono::steady_clock::now();
  Status st = acquisition.run([&] {
    return g_stop != 0 || (o.duration_s > 0 && std::chrono::steady_clock::now() - start >
                                                   std::chrono::duration<double>(o.duration_s));
  });
  if (pipeline && csv) write_solved(pipeline->flush());
  if (csv) csv->commit();
  for (const daq::NodeReport& r : acquisition.reports()) {
    std::fprintf(stderr,
                 "plumb daq: node %u: %llu bins stored, %llu lost (gaps), %llu duplicates "
                 "ignored, %llu failed requests%s\n",
                 r.node, static_cast<unsigned long long>(r.bins),
                 static_cast<unsigned long long>(r.gap_bins),
                 static_cast<unsigned long long>(r.duplicates),
                 static_cast<unsigned long long>(r.failures), r.answering ? "" : ", NOT ANSWERING");
  }
  if (!st.ok()) throw CommandError(st.message());
  return 0;
}

const bool registered = register_command(
    "daq", "acquire bins from nodes through a bridge into SQLite and/or CSV", [](CLI::App& app) {
      auto o = std::make_shared<Options>();
      app.add_option("--connect", o->connect, "the bridge, HOST:PORT")->required();
      app.add_option("--nodes", o->nodes, "node addresses, e.g. 1,2 or 1-8")->required();
      app.add_option("--out", o->out, "SQLite database (docs/formats.md); resumes where it ended");
      app.add_option("--csv", o->csv,
                     "human-readable CSV per bin ('-' = standard output, the default without "
                     "--out); a file is written when the DAQ stops");
      app.add_option("--cal", o->cal,
                     "NODE=cal.json: calibrated columns for that node "
                     "(repeatable)");
      app.add_option("--model", o->model,
                     "model.json: live hour angle, declination, altitude, horizon flag, each "
                     "tube bin solved with the hour-axis bin of its time (hour_seq)");
      app.add_option("--average", o->average_s,
                     "with --model: also solve the mean of the last S seconds of readings "
                     "(restarted when the mount moves; avg_* columns); 0 = off, at most 10")
          ->capture_default_str();
      app.add_option("--tube", o->tube, "node of the tube sensor (default: the first of --nodes)");
      app.add_option("--hour", o->hour, "node of the hour-axis sensor (default: the second)");
      app.add_option("--horizon-deg", o->horizon_deg, "horizon limit for the flag, degrees")
          ->capture_default_str();
      app.add_option("--token-file", o->token_file,
                     "file with the bridge's shared token (else $PLUMB_BRIDGE_TOKEN)");
      app.add_option("--duration", o->duration_s,
                     "stop after this many seconds (default: at "
                     "SIGINT/SIGTERM)");
      app.add_option("--max-bins", o->max_bins,
                     "bins per download request (1..7; never more than half the node's queue)")
          ->capture_default_str();
      app.add_option("--sync", o->sync,
                     "normal: a stored bin survives kill -9 (power loss may roll back the last "
                     "commits, recorded as a gap); full: an fsync per commit, survives power loss")
          ->capture_default_str();
      app.add_option("--stagger", o->stagger,
                     "spread the nodes' bin ends over the bin period (a staggered sync-start at "
                     "start-up): on, off, or auto = on for 3 or more nodes without --model")
          ->capture_default_str();
      app.add_option("--overlap", o->overlap,
                     "on: a node with a backlog has its next request travel while its bins are "
                     "committed (the bridge holds the request's CRC until the commit is done); "
                     "off: each request after its commit")
          ->capture_default_str();
      return [o] { return run(*o); };
    });

}  // namespace daq_cmd
}  // namespace plumb::cli
