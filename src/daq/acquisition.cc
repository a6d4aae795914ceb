#include "daq/acquisition.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <thread>

#include "bus/timing_marks.h"
#include "protocol/master.h"

namespace plumb::daq {
namespace {

double system_now() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

std::string seconds_text(double s) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f s", s);
  return buf;
}

// Bin period in seconds from its sample count and the ODR code in its status; 0 if unknown.
double bin_period_s(const protocol::Bin& b) {
  uint32_t mhz = protocol::odr_millihertz(static_cast<uint8_t>(protocol::bin_status_odr(b.status)));
  return mhz == 0 ? 0.0 : b.n / (mhz * 1e-3);
}

}  // namespace

Result<std::vector<uint8_t>> parse_node_list(const std::string& text) {
  std::vector<uint8_t> out;
  size_t pos = 0;
  auto bad = [&](const std::string& item) {
    return Status(StatusCode::kInvalidInput,
                  "--nodes: '" + item + "' is not a node address or range (1..239), e.g. 1,2,5-7");
  };
  while (pos <= text.size()) {
    size_t comma = text.find(',', pos);
    std::string item =
        text.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
    int lo = 0, hi = 0;
    size_t dash = item.find('-');
    std::string a = item.substr(0, dash), b = dash == std::string::npos ? a : item.substr(dash + 1);
    auto r1 = std::from_chars(a.data(), a.data() + a.size(), lo);
    auto r2 = std::from_chars(b.data(), b.data() + b.size(), hi);
    if (item.empty() || r1.ec != std::errc() || r1.ptr != a.data() + a.size() ||
        r2.ec != std::errc() || r2.ptr != b.data() + b.size() ||
        !protocol::is_node_address(static_cast<uint8_t>(lo)) || lo > 255 || hi > 255 ||
        !protocol::is_node_address(static_cast<uint8_t>(hi)) || hi < lo) {
      return bad(item);
    }
    for (int n = lo; n <= hi; ++n) {
      if (std::find(out.begin(), out.end(), n) == out.end()) out.push_back(static_cast<uint8_t>(n));
    }
    if (comma == std::string::npos) break;
    pos = comma + 1;
  }
  return out;
}

Acquisition::Acquisition(BridgeClient& client, Storage& storage, AcquisitionOptions options)
    : client_(client), storage_(storage), options_(std::move(options)) {
  PLUMB_CHECK(options_.max_bins >= 1 && options_.max_bins <= protocol::kMaxBinsPerReply);
  overlap_ = options_.overlap_commit;
  for (uint8_t n : options_.nodes) {
    nodes_[n].report.node = n;
    nodes_[n].max_bins = options_.max_bins;
    nodes_[n].bins_limit = options_.max_bins;
  }
}

void Acquisition::log(const std::string& line) const {
  if (options_.log) options_.log(line);
}

double Acquisition::now() const { return options_.now_unix ? options_.now_unix() : system_now(); }

std::vector<NodeReport> Acquisition::reports() const {
  std::vector<NodeReport> out;
  for (const auto& [n, s] : nodes_) out.push_back(s.report);
  return out;
}

void Acquisition::failed(NodeState& s, uint8_t node, const Status& why) {
  ++s.report.failures;
  s.report.last_error = why.message();
  if (client_.last_status() == BridgeStatus::kCrcError) {
    s.max_bins = static_cast<uint8_t>(std::max(1, s.max_bins / 2));
    return;  // the node is there; retry at once
  }
  ++s.consecutive_failures;
  if (s.consecutive_failures < options_.failures_before_backoff) return;
  const double limit = backoff_limit_s(s);
  s.backoff_s = std::min(limit, s.backoff_s == 0 ? options_.backoff_initial_s : 2 * s.backoff_s);
  s.next_try_unix = now() + s.backoff_s;
  if (s.report.answering) {
    s.report.answering = false;
    s.down_since_unix = now();
    log("node " + std::to_string(node) + " stopped answering: " + why.message() +
        "; retrying with back-off");
    static_cast<void>(storage_.record_event(now(), node, "down", why.message()));
  }
}

