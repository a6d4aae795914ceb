// `plumb daq`: poll nodes through a bridge, store every bin once, print them as they come.
#include <cmath>
#include <csignal>
#include <cstdio>
#include <ctime>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include "cli/bridge_token.h"
#include "cli/command.h"
#include "daq/acquisition.h"
#include "daq/bridge_client.h"
#include "daq/storage.h"
#include "io/csv.h"
#include "mount/average.h"
#include "mount/horizon.h"
#include "mount/model.h"
#include "mount/solve.h"
#include "protocol/master.h"
#include "sensor/calibration.h"

namespace plumb::cli {
namespace {

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

constexpr double kDeg = 180.0 / std::numbers::pi;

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

double chip_temp_c(const protocol::BinStats& s) {
  if (std::isfinite(s.temp_lo_c) && std::isfinite(s.temp_hi_c)) {
    return 0.5 * (s.temp_lo_c + s.temp_hi_c);
  }
  return std::isfinite(s.temp_lo_c) ? s.temp_lo_c : s.temp_hi_c;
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
  // Longer windows mistake tracking for motion: the window's mean lags the newest reading by
  // half the window at 15"/s, and beyond ~20 s (computed, for 4.5e-4 g bins) that lag passes the
  // motion test's noise.
  if (!(o.average_s >= 0 && o.average_s <= 10)) {
    throw CommandError("--average must be 0 (off) .. 10 seconds");
  }

  std::map<uint8_t, sensor::Calibration> cals;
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
  }
  std::optional<mount::Solver> solver;
  std::optional<mount::HorizonLimit> horizon;
  uint8_t tube = 0, hour = 0;
  if (!o.model.empty()) {
    auto model = mount::parse_model_json(io::read_text_file(o.model));
    if (!model.ok()) throw io::InputError(o.model + ": " + model.status().message());
    tube = static_cast<uint8_t>(o.tube >= 0 ? o.tube : nodes->front());
    if (model->has_hour_sensor) {
      if (o.hour >= 0) {
        hour = static_cast<uint8_t>(o.hour);
      } else if (nodes->size() >= 2) {
        hour = nodes.value()[1] == tube ? nodes.value()[0] : nodes.value()[1];
      }
    }
    for (uint8_t n : {tube, hour}) {
      if (n != 0 && !cals.count(n)) {
        throw CommandError("--model needs calibrated readings: give --cal " + std::to_string(n) +
                           "=FILE for node " + std::to_string(n));
      }
    }
    solver.emplace(model.value());
    horizon.emplace(o.horizon_deg / kDeg, 0.5 / kDeg);
  }
  std::optional<mount::ReadingAverager> averager;
  if (solver && o.average_s > 0) averager.emplace(mount::AverageOptions{.window_s = o.average_s});

  std::vector<std::string> columns = {"time_utc", "node", "seq",  "x_g",       "y_g",      "z_g",
                                      "sx_g",     "sy_g", "sz_g", "temp_lo_c", "temp_hi_c"};
  if (!cals.empty()) columns.insert(columns.end(), {"cal_x_g", "cal_y_g", "cal_z_g"});
  if (solver) {
    columns.insert(columns.end(),
                   {"ha_deg", "dec_deg", "alt_deg", "horizon", "flag", "sigma_arcsec"});
  }
  if (averager) {
    columns.insert(columns.end(), {"avg_bins", "avg_time_utc", "avg_ha_deg", "avg_dec_deg",
                                   "avg_flag", "avg_sigma_arcsec"});
  }
  std::string csv_path = o.csv.empty() && o.out.empty() ? "-" : o.csv;
  std::unique_ptr<io::CsvWriter> csv;
  if (!csv_path.empty()) csv = std::make_unique<io::CsvWriter>(csv_path, columns);

  auto client = daq::BridgeClient::connect(o.connect, read_bridge_token(o.token_file));
  if (!client.ok()) throw CommandError(client.status().message());
  auto storage = daq::Storage::open(o.out.empty() ? ":memory:" : o.out,
                                    {.synchronous_full = o.sync == "full"});
  if (!storage.ok()) throw CommandError(storage.status().message());

