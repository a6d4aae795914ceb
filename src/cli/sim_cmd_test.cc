// `plumb sim --scene` as its own process: the truth file written as the bins close, SIGTERM,
// a socket already taken, and a campaign through `plumb bridge` (--connect --truth) whose truth
// columns match the simulator's file; the truth of nodes at rest surviving SIGKILL; --help.
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "cli/process_test_support.h"
#include "io/csv.h"

namespace {

using namespace std::chrono_literals;
namespace fs = std::filesystem;

using plumb::cli::test::Child;
using plumb::cli::test::slurp;
using plumb::cli::test::wait_for_text;

class SimScene : public ::testing::Test {
 protected:
  void SetUp() override {
    // Short: a Unix socket path holds at most 107 bytes.
    dir_ = fs::temp_directory_path() /
           ("plumb-simt-" + std::to_string(getpid()) + "-" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

int run_plumb(const std::string& args, const std::string& log) {
  return WEXITSTATUS(
      std::system((std::string(PLUMB_EXE) + " " + args + " > " + log + " 2>&1").c_str()));
}

TEST_F(SimScene, TruthIsOnDiskWhileRunningAndSigtermEndsCleanly) {
  Child sim({PLUMB_EXE, "sim", "--scene", "static", "--sensors", "5,6", "--speed", "20",
             "--bin-samples", "80", "--socket", path("s.sock"), "--truth", path("truth.csv")},
            path("sim.log"));
  ASSERT_TRUE(wait_for_text(path("sim.log"), "plumb sim: serving", 10s)) << slurp(path("sim.log"));
  // 0.1 s bins at 20x: about 200 bins per node and second. Rows appear while it runs.
  std::this_thread::sleep_for(500ms);
  const plumb::io::CsvTable running = plumb::io::read_csv(path("truth.csv"));
  EXPECT_GT(running.rows(), 20u);
  sim.signal(SIGTERM);
  ASSERT_EQ(sim.wait(5s), 0) << slurp(path("sim.log"));
  const plumb::io::CsvTable t = plumb::io::read_csv(path("truth.csv"));
  EXPECT_GE(t.rows(), running.rows());
  EXPECT_NE(slurp(path("sim.log")).find("truth rows in"), std::string::npos);
  // Every node's bins in order, one row each; the true force of a unit at rest is gravity.
  std::map<int, long> last_seq;
  for (size_t r = 0; r < t.rows(); ++r) {
    const int node = static_cast<int>(t.number(r, t.require("node")));
    ASSERT_TRUE(node == 5 || node == 6) << t.where(r);
    const long seq = static_cast<long>(t.number(r, t.require("seq")));
    if (last_seq.count(node)) {
      EXPECT_EQ(seq, last_seq[node] + 1) << t.where(r);
    }
    last_seq[node] = seq;
    const double fx = t.number(r, t.require("fx_end"));
    const double fy = t.number(r, t.require("fy_end"));
    const double fz = t.number(r, t.require("fz_end"));
    EXPECT_NEAR(std::sqrt(fx * fx + fy * fy + fz * fz), 1.0, 1e-12) << t.where(r);
    EXPECT_EQ(t.text(r, t.require("ha_start_deg")), "") << "no pose outside the scope";
  }
  EXPECT_EQ(last_seq.size(), 2u);
  EXPECT_FALSE(fs::exists(path("s.sock"))) << "the socket is removed at exit";
}

// Nodes at rest: the truth is on disk bin by bin, so a simulator killed outright (SIGKILL, no
// chance to clean up) leaves every row written so far, each a whole row.
TEST_F(SimScene, NodesAtRestTruthSurvivesSigkill) {
  Child sim({PLUMB_EXE, "sim", "--nodes", "1,2", "--speed", "20", "--bin-samples", "80", "--socket",
             path("n.sock"), "--truth", path("truth.csv")},
            path("sim.log"));
  ASSERT_TRUE(wait_for_text(path("sim.log"), "plumb sim: serving", 10s)) << slurp(path("sim.log"));
  // 0.1 s bins at 20x: about 200 bins per node and second.
  std::this_thread::sleep_for(500ms);
  sim.signal(SIGKILL);
  ASSERT_EQ(sim.wait(5s), 128 + SIGKILL);
  const std::string text = slurp(path("truth.csv"));
  ASSERT_FALSE(text.empty()) << "no truth file after SIGKILL";
  EXPECT_EQ(text.back(), '\n') << "a torn last row";
  EXPECT_EQ(text.rfind("# every bin the simulated nodes closed", 0), 0u) << text.substr(0, 200);
  const plumb::io::CsvTable t = plumb::io::read_csv(path("truth.csv"));
  EXPECT_GT(t.rows(), 20u);
  std::map<int, long> last_seq;
  for (size_t r = 0; r < t.rows(); ++r) {
    const int node = static_cast<int>(t.number(r, t.require("node")));
    ASSERT_TRUE(node == 1 || node == 2) << t.where(r);
    const long seq = static_cast<long>(t.number(r, t.require("seq")));
    if (last_seq.count(node)) {
      EXPECT_EQ(seq, last_seq[node] + 1) << t.where(r);
    }
    last_seq[node] = seq;
    EXPECT_EQ(t.number(r, t.require("n")), 80) << t.where(r);
  }
  EXPECT_EQ(last_seq.size(), 2u);
}

// Master-paced time (--pace-lead): with no master on the bus, simulated time stops a lead past
// the start instead of running at --speed. In the same 0.5 s of real time at 20x, real time
// closes about 100 bins per node (the test above); paced with a 0.3 s lead, at most the 3 bins
// of 0.1 s that fit in the lead (and one closing at its edge). A negative lead is refused.
TEST_F(SimScene, PaceLeadHoldsTheWorldWhileNoMasterSpeaks) {
  Child sim({PLUMB_EXE, "sim", "--nodes", "1,2", "--speed", "20", "--bin-samples", "80",
             "--pace-lead", "0.3", "--socket", path("p.sock"), "--truth", path("truth.csv")},
            path("sim.log"));
  ASSERT_TRUE(wait_for_text(path("sim.log"), "plumb sim: serving", 10s)) << slurp(path("sim.log"));
  EXPECT_NE(slurp(path("sim.log")).find("master-paced (lead 0.3 s)"), std::string::npos);
  std::this_thread::sleep_for(500ms);
  sim.signal(SIGTERM);
  ASSERT_EQ(sim.wait(5s), 0) << slurp(path("sim.log"));
  const plumb::io::CsvTable t = plumb::io::read_csv(path("truth.csv"));
  std::map<int, int> bins;
  for (size_t r = 0; r < t.rows(); ++r) ++bins[static_cast<int>(t.number(r, t.require("node")))];
  for (const auto& [node, n] : bins) EXPECT_LE(n, 4) << "node " << node;
  // The summary line "plumb sim: T s simulated; ...": T within the lead (and one bin).
  const std::string log = slurp(path("sim.log"));
  const size_t end = log.find(" s simulated");
  ASSERT_NE(end, std::string::npos) << log;
  const size_t start = log.rfind("plumb sim: ", end);
  ASSERT_NE(start, std::string::npos) << log;
  EXPECT_LE(std::stod(log.substr(start + 11, end - start - 11)), 0.45) << log;

  EXPECT_NE(run_plumb("sim --nodes 1 --pace-lead -1 --socket " + path("q.sock"), path("neg.log")),
            0);
  EXPECT_NE(slurp(path("neg.log")).find("--pace-lead must be"), std::string::npos)
      << slurp(path("neg.log"));
}

// --help says what the units of --vanish are and how --truth is written.
TEST_F(SimScene, HelpGivesVanishUnitsAndHowTheTruthIsWritten) {
  ASSERT_EQ(run_plumb("sim --help", path("help.log")), 0) << slurp(path("help.log"));
  const std::string help = slurp(path("help.log"));
  EXPECT_NE(help.find("simulated seconds"), std::string::npos) << help;
  EXPECT_NE(help.find("flushed bin by bin"), std::string::npos) << help;
  EXPECT_EQ(help.find("written at exit"), std::string::npos) << help;
}

TEST_F(SimScene, RefusesASocketInUseOrAFileInTheWay) {
  Child first({PLUMB_EXE, "sim", "--nodes", "1", "--socket", path("s.sock")}, path("first.log"));
  ASSERT_TRUE(wait_for_text(path("first.log"), "plumb sim: serving", 10s));
  EXPECT_EQ(run_plumb("sim --scene static --sensors 5 --socket " + path("s.sock"), path("2.log")),
            1);
  EXPECT_NE(slurp(path("2.log")).find("another simulator is serving"), std::string::npos)
      << slurp(path("2.log"));
  { std::ofstream(path("plain")) << "data\n"; }
  EXPECT_EQ(run_plumb("sim --scene static --sensors 5 --socket " + path("plain"), path("3.log")),
            1);
  EXPECT_NE(slurp(path("3.log")).find("not a socket"), std::string::npos) << slurp(path("3.log"));
  EXPECT_EQ(slurp(path("plain")), "data\n") << "left intact";
  // Bad scenes are named.
  EXPECT_EQ(run_plumb("sim --scene scope --motors 25 --sensors 11,12 --socket " + path("x.sock"),
                      path("4.log")),
            1);
  EXPECT_NE(slurp(path("4.log")).find("needs 2 motor(s)"), std::string::npos)
      << slurp(path("4.log"));
  // The first one still serves.
  first.signal(SIGINT);
  EXPECT_EQ(first.wait(5s), 0);
}

TEST_F(SimScene, CampaignThroughTheBridgeGetsTheSimulatorsTruth) {
  Child sim({PLUMB_EXE, "sim", "--scene", "rig2", "--seed", "3", "--motors", "21,22", "--sensors",
             "11,12", "--speed", "20", "--socket", path("r.sock"), "--truth", path("truth.csv")},
            path("sim.log"));
  ASSERT_TRUE(wait_for_text(path("sim.log"), "plumb sim: serving", 10s)) << slurp(path("sim.log"));
  Child bridge({PLUMB_EXE, "bridge", "--bus", "sim:" + path("r.sock"), "--listen", "127.0.0.1:0",
                "--port-file", path("port"), "--margin-ms", "20"},
               path("bridge.log"));
  ASSERT_TRUE(wait_for_text(path("port"), "\n", 10s)) << slurp(path("bridge.log"));
  const std::string addr =
      "127.0.0.1:" + slurp(path("port")).substr(0, slurp(path("port")).find('\n'));
  ASSERT_EQ(run_plumb("campaign sphere --connect " + addr + " --truth " + path("truth.csv") +
                          " --motors 21,22 --sensors 11,12 --points 6 --bin 200 --out " +
                          path("sphere.csv"),
                      path("campaign.log")),
            0)
      << slurp(path("campaign.log"));
  bridge.signal(SIGTERM);
  EXPECT_EQ(bridge.wait(5s), 0);
  sim.signal(SIGTERM);
  ASSERT_EQ(sim.wait(5s), 0);
  // Independent join: every campaign row's truth columns are the truth file's row of that bin.
  const plumb::io::CsvTable truth = plumb::io::read_csv(path("truth.csv"));
  std::map<std::pair<int, long>, size_t> by_bin;
  for (size_t r = 0; r < truth.rows(); ++r) {
    by_bin[{static_cast<int>(truth.number(r, truth.require("node"))),
            static_cast<long>(truth.number(r, truth.require("seq")))}] = r;
  }
  for (int node : {11, 12}) {
    const plumb::io::CsvTable t =
        plumb::io::read_csv(path("sphere-node" + std::to_string(node) + ".csv"));
    ASSERT_EQ(t.rows(), 6u);
    for (size_t r = 0; r < t.rows(); ++r) {
      auto it = by_bin.find({node, static_cast<long>(t.number(r, t.require("seq")))});
      ASSERT_NE(it, by_bin.end()) << t.where(r);
      double g2 = 0, d2 = 0;
      for (const char* a : {"x", "y", "z"}) {
        const double g = t.number(r, t.require(std::string("g") + a));
        EXPECT_DOUBLE_EQ(g, truth.number(it->second, truth.require(std::string("f") + a + "_end")))
            << t.where(r);
        g2 += g * g;
        const double raw = t.number(r, t.require(a));
        d2 += (raw - g) * (raw - g);
      }
      EXPECT_NEAR(std::sqrt(g2), 1.0, 1e-12) << t.where(r);
      // The uncalibrated reading is the true force within the unit's errors (~0.035 g).
      EXPECT_LT(std::sqrt(d2), 0.1) << t.where(r);
    }
  }
}

// The AVR images under simavr instead of the host build, slowed down to what simavr keeps up
// with on a loaded machine (docs/simulator.md): every bin arrives, none lost.
TEST_F(SimScene, SimavrNodesServeBinsThroughTheBridge) {
  std::string images;
  for (const std::string& d : {std::string(PLUMB_BINARY_DIR) + "/firmware",
                               std::string(PLUMB_SOURCE_DIR) + "/build/firmware"}) {
    if (fs::exists(d + "/node-atmega8.elf") && fs::exists(d + "/boot-atmega8.elf")) {
      images = d;
      break;
    }
  }
  ASSERT_FALSE(images.empty()) << "no atmega8 images: run make firmware";
  Child sim({PLUMB_EXE, "sim", "--nodes", "3", "--simavr", images, "--speed", "0.25",
             "--bin-samples", "80", "--socket", path("a.sock")},
            path("sim.log"));
  ASSERT_TRUE(wait_for_text(path("sim.log"), "under simavr", 20s)) << slurp(path("sim.log"));
  Child bridge({PLUMB_EXE, "bridge", "--bus", "sim:" + path("a.sock"), "--listen", "127.0.0.1:0",
                "--port-file", path("port")},
               path("bridge.log"));
  ASSERT_TRUE(wait_for_text(path("port"), "\n", 10s)) << slurp(path("bridge.log"));
  const std::string port = slurp(path("port"));
  const std::string addr = "127.0.0.1:" + port.substr(0, port.find('\n'));
  ASSERT_EQ(run_plumb("daq --connect " + addr + " --nodes 3 --duration 8 --csv " + path("d.csv"),
                      path("daq.log")),
            0)
      << slurp(path("daq.log"));
  const plumb::io::CsvTable t = plumb::io::read_csv(path("d.csv"));
  // 8 s at 0.25: 2 s simulated, 20 bins of 0.1 s; allow for the start-up.
  EXPECT_GE(t.rows(), 10u) << slurp(path("daq.log"));
  EXPECT_NE(slurp(path("daq.log")).find("0 lost (gaps)"), std::string::npos)
      << slurp(path("daq.log"));
  for (size_t r = 0; r < t.rows(); ++r) {
    const double x = t.number(r, t.require("x_g")), y = t.number(r, t.require("y_g")),
                 z = t.number(r, t.require("z_g"));
    EXPECT_NEAR(std::sqrt(x * x + y * y + z * z), 1.0, 0.1) << t.where(r);
  }
}

}  // namespace
