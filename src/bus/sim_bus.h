// SimBus: the simulated RS485 bus that `plumb sim` serves to one bridge over a Unix socket.
//
// It hosts N SimNodes (the host build of the node firmware fed by the sensor physics, or AVR
// images under simavr) and carries 9-bit words between them and the master with the timing of
// the wire: each word takes 11 bit times at the configured baud rate; a node's words leave when
// the node sends them (its firmware models its own reply delay); the master's and the nodes'
// words share one wire and are serialised on it (collisions are not modelled: a well-behaved master
// waits for the reply or its timeout). Simulated time runs at `speed` times real time, so tests can
// run faster than real time; timings seen by the master scale by 1/speed.
//
// Master-paced time (SimBusConfig::pace_lead_s > 0), for tests: simulated time never runs more
// than pace_lead_s simulated seconds past the master's last word (or the end of the last word
// on the wire, so a reply in flight always arrives). A master that a loaded
// machine starves, or a bus thread that was not scheduled for a while, then stops the simulated
// world (the nodes keep their queues) instead of letting the nodes' queues overflow, so what a
// test sees does not depend on the machine's load. While the master keeps talking, as a polling
// DAQ does, the clock is the real-time one above. 0 (the default) is real time, as on hardware.
//
// Faults, drawn from a seeded generator so runs repeat:
//   corrupt_word_rate  each word on the wire, in either direction, has one of its 9 bits
//                      flipped with this probability;
//   drop_reply_rate    a node's whole reply is lost with this probability;
//   vanish             a node leaves the bus for an interval (it keeps measuring, hears nothing
//                      and sends nothing), then comes back.
//
//   SimBus bus(config, std::move(nodes));
//   std::thread t([&] { bus.serve("/tmp/sim.sock"); });   // until bus.stop()
#pragma once

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "bus/word.h"
#include "core/status.h"

namespace plumb::bus {

// A word with the simulated time at which its stop bit ended.
struct TimedWord {
  double end_s = 0;
  Word word = 0;
};

// A node as the bus sees it. Called from the SimBus thread only.
class SimNode {
 public:
  virtual ~SimNode() = default;
  // The node's bus address (1..239), for fault configuration and logs.
  virtual uint8_t address() const = 0;
  // Runs the node's firmware up to simulated time `t_s` (seconds since the simulation
  // started; never decreases): sampling, binning, answering frames.
  virtual void advance_to(double t_s) = 0;
  // A word whose stop bit reached the node's UART at `end_s` (<= the last advance_to time,
  // unless the node takes words early).
  virtual void on_word(Word w, double end_s) = 0;
  // True for a node that takes each word as soon as the master has sent it, with its future
  // end_s, and keeps it until its own clock gets there (firmware::HostNode): its receive
  // interrupt then runs in the middle of a main-loop pass, as on the AVR, instead of after it.
  virtual bool takes_words_early() const { return false; }
  // The words the node has transmitted up to the last advance_to, oldest first, each stamped
  // with the end of its stop bit (the node models its own reply delay and character timing).
  virtual std::vector<TimedWord> take_output() = 0;
};

struct SimVanish {
  uint8_t address = 0;
  double start_s = 0;     // simulated time it leaves the bus
  double duration_s = 0;  // how long it stays away
};

struct SimFaults {
  double corrupt_word_rate = 0;  // [0, 1]
  double drop_reply_rate = 0;    // [0, 1]
  std::vector<SimVanish> vanish;
  uint64_t seed = 1;
};

struct SimBusConfig {
  int baud = 115200;
  double speed = 1.0;         // simulated seconds per real second (> 0)
  double node_step_s = 1e-3;  // nodes are advanced at least this often (simulated time)
  double pace_lead_s = 0;     // > 0: master-paced time (above), simulated seconds; 0: real time
  SimFaults faults;
};

struct SimBusCounters {
  uint64_t words_from_master = 0;
  uint64_t words_to_master = 0;
  uint64_t corrupted_words = 0;
  uint64_t dropped_replies = 0;
  uint64_t words_missed_while_vanished = 0;
  uint64_t master_connections = 0;
  double paused_s = 0;  // real seconds master-paced time has stood still (0 in real time)
};

class SimBus {
 public:
  SimBus(SimBusConfig config, std::vector<std::unique_ptr<SimNode>> nodes);
  ~SimBus();

  // Listens on the Unix socket `socket_path` (replacing a stale socket file) and serves one
  // master at a time until stop(). Returns kUnavailable if the socket cannot be created.
  Status serve(const std::string& socket_path);
  // Makes serve() return soon. Thread-safe.
  void stop();
  // Simulated time now, seconds since serve() started (0 before); master-paced time may stand
  // still at the bus thread's last step. Thread-safe.
  double now_s() const;
  // True once serve() listens: a master's connect succeeds from then on (the socket file
  // appears at bind(), a moment earlier, when a connect is still refused). Thread-safe.
  bool listening() const { return start_ns_.load() != 0; }
  SimBusCounters counters() const;
  // Whether `address` is off the bus at simulated time `t_s`.
  bool vanished(uint8_t address, double t_s) const;

 private:
  struct PendingWord {
    Word word;     // as the receiving end hears it (a fault may have corrupted it)
    double end_s;  // simulated time its last bit leaves the wire
  };
  void step_nodes(double t_s);
  // Simulated time from the steady clock, less the time held so far.
  double unheld_s() const;
  // The bus thread's clock: now_s(), held (in master-paced time) at pace_lead_s past the
  // master's last word or the wire's last word, the excess added to paused_ns_.
  double clock_s();
  double pace_limit_s() const {
    return std::max(last_master_s_, wire_free_s_) + config_.pace_lead_s;
  }
  // Whether master-paced time stands still now (the master has been silent for pace_lead_s).
  bool held(double t_s) const { return config_.pace_lead_s > 0 && t_s >= pace_limit_s(); }
  // Steady-clock nanoseconds of simulated time t_s (for timing marks).
  int64_t to_steady_ns(double t_s) const {
    return start_ns_.load() + paused_ns_.load() + static_cast<int64_t>(t_s / config_.speed * 1e9);
  }
  Word maybe_corrupt(Word w);
  void run_connection(int fd, int listen_fd);

  SimBusConfig config_;
  std::vector<std::unique_ptr<SimNode>> nodes_;
  std::mt19937_64 rng_;
  std::atomic<bool> stop_{false};
  std::atomic<int64_t> start_ns_{0};
  std::atomic<int64_t> paused_ns_{0};  // real time master-paced time stood still
  std::atomic<double> limit_s_{0};     // pace_limit_s() at the bus thread's last clock_s()
  double last_master_s_ = 0;           // simulated time of the master's last word (bus thread)
  mutable std::mutex counters_mutex_;
  SimBusCounters counters_;
  double wire_free_s_ = 0;
  double last_step_s_ = 0;
  int stop_pipe_[2] = {-1, -1};
};

}  // namespace plumb::bus
