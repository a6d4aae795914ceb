#include "daq/storage.h"

#include <sqlite3.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "protocol/master.h"

namespace plumb::daq {
namespace {

const char* const kSchema = R"sql(
CREATE TABLE IF NOT EXISTS meta (
  key   TEXT PRIMARY KEY,
  value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS bins (
  node          INTEGER NOT NULL,
  seq           INTEGER NOT NULL,
  wire_seq      INTEGER NOT NULL,
  t_unix        REAL    NOT NULL,
  received_unix REAL    NOT NULL,
  n             INTEGER NOT NULL,
  sum_x INTEGER NOT NULL, sum_y INTEGER NOT NULL, sum_z INTEGER NOT NULL,
  sumsq_x INTEGER NOT NULL, sumsq_y INTEGER NOT NULL, sumsq_z INTEGER NOT NULL,
  mean_x_g REAL, mean_y_g REAL, mean_z_g REAL,
  sd_x_g REAL, sd_y_g REAL, sd_z_g REAL,
  temp_lo_c REAL, temp_hi_c REAL,
  temp_lo_raw INTEGER NOT NULL, temp_hi_raw INTEGER NOT NULL,
  status INTEGER NOT NULL,
  PRIMARY KEY (node, seq)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS gaps (
  node          INTEGER NOT NULL,
  first_seq     INTEGER NOT NULL,
  count         INTEGER NOT NULL,
  reason        TEXT    NOT NULL,
  detected_unix REAL    NOT NULL,
  PRIMARY KEY (node, first_seq)
);
CREATE TABLE IF NOT EXISTS events (
  id     INTEGER PRIMARY KEY,
  t_unix REAL NOT NULL,
  node   INTEGER,
  kind   TEXT NOT NULL,
  detail TEXT NOT NULL
);
)sql";

// Finalises a prepared statement on scope exit.
struct Stmt {
  sqlite3_stmt* s = nullptr;
  ~Stmt() { sqlite3_finalize(s); }
};

void bind_real_or_null(sqlite3_stmt* s, int i, double v) {
  if (std::isfinite(v)) {
    sqlite3_bind_double(s, i, v);
  } else {
    sqlite3_bind_null(s, i);
  }
}

}  // namespace

// The writer's WAL hook wakes the thread; it runs a PASSIVE checkpoint on its own connection,
// which copies what no reader still needs while the writer goes on appending to the WAL. The
// next commit after a complete checkpoint starts the WAL from its beginning again.
class Storage::Checkpointer {
 public:
  // A writer that never pauses leaves the thread no moment to finish a checkpoint, and the WAL
  // starts again from its beginning only after one has finished: at 4 × `pages` the writer
  // checkpoints itself, as SQLite would.
  Checkpointer(sqlite3* db, int pages)
      : db_(db), pages_(pages), inline_pages_(4 * pages), thread_([this] { run(); }) {}
  ~Checkpointer() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    wake_.notify_one();
    thread_.join();
    sqlite3_close(db_);
  }

  static int on_commit(void* self, sqlite3* writer, const char* name, int wal_pages) {
    auto* c = static_cast<Checkpointer*>(self);
    if (wal_pages >= c->inline_pages_) {
      const int rc =
          sqlite3_wal_checkpoint_v2(writer, name, SQLITE_CHECKPOINT_PASSIVE, nullptr, nullptr);
      std::lock_guard<std::mutex> lock(c->mutex_);
      ++c->stats_.inline_runs;
      // Busy: the thread's checkpoint is running; it or the next commit carries on.
      if (rc != SQLITE_OK && rc != SQLITE_BUSY) c->stats_.error = sqlite3_errmsg(writer);
    } else if (wal_pages >= c->pages_) {
      {
        std::lock_guard<std::mutex> lock(c->mutex_);
        c->due_ = true;
      }
      c->wake_.notify_one();
    }
    return SQLITE_OK;
  }

  CheckpointStats stats() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return stats_;
  }

