// Acquisition: the DAQ's polling loop. Reads the bins of some nodes through a bridge, stores
// each exactly once, and reports nodes that stop answering.
//
// Per node, round-robin: a Download request (protocol/wire.h) with cursor = the seq after the
// last bin stored, which also acknowledges everything before it, so the node frees those bins
// only once they are on disk (a kill -9 of the DAQ loses nothing acknowledged; after a restart
// the cursor comes from the database). Bins come back oldest first; a jump in seq (the node's
// queue overflowed while nobody read it) is stored as a gap. A node that stays silent
// `failures_before_backoff` times in a row is reported and retried with exponential back-off;
// the other nodes keep flowing. The back-off never exceeds half the node's queue time (queue
// depth from its queue status × bin period, in host seconds): a node that comes back is read
// before its queue has overflowed for more than half of it, so it loses at most about half a
// queue of the bins it closes after its return (backoff_max_s alone, 5 s of wall-clock time,
// kept a 0.8 s queue unread for up to 5 s). A down node is probed with a queue-status request
// (a 6-byte request, a 15-byte reply; it also re-checks the cursor against storage, as at
// start-up, so a node that restarted while away is seen), not with a download, and read again
// at once when it answers. Corrupted replies (CRC errors) prove the node is alive: they
// are retried at once with fewer bins per download (halved on each CRC error, grown by one
// on each success), which keeps a noisy line moving: at 1% bad bytes a 7-bin reply (225
// bytes) arrives intact 10% of the time, a 2-bin reply 45%.
//
// Bin times: a bin carries no clock. Its end time is estimated as seq × period + offset, with
// period = n / ODR and the offset bracketed by every download that emptied the queue (its
// newest bin ended before the reply came back, and the next one after the request left, which
// an empty reply also shows);
// the estimate is the middle of the bracket, which shrinks to the host's latency. When the
// bracket becomes empty (the node's oscillator drifts against the host clock) it restarts.
//
// Scheduling: once a node's time model is known, the node is polled again just after its next
// bin is due to end (predicted end + poll_guard_s), or at once while its queue still holds
// bins; an early poll that finds nothing retries after poll_guard_s. This keeps the latency
// from a bin's end to its row in storage near one transaction, and leaves the bus free for
// other clients between bins.
//
// Throughput: a download asks for at most half the node's queue (4 of 8 bins), so a node with a
// backlog fills every reply; and a node with a backlog has its request sent while the previous
// node's reply is still on the wire or being stored (pipeline_depth 2), so the bus never waits
// for the DAQ's round trip and commit. Latency: with `stagger`, a staggered sync-start spreads
// the nodes' bin ends over the period, so their downloads do not queue behind each other.
//
//   Acquisition daq(client, storage, options);
//   while (running) daq.poll_once();        // returns the bins stored in this pass
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "daq/bridge_client.h"
#include "daq/storage.h"

namespace plumb::daq {

struct AcquisitionOptions {
  std::vector<uint8_t> nodes;
  // Per download, 1..7. The DAQ also caps it at half the queue the node reports (4 of 8): the
  // bins of a reply stay queued until the next request acknowledges them, so a node whose
  // queue is full can only offer queue - max_bins new bins to the next request (7 then 1, or
  // 4 then 4: the same bins per two transactions, but 4 + 4 keeps every reply full).
  uint8_t max_bins = protocol::kMaxBinsPerReply;
  int failures_before_backoff = 5;  // consecutive timeouts; CRC errors never count
  double backoff_initial_s = 0.25;
  // Host seconds; and never more than half the node's queue time, once that is known.
  double backoff_max_s = 5.0;
  // Pause after a pass in which no node had a bin (keeps an idle bus from being saturated by
  // empty polls; bounds the added latency).
  double idle_pause_s = 0.004;
  double poll_guard_s = 0.002;
  // Downloads kept in flight at the bridge (1 = strictly one at a time; 2 = the next node's
  // request waits in the bridge's queue while this one is on the wire or being stored, so the
  // bus does not idle for the DAQ's round trip and commit). Only nodes with a backlog (their
  // last reply was full) are sent ahead; a node never has two requests in flight.
  int pipeline_depth = 2;
  // A node whose reply was full (a backlog), with no other request of ours in flight, would
  // leave the bus idle while its bins are committed: its next request (whose cursor
  // acknowledges them) is sent held instead, travels while the commit runs, and gets its CRC,
  // which makes it take effect, only when the commit is done (BridgeClient::Submit::kHeld).
  // So one node with fsync-per-commit storage keeps the bus busy. When a commit outlasts the
  // bridge's hold limit (10 ms of bus time: a disk's slow write; a slow SD card, or the
  // simulator at high speed, every time) the request is withheld and retried, and the DAQ logs
  // it and pauses the overlap for 5 s; the third time it is off for the run, and each request
  // follows its commit, as without it. Used by run() only; poll_once() finishes every request
  // it sends.
  bool overlap_commit = true;
  // Before the first poll, spread the nodes' bin ends over the bin period with a staggered
  // multicast sync-start (docs/protocol.md): slots = the span of the node addresses, each
  // slot bin_samples / slots samples. Bins that end together queue their downloads on the
  // wire (8 one-bin downloads take 36.7 ms at 115200 baud); staggered, each has the wire to
  // itself. Off by default: a pointing setup wants its tube and hour sensors' bins
  // simultaneous, and the sync-start restarts the bins of every node in the address range.
  bool stagger = false;
  // Node seconds per host second: 1 on hardware; the simulator's speed on `plumb sim` (the
  // bridge reports it in its statistics). Bin periods are divided by it.
  double time_scale = 1.0;
  // One line per notable event (a node stops or resumes answering, a gap, a restart).
  std::function<void(const std::string&)> log;
  // Every bin once stored, in order per node.
  std::function<void(const StoredBin&)> on_bin;
  // Wall clock, seconds since 1970 (replaceable in tests).
  std::function<double()> now_unix;
};

struct NodeReport {
  uint8_t node = 0;
  bool answering = true;
  uint64_t bins = 0;        // stored by this DAQ
  uint64_t duplicates = 0;  // received again after a lost reply and ignored
  uint64_t gap_bins = 0;    // recorded as lost
  uint64_t failures = 0;    // failed requests
  std::string last_error;
};

class Acquisition {
 public:
  Acquisition(BridgeClient& client, Storage& storage, AcquisitionOptions options);

