// Figures for `make bench`: bus capacity, storage latency and bridge throughput, all in real
// time on a simulated bus of firmware nodes at 115200 baud (in this process: plumb sim's bus
// on a Unix socket, the bridge on a loopback port, DAQ threads with their own SQLite files).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <numeric>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "bus/timing_marks.h"
#include "daq/acquisition.h"
#include "daq/bridge_client.h"
#include "daq/daq_test_support.h"
#include "daq/storage.h"
#include "protocol/master.h"

namespace plumb::daq {
namespace {

using testing::SimRig;
using testing::wall_unix;
constexpr int kBaud = 115200;

bus::SimBusConfig real_time_bus() {
  bus::SimBusConfig c;
  c.baud = kBaud;
  c.speed = 1.0;
  return c;
}

// Bins per second the wire can carry with 7-bin downloads and no idle time:
// request 6 + 3 bytes, reply 6 + 2 + 7 x 31 bytes, 11 bits per byte.
double theoretical_bins_per_s() {
  const double chars = protocol::frame_size(protocol::kDownloadRequestSize) +
                       protocol::frame_size(protocol::download_reply_size(7));
  return 7.0 / (chars * 11.0 / kBaud);
}

struct DaqRun {
  double bins_per_s = 0;
  std::vector<double> latency_s;
  uint64_t gap_bins = 0;
  uint64_t failures = 0;
  std::string last_error;
};

// `daqs` DAQ threads share the nodes round-robin; counts bins stored in [warmup, warmup+window].
DaqRun run_daqs(SimRig& rig, const std::vector<uint8_t>& nodes, int daqs, double window_s,
                bool sync_full, bool measure_latency, bool stagger = false, bool overlap = true) {
  const double warmup_s = 1.0;
  std::atomic<bool> stop{false};
  std::atomic<uint64_t> counted{0};
  std::mutex mutex;
  DaqRun out;
  const double t0 = wall_unix();
  std::vector<std::thread> threads;
  std::vector<std::string> paths;
  for (int d = 0; d < daqs; ++d) {
    std::vector<uint8_t> mine;
    for (size_t i = d; i < nodes.size(); i += daqs) mine.push_back(nodes[i]);
    paths.push_back(testing::temp_path("bench") + ".db");
    threads.emplace_back([&, mine, path = paths.back()] {
      auto client = BridgeClient::connect(rig.address());
      auto db = Storage::open(path, {.synchronous_full = sync_full});
      PLUMB_CHECK(client.ok() && db.ok());
      AcquisitionOptions o;
      o.nodes = mine;
      o.stagger = stagger;
      o.overlap_commit = overlap;
      o.on_bin = [&](const StoredBin& b) {
        double now = wall_unix();
        if (now - t0 < warmup_s || now - t0 > warmup_s + window_s) return;
        ++counted;
        if (measure_latency) {
          std::lock_guard<std::mutex> lock(mutex);
          out.latency_s.push_back(now);  // converted below, once the truth is known
          out.latency_s.push_back(b.node);
          out.latency_s.push_back(b.bin.seq);
        }
      };
      Acquisition a(*client.value(), *db.value(), o);
      static_cast<void>(a.run([&] { return stop.load(); }));
      std::lock_guard<std::mutex> lock(mutex);
      for (const NodeReport& r : a.reports()) {
        out.gap_bins += r.gap_bins;
        out.failures += r.failures;
        if (!r.last_error.empty()) out.last_error = r.last_error;
      }
    });
  }
  std::this_thread::sleep_for(std::chrono::duration<double>(warmup_s + window_s + 0.2));
  stop = true;
  for (auto& t : threads) t.join();
  for (const auto& p : paths) {
    std::filesystem::remove(p);
    std::filesystem::remove(p + "-wal");
    std::filesystem::remove(p + "-shm");
  }
  out.bins_per_s = static_cast<double>(counted.load()) / window_s;
  if (measure_latency) {
    // A bin ends at the wall time that corresponds to its simulated closing time. The bus maps
    // simulated to wall time by a fixed offset; its best estimate is the smallest observed
    // (wall stamp - simulated time), since the stamps lag the true instant by >= 0.
    auto truth = rig.truth();
    double offset = 1e300;
    for (auto& [node, bins] : truth) {
      for (auto& [seq, t] : bins) offset = std::min(offset, t.t_wall_unix - t.t_sim_s);
    }
    std::vector<double> lat;
    for (size_t i = 0; i + 2 < out.latency_s.size(); i += 3) {
      auto& tn = truth[static_cast<uint8_t>(out.latency_s[i + 1])];
      auto it = tn.find(static_cast<uint16_t>(out.latency_s[i + 2]));
      if (it != tn.end()) lat.push_back(out.latency_s[i] - (it->second.t_sim_s + offset));
    }
    out.latency_s = lat;
  }
  return out;
}

// Where the time of a transaction goes (one node, one DAQ: one transaction at a time).
void print_breakdown() {
  const bus::timing::Breakdown b = bus::timing::breakdown();
  std::printf("    per transaction (mean of %lld), ms:", static_cast<long long>(b.transactions));
  for (int i = 0; i < bus::timing::kMarkCount; ++i) {
    std::printf("%s %s %.3f", i % 3 == 0 ? "\n     " : ";", bus::timing::interval_name(i).c_str(),
                b.intervals_ms[i]);
  }
  std::printf("\n    request sent -> bins stored %.3f ms\n", b.send_to_stored_ms);
}

// With `overlap` off each request waits for the previous commit (AcquisitionOptions::
// overlap_commit); only then is one transaction at a time, as the breakdown needs.
void capacity(int node_count, uint16_t bin_samples, int daqs, bool sync_full, bool overlap = true,
              bool breakdown = false) {
  std::vector<uint8_t> nodes;
  for (int i = 1; i <= node_count; ++i) nodes.push_back(static_cast<uint8_t>(i));
  SimRig rig(nodes, real_time_bus(), {}, bin_samples);
  bus::timing::reset();
  bus::timing::enable(breakdown && !overlap);
  DaqRun r = run_daqs(rig, nodes, daqs, 4.0, sync_full, false, false, overlap);
  bus::timing::enable(false);
  const double offered = node_count * 800.0 / bin_samples;
  std::printf(
      "  %2d nodes x %5.1f bins/s (offered %5.0f/s), %d DAQ%s, sync=%s%s: %6.1f bins/s = "
      "%5.1f%% of capacity\n",
      node_count, 800.0 / bin_samples, offered, daqs, daqs > 1 ? "s" : " ",
      sync_full ? "full  " : "normal", overlap ? "" : ", no overlap", r.bins_per_s,
      100.0 * r.bins_per_s / theoretical_bins_per_s());
  if (overlap && node_count == 1) {
    // How many requests travelled held during a commit, and whether any release came late.
    auto c = BridgeClient::connect(rig.address());
    Result<std::string> st = c.ok() ? c.value()->statistics() : Result<std::string>(c.status());
    if (st.ok()) {
      const nlohmann::json j = nlohmann::json::parse(st.value(), nullptr, false);
      if (j.contains("nodes") && j["nodes"].contains("1")) {
        const auto& n = j["nodes"]["1"];
        std::printf("    %llu of %llu requests sent held during the commit, %llu withheld\n",
                    n.value("held", 0ull), n.value("transactions", 0ull),
                    n.value("withheld", 0ull));
      }
    }
  }
  if (r.failures > 0) {
    std::printf("    %llu failed requests, e.g. %s\n", static_cast<unsigned long long>(r.failures),
                r.last_error.c_str());
  }
  if (breakdown) print_breakdown();
}

enum class Phases { kAligned, kRandom, kDaqStaggers };

void latency(Phases phases, bool sync_full) {
  std::vector<uint8_t> nodes = {1, 2, 3, 4, 5, 6, 7, 8};
  std::vector<double> power_on;
  if (phases == Phases::kRandom) {
    // Nodes powered at random instants within a bin period (seeded: the same every run).
    std::mt19937_64 rng(20261212);
    std::uniform_real_distribution<double> u(0.0, 0.1);
    for (size_t i = 0; i < nodes.size(); ++i) power_on.push_back(u(rng));
  }
  SimRig rig(nodes, real_time_bus(), {}, 80, power_on);
  DaqRun r = run_daqs(rig, nodes, 1, 8.0, sync_full, true, phases == Phases::kDaqStaggers);
  std::vector<double>& v = r.latency_s;
  std::sort(v.begin(), v.end());
  if (v.empty()) {
    std::printf("  no bins measured\n");
    return;
  }
  auto pct = [&](double p) { return v[static_cast<size_t>(p * (v.size() - 1))] * 1e3; };
  double mean = std::accumulate(v.begin(), v.end(), 0.0) / v.size() * 1e3;
  const char* what = phases == Phases::kAligned  ? "bins end together, no stagger"
                     : phases == Phases::kRandom ? "bins at random phases"
                                                 : "bins end together, DAQ --stagger";
  std::printf(
      "  8 nodes x 10 Hz (%s), one DAQ, sync=%s: %zu bins, %.1f bins/s; latency mean "
      "%.1f ms, median %.1f, p95 %.1f, p99 %.1f, max %.1f ms (target <= 20 ms)\n",
      what, sync_full ? "full" : "normal", v.size(), r.bins_per_s, mean, pct(0.5), pct(0.95),
      pct(0.99), v.back() * 1e3);
}

void bridge_throughput() {
  std::vector<uint8_t> nodes = {1, 2, 3, 4, 5, 6, 7, 8};
  SimRig rig(nodes, real_time_bus(), {}, 80);
  const int clients = 16;
  const double window_s = 4.0;
  std::atomic<bool> stop{false};
  std::vector<uint64_t> done(clients, 0), failed(clients, 0);
  std::vector<std::thread> threads;
  for (int c = 0; c < clients; ++c) {
    threads.emplace_back([&, c] {
      auto client = BridgeClient::connect(rig.address());
      PLUMB_CHECK(client.ok());
      uint8_t seq = 0;
      for (int i = 0; !stop; ++i) {
        uint8_t node = nodes[(c + i) % nodes.size()];
        auto r = client.value()->call(protocol::make_queue_status(node, seq++));
        (r.ok() ? done : failed)[c]++;
      }
    });
  }
  std::this_thread::sleep_for(std::chrono::duration<double>(window_s));
  stop = true;
  for (auto& t : threads) t.join();
  uint64_t total = std::accumulate(done.begin(), done.end(), uint64_t{0});
  uint64_t fails = std::accumulate(failed.begin(), failed.end(), uint64_t{0});
  auto [mn, mx] = std::minmax_element(done.begin(), done.end());
  // queue-status: request 6 bytes, reply 6 + 1 + 8 bytes.
  const double wire_per_s =
      kBaud / 11.0 /
      (protocol::frame_size(0) + protocol::frame_size(1 + protocol::kQueueStatusSize));
  std::printf(
      "  16 clients, queue-status to 8 nodes: %.1f transactions/s (wire limit %.1f/s: "
      "%.1f%%), %llu failed; per client min %llu, max %llu in %.0f s\n",
      total / window_s, wire_per_s, 100.0 * total / window_s / wire_per_s,
      static_cast<unsigned long long>(fails), static_cast<unsigned long long>(*mn),
      static_cast<unsigned long long>(*mx), window_s);
}

// Time of one store() of a 4-bin download (what a saturated node's commit costs the DAQ),
// over enough commits to take in several WAL checkpoints (every 1000 pages), 5 ms apart (a
// saturated node's DAQ commits every 14 ms) so that they run on the storage's thread.
void storage_commit(bool sync_full) {
  auto db =
      Storage::open(testing::temp_path("bench-storage") + ".db", {.synchronous_full = sync_full});
  PLUMB_CHECK(db.ok());
  constexpr int kCommits = 2000;
  std::vector<double> ms;
  std::vector<StoredBin> bins(4);
  for (int k = 0; k < kCommits; ++k) {
    for (size_t i = 0; i < bins.size(); ++i) {
      bins[i].node = 1;
      bins[i].seq = 4 * k + static_cast<int64_t>(i);
      bins[i].t_unix = wall_unix();
      bins[i].bin.n = 80;
    }
    const double t = wall_unix();
    PLUMB_CHECK(db.value()->store(bins, {}).ok());
    ms.push_back((wall_unix() - t) * 1e3);
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  const Storage::CheckpointStats cs = db.value()->checkpoint_stats();
  const std::string path = db.value()->path();
  db.value().reset();
  std::remove(path.c_str());
  std::remove((path + "-wal").c_str());
  std::remove((path + "-shm").c_str());
  const double mean = std::accumulate(ms.begin(), ms.end(), 0.0) / static_cast<double>(ms.size());
  std::sort(ms.begin(), ms.end());
  auto q = [&](double p) {
    return ms[static_cast<size_t>(p * static_cast<double>(ms.size() - 1))];
  };
  std::printf(
      "  sync=%-6s: %d commits of 4 bins, ms: mean %.3f, median %.3f, p90 %.3f, p99 %.3f, "
      "max %.3f; checkpoints on the storage's thread %llu (%llu finished), in a commit %llu\n",
      sync_full ? "full" : "normal", kCommits, mean, q(0.5), q(0.9), q(0.99), ms.back(),
      static_cast<unsigned long long>(cs.runs), static_cast<unsigned long long>(cs.completed),
      static_cast<unsigned long long>(cs.inline_runs));
}

}  // namespace
}  // namespace plumb::daq

// `daq_bench [storage|capacity|latency|bridge]` runs one section; no argument runs all.
int main(int argc, char** argv) {
  using namespace plumb::daq;
  const std::string only = argc > 1 ? argv[1] : "";
  auto want = [&](const char* section) { return only.empty() || only == section; };
  const double chars = plumb::protocol::frame_size(plumb::protocol::kDownloadRequestSize) +
                       plumb::protocol::frame_size(plumb::protocol::download_reply_size(7));
  std::printf("daq_bench: simulated bus of firmware nodes, 115200 baud, real time\n");
  std::printf(
      "capacity: a 7-bin download is %.0f + %.0f bytes = %.0f chars x 11 bits = %.2f ms "
      "-> %.1f bins/s (payload alone, 31 bytes/bin: %.1f bins/s)\n",
      static_cast<double>(plumb::protocol::frame_size(plumb::protocol::kDownloadRequestSize)),
      static_cast<double>(plumb::protocol::frame_size(plumb::protocol::download_reply_size(7))),
      chars, chars * 11.0 / kBaud * 1e3, theoretical_bins_per_s(),
      kBaud / 11.0 / plumb::protocol::kBinSize);
  if (want("storage")) {
    std::printf("storage: one DAQ commit (Storage::store) on this disk\n");
    storage_commit(true);
    storage_commit(false);
  }
  if (want("capacity")) {
    // Offered load twice the capacity, so that every queue is full when it is polled.
    // plumb daq's default storage (sync=normal) first, then an fsync per commit (--sync full).
    capacity(1, 1, 1, false);
    capacity(1, 1, 1, false, false, true);
    capacity(8, 8, 1, false);
    capacity(8, 8, 8, false);
    capacity(32, 32, 1, false);
    capacity(32, 32, 8, false);
    capacity(1, 1, 1, true);
    capacity(1, 1, 1, true, false, true);
    capacity(8, 8, 1, true);
    capacity(32, 32, 1, true);
  }
  if (want("latency")) {
    std::printf("latency (end of a bin to its row committed in storage):\n");
    // 8 one-bin downloads back to back: the k-th waits for k of them.
    const double one_bin_s =
        (plumb::protocol::frame_size(plumb::protocol::kDownloadRequestSize) +
         plumb::protocol::frame_size(plumb::protocol::download_reply_size(1))) *
        11.0 / kBaud;
    std::printf(
        "  bound when 8 bins end together: a 1-bin download is %.0f + %.0f chars = %.2f ms, 8 "
        "back to back %.1f ms; the k-th waits k of them: mean >= %.1f ms, max >= %.1f ms\n",
        static_cast<double>(plumb::protocol::frame_size(plumb::protocol::kDownloadRequestSize)),
        static_cast<double>(plumb::protocol::frame_size(plumb::protocol::download_reply_size(1))),
        one_bin_s * 1e3, 8 * one_bin_s * 1e3, 4.5 * one_bin_s * 1e3, 8 * one_bin_s * 1e3);
    latency(Phases::kAligned, false);
    latency(Phases::kRandom, false);
    latency(Phases::kDaqStaggers, false);
    latency(Phases::kDaqStaggers, true);
  }
  if (want("bridge")) {
    std::printf("bridge throughput:\n");
    bridge_throughput();
  }
  return 0;
}