 private:
  void run() {
    std::unique_lock<std::mutex> lock(mutex_);
    while (true) {
      wake_.wait(lock, [&] { return due_ || stop_; });
      if (stop_) return;
      due_ = false;
      lock.unlock();
      // Frames committed while a checkpoint runs are left for the next one: a few passes catch
      // up with a writer that pauses between commits.
      int rc = SQLITE_OK, passes = 0, log = 0, done = 0;
      do {
        rc = sqlite3_wal_checkpoint_v2(db_, nullptr, SQLITE_CHECKPOINT_PASSIVE, &log, &done);
      } while (rc == SQLITE_OK && done < log && ++passes < 8);
      std::string why = rc == SQLITE_OK || rc == SQLITE_BUSY ? "" : sqlite3_errmsg(db_);
      // log < 0: this connection does not see the WAL (it never read the database).
      if (rc == SQLITE_OK && log < 0) why = "the checkpoint connection does not see the WAL";
      lock.lock();
      ++stats_.runs;
      if (rc == SQLITE_OK && log > 0 && done == log) ++stats_.completed;
      if (!why.empty()) stats_.error = why;
      // At most 50 a second while a reader keeps the checkpoints from finishing.
      wake_.wait_for(lock, std::chrono::milliseconds(20), [&] { return stop_; });
    }
  }

  sqlite3* db_;
  const int pages_;
  const int inline_pages_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  bool due_ = false;
  bool stop_ = false;
  CheckpointStats stats_;
  std::thread thread_;  // last: starts once the rest is initialised
};

Storage::Storage(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}

Storage::CheckpointStats Storage::checkpoint_stats() const {
  return checkpointer_ ? checkpointer_->stats() : CheckpointStats{};
}

Storage::~Storage() {
  if (checkpointer_) {
    sqlite3_wal_hook(db_, nullptr, nullptr);
    checkpointer_.reset();  // before db_ closes, so that db_'s close checkpoints the rest
  }
  sqlite3_finalize(insert_bin_);
  sqlite3_finalize(insert_gap_);
  sqlite3_close(db_);
}

Status Storage::error(const std::string& what) const {
  return Status(StatusCode::kUnavailable,
                path_ + ": " + what + ": " + sqlite3_errmsg(db_) +
                    "; check the disk and that no other program holds the file");
}

Status Storage::exec(const char* sql) {
  char* msg = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &msg) != SQLITE_OK) {
    std::string text = msg ? msg : "?";
    sqlite3_free(msg);
    return Status(StatusCode::kUnavailable, path_ + ": " + text);
  }
  return Status::Ok();
}

Result<std::unique_ptr<Storage>> Storage::open(const std::string& path, StorageOptions options) {
  sqlite3* db = nullptr;
  int rc =
      sqlite3_open_v2(path.c_str(), &db,
                      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX, nullptr);
  if (rc != SQLITE_OK) {
    std::string why = db ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    return Status(StatusCode::kUnavailable, "cannot open database " + path + ": " + why);
  }
  std::unique_ptr<Storage> s(new Storage(db, path));
  sqlite3_busy_timeout(db, 5000);
  if (Status st = s->exec("PRAGMA journal_mode=WAL;"); !st.ok()) return st;
  if (Status st = s->exec(options.synchronous_full ? "PRAGMA synchronous=FULL;"
                                                   : "PRAGMA synchronous=NORMAL;");
      !st.ok()) {
    return st;
  }
  // After a WAL has grown (a writer that never paused), keep no more of it than the
  // checkpoint threshold once it starts again.
  const std::string limit =
      "PRAGMA journal_size_limit=" + std::to_string(std::max(1, options.checkpoint_pages) * 4096) +
      ";";
  if (Status st = s->exec(limit.c_str()); !st.ok()) return st;
  if (Status st = s->exec(kSchema); !st.ok()) return st;
  Stmt q;
  sqlite3_prepare_v2(db, "SELECT value FROM meta WHERE key='schema_version'", -1, &q.s, nullptr);
  if (sqlite3_step(q.s) == SQLITE_ROW) {
    int v = sqlite3_column_int(q.s, 0);
    if (v != kStorageSchemaVersion) {
      return Status(StatusCode::kInvalidInput,
                    path + ": schema version " + std::to_string(v) + ", this plumb writes " +
                        std::to_string(kStorageSchemaVersion) + "; use a new --out file");
    }
  } else {
    std::string sql = "INSERT OR IGNORE INTO meta VALUES ('schema_version', '" +
                      std::to_string(kStorageSchemaVersion) + "');";
    if (Status st = s->exec(sql.c_str()); !st.ok()) return st;
  }
  if (path != ":memory:" && !path.empty()) {
    sqlite3* cp = nullptr;
    if (sqlite3_open_v2(path.c_str(), &cp, SQLITE_OPEN_READWRITE | SQLITE_OPEN_FULLMUTEX,
                        nullptr) != SQLITE_OK) {
      std::string why = cp ? sqlite3_errmsg(cp) : "out of memory";
      sqlite3_close(cp);
      return Status(StatusCode::kUnavailable,
                    "cannot open database " + path + " for its checkpoints: " + why);
    }
    sqlite3_busy_timeout(cp, 1000);
    // The checkpoint's fsyncs follow the connection's synchronous setting. The read opens the
    // WAL for this connection: a connection that has never read the database checkpoints
    // nothing (and says OK).
    const std::string setup = std::string(options.synchronous_full ? "PRAGMA synchronous=FULL;"
                                                                   : "PRAGMA synchronous=NORMAL;") +
                              "SELECT count(*) FROM sqlite_schema;";
    char* msg = nullptr;
    if (sqlite3_exec(cp, setup.c_str(), nullptr, nullptr, &msg) != SQLITE_OK) {
      std::string why = msg ? msg : sqlite3_errmsg(cp);
      sqlite3_free(msg);
      sqlite3_close(cp);
      return Status(StatusCode::kUnavailable,
                    "cannot open database " + path + " for its checkpoints: " + why);
    }
    s->checkpointer_ = std::make_unique<Checkpointer>(cp, std::max(1, options.checkpoint_pages));
    sqlite3_wal_hook(s->db_, &Checkpointer::on_commit, s->checkpointer_.get());
  }
  return s;
}