  // On the simulated bus, node time runs at the simulator's speed.
  double time_scale = 1.0;
  if (auto stats = client.value()->statistics(); stats.ok()) {
    auto j = nlohmann::json::parse(stats.value(), nullptr, false);
    if (j.is_object() && j.contains("speed") && j["speed"].is_number()) time_scale = j["speed"];
  }
  std::map<uint8_t, Eigen::RowVector3d> latest_cal;
  std::map<uint8_t, mount::BinSpread> latest_spread;  // each node's latest bin: spreads and n
  std::map<uint8_t, int64_t> latest_seq;
  int64_t averaged_hour_seq = -1;  // the hour-axis bin of the newest averaged reading
  daq::AcquisitionOptions ao;
  ao.nodes = nodes.value();
  ao.max_bins = static_cast<uint8_t>(o.max_bins);
  // auto: stagger three or more nodes, never a pointing setup (--model wants the tube and
  // hour sensors' bins simultaneous).
  ao.stagger = o.stagger == "on" || (o.stagger == "auto" && nodes->size() >= 3 && !solver);
  ao.overlap_commit = o.overlap == "on";
  ao.time_scale = time_scale > 0 ? time_scale : 1.0;
  ao.log = [](const std::string& line) { std::fprintf(stderr, "plumb daq: %s\n", line.c_str()); };
  ao.on_bin = [&](const daq::StoredBin& b) {
    if (!csv) return;
    protocol::BinStats s = protocol::bin_stats(b.bin);
    std::vector<std::string> row = {
        iso_time(b.t_unix),    std::to_string(b.node), std::to_string(b.seq), num(s.mean_g[0]),
        num(s.mean_g[1]),      num(s.mean_g[2]),       num(s.stddev_g[0], 3), num(s.stddev_g[1], 3),
        num(s.stddev_g[2], 3), num(s.temp_lo_c, 5),    num(s.temp_hi_c, 5)};
    if (!cals.empty()) {
      auto it = cals.find(b.node);
      if (it == cals.end()) {
        row.insert(row.end(), {"", "", ""});
      } else {
        Eigen::RowVector3d raw(s.mean_g[0], s.mean_g[1], s.mean_g[2]);
        Eigen::RowVector3d a = it->second.apply(raw, chip_temp_c(s));
        latest_cal[b.node] = a;
        latest_seq[b.node] = b.seq;
        latest_spread[b.node] = {Eigen::RowVector3d(s.stddev_g[0], s.stddev_g[1], s.stddev_g[2]),
                                 std::max<int>(1, b.bin.n)};
        row.insert(row.end(), {num(a[0], 7), num(a[1], 7), num(a[2], 7)});
      }
    }
    if (solver) {
      if (b.node == tube && latest_cal.count(tube)) {
        const Eigen::RowVector3d* hour_g =
            hour != 0 && latest_cal.count(hour) ? &latest_cal[hour] : nullptr;
        if (!solver->model().has_hour_sensor) hour_g = nullptr;
        // The noise this reading carries: its bins' own and the model's residual in quadrature.
        const double white_g = hour_g != nullptr
                                   ? mount::bins_white_g({latest_spread[tube], latest_spread[hour]})
                                   : mount::bins_white_g({latest_spread[tube]});
        const double floor_g = solver->model().noise_g;
        mount::Solution sol =
            solver->solve(latest_cal[tube], hour_g, nullptr, std::hypot(white_g, floor_g));
        // The horizon switch takes every bin as it comes: no averaging delays a stop.
        bool below = horizon->update(solver->altitude_from_tube(latest_cal[tube]), sol.sigma_rad);
        row.insert(row.end(), {num(sol.ha_rad * kDeg, 7), num(sol.dec_rad * kDeg, 7),
                               num(sol.alt_rad * kDeg, 7), below ? "below" : "ok",
                               mount::flag_name(sol.flag), num(sol.sigma_rad * kDeg * 3600, 4)});
        if (averager) {
          // An hour-axis bin goes into the average once: several tube bins may arrive before
          // the next hour bin (a backlog read in one download, or a silent hour node).
          const bool hour_new = hour_g != nullptr && latest_seq[hour] != averaged_hour_seq;
          if (hour_g != nullptr) averaged_hour_seq = latest_seq[hour];
          // The mean of the last --average seconds of the node's time (the simulator's, at its
          // speed), restarted when the mount moves; it describes the mount at the mean time of
          // its bins (avg_time_utc). Each sensor's channels are weighed by its own bin noise.
          const mount::ReadingAverage m = averager->add(
              {.t_s = b.t_unix * ao.time_scale,
               .tube_g = latest_cal[tube],
               .hour_g = hour_g,
               .white_g = mount::bins_white_g({latest_spread[tube]}),
               .hour_white_g = hour_g ? mount::bins_white_g({latest_spread[hour]}) : -1.0,
               .hour_new = hour_new});
          const mount::Solution avg = solver->solve(m.tube_g, m.has_hour ? &m.hour_g : nullptr,
                                                    nullptr, std::hypot(m.white_g, floor_g));
          row.insert(row.end(), {std::to_string(m.count), iso_time(m.t_mid_s / ao.time_scale),
                                 num(avg.ha_rad * kDeg, 7), num(avg.dec_rad * kDeg, 7),
                                 mount::flag_name(avg.flag), num(avg.sigma_rad * kDeg * 3600, 4)});
        }
      } else {
        row.insert(row.end(), {"", "", "", "", "", ""});
        if (averager) row.insert(row.end(), {"", "", "", "", "", ""});
      }
    }
    csv->row(row);
    if (csv_path == "-") std::fflush(stdout);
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
                     "model.json: live hour angle, declination, altitude, horizon flag");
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

}  // namespace
}  // namespace plumb::cli
