// The bridge's bus side: one transaction at a time on a Transport, fairly shared by clients.
//
// TransactionEngine runs a single request/reply exchange. A request frame (protocol/wire.h,
// addr first) goes on the wire as an address word and data words. A multicast request gets no
// reply: the engine waits for the frame's wire time and the protocol's settle time and answers
// kOk. Otherwise the reply is collected until it is a complete frame (ReplyAssembler: len + 6
// bytes), with three deadlines:
//   - the first byte must arrive within the request's wire time + the reply delay the
//     protocol guarantees for its command (protocol::max_reply_delay_us) + margin;
//   - each further byte within two character times + margin of the previous one;
//   - the whole exchange within the client's timeout (if it gave one).
// Protocol times are divided by the transport's speed factor (simulated bus faster than real
// time); `margin` is the host's own latency (USB adapters deliver bytes in bursts of up to the
// latency timer, 16 ms by default on FTDI; see docs/bus.md). A complete frame whose CRC fails,
// or any reply word with the 9th bit set, is kCrcError. After a failed exchange the engine
// waits until the line has been quiet for a few character times, so the tail of a late reply
// cannot corrupt the next transaction. A complete, good frame that does not answer this request
// (another address, command or seq: the late reply to an earlier one) is counted and skipped,
// and the engine keeps listening for the right one until its deadline.
//
// A held request (bridge_protocol.h) goes out without its last two bytes (the CRC); the engine
// sends them when the client's TailGate is released, or answers kWithheld if it is withdrawn or
// not released within the hold limit. The reply's deadlines start when the CRC has gone out.
//
// BusScheduler gives each client a bounded FIFO and serves the clients round-robin (one
// transaction per client per turn), on its own thread. A client that goes away loses its
// queued requests; the one in flight completes and its answer is dropped by the server.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <vector>

#include "bus/transport.h"
#include "daq/bridge_protocol.h"

namespace plumb::daq {

// Counters for one node (or the totals), since the bridge started.
struct NodeCounters {
  uint64_t transactions = 0;  // requests put on the wire
  uint64_t ok = 0;
  uint64_t timeouts = 0;
  uint64_t crc_errors = 0;
  uint64_t refused = 0;     // refused before reaching the wire (token, upgrade, malformed)
  uint64_t multicasts = 0;  // requests to the multicast address (no reply expected)
  uint64_t reply_bytes = 0;
  uint64_t stale_replies = 0;  // good frames that answered an earlier request (late), skipped
  uint64_t held = 0;           // held requests (their CRC waited for the client's release)
  uint64_t withheld = 0;       // ... whose CRC never went out (withdrawn, or released too late)
  double bus_seconds = 0;      // real time the bus spent on this node's transactions
};

struct EngineTiming {
  double margin_s = 2e-3;  // host latency allowance added to every protocol deadline
  double max_timeout_s = 2.0;
  // How long a held request's CRC waits for the client's release, in bus time (divided by the
  // transport's speed): half the 20 ms of silence after which a node drops a partial frame.
  double hold_limit_s = 10e-3;
};

// The end of a held request: released by the client when the request may take effect, or
// withdrawn. Shared by the session that receives the client's messages and the engine.
class TailGate {
 public:
  void release();
  void withdraw();
  // True once released; false when withdrawn or at `until`.
  bool wait(bus::Clock::time_point until);

 private:
  enum class State { kHeld, kReleased, kWithdrawn };
  std::mutex mutex_;
  std::condition_variable cv_;
  State state_ = State::kHeld;
};

class TransactionEngine {
 public:
  TransactionEngine(bus::Transport& transport, EngineTiming timing);

  // Runs one exchange. `frame` is a well-formed request (the server has checked it);
  // `timeout` 0 means no client limit beyond the protocol's deadlines. With a `gate`, the
  // frame's CRC waits for its release.
  BridgeAnswer execute(std::span<const uint8_t> frame, std::chrono::milliseconds timeout,
                       TailGate* gate = nullptr);

  const bus::Transport& transport() const { return transport_; }
  std::map<uint8_t, NodeCounters> counters() const;
  void count_refused(uint8_t node);

 private:
  void wait_quiet();
  bus::Transport& transport_;
  EngineTiming timing_;
  mutable std::mutex mutex_;
  std::map<uint8_t, NodeCounters> counters_;
};

class BusScheduler {
 public:
  using Done = std::function<void(BridgeAnswer)>;
  struct Job {
    uint32_t id = 0;
    std::vector<uint8_t> frame;
    std::chrono::milliseconds timeout{0};
    std::shared_ptr<TailGate> gate;  // a held request
    Done done;
  };

  BusScheduler(TransactionEngine& engine, size_t max_queue_per_client);
  ~BusScheduler();

  uint64_t add_client();
  // Drops the client's queued jobs (their `done` is never called).
  void remove_client(uint64_t client);
  // Queues a job; false (and `job` untouched) if the client's queue is full.
  bool submit(uint64_t client, Job& job);
  // Runs jobs on the calling thread until stop(); `done` is called on this thread.
  void run();
  void stop();
  size_t clients() const;

 private:
  TransactionEngine& engine_;
  size_t max_queue_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  bool stop_ = false;
  uint64_t next_client_ = 1;
  std::map<uint64_t, std::deque<Job>> queues_;
  std::deque<uint64_t> ready_;  // clients with queued jobs, in turn order
};

}  // namespace plumb::daq
