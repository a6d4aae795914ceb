// End to end with real processes on loopback: plumb sim + plumb bridge + plumb daq.
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "cli/process_test_support.h"
#include "core/units.h"
#include "io/csv.h"

namespace {

using namespace std::chrono_literals;
namespace fs = std::filesystem;

using plumb::cli::test::Child;
using plumb::cli::test::slurp;
using plumb::cli::test::wait_for_text;

bool wait_for_file(const std::string& path, std::chrono::milliseconds limit) {
  auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end) {
    std::error_code ec;
    if (fs::is_socket(path, ec) || (fs::is_regular_file(path, ec) && fs::file_size(path, ec) > 0)) {
      return true;
    }
    std::this_thread::sleep_for(10ms);
  }
  return false;
}

struct Key {
  int node;
  long seq;
  bool operator<(const Key& o) const { return std::tie(node, seq) < std::tie(o.node, o.seq); }
};

// The fields compared between storage and truth: n, sums, sums of squares, temps, status.
using Fields = std::vector<std::string>;

std::vector<std::vector<std::string>> query(const std::string& db, const std::string& sql) {
  std::string cmd = "sqlite3 -csv -noheader " + db + " \"" + sql + "\"";
  FILE* p = ::popen(cmd.c_str(), "r");
  std::vector<std::vector<std::string>> rows;
  if (!p) return rows;
  char line[1024];
  while (std::fgets(line, sizeof line, p)) {
    std::vector<std::string> row;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) {
      while (!cell.empty() && (cell.back() == '\n' || cell.back() == '\r')) cell.pop_back();
      row.push_back(cell);
    }
    rows.push_back(row);
  }
  ::pclose(p);
  return rows;
}

// Runs plumb daq for `t`, then stops it with SIGTERM: it must exit cleanly.
void run_daq_for(const std::vector<std::string>& daq, const std::string& log,
                 std::chrono::milliseconds t) {
  Child d(daq, log);
  std::this_thread::sleep_for(t);
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait(std::chrono::seconds(5)), 0) << slurp(log);
}

struct Check {
  size_t stored = 0, truth = 0, mismatched = 0, unaccounted = 0, gap_bins = 0, duplicates = 0;
};

// Storage (all DAQs' databases) against the simulator's truth. Stored bins are matched to
// truth by (node, wire seq); every truth bin between a node's first and last stored bin must
// be stored or inside a recorded gap.
Check check(const std::vector<std::string>& dbs, const std::string& truth_csv) {
  Check c;
  std::map<Key, Fields> truth;
  plumb::io::CsvTable t = plumb::io::read_csv(truth_csv);
  const std::vector<std::string> cols = {"n",           "sum_x",   "sum_y",   "sum_z",
                                         "sumsq_x",     "sumsq_y", "sumsq_z", "temp_lo_raw",
                                         "temp_hi_raw", "status"};
  for (size_t r = 0; r < t.rows(); ++r) {
    Fields f;
    for (const auto& name : cols) f.push_back(t.text(r, t.require(name)));
    truth[{std::stoi(t.text(r, t.require("node"))), std::stol(t.text(r, t.require("seq")))}] = f;
  }
  c.truth = truth.size();
  std::map<int, std::map<long, long>> stored;  // node -> unwrapped seq -> wire seq
  std::map<int, std::vector<std::pair<long, long>>> gaps;
  for (const std::string& db : dbs) {
    for (const auto& row : query(db,
                                 "SELECT node, seq, wire_seq, n, sum_x, sum_y, sum_z, sumsq_x, "
                                 "sumsq_y, sumsq_z, temp_lo_raw, temp_hi_raw, status FROM bins")) {
      int node = std::stoi(row[0]);
      long seq = std::stol(row[1]), wire = std::stol(row[2]);
      if (stored[node].count(seq)) ++c.duplicates;
      stored[node][seq] = wire;
      ++c.stored;
      Fields f(row.begin() + 3, row.end());
      auto it = truth.find({node, wire});
      if (it == truth.end() || it->second != f) ++c.mismatched;
    }
    for (const auto& row : query(db, "SELECT node, first_seq, count FROM gaps")) {
      gaps[std::stoi(row[0])].push_back({std::stol(row[1]), std::stol(row[2])});
      c.gap_bins += std::stoul(row[2]);
    }
  }
  for (const auto& [node, seqs] : stored) {
    for (long s = seqs.begin()->first; s <= seqs.rbegin()->first; ++s) {
      if (seqs.count(s)) continue;
      bool in_gap = false;
      for (auto [first, count] : gaps[node]) in_gap |= s >= first && s < first + count;
      if (!in_gap) ++c.unaccounted;
    }
  }
  return c;
}