double Acquisition::backoff_limit_s(const NodeState& s) const {
  // The queue holds queue_bins × period_s of host time: a node that comes back is probed
  // within half of it, so half the queue is still free of overflow when it is read again.
  if (s.queue_bins == 0 || s.period_s <= 0) return options_.backoff_max_s;
  return std::min(options_.backoff_max_s, 0.5 * s.queue_bins * s.period_s);
}

void Acquisition::succeeded(NodeState& s, uint8_t node) {
  s.max_bins = static_cast<uint8_t>(std::min<int>(s.bins_limit, s.max_bins + 1));
  s.consecutive_failures = 0;
  s.backoff_s = 0;
  s.next_try_unix = 0;
  if (!s.report.answering) {
    s.report.answering = true;
    std::string away = seconds_text(now() - s.down_since_unix);
    log("node " + std::to_string(node) + " answers again after " + away);
    static_cast<void>(storage_.record_event(now(), node, "up", "after " + away));
  }
}

Status Acquisition::sync(NodeState& s, uint8_t node) {
  Result<protocol::ReplyFrame> r = client_.call(protocol::make_queue_status(node, s.request_seq++));
  if (!r.ok()) return r.status();
  Result<protocol::QueueStatus> q = protocol::parse_queue_status(r.value());
  if (!q.ok()) return q.status();
  s.queue_bins = q->capacity;
  s.bins_limit = static_cast<uint8_t>(std::clamp<int>(q->capacity / 2, 1, options_.max_bins));
  s.max_bins = std::min(s.max_bins, s.bins_limit);
  Result<std::optional<int64_t>> last = storage_.last_seq(node);
  if (!last.ok()) {
    storage_error_ = last.status();
    return last.status();
  }
  if (!last.value().has_value()) {
    // A new log: everything still queued on the node is ours.
    s.cursor = q->oldest_seq;
    s.next_seq = q->oldest_seq;
  } else {
    const int64_t stored = *last.value();
    const uint16_t want = static_cast<uint16_t>(stored + 1);
    // The node's queue covers [oldest, next]; `want` should lie in it (or before it: bins lost).
    if (protocol::seq_before(q->next_seq, want)) {
      // The node is behind what we stored: it restarted and counts from scratch.
      log("node " + std::to_string(node) + " restarted (its seq " + std::to_string(q->next_seq) +
          " precedes the stored " + std::to_string(want) + "); continuing after the stored bins");
      static_cast<void>(storage_.record_event(
          now(), node, "restart", "node seq went back to " + std::to_string(q->oldest_seq)));
      s.cursor = q->oldest_seq;
      s.next_seq = stored + 1;
    } else {
      s.cursor = want;
      s.next_seq = stored + 1;
    }
  }
  s.synced = true;
  return Status::Ok();
}

Result<Acquisition::InFlight> Acquisition::begin_download(NodeState& s, uint8_t node, bool behind,
                                                          std::optional<uint16_t> cursor,
                                                          BridgeClient::Submit how) {
  InFlight f;
  f.node = node;
  f.request = protocol::make_download(node, s.request_seq++, cursor.value_or(s.cursor), s.max_bins);
  f.sent_unix = now();
  f.sent_exact = !behind;
  f.request_bins = s.max_bins;
  f.ahead = how == BridgeClient::Submit::kHeld;
  bus::timing::mark(bus::timing::kClientSend);
  Result<uint32_t> id = client_.submit(f.request, 0, how);
  if (!id.ok()) return id.status();
  f.id = id.value();
  return f;
}