Result<size_t> Storage::store(std::span<const StoredBin> bins, std::span<const Gap> gaps) {
  if (Status st = exec("BEGIN IMMEDIATE;"); !st.ok()) return st;
  size_t added = 0;
  bool ok = true;
  if (!insert_bin_) {
    ok = sqlite3_prepare_v2(db_,
                            "INSERT OR IGNORE INTO bins VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,"
                            "?,?,?,?,?,?)",
                            -1, &insert_bin_, nullptr) == SQLITE_OK;
  }
  if (ok && !insert_gap_) {
    ok = sqlite3_prepare_v2(db_, "INSERT OR IGNORE INTO gaps VALUES (?,?,?,?,?)", -1, &insert_gap_,
                            nullptr) == SQLITE_OK;
  }
  for (size_t k = 0; ok && k < bins.size(); ++k) {
    const StoredBin& b = bins[k];
    protocol::BinStats st = protocol::bin_stats(b.bin);
    sqlite3_stmt* s = insert_bin_;
    sqlite3_reset(s);
    int i = 1;
    sqlite3_bind_int(s, i++, b.node);
    sqlite3_bind_int64(s, i++, b.seq);
    sqlite3_bind_int(s, i++, b.bin.seq);
    sqlite3_bind_double(s, i++, b.t_unix);
    sqlite3_bind_double(s, i++, b.received_unix);
    sqlite3_bind_int(s, i++, b.bin.n);
    for (int a = 0; a < 3; ++a) sqlite3_bind_int64(s, i++, b.bin.sum[a]);
    for (int a = 0; a < 3; ++a) sqlite3_bind_int64(s, i++, b.bin.sumsq[a]);
    for (int a = 0; a < 3; ++a) bind_real_or_null(s, i++, st.mean_g[a]);
    for (int a = 0; a < 3; ++a) bind_real_or_null(s, i++, st.stddev_g[a]);
    bind_real_or_null(s, i++, st.temp_lo_c);
    bind_real_or_null(s, i++, st.temp_hi_c);
    sqlite3_bind_int(s, i++, b.bin.temp_lo);
    sqlite3_bind_int(s, i++, b.bin.temp_hi);
    sqlite3_bind_int(s, i++, b.bin.status);
    ok = sqlite3_step(s) == SQLITE_DONE;
    added += static_cast<size_t>(sqlite3_changes(db_));
    sqlite3_reset(s);  // a statement left stepped would hold a read lock past the commit
  }
  for (size_t k = 0; ok && k < gaps.size(); ++k) {
    const Gap& g = gaps[k];
    sqlite3_stmt* s = insert_gap_;
    sqlite3_reset(s);
    sqlite3_bind_int(s, 1, g.node);
    sqlite3_bind_int64(s, 2, g.first_seq);
    sqlite3_bind_int64(s, 3, g.count);
    sqlite3_bind_text(s, 4, g.reason.c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_bind_double(s, 5, g.detected_unix);
    ok = sqlite3_step(s) == SQLITE_DONE;
    sqlite3_reset(s);
  }
  if (!ok) {
    Status e = error("cannot store bins");
    static_cast<void>(exec("ROLLBACK;"));  // the first error is the one to report
    return e;
  }
  if (Status st = exec("COMMIT;"); !st.ok()) {
    static_cast<void>(exec("ROLLBACK;"));  // the first error is the one to report
    return st;
  }
  return added;
}

Result<std::optional<int64_t>> Storage::last_seq(uint8_t node) {
  Stmt q;
  if (sqlite3_prepare_v2(db_,
                         "SELECT max(m) FROM (SELECT max(seq) AS m FROM bins WHERE node=?1 "
                         "UNION ALL SELECT max(first_seq + count - 1) FROM gaps WHERE node=?1)",
                         -1, &q.s, nullptr) != SQLITE_OK) {
    return error("cannot query");
  }
  sqlite3_bind_int(q.s, 1, node);
  if (sqlite3_step(q.s) != SQLITE_ROW) return error("cannot query");
  if (sqlite3_column_type(q.s, 0) == SQLITE_NULL) return std::optional<int64_t>{};
  return std::optional<int64_t>(sqlite3_column_int64(q.s, 0));
}

Status Storage::record_event(double t_unix, int node, const std::string& kind,
                             const std::string& detail) {
  Stmt q;
  if (sqlite3_prepare_v2(db_, "INSERT INTO events (t_unix, node, kind, detail) VALUES (?,?,?,?)",
                         -1, &q.s, nullptr) != SQLITE_OK) {
    return error("cannot record an event");
  }
  sqlite3_bind_double(q.s, 1, t_unix);
  if (node >= 0) {
    sqlite3_bind_int(q.s, 2, node);
  } else {
    sqlite3_bind_null(q.s, 2);
  }
  sqlite3_bind_text(q.s, 3, kind.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(q.s, 4, detail.c_str(), -1, SQLITE_TRANSIENT);
  if (sqlite3_step(q.s) != SQLITE_DONE) return error("cannot record an event");
  return Status::Ok();
}

Result<std::vector<StoredBin>> Storage::bins(std::optional<uint8_t> node) {
  Stmt q;
  const char* sql =
      "SELECT node, seq, t_unix, received_unix, n, sum_x, sum_y, sum_z, sumsq_x, sumsq_y, "
      "sumsq_z, temp_lo_raw, temp_hi_raw, status, wire_seq FROM bins WHERE ?1 IS NULL OR node=?1 "
      "ORDER BY node, seq";
  if (sqlite3_prepare_v2(db_, sql, -1, &q.s, nullptr) != SQLITE_OK) return error("cannot query");
  if (node) sqlite3_bind_int(q.s, 1, *node);
  std::vector<StoredBin> out;
  while (sqlite3_step(q.s) == SQLITE_ROW) {
    StoredBin b;
    b.node = static_cast<uint8_t>(sqlite3_column_int(q.s, 0));
    b.seq = sqlite3_column_int64(q.s, 1);
    b.t_unix = sqlite3_column_double(q.s, 2);
    b.received_unix = sqlite3_column_double(q.s, 3);
    b.bin.n = static_cast<uint16_t>(sqlite3_column_int(q.s, 4));
    for (int a = 0; a < 3; ++a) {
      b.bin.sum[a] = static_cast<int32_t>(sqlite3_column_int64(q.s, 5 + a));
      b.bin.sumsq[a] = static_cast<uint32_t>(sqlite3_column_int64(q.s, 8 + a));
    }
    b.bin.temp_lo = static_cast<int16_t>(sqlite3_column_int(q.s, 11));
    b.bin.temp_hi = static_cast<int16_t>(sqlite3_column_int(q.s, 12));
    b.bin.status = static_cast<uint16_t>(sqlite3_column_int(q.s, 13));
    b.bin.seq = static_cast<uint16_t>(sqlite3_column_int(q.s, 14));
    out.push_back(b);
  }
  return out;
}

Result<std::vector<Gap>> Storage::gaps(std::optional<uint8_t> node) {
  Stmt q;
  const char* sql =
      "SELECT node, first_seq, count, reason, detected_unix FROM gaps WHERE ?1 IS NULL OR "
      "node=?1 ORDER BY node, first_seq";
  if (sqlite3_prepare_v2(db_, sql, -1, &q.s, nullptr) != SQLITE_OK) return error("cannot query");
  if (node) sqlite3_bind_int(q.s, 1, *node);
  std::vector<Gap> out;
  while (sqlite3_step(q.s) == SQLITE_ROW) {
    Gap g;
    g.node = static_cast<uint8_t>(sqlite3_column_int(q.s, 0));
    g.first_seq = sqlite3_column_int64(q.s, 1);
    g.count = sqlite3_column_int64(q.s, 2);
    g.reason = reinterpret_cast<const char*>(sqlite3_column_text(q.s, 3));
    g.detected_unix = sqlite3_column_double(q.s, 4);
    out.push_back(g);
  }
  return out;
}

}  // namespace plumb::daq
