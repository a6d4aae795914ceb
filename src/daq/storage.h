// Storage: the DAQ's SQLite log of bins, gaps and events (schema in docs/formats.md).
//
// One database file per acquisition, in WAL mode. Each bin is stored exactly once, keyed by
// (node, seq) where seq is the node's 16-bit sequence number unwrapped to 64 bits by the DAQ;
// inserting a bin that is already there is a no-op (a retried download returns the same bins).
// Bins lost on the node (queue overflow while nobody read it, a node restart) are recorded as
// gaps: ranges of seq that will never arrive. store() writes bins and gaps in one transaction:
// when it returns OK they are in the WAL (the default synchronous=NORMAL: in the operating
// system's cache, so they survive kill -9; power loss may roll back the last commits, which the DAQ
// then records as a "seq jump" gap on restart; synchronous=FULL: they are on the disk and survive
// power loss), and only then may the DAQ acknowledge them to the node (by advancing its download
// cursor).
//
//   auto db = Storage::open("log.db");
//   db.value()->store(bins, gaps);
//   std::optional<int64_t> last = db.value()->last_seq(3).value();   // resume after a restart
//
// Checkpoints (copying the WAL into the database file) run on a thread of the Storage's own with
// a second connection, whenever the WAL has grown past 1000 pages (StorageOptions::
// checkpoint_pages). The WAL starts again from its beginning only after a checkpoint pass that
// no commit interrupted; a pass takes about two fsyncs (0.5 ms on this project's virtual disks,
// measured; much longer on an SD card, not measured here). While commits come further apart than
// that, no store() waits for a checkpoint; when they come closer, the WAL grows to 4000 pages and
// store() runs the checkpoint itself, as SQLite would at 1000.
//
// Not thread-safe: one Storage per thread (SQLite itself serialises writers across processes;
// two DAQs may share one file, each writing its own nodes).
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "core/status.h"
#include "protocol/wire.h"

struct sqlite3;
struct sqlite3_stmt;

namespace plumb::daq {

inline constexpr int kStorageSchemaVersion = 1;

struct StoredBin {
  uint8_t node = 0;
  int64_t seq = 0;    // unwrapped sequence number (wire seq = seq mod 2^16)
  double t_unix = 0;  // estimated end of the bin, seconds since 1970 (UTC)
  // How well: the bin ended within t_unix ± this, s (the half width of the acquisition's
  // bracket, acquisition.h, or the queue's time before there is one; not stored).
  double t_half_width_s = 0;
  double received_unix = 0;  // when the DAQ received it
  protocol::Bin bin{};       // the integers as the node sent them
};

struct Gap {
  uint8_t node = 0;
  int64_t first_seq = 0;  // first missing unwrapped seq
  int64_t count = 0;      // number of bins missing (> 0)
  std::string reason;     // "queue overflow", "node restarted", ...
  double detected_unix = 0;
};

struct StorageOptions {
  // false (default): synchronous=NORMAL, survives kill -9, not power loss (SQLite's advice for
  // WAL mode; an fsync costs 0.2-0.3 ms on this project's virtual disks, measured; an SD card's is
  // much slower, not measured here). true: synchronous=FULL, an fsync per commit.
  bool synchronous_full = false;
  // WAL pages (4 KiB) at which the Storage's thread checkpoints; SQLite's own default.
  int checkpoint_pages = 1000;
};

class Storage {
 public:
  // Opens or creates the database; kUnavailable with the path and SQLite's reason on failure,
  // kInvalidInput if the file has another schema version.
  static Result<std::unique_ptr<Storage>> open(const std::string& path,
                                               StorageOptions options = {});
  ~Storage();
  Storage(const Storage&) = delete;
  Storage& operator=(const Storage&) = delete;

  // Stores bins and gaps in one transaction. Returns how many bins were new (the others were
  // already stored).
  Result<size_t> store(std::span<const StoredBin> bins, std::span<const Gap> gaps);
  // Highest stored seq of `node` (bins or gaps), nullopt if none.
  Result<std::optional<int64_t>> last_seq(uint8_t node);
  // An entry in the events table ("node 3 stopped answering", "resumed", ...).
  Status record_event(double t_unix, int node, const std::string& kind, const std::string& detail);

  // Reading back, ordered by (node, seq).
  Result<std::vector<StoredBin>> bins(std::optional<uint8_t> node = std::nullopt);
  Result<std::vector<Gap>> gaps(std::optional<uint8_t> node = std::nullopt);

  const std::string& path() const { return path_; }

  // The background checkpoints so far (none for ":memory:"); inline_runs: those the writer
  // ran itself because the WAL had reached 4 × checkpoint_pages (a writer that never pauses);
  // error: the last failure's message, empty if none (retried as the WAL grows).
  struct CheckpointStats {
    uint64_t runs = 0;       // wake-ups of the thread (each up to 8 passes)
    uint64_t completed = 0;  // ... that copied the whole WAL (it then starts again)
    uint64_t inline_runs = 0;
    std::string error;
  };
  CheckpointStats checkpoint_stats() const;

 private:
  class Checkpointer;
  Storage(sqlite3* db, std::string path);
  Status exec(const char* sql);
  Status error(const std::string& what) const;

  sqlite3* db_;
  std::string path_;
  // store()'s two INSERTs, prepared once (a download is stored every few milliseconds).
  sqlite3_stmt* insert_bin_ = nullptr;
  sqlite3_stmt* insert_gap_ = nullptr;
  std::unique_ptr<Checkpointer> checkpointer_;
};

}  // namespace plumb::daq