Result<size_t> Acquisition::finish_download(NodeState& s, const InFlight& f, bool may_send_ahead) {
  const uint8_t node = f.node;
  const double sent = f.sent_unix;
  Result<protocol::ReplyFrame> r = client_.await(f.id, f.request);
  bus::timing::mark(bus::timing::kClientAnswer);
  const double received = now();
  if (!r.ok()) return r.status();
  Result<std::vector<protocol::Bin>> bins = protocol::parse_download(r.value());
  if (!bins.ok()) return bins.status();

  std::vector<StoredBin> rows;
  std::vector<Gap> gaps;
  uint16_t cursor = s.cursor;
  int64_t next = s.next_seq;
  for (const protocol::Bin& b : bins.value()) {
    if (protocol::seq_before(b.seq, cursor)) {
      // Already acknowledged: the node should have released it. Ignore, but say so.
      ++s.report.duplicates;
      continue;
    }
    const uint16_t jump = static_cast<uint16_t>(b.seq - cursor);
    if (jump > 0) {
      gaps.push_back({node, next, jump,
                      (b.status & protocol::kBinOverflow) ? "queue overflow" : "seq jump",
                      received});
      next += jump;
    }
    StoredBin row;
    row.node = node;
    row.seq = next;
    row.received_unix = received;
    row.bin = b;
    rows.push_back(row);
    ++next;
    cursor = static_cast<uint16_t>(b.seq + 1);
  }
  // Bin times (see the header). The newest bin of a reply that emptied the queue ended within
  // (sent - period, received].
  if (rows.empty() && s.have_offset && s.period_s > 0) {
    // Nothing new: the bin `next` had not ended when the request left.
    s.offset_lo = std::max(s.offset_lo, sent - static_cast<double>(next) * s.period_s);
    if (s.offset_lo > s.offset_hi) s.have_offset = false;  // drift: start the bracket again
  }
  if (!rows.empty()) {
    double period = bin_period_s(rows.back().bin) / options_.time_scale;
    if (period > 0 && std::abs(period - s.period_s) > 1e-9) {
      s.period_s = period;
      s.have_offset = false;
    }
    const double seq_t = static_cast<double>(rows.back().seq) * s.period_s;
    if (rows.size() < f.request_bins && !f.sent_exact) {
      // Queued behind another request: when it left is not known, only when it came back.
      const double hi = received - seq_t;
      if (s.have_offset && hi >= s.offset_lo) s.offset_hi = std::min(hi, s.offset_hi);
    } else if (rows.size() < f.request_bins) {
      double lo = sent - s.period_s - seq_t, hi = received - seq_t;
      if (!s.have_offset || std::max(lo, s.offset_lo) > std::min(hi, s.offset_hi)) {
        s.offset_lo = lo;
        s.offset_hi = hi;
        s.have_offset = true;
      } else {
        s.offset_lo = std::max(lo, s.offset_lo);
        s.offset_hi = std::min(hi, s.offset_hi);
      }
    }
    const double offset = s.have_offset ? 0.5 * (s.offset_lo + s.offset_hi) : received - seq_t;
    // Without a bracket yet (the replies were full: a backlog) the newest bin ended before the
    // reply came back, by up to the queue's time.
    const double half_width = s.have_offset ? 0.5 * (s.offset_hi - s.offset_lo)
                                            : std::max<int>(1, s.queue_bins) * s.period_s;
    for (StoredBin& row : rows) {
      row.t_unix = static_cast<double>(row.seq) * s.period_s + offset;
      row.t_half_width_s = half_width;
    }
  }
  // When the next poll is worth it: at once if the reply was full (more may be queued), else
  // just after the next bin is due, or soon if the model does not predict yet.
  s.backlog = rows.size() >= f.request_bins;
  if (s.backlog) {
    s.not_before_unix = 0;
  } else if (s.have_offset && s.period_s > 0) {
    const double offset = 0.5 * (s.offset_lo + s.offset_hi);
    const double due = static_cast<double>(rows.empty() ? s.next_seq : next) * s.period_s + offset +
                       options_.poll_guard_s;
    s.not_before_unix = std::max(due, received + options_.poll_guard_s);
  } else {
    s.not_before_unix = received + options_.poll_guard_s;
  }
  if (rows.empty() && gaps.empty()) return size_t{0};  // nothing to store or acknowledge
  // The next request, acknowledging these bins, travels while they are committed; its CRC
  // (which makes the node act on it) goes out only once they are on disk.
  std::optional<InFlight> ahead;
  if (may_send_ahead && overlap_ && s.backlog && flight_.empty() && now() >= overlap_resume_unix_) {
    Result<InFlight> g = begin_download(s, node, true, cursor, BridgeClient::Submit::kHeld);
    if (g.ok()) ahead = std::move(g.value());
  }
  Result<size_t> added = storage_.store(rows, gaps);
  bus::timing::mark(bus::timing::kClientStored);
  if (ahead) {
    // Withdrawn, the request never takes effect: the bins stay on the node.
    static_cast<void>(added.ok() ? client_.release(ahead->id) : client_.withdraw(ahead->id));
    flight_.push_back(std::move(*ahead));
  }
  if (!added.ok()) {  // cursor not advanced: nothing acknowledged
    storage_error_ = added.status();
    return added;
  }
  s.report.duplicates += rows.size() - added.value();
  for (const Gap& g : gaps) {
    s.report.gap_bins += static_cast<uint64_t>(g.count);
    log("node " + std::to_string(node) + ": " + std::to_string(g.count) + " bins lost (" +
        g.reason + "), seq " + std::to_string(g.first_seq) + ".." +
        std::to_string(g.first_seq + g.count - 1));
  }
  s.cursor = cursor;
  s.next_seq = next;
  s.report.bins += added.value();
  if (options_.on_bin) {
    for (const StoredBin& row : rows) options_.on_bin(row);
  }
  return added.value();
}