  // One round-robin pass over the nodes that are due; the number of bins newly stored.
  // kUnavailable only when storage fails (then nothing was acknowledged).
  Result<size_t> poll_once();
  // Polls until `stop()` returns true; the idle pause applies.
  Status run(const std::function<bool()>& stop);

  std::vector<NodeReport> reports() const;

 private:
  struct NodeState {
    NodeReport report;
    bool synced = false;      // cursor known
    uint16_t cursor = 0;      // next wire seq wanted
    int64_t next_seq = 0;     // unwrapped seq of `cursor`
    uint8_t request_seq = 0;  // frame seq for requests
    uint8_t max_bins = 0;     // bins per download now (adapts to CRC errors)
    int consecutive_failures = 0;
    double backoff_s = 0;
    double next_try_unix = 0;
    double down_since_unix = 0;
    // Bin time model: t_end(seq) = seq * period_s + offset
    double period_s = 0;
    double offset_lo = 0, offset_hi = 0;
    bool have_offset = false;
    double not_before_unix = 0;  // next poll when the queue was found empty
    uint8_t bins_limit = 0;      // max_bins capped at half the node's queue
    uint8_t queue_bins = 0;      // the node's queue capacity (0: not known yet)
    bool backlog = false;        // the last reply was full: more bins are waiting
  };
  // A download request sent to the bridge whose answer has not been read yet.
  struct InFlight {
    uint8_t node = 0;
    protocol::Request request;
    uint32_t id = 0;
    uint8_t request_bins = 0;  // max_bins asked for
    double sent_unix = 0;
    bool sent_exact = true;  // false: queued behind another request of ours at the bridge
    bool ahead = false;      // sent held while the previous reply's bins were committed
  };

  // One pass; with `keep_last`, the last request of a pass that found a backlog stays in
  // flight into the next pass (run() does this; poll_once() always finishes its requests).
  Result<size_t> pass(bool keep_last);
  Status sync(NodeState& s, uint8_t node);
  // The staggered sync-start (options.stagger); failures are logged, not fatal.
  void stagger_bins();
  // A download request with the node's cursor (or `cursor`), submitted to the bridge.
  Result<InFlight> begin_download(NodeState& s, uint8_t node, bool behind,
                                  std::optional<uint16_t> cursor = std::nullopt,
                                  BridgeClient::Submit how = BridgeClient::Submit::kNow);
  // Awaits the answer, stores its bins and advances the cursor. With `may_send_ahead`, a node
  // with a backlog and nothing else in flight has its next request sent held before the
  // commit and released after it (options.overlap_commit); it is left in flight_.
  Result<size_t> finish_download(NodeState& s, const InFlight& f, bool may_send_ahead = false);
  void failed(NodeState& s, uint8_t node, const Status& why);
  // The longest back-off for this node: backoff_max_s, and half its queue time once known.
  double backoff_limit_s(const NodeState& s) const;
  void succeeded(NodeState& s, uint8_t node);
  void log(const std::string& line) const;
  double now() const;

  BridgeClient& client_;
  Storage& storage_;
  AcquisitionOptions options_;
  std::map<uint8_t, NodeState> nodes_;
  std::vector<InFlight> flight_;  // oldest first; the bridge answers in this order
  bool staggered_ = false;
  Status storage_error_;  // set when the database failed: the DAQ must stop
  bool overlap_ = true;   // options.overlap_commit, until holds keep outlasting the commit
  int withheld_ = 0;      // held requests whose commit outlasted the bridge's hold
  double overlap_resume_unix_ = 0;
};

// Parses "1,2,5-7" into node addresses (1..239); kInvalidInput naming the bad item.
Result<std::vector<uint8_t>> parse_node_list(const std::string& text);

}  // namespace plumb::daq