struct Dir {
  fs::path path;
  Dir() {
    path = fs::temp_directory_path() /
           ("plumb-e2e-" + std::to_string(::getpid()) + "-" + std::to_string(std::rand()));
    fs::create_directories(path);
  }
  ~Dir() { fs::remove_all(path); }
  std::string operator/(const std::string& name) const { return (path / name).string(); }
};

std::vector<std::string> concat(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

// `plumb sim --socket DIR/bus.sock SIM_ARGS` and a `plumb bridge` on it, on a port the kernel
// picks; logs in DIR/sim.log and DIR/bridge.log. Check `up` (ASSERT_TRUE(rig.up) << rig.why())
// before using `at`.
struct SimAndBridge {
  SimAndBridge(const Dir& dir, const std::vector<std::string>& sim_args)
      : dir_(dir),
        sim(concat({PLUMB_EXE, "sim", "--socket", dir / "bus.sock"}, sim_args), dir / "sim.log"),
        sim_up(wait_for_text(dir / "sim.log", "plumb sim: serving", 10s)),
        bridge({PLUMB_EXE, "bridge", "--bus", "sim:" + (dir / "bus.sock"), "--listen",
                "127.0.0.1:0", "--port-file", dir / "port", "--margin-ms", "20"},
               dir / "bridge.log"),
        up(sim_up && wait_for_file(dir / "port", 5s)) {
    if (!up) return;
    std::string port = slurp(dir / "port");
    port.erase(port.find_last_not_of("\n") + 1);
    at = "127.0.0.1:" + port;
  }
  std::string why() const { return slurp(dir_ / "sim.log") + slurp(dir_ / "bridge.log"); }

  const Dir& dir_;
  Child sim;
  bool sim_up;
  Child bridge;
  bool up;
  std::string at;  // HOST:PORT of the bridge
};

TEST(DaqEndToEnd, TwoDaqsThroughOneBridgeWithFaults) {
  Dir dir;
  const std::string exe = PLUMB_EXE;
  SimAndBridge rig(dir, {"--nodes", "1,2", "--speed", "2", "--corrupt", "0.01", "--drop", "0.01",
                         "--truth", dir / "truth.csv"});
  ASSERT_TRUE(rig.up) << rig.why();
  const std::string& at = rig.at;
  // One DAQ per node, side by side, into one database; a third client shares the bridge.
  Child daq1({exe, "daq", "--connect", at, "--nodes", "1", "--out", dir / "log.db", "--csv",
              dir / "n1.csv", "--duration", "4"},
             dir / "daq1.log");
  Child daq2(
      {exe, "daq", "--connect", at, "--nodes", "2", "--out", dir / "log.db", "--duration", "4"},
      dir / "daq2.log");
  EXPECT_EQ(daq1.wait(20s), 0) << slurp(dir / "daq1.log");
  EXPECT_EQ(daq2.wait(20s), 0) << slurp(dir / "daq2.log");
  rig.bridge.signal(SIGTERM);
  EXPECT_EQ(rig.bridge.wait(5s), 0);
  rig.sim.signal(SIGTERM);
  ASSERT_EQ(rig.sim.wait(5s), 0) << slurp(dir / "sim.log");

  Check c = check({dir / "log.db"}, dir / "truth.csv");
  // 2 nodes x 10 bins/s x 8 simulated seconds, less the first moments.
  EXPECT_GT(c.stored, 100u);
  EXPECT_EQ(c.mismatched, 0u) << "bins stored that the nodes never produced";
  EXPECT_EQ(c.unaccounted, 0u) << "bins missing without a recorded gap";
  EXPECT_EQ(c.duplicates, 0u);
  // The faults were real: the bridge saw CRC errors and timeouts.
  std::string blog = slurp(dir / "bridge.log");
  EXPECT_NE(blog.find("crc errors"), std::string::npos) << blog;
  // The CSV names the part the node reported before its header (docs/formats.md, "The sensor
  // type"): the simulated node is the paper's MMA8453Q.
  std::string csv = slurp(dir / "n1.csv");
  EXPECT_EQ(csv.rfind("# sensor: mma8453q\n", 0), 0u) << csv.substr(0, 200);
  size_t header = 0;
  while (header < csv.size() && csv[header] == '#') header = csv.find('\n', header) + 1;
  const std::string columns = "time_utc,node,seq,x_g,y_g,z_g,sx_g,sy_g,sz_g,temp_lo_c,temp_hi_c";
  EXPECT_EQ(csv.compare(header, columns.size(), columns), 0) << csv.substr(0, 300);
}

TEST(DaqEndToEnd, KillNineLosesNothingAcknowledged) {
  Dir dir;
  const std::string exe = PLUMB_EXE;
  // 5 bins per second: a node's queue (8 bins) holds 1.6 s, far more than a restart takes.
  SimAndBridge rig(
      dir, {"--nodes", "1", "--speed", "1", "--bin-samples", "160", "--truth", dir / "truth.csv"});
  ASSERT_TRUE(rig.up) << rig.why();
  const std::vector<std::string> daq = {exe,       "daq", "--connect", rig.at,
                                        "--nodes", "1",   "--out",     dir / "log.db"};
  for (int round = 0; round < 3; ++round) {
    Child d(daq, dir / "daq.log");
    std::this_thread::sleep_for(900ms);
    d.signal(SIGKILL);
    EXPECT_EQ(d.wait(5s), 128 + SIGKILL);
  }
  run_daq_for(daq, dir / "daq.log", 900ms);
  rig.sim.signal(SIGTERM);
  ASSERT_EQ(rig.sim.wait(5s), 0);
  Check c = check({dir / "log.db"}, dir / "truth.csv");
  EXPECT_GT(c.stored, 15u);
  EXPECT_EQ(c.mismatched, 0u);
  // Restarts take well under the 1.6 s a node's queue holds: nothing may be missing at all.
  EXPECT_EQ(c.gap_bins, 0u) << slurp(dir / "daq.log");
  EXPECT_EQ(c.unaccounted, 0u);
}

// With the default --sync normal a power cut may roll back the last commits after the node
// has freed their bins. Simulated by deleting the newest stored bins while the DAQ is down:
// the restarted DAQ must download again those the node still holds (the last reply's, never
// acknowledged), record the others as one gap ("seq jump") and carry on.
TEST(DaqEndToEnd, CommitsLostToAPowerCutBecomeAGap) {
  Dir dir;
  const std::string exe = PLUMB_EXE;
  // 2 bins per second: the node's queue (8 bins) holds 4 s, far more than the DAQ's exit, the
  // "power cut" and its restart take.
  SimAndBridge rig(
      dir, {"--nodes", "1", "--speed", "1", "--bin-samples", "400", "--truth", dir / "truth.csv"});
  ASSERT_TRUE(rig.up) << rig.why();
  const std::string db = dir / "log.db";
  const std::vector<std::string> daq = {exe,       "daq", "--connect", rig.at,
                                        "--nodes", "1",   "--out",     db};
  run_daq_for(daq, dir / "daq.log", 3000ms);
  auto last = query(db, "SELECT max(seq), count(*) FROM bins WHERE node=1");
  ASSERT_EQ(last.size(), 1u);
  ASSERT_GE(std::stol(last[0][1]), 4) << slurp(dir / "daq.log");
  const long lost_from = std::stol(last[0][0]) - 2;  // the last three bins "never reached disk"
  query(db, "DELETE FROM bins WHERE node=1 AND seq>=" + std::to_string(lost_from));
  run_daq_for(daq, dir / "daq.log", 2000ms);
  rig.sim.signal(SIGTERM);
  ASSERT_EQ(rig.sim.wait(5s), 0);
  auto gaps = query(db, "SELECT first_seq, count, reason FROM gaps WHERE node=1");
  ASSERT_EQ(gaps.size(), 1u) << slurp(dir / "daq.log");
  EXPECT_EQ(std::stol(gaps[0][0]), lost_from);
  const long gap = std::stol(gaps[0][1]);
  EXPECT_GE(gap, 1);
  EXPECT_LE(gap, 3);
  EXPECT_EQ(gaps[0][2], "\"seq jump\"");  // sqlite3 -csv quotes a text with a space
  auto again =
      query(db, "SELECT count(*) FROM bins WHERE node=1 AND seq>=" + std::to_string(lost_from) +
                    " AND seq<" + std::to_string(lost_from + 3));
  EXPECT_EQ(std::stol(again[0][0]) + gap, 3) << "each lost bin is stored again or in the gap";
  Check c = check({db}, dir / "truth.csv");
  EXPECT_GE(c.stored, 5u);
  EXPECT_EQ(c.mismatched, 0u);
  EXPECT_EQ(c.duplicates, 0u);
  EXPECT_EQ(c.unaccounted, 0u);
  EXPECT_EQ(c.gap_bins, static_cast<size_t>(gap));
}

// ---- an ideal German equatorial mount from its physical axes, for the expected values ----
// World frame x0 south, y0 east, z0 zenith (docs/conventions.md); a sensor at rest reads the
// upward unit vector in its own axes.
using Vec = std::array<double, 3>;
using Mat = std::array<Vec, 3>;  // rows

using plumb::units::kArcsec;
using plumb::units::kDeg;
using plumb::units::kPi;

Vec scaled(const Vec& a, double k) { return {a[0] * k, a[1] * k, a[2] * k}; }
Vec sum(const Vec& a, const Vec& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
double dot(const Vec& a, const Vec& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec cross(const Vec& a, const Vec& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
Vec unit(const Vec& a) { return scaled(a, 1 / std::sqrt(dot(a, a))); }

// The hour-axis frame's axes (world vectors) at hour angle τ: z along the polar axis (north,
// elevation φ); at τ = 0, x at the meridian's equator point and y east; τ turns x west.
std::array<Vec, 3> hour_axes(double phi, double tau) {
  const Vec pole = {-std::cos(phi), 0, std::sin(phi)}, equator = {std::sin(phi), 0, std::cos(phi)},
            east = {0, 1, 0};
  return {sum(scaled(equator, std::cos(tau)), scaled(east, -std::sin(tau))),
          sum(scaled(equator, std::sin(tau)), scaled(east, std::cos(tau))), pole};
}
// The tube frame: x (the optical axis) turned from the hour frame's x towards the pole by δ.
std::array<Vec, 3> tube_axes(double phi, double tau, double delta) {
  const std::array<Vec, 3> h = hour_axes(phi, tau);
  return {sum(scaled(h[0], std::cos(delta)), scaled(h[2], std::sin(delta))), h[1],
          sum(scaled(h[0], -std::sin(delta)), scaled(h[2], std::cos(delta)))};
}
// The upward unit vector in a frame's coordinates.
Vec vertical_in(const std::array<Vec, 3>& axes) { return {axes[0][2], axes[1][2], axes[2][2]}; }

// The rotation A with u·A = v for unit row vectors u, v (about u × v): the attitude of a
// sensor that reads v where an ideal one reads u.
Mat attitude_taking(const Vec& u, const Vec& v) {
  const Vec k = unit(cross(u, v));
  const double c = dot(u, v), s = std::sqrt(std::max(0.0, 1 - c * c));
  // M = c I + s [k]x + (1 − c) k kᵀ turns u into v (column vectors); A = Mᵀ.
  Mat m{};
  const Mat kx = {Vec{0, -k[2], k[1]}, Vec{k[2], 0, -k[0]}, Vec{-k[1], k[0], 0}};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m[i][j] = (i == j ? c : 0) + s * kx[i][j] + (1 - c) * k[i] * k[j];
  Mat a{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) a[i][j] = m[j][i];
  return a;
}

std::string json_rows(const Mat& a) {
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "[[%.15f, %.15f, %.15f], [%.15f, %.15f, %.15f], [%.15f, %.15f, %.15f]]", a[0][0],
                a[0][1], a[0][2], a[1][0], a[1][1], a[1][2], a[2][0], a[2][1], a[2][2]);
  return buf;
}

std::string json_vec(const Vec& v) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "[%.15f, %.15f, %.15f]", v[0], v[1], v[2]);
  return buf;
}

// The mean raw reading of each node in a `plumb daq` CSV, and its bins' white noise (per axis,
// g: the samples' spread over sqrt(80 samples), RMS over the axes and rows).
struct NodeMean {
  Vec g{};
  double white_g = 0;
  size_t rows = 0;
};
std::map<int, NodeMean> node_means(const std::string& csv_path) {
  plumb::io::CsvTable t = plumb::io::read_csv(csv_path);
  std::map<int, NodeMean> out;
  std::map<int, double> white2;
  for (size_t r = 0; r < t.rows(); ++r) {
    NodeMean& m = out[static_cast<int>(t.number(r, t.require("node")))];
    int k = 0;
    for (const char* c : {"x_g", "y_g", "z_g"}) m.g[k++] += t.number(r, t.require(c));
    for (const char* c : {"sx_g", "sy_g", "sz_g"}) {
      const double s = t.number(r, t.require(c));
      white2[static_cast<int>(t.number(r, t.require("node")))] += s * s / (3 * 80);
    }
    ++m.rows;
  }
  for (auto& [node, m] : out) {
    m.g = scaled(m.g, 1.0 / double(m.rows));
    m.white_g = std::sqrt(white2[node] / double(m.rows));
  }
  return out;
}

// The pointing columns of `plumb daq --model` against the truth: two nodes at rest (the tube
// sensor 3 and the hour-axis sensor 4) whose model says that this is the mount at τ = 20°,
// δ = 30° (an ideal mount at 47.9° north, the sensors' attitudes taken from their readings).
// The hour angle and declination must be those, within what the bins' noise allows; every flag
// "ok"; the horizon switch "below" with the limit above the true altitude (66.4°) and "ok" with
// it below; each tube bin paired with the hour bin of its own seq; the averages likewise.
TEST(DaqEndToEnd, CalibratedAndPointingColumns) {
  Dir dir;
  const std::string exe = PLUMB_EXE;
  SimAndBridge rig(dir, {"--nodes", "3,4", "--speed", "2"});
  ASSERT_TRUE(rig.up) << rig.why();
  // First the nodes' rest readings, uncalibrated.
  {
    Child d({exe, "daq", "--connect", rig.at, "--nodes", "3,4", "--csv", dir / "rest.csv",
             "--duration", "1.5"},
            dir / "rest.log");
    ASSERT_EQ(d.wait(20s), 0) << slurp(dir / "rest.log");
  }
  std::map<int, NodeMean> rest = node_means(dir / "rest.csv");
  ASSERT_GE(rest[3].rows, 10u);
  ASSERT_GE(rest[4].rows, 10u);
  const double phi = 47.9 * kDeg, tau = 20 * kDeg, delta = 30 * kDeg;
  const double true_alt_deg = std::asin(tube_axes(phi, tau, delta)[0][2]) / kDeg;
  ASSERT_NEAR(true_alt_deg, 66.44, 0.01);
  for (int node : {3, 4}) {
    // A calibration that only scales the unit to |a| = 1 at rest.
    const double norm = std::sqrt(dot(rest[node].g, rest[node].g));
    std::ofstream cal(dir / ("cal" + std::to_string(node) + ".json"));
    cal << R"({"format": "plumb-calibration", "version": 1,
      "prescale": {"offset": [0, 0, 0], "scale": [)"
        << norm << ", " << norm << ", " << norm << R"(]}, "tables": null,
      "affine": {"A": {"xx": 0, "yy": 0, "zz": 0, "xy": 0, "xz": 0, "yz": 0}, "d": [0, 0, 0]},
      "thermal": null, "site": null,
      "covered": {"table_input": null, "bands": [{"axis": )"
        << json_vec(unit(rest[node].g)) << R"(, "range": )"
        << (node == 3 ? "[0.9, 1]" : "[-1, 0.5]") << "}]}}";
  }
  {
    const Mat tube_a = attitude_taking(vertical_in(tube_axes(phi, tau, delta)), unit(rest[3].g));
    const Mat hour_a = attitude_taking(vertical_in(hour_axes(phi, tau)), unit(rest[4].g));
    std::ofstream model(dir / "model.json");
    model << R"({"format": "plumb-mount-model", "version": 1, "latitude_deg": 47.9,
      "terms": {}, "tube_attitude": )"
          << json_rows(tube_a) << R"(, "hour_attitude": )" << json_rows(hour_a)
          << R"(, "noise_g": 0.00002})";
  }
  // One bin's error bound, radians: 5σ of the white noise through the geometry (the hour angle
  // is known to white / cos φ from the hour sensor, the declination to white from the tube's),
  // plus the rest readings' own error (their mean over the first run's bins).
  const double white = std::max(rest[3].white_g, rest[4].white_g);
  const double per_bin = white * std::sqrt(1 + 1 / (std::cos(phi) * std::cos(phi)));
  const double reference = 3 * per_bin / std::sqrt(double(std::min(rest[3].rows, rest[4].rows)));
  for (const double limit_deg : {70.0, 60.0}) {
    SCOPED_TRACE("horizon limit " + std::to_string(limit_deg));
    const std::string out = dir / ("out" + std::to_string(int(limit_deg)) + ".csv");
    Child daq(
        {exe, "daq", "--connect", rig.at, "--nodes", "3,4", "--cal", "3=" + (dir / "cal3.json"),
         "--cal", "4=" + (dir / "cal4.json"), "--model", dir / "model.json", "--horizon-deg",
         std::to_string(limit_deg), "--csv", out, "--duration", "2"},
        dir / "daq.log");
    ASSERT_EQ(daq.wait(20s), 0) << slurp(dir / "daq.log");
    EXPECT_NE(slurp(dir / "daq.log").find("node 4: a reading outside its calibration's covered"),
              std::string::npos)
        << slurp(dir / "daq.log");
    EXPECT_EQ(slurp(dir / "daq.log").find("node 3: a reading outside"), std::string::npos);
    plumb::io::CsvTable t = plumb::io::read_csv(out);
    size_t tube_rows = 0, full = 0, unpaired = 0;
    long first_seq = -1;
    double err2 = 0;
    for (size_t r = 0; r < t.rows(); ++r) {
      const int node = static_cast<int>(t.number(r, t.require("node")));
      // Calibrated: |a| = 1 at rest, within the noise.
      const double norm =
          std::sqrt(t.number(r, t.require("cal_x_g")) * t.number(r, t.require("cal_x_g")) +
                    t.number(r, t.require("cal_y_g")) * t.number(r, t.require("cal_y_g")) +
                    t.number(r, t.require("cal_z_g")) * t.number(r, t.require("cal_z_g")));
      EXPECT_NEAR(norm, 1.0, 8 * white);
      // Node 3's region holds its rest direction, node 4's excludes it.
      EXPECT_EQ(t.text(r, t.require("covered")), node == 3 ? "1" : "0") << "row " << r;
      if (node == 4) {
        EXPECT_EQ(t.text(r, t.require("ha_deg")), "");  // the hour sensor's rows: no solution
        continue;
      }
      ++tube_rows;
      // A tube bin that no hour bin pairs with (the DAQ's wall-clock bin times, on a machine so
      // loaded that their uncertainty outgrows half a period) is solved from the tube alone:
      // ambiguous, and said so, never a quiet wrong position. Such rows must stay rare.
      if (t.text(r, t.require("hour_seq")).empty()) {
        ++unpaired;
        EXPECT_NE(t.text(r, t.require("flag")), "ok") << "row " << r;
        continue;
      }
      EXPECT_EQ(t.text(r, t.require("flag")), "ok");
      EXPECT_EQ(t.text(r, t.require("horizon")), limit_deg > true_alt_deg ? "below" : "ok");
      // The nodes were powered together: bin k of one ends with bin k of the other. The first
      // bins of a run (the queue's backlog, read before the DAQ's bin-time model has a
      // bracket) are known to a period only, and may pair with a neighbour.
      const long seq = std::stol(t.text(r, t.require("seq")));
      const long hour_seq = std::stol(t.text(r, t.require("hour_seq")));
      if (first_seq < 0) first_seq = seq;
      EXPECT_LE(std::abs(hour_seq - seq), seq < first_seq + 10 ? 1 : 0) << "row " << r;
      const double dha = (t.number(r, t.require("ha_deg")) - 20) * kDeg;
      const double ddec = (t.number(r, t.require("dec_deg")) - 30) * kDeg;
      const double e = std::hypot(dha * std::cos(delta), ddec);
      EXPECT_LT(e, 5 * per_bin + reference) << "row " << r << ": " << e / kDeg << " deg";
      err2 += e * e;
      EXPECT_NEAR(t.number(r, t.require("alt_deg")), true_alt_deg, (5 * white + reference) / kDeg);
      // --average 1 (the default): at rest the window fills to the 10 bins of one second of node
      // time (at --speed 2); its mean time lies within it.
      const int bins = std::stoi(t.text(r, t.require("avg_bins")));
      EXPECT_GE(bins, 1);
      EXPECT_LE(bins, 11);  // estimated bin times jitter: an 11th may fit in the second
      EXPECT_LE(t.text(r, t.require("avg_time_utc")), t.text(r, t.require("time_utc")));
      EXPECT_EQ(t.text(r, t.require("avg_flag")), "ok");
      const double ae =
          std::hypot((t.number(r, t.require("avg_ha_deg")) - 20) * kDeg * std::cos(delta),
                     (t.number(r, t.require("avg_dec_deg")) - 30) * kDeg);
      EXPECT_LT(ae, 5 * per_bin / std::sqrt(double(bins)) + reference) << "row " << r;
      full += bins >= 10;
    }
    EXPECT_GT(tube_rows, 20u);
    EXPECT_LE(unpaired * 10, tube_rows) << unpaired << " of " << tube_rows << " tube bins unpaired";
    EXPECT_GT(full, 3u);
    // And as a whole: the RMS within one σ of the geometry's bound (and the reference's error).
    EXPECT_LT(std::sqrt(err2 / double(tube_rows - unpaired)), per_bin + reference);
    std::printf(
        "[ measured ] plumb daq --model, %zu tube bins (%zu unpaired): error RMS %.1f\" (bound "
        "on the RMS %.1f\", on one bin %.1f\")\n",
        tube_rows, unpaired, std::sqrt(err2 / double(tube_rows - unpaired)) / kArcsec,
        (per_bin + reference) / kArcsec, (5 * per_bin + reference) / kArcsec);
  }
}

TEST(DaqEndToEnd, StaggerSpreadsTheBinEndsOverThePeriod) {
  Dir dir;
  const std::string exe = PLUMB_EXE;
  // Three nodes powered together: their 80-sample bins (0.1 s) end at the same instant.
  SimAndBridge rig(dir, {"--nodes", "1-3", "--speed", "2", "--truth", dir / "truth.csv"});
  ASSERT_TRUE(rig.up) << rig.why();
  // --stagger auto: three nodes without --model are staggered.
  Child daq({exe, "daq", "--connect", rig.at, "--nodes", "1-3", "--out", dir / "log.db",
             "--duration", "2"},
            dir / "daq.log");
  EXPECT_EQ(daq.wait(20s), 0) << slurp(dir / "daq.log");
  rig.sim.signal(SIGTERM);
  ASSERT_EQ(rig.sim.wait(5s), 0) << slurp(dir / "sim.log");
  EXPECT_NE(slurp(dir / "daq.log").find("staggered by 26 samples"), std::string::npos)
      << slurp(dir / "daq.log");
  auto events = query(dir / "log.db", "SELECT kind FROM events WHERE kind = 'stagger'");
  EXPECT_EQ(events.size(), 1u);
  Check c = check({dir / "log.db"}, dir / "truth.csv");
  EXPECT_GT(c.stored, 60u);
  EXPECT_EQ(c.mismatched, 0u);
  EXPECT_EQ(c.unaccounted, 0u);
  // The last bins: node k ends (k - 1) x 26 samples (32.5 ms) after node 1, modulo the period.
  plumb::io::CsvTable t = plumb::io::read_csv(dir / "truth.csv");
  std::map<int, double> last_end;
  for (size_t r = 0; r < t.rows(); ++r) {
    last_end[static_cast<int>(t.number(r, t.require("node")))] = t.number(r, t.require("t_sim_s"));
  }
  ASSERT_EQ(last_end.size(), 3u);
  for (int k = 2; k <= 3; ++k) {
    double lag = std::fmod(last_end[k] - last_end[1] + 1.0, 0.1);
    EXPECT_NEAR(lag, (k - 1) * 26 / 800.0, 0.003) << "node " << k;
  }
}

TEST(DaqEndToEnd, ClearErrors) {
  Dir dir;
  const std::string exe = PLUMB_EXE;
  std::string cmd = exe + " daq --connect 127.0.0.1:1 --nodes 1 2>&1";
  FILE* p = ::popen(cmd.c_str(), "r");
  char buf[512] = {0};
  size_t n = std::fread(buf, 1, sizeof buf - 1, p);
  int rc = ::pclose(p);
  EXPECT_NE(rc, 0);
  EXPECT_NE(std::string(buf, n).find("is `plumb bridge` running there?"), std::string::npos) << buf;
  cmd = exe + " bridge --bus sim:" + (dir / "none.sock") + " 2>&1";
  p = ::popen(cmd.c_str(), "r");
  n = std::fread(buf, 1, sizeof buf - 1, p);
  rc = ::pclose(p);
  EXPECT_NE(rc, 0);
  EXPECT_NE(std::string(buf, n).find("is `plumb sim` running?"), std::string::npos) << buf;
  cmd = "env -u PLUMB_BRIDGE_TOKEN " + exe + " bridge --bus sim:x --listen 0.0.0.0:0 2>&1";
  p = ::popen(cmd.c_str(), "r");
  n = std::fread(buf, 1, sizeof buf - 1, p);
  rc = ::pclose(p);
  EXPECT_NE(rc, 0);
  EXPECT_NE(std::string(buf, n).find("needs a shared token"), std::string::npos) << buf;
  cmd = exe + " daq --connect 127.0.0.1:1 --nodes 1 --average -1 2>&1";
  p = ::popen(cmd.c_str(), "r");
  n = std::fread(buf, 1, sizeof buf - 1, p);
  rc = ::pclose(p);
  EXPECT_NE(rc, 0);
  EXPECT_NE(std::string(buf, n).find("--average must be 0 (off) .. 10 seconds"), std::string::npos)
      << buf;
}

}  // namespace