Result<size_t> Acquisition::poll_once() { return pass(false); }

void Acquisition::stagger_bins() {
  staggered_ = true;
  if (nodes_.empty()) return;
  // The bin length from the nodes' configuration (the first that answers; they should agree).
  int bin_samples = 0;
  uint8_t seq = 0;
  for (auto& [node, s] : nodes_) {
    Result<protocol::ReplyFrame> r = client_.call(protocol::make_get_config(node, s.request_seq++));
    Result<protocol::Config> c =
        r.ok() ? protocol::parse_config(r.value()) : Result<protocol::Config>(r.status());
    if (!c.ok()) {
      log("stagger: node " + std::to_string(node) + ": " + c.status().message());
      continue;
    }
    if (bin_samples == 0) {
      bin_samples = c->bin_samples;
      seq = s.request_seq;
    } else if (c->bin_samples != bin_samples) {
      log("stagger: node " + std::to_string(node) + " has " + std::to_string(c->bin_samples) +
          "-sample bins, not " + std::to_string(bin_samples) + "; its phase will drift");
    }
  }
  if (bin_samples == 0) {
    log("stagger: no node told its bin length; bins not staggered");
    return;
  }
  const uint8_t first = nodes_.begin()->first, last = nodes_.rbegin()->first;
  protocol::SyncStartRequest req;
  req.first = first;
  req.slots = static_cast<uint8_t>(last - first + 1);
  req.slot_samples = static_cast<uint16_t>(std::max(1, bin_samples / req.slots));
  Result<protocol::ReplyFrame> r = client_.call(protocol::make_sync_start(seq, req));
  if (!r.ok()) {
    log("stagger: " + r.status().message());
    return;
  }
  // Every node's bins restart at a new phase: their time models start again.
  for (auto& [node, s] : nodes_) {
    s.have_offset = false;
    s.not_before_unix = 0;
  }
  const std::string what = "bins of nodes " + std::to_string(first) + ".." + std::to_string(last) +
                           " staggered by " + std::to_string(req.slot_samples) +
                           " samples per address";
  log(what);
  static_cast<void>(storage_.record_event(now(), 0, "stagger", what));
}

Result<size_t> Acquisition::pass(bool keep_last) {
  if (options_.stagger && !staggered_) stagger_bins();
  size_t total = 0;
  bool any_full = false;
  double earliest = now() + options_.idle_pause_s;
  std::vector<InFlight>& flight = flight_;
  // Reads the oldest answer, stores its bins; false only when storage failed. With `ahead`
  // (run() only), the node's next request may be sent held during the commit.
  auto finish_oldest = [&](bool ahead) -> bool {
    InFlight f = std::move(flight.front());
    flight.erase(flight.begin());
    NodeState& s = nodes_[f.node];
    Result<size_t> n = finish_download(s, f, ahead && keep_last);
    if (!n.ok()) {
      if (!storage_error_.ok()) return false;
      if (f.ahead && client_.last_status() == BridgeStatus::kWithheld) {
        // The commit outlasted the bridge's hold: not the node's fault. Its cursor is right
        // (the bins were stored). A disk's rare slow write pauses the overlap for a while;
        // the third time it is off for the run (a slow disk, or a simulator too fast for it).
        constexpr int kWithheldForGood = 3;
        constexpr double kPause_s = 5.0;
        const bool for_good = ++withheld_ >= kWithheldForGood;
        if (for_good) overlap_ = false;
        overlap_resume_unix_ = now() + kPause_s;
        log("node " + std::to_string(f.node) +
            ": a commit took longer than the bridge's hold limit (" + n.status().message() +
            "); requests follow their commits " +
            (for_good ? std::string("for the rest of the run")
                      : "for " + std::to_string(static_cast<int>(kPause_s)) + " s"));
        return true;
      }
      failed(s, f.node, n.status());
      return true;
    }
    succeeded(s, f.node);
    total += n.value();
    if (s.backlog) any_full = true;
    return true;
  };
  // Finishes the requests in flight; with `ahead`, only those in flight now (one sent ahead
  // meanwhile stays in flight).
  auto drain = [&](bool ahead) -> bool {
    for (size_t n = ahead ? flight.size() : SIZE_MAX; n > 0 && !flight.empty(); --n) {
      if (!finish_oldest(ahead)) return false;
    }
    return true;
  };
  const size_t depth = static_cast<size_t>(std::max(1, options_.pipeline_depth));
  for (auto& [node, s] : nodes_) {
    if (s.next_try_unix > 0 && now() < s.next_try_unix) {
      earliest = std::min(earliest, s.next_try_unix);
      continue;
    }
    if (s.not_before_unix > 0 && now() < s.not_before_unix) {
      earliest = std::min(earliest, s.not_before_unix);
      continue;
    }
    // Only a node with a backlog goes ahead of an unanswered request: its reply will be full,
    // so not knowing when its request reached the wire costs the time model nothing. A node
    // never has two requests in flight.
    const auto my = std::find_if(flight.begin(), flight.end(),
                                 [&, n = node](const InFlight& f) { return f.node == n; });
    if (my != flight.end() && my->ahead) {
      // Its next download was sent during the last commit: finish everything up to it (it may
      // send the one after ahead in turn).
      for (bool last = false; !last && !flight.empty();) {
        last = flight.front().node == node && flight.front().ahead;
        if (!finish_oldest(last)) return storage_error_;
      }
      continue;
    }
    const bool mine = my != flight.end();
    if (!s.synced || !s.backlog || mine) {
      if (!drain(false)) return storage_error_;
    }
    // A node that stopped answering is probed with its queue status (sync: a short request
    // and reply), not with a download; the cursor is checked against storage again, since the
    // node may have restarted while it was away. When it answers it is read at once.
    if (!s.report.answering) s.synced = false;
    if (!s.synced) {
      if (Status st = sync(s, node); !st.ok()) {
        if (!storage_error_.ok()) return storage_error_;
        failed(s, node, st);
        continue;
      }
      if (!s.report.answering) succeeded(s, node);
    }
    Result<InFlight> f = begin_download(s, node, !flight.empty());
    if (!f.ok()) {
      failed(s, node, f.status());
      continue;
    }
    flight.push_back(std::move(f.value()));
    while (flight.size() >= depth) {
      if (!finish_oldest(false)) return storage_error_;
    }
  }
  // Leave the last request in flight if the next pass will have work at once (a backlog).
  if (!(keep_last && any_full && flight.size() == 1 && nodes_.size() > 1)) {
    if (!drain(keep_last)) return storage_error_;
  }
  if (total == 0 && !any_full) {
    const double wait_s = earliest - now();
    if (wait_s > 0) std::this_thread::sleep_for(std::chrono::duration<double>(wait_s));
  }
  return total;
}

Status Acquisition::run(const std::function<bool()>& stop) {
  while (!stop()) {
    Result<size_t> n = pass(true);
    if (!n.ok()) return n.status();
  }
  // Finish what is still in flight (its bins are stored, then acknowledged by nobody: the
  // next run's cursor comes from the database).
  while (!flight_.empty()) {
    InFlight f = std::move(flight_.front());
    flight_.erase(flight_.begin());
    NodeState& s = nodes_[f.node];
    Result<size_t> n = finish_download(s, f);
    if (!n.ok() && !storage_error_.ok()) return storage_error_;
    if (n.ok()) succeeded(s, f.node);
  }
  return Status::Ok();
}

}  // namespace plumb::daq
