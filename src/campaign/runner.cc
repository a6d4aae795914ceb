#include "campaign/runner.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <map>
#include <numbers>
#include <set>
#include <thread>

#include "io/csv.h"
#include "mount/model.h"
#include "mount/rotation.h"
#include "sim/rigs.h"

namespace plumb::campaign {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

void pause_ms(int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }

int32_t steps_for(double angle_rad, const protocol::MotorConfig& c) {
  return static_cast<int32_t>(
      std::lround(angle_rad / (2 * std::numbers::pi) * protocol::motor_steps_per_output_rev(c)));
}

std::string num(double v) { return io::format_number(v); }

// An append-only CSV file of one sensor: header + "# plan: <signature>" comment, then rows.
class AppendLog {
 public:
  AppendLog(std::string path, std::vector<std::string> columns, std::string signature)
      : path_(std::move(path)), columns_(std::move(columns)), signature_(std::move(signature)) {}
  ~AppendLog() {
    if (fd_ >= 0) ::close(fd_);
  }

  // Reads what the file holds: the points with a complete row and the byte offset of each
  // row. InputError if the file belongs to another plan or another layout.
  Status scan() {
    struct stat st;
    if (::stat(path_.c_str(), &st) != 0) return Status::Ok();  // a new file
    const std::string text = io::read_text_file(path_);
    size_t pos = 0;
    int line_no = 0;
    bool header_seen = false, plan_seen = false;
    while (pos < text.size()) {
      const size_t nl = text.find('\n', pos);
      if (nl == std::string::npos) break;  // torn last line: cut off below
      const std::string line = text.substr(pos, nl - pos);
      ++line_no;
      if (!header_seen) {
        if (line.rfind("# plan: ", 0) == 0) {
          if (line.substr(8) != signature_) {
            return Status(StatusCode::kInvalidInput,
                          path_ + ":" + std::to_string(line_no) +
                              ": this file holds another campaign (" + line.substr(8) +
                              "); give another --out, or the same options to resume it");
          }
          plan_seen = true;
        } else if (!line.empty() && line[0] != '#') {
          if (line != join(columns_)) {
            return Status(StatusCode::kInvalidInput,
                          path_ + ":" + std::to_string(line_no) +
                              ": header does not match this campaign's columns; give another "
                              "--out");
          }
          if (!plan_seen) {
            return Status(StatusCode::kInvalidInput,
                          path_ +
                              ": no '# plan:' line before the header; not a campaign file "
                              "this tool can resume; give another --out");
          }
          header_seen = true;
        }
      } else if (!line.empty() && line[0] != '#') {
        const size_t comma = line.find(',');
        char* end = nullptr;
        const long point = std::strtol(line.c_str(), &end, 10);
        if (comma == std::string::npos || end != line.c_str() + comma || point < 0) {
          return Status(StatusCode::kInvalidInput,
                        path_ + ":" + std::to_string(line_no) +
                            ": row does not start with a point index; repair or remove the file");
        }
        rows_.push_back({static_cast<size_t>(point), pos});
      }
      pos = nl + 1;
    }
    valid_end_ = header_seen ? pos : 0;
    exists_ = true;
    return Status::Ok();
  }

  std::set<size_t> points() const {
    std::set<size_t> s;
    for (const Row& r : rows_) s.insert(r.point);
    return s;
  }

  // Opens for appending after cutting off rows of points not in `keep` and any torn tail.
  Status open(const std::set<size_t>& keep) {
    size_t end = valid_end_;
    for (const Row& r : rows_) {
      if (!keep.count(r.point)) {
        end = r.offset;
        break;
      }
    }
    fd_ = ::open(path_.c_str(), O_WRONLY | O_CREAT, 0644);
    if (fd_ < 0) {
      return Status(StatusCode::kUnavailable,
                    path_ + ": cannot open for writing: " + std::strerror(errno));
    }
    if (::ftruncate(fd_, static_cast<off_t>(end)) != 0 ||
        ::lseek(fd_, static_cast<off_t>(end), SEEK_SET) < 0) {
      return Status(StatusCode::kUnavailable, path_ + ": cannot truncate: " + std::strerror(errno));
    }
    if (end == 0) return append("# plan: " + signature_ + "\n" + join(columns_) + "\n");
    return Status::Ok();
  }

  // Writes and fsyncs; kUnavailable with the reason (disk full, ...).
  Status append(const std::string& text) {
    size_t done = 0;
    while (done < text.size()) {
      const ssize_t n = ::write(fd_, text.data() + done, text.size() - done);
      if (n < 0) {
        if (errno == EINTR) continue;
        return Status(StatusCode::kUnavailable, path_ + ": write failed: " + std::strerror(errno));
      }
      done += static_cast<size_t>(n);
    }
    if (::fsync(fd_) != 0) {
      return Status(StatusCode::kUnavailable, path_ + ": fsync failed: " + std::strerror(errno));
    }
    return Status::Ok();
  }

  static std::string join(const std::vector<std::string>& v) {
    std::string s;
    for (size_t i = 0; i < v.size(); ++i) s += (i ? "," : "") + v[i];
    return s;
  }

 private:
  struct Row {
    size_t point;
    size_t offset;
  };
  std::string path_;
  std::vector<std::string> columns_;
  std::string signature_;
  std::vector<Row> rows_;
  size_t valid_end_ = 0;
  bool exists_ = false;
  int fd_ = -1;
};

}  // namespace

// ---- Link -----------------------------------------------------------------------------------

Result<protocol::ReplyFrame> Link::call(protocol::Request request) {
  Status last;
  for (int attempt = 0; attempt <= retries_; ++attempt) {
    // Back off a little more after each failure (a busy host, a node that was away).
    if (attempt > 0) pause_ms(20 * attempt);
    request.seq = seq_++;
    auto answer = client_.transact(request.address, request.bytes());
    if (!answer.ok()) {
      last = answer.status();
      continue;
    }
    if (!request.expects_reply() && answer->status == daq::BridgeStatus::kOk) {
      return protocol::ReplyFrame{};
    }
    if (answer->status != daq::BridgeStatus::kOk) {
      // Timeouts, CRC errors and a full queue are worth another attempt; so is a late reply
      // to an earlier attempt (below). A refusal by the bridge or a dead bus is not.
      const std::string what = "node " + std::to_string(request.address) + ": " +
                               protocol::command_name(request.cmd) + ": bridge answered " +
                               std::to_string(static_cast<int>(answer->status)) + " " +
                               answer->text();
      if (answer->status == daq::BridgeStatus::kTimeout ||
          answer->status == daq::BridgeStatus::kCrcError ||
          answer->status == daq::BridgeStatus::kBusy) {
        last = Status(StatusCode::kUnavailable, what);
        continue;
      }
      return Status(StatusCode::kUnavailable, what);
    }
    Result<protocol::ReplyFrame> f = protocol::parse_reply(answer->data);
    if (!f.ok()) {
      last = f.status();
      continue;
    }
    if (f->address == request.address && f->cmd == request.cmd && f->seq != request.seq) {
      last = Status(StatusCode::kUnavailable, "node " + std::to_string(request.address) +
                                                  ": a late reply to an earlier attempt");
      continue;
    }
    if (Status m = protocol::match_reply(request, f.value()); !m.ok()) return m;
    return f;
  }
  return Status(last.code(), last.message() + " (after " + std::to_string(retries_ + 1) +
                                 " attempts; check the bus and the node)");
}

Status Link::sync_start() {
  auto r = call(protocol::make_sync_start(0));
  return r.ok() ? Status::Ok() : r.status();
}

Result<protocol::MotorStatus> Link::motor_status(uint8_t node) {
  auto r = call(protocol::make_motor_status(node, 0));
  if (!r.ok()) return r.status();
  return protocol::parse_motor_status(r.value());
}

Result<protocol::MotorStatus> Link::motor_move(uint8_t node, int32_t target) {
  auto r = call(protocol::make_motor_move(node, 0, target));
  if (!r.ok()) return r.status();
  return protocol::parse_motor_status(r.value());
}

Result<protocol::MotorStatus> Link::motor_home(uint8_t node) {
  auto r = call(protocol::make_motor_home(node, 0));
  if (!r.ok()) return r.status();
  return protocol::parse_motor_status(r.value());
}

Result<protocol::MotorConfig> Link::motor_config(uint8_t node) {
  auto r = call(protocol::make_motor_get_config(node, 0));
  if (!r.ok()) return r.status();
  return protocol::parse_motor_config(r.value());
}

Result<protocol::MotorConfig> Link::motor_configure(uint8_t node, const protocol::MotorConfig& c) {
  auto r = call(protocol::make_motor_configure(node, 0, c));
  if (!r.ok()) return r.status();
  return protocol::parse_motor_config(r.value());
}

Status Link::configure_bins(uint8_t node, uint16_t bin_samples) {
  auto g = call(protocol::make_get_config(node, 0));
  if (!g.ok()) return g.status();
  auto c = protocol::parse_config(g.value());
  if (!c.ok()) return c.status();
  protocol::Config want = c.value();
  if (want.bin_samples == bin_samples) return Status::Ok();
  want.bin_samples = bin_samples;
  auto r = call(protocol::make_configure(node, 0, want, false));
  if (!r.ok()) return r.status();
  auto now = protocol::parse_config(r.value());
  return now.ok() ? Status::Ok() : now.status();
}

Result<protocol::QueueStatus> Link::queue_status(uint8_t node) {
  auto r = call(protocol::make_queue_status(node, 0));
  if (!r.ok()) return r.status();
  return protocol::parse_queue_status(r.value());
}

Result<std::vector<protocol::Bin>> Link::download(uint8_t node, uint16_t cursor) {
  auto r = call(protocol::make_download(node, 0, cursor, protocol::kMaxBinsPerReply));
  if (!r.ok()) return r.status();
  return protocol::parse_download(r.value());
}

Result<protocol::SkyPositionRad> Link::sky_position(uint8_t node) {
  auto r = call(protocol::make_sky_position(node, 0));
  if (!r.ok()) return r.status();
  return protocol::parse_sky_position(r.value());
}

Status Link::home_all(const std::vector<uint8_t>& motors) {
  for (uint8_t m : motors) {
    auto s = motor_status(m);
    if (!s.ok()) return s.status();
    if (!(s->flags & protocol::kMotorHomed)) {
      auto h = motor_home(m);
      if (!h.ok()) return h.status();
    }
  }
  return wait_settled(motors, 600);
}

Status Link::move_and_settle(const std::vector<uint8_t>& motors,
                             const std::vector<int32_t>& targets, double timeout_s) {
  PLUMB_CHECK(motors.size() == targets.size());
  for (size_t i = 0; i < motors.size(); ++i) {
    auto s = motor_move(motors[i], targets[i]);
    if (!s.ok()) return s.status();
  }
  return wait_settled(motors, timeout_s);
}

Status Link::wait_settled(const std::vector<uint8_t>& motors, double timeout_s) {
  const Clock::time_point t0 = Clock::now();
  std::vector<uint8_t> pending = motors;
  while (true) {
    std::vector<uint8_t> still;
    for (uint8_t m : pending) {
      auto s = motor_status(m);
      if (!s.ok()) return s.status();
      if (s->flags & (protocol::kMotorMoving | protocol::kMotorSettling)) still.push_back(m);
    }
    if (still.empty()) return Status::Ok();
    if (seconds_since(t0) > timeout_s) {
      return Status(StatusCode::kUnavailable,
                    "node " + std::to_string(still.front()) + ": still moving after " +
                        std::to_string(static_cast<int>(timeout_s)) +
                        " s; check the mechanics and the motor configuration");
    }
    pending = still;
    pause_ms(5);
  }
}

Result<std::vector<protocol::Bin>> Link::read_static(const std::vector<uint8_t>& sensors,
                                                     double timeout_s) {
  std::vector<uint16_t> first(sensors.size());
  for (size_t i = 0; i < sensors.size(); ++i) {
    auto q = queue_status(sensors[i]);
    if (!q.ok()) return q.status();
    first[i] = q->next_seq;
  }
  if (Status s = sync_start(); !s.ok()) return s;
  std::vector<std::optional<protocol::Bin>> got(sensors.size());
  const Clock::time_point t0 = Clock::now();
  while (true) {
    bool all = true;
    for (size_t i = 0; i < sensors.size(); ++i) {
      if (got[i]) continue;
      auto bins = download(sensors[i], first[i]);
      if (!bins.ok()) return bins.status();
      for (const protocol::Bin& b : bins.value()) {
        if (!protocol::seq_before(b.seq, first[i]) && (b.status & protocol::kBinSync)) {
          got[i] = b;
          break;
        }
      }
      if (!got[i]) all = false;
    }
    if (all) break;
    if (seconds_since(t0) > timeout_s) {
      for (size_t i = 0; i < sensors.size(); ++i) {
        if (!got[i]) {
          return Status(StatusCode::kUnavailable, "node " + std::to_string(sensors[i]) +
                                                      ": no bin after sync-start within " +
                                                      std::to_string(static_cast<int>(timeout_s)) +
                                                      " s; is it a sensor node and sampling?");
        }
      }
    }
    pause_ms(10);
  }
  std::vector<protocol::Bin> out;
  for (auto& g : got) out.push_back(*g);
  return out;
}

// ---- Plans ----------------------------------------------------------------------------------

Plan sphere_plan(const std::vector<Eigen::RowVector3d>& mesh, const std::vector<uint8_t>& motors,
                 const std::vector<protocol::MotorConfig>& configs) {
  PLUMB_CHECK(motors.size() == 2 && configs.size() == 2);
  Plan p;
  p.kind = "sphere";
  p.motors = motors;
  p.columns = {"dir_x", "dir_y", "dir_z", "gear1_deg", "gear2_deg"};
  for (const Eigen::RowVector3d& d : mesh) {
    const sim::RigAngles a = sim::TwoAxisRig::angles_for(d);
    PlanStep s;
    s.targets = {steps_for(a.gear1_rad, configs[0]), steps_for(a.gear2_rad, configs[1])};
    s.extra = {num(d.x()), num(d.y()), num(d.z()), num(a.gear1_rad * 180 / std::numbers::pi),
               num(a.gear2_rad * 180 / std::numbers::pi)};
    p.steps.push_back(std::move(s));
  }
  p.signature = "sphere points=" + std::to_string(mesh.size()) +
                " motors=" + std::to_string(motors[0]) + "," + std::to_string(motors[1]);
  return p;
}

Plan circles_plan(int steps_per_circle, const std::vector<uint8_t>& motors,
                  const std::vector<protocol::MotorConfig>& configs) {
  PLUMB_CHECK(motors.size() == 2 && configs.size() == 2 && steps_per_circle >= 3);
  Plan p;
  p.kind = "circles";
  p.motors = motors;
  p.columns = {"run", "step", "shaft_deg"};
  for (int run = 1; run <= 4; ++run) {
    for (int k = 0; k < steps_per_circle; ++k) {
      const double shaft = 2 * std::numbers::pi * k / steps_per_circle;
      PlanStep s;
      s.targets = {steps_for(shaft, configs[0]), run - 1};
      s.extra = {std::to_string(run), std::to_string(k), num(shaft * 180 / std::numbers::pi)};
      p.steps.push_back(std::move(s));
    }
  }
  p.signature = "circles steps=" + std::to_string(steps_per_circle) +
                " motors=" + std::to_string(motors[0]) + "," + std::to_string(motors[1]);
  return p;
}

Plan pointing_plan(const std::vector<std::pair<double, double>>& positions,
                   const std::vector<uint8_t>& motors,
                   const std::vector<protocol::MotorConfig>& configs, uint8_t astrometry) {
  PLUMB_CHECK(motors.size() == 2 && configs.size() == 2);
  Plan p;
  p.kind = "pointing";
  p.motors = motors;
  p.columns = {"cmd_ha_deg", "cmd_dec_deg"};
  p.astrometry = astrometry;
  for (const auto& [tau, delta] : positions) {
    PlanStep s;
    s.targets = {steps_for(tau, configs[0]), steps_for(delta, configs[1])};
    s.extra = {num(tau * 180 / std::numbers::pi), num(delta * 180 / std::numbers::pi)};
    p.steps.push_back(std::move(s));
  }
  p.signature = "pointing positions=" + std::to_string(positions.size()) +
                " motors=" + std::to_string(motors[0]) + "," + std::to_string(motors[1]) +
                " astrometry=" + std::to_string(astrometry);
  return p;
}

std::vector<std::pair<double, double>> reference_positions(int count, double latitude_rad,
                                                           double min_alt_rad) {
  // Candidates: a near-uniform lattice of (τ, δ) directions; kept when an ideal mount at this
  // latitude points above min_alt_rad + 5° and away from the pole; `count` of them evenly
  // spaced along the lattice, alternating the side of the pier.
  mount::MountModel ideal;
  ideal.latitude_rad = latitude_rad;
  std::vector<std::pair<double, double>> candidates;
  for (const Eigen::RowVector3d& v : sim::fibonacci_sphere(40 * std::max(count, 1))) {
    const double delta = std::asin(std::clamp(v.z(), -1.0, 1.0));
    const double tau = std::atan2(v.y(), v.x());
    if (std::abs(delta) > 1.35) continue;
    if (mount::altitude(ideal, tau, delta) < min_alt_rad + 0.09) continue;
    candidates.push_back({tau, delta});
  }
  std::vector<std::pair<double, double>> out;
  if (candidates.empty()) return out;
  for (int k = 0; k < count; ++k) {
    const auto [tau, delta] = candidates[(2 * k + 1) * candidates.size() / (2 * count)];
    if (k % 2 == 0) {
      out.push_back({tau, delta});
    } else {
      out.push_back(
          {mount::wrap_pi(tau + std::numbers::pi), mount::wrap_pi(std::numbers::pi - delta)});
    }
  }
  return out;
}

// ---- Running --------------------------------------------------------------------------------

std::string campaign_file(const std::string& stem, uint8_t sensor) {
  return stem + "-node" + std::to_string(sensor) + ".csv";
}

Result<CampaignReport> run_campaign(Link& link, const Plan& plan, const CampaignOptions& options) {
  if (options.sensors.empty()) {
    return Status(StatusCode::kInvalidInput, "no sensors given; use --sensors ID[,ID...]");
  }
  std::vector<std::string> columns = {"point"};
  columns.insert(columns.end(), plan.columns.begin(), plan.columns.end());
  for (const char* c :
       {"x", "y", "z", "sx", "sy", "sz", "n", "temp", "temp_lo", "temp_hi", "seq"}) {
    columns.push_back(c);
  }
  for (size_t i = 0; i < plan.motors.size(); ++i) {
    columns.push_back("motor" + std::to_string(plan.motors[i]) + "_steps");
  }
  if (plan.astrometry) {
    columns.push_back("ha_deg");
    columns.push_back("dec_deg");
  }
  if (options.truth) {
    for (const char* c : {"gx", "gy", "gz"}) columns.push_back(c);
    if (plan.astrometry) {
      columns.push_back("true_ha_deg");
      columns.push_back("true_dec_deg");
    }
  }

  std::vector<std::unique_ptr<AppendLog>> logs;
  CampaignReport report;
  report.steps_total = plan.steps.size();
  std::set<size_t> done;
  for (size_t i = 0; i < options.sensors.size(); ++i) {
    const std::string path = campaign_file(options.stem, options.sensors[i]);
    report.files.push_back(path);
    logs.push_back(std::make_unique<AppendLog>(path, columns, plan.signature));
    if (Status s = logs.back()->scan(); !s.ok()) return s;
    const std::set<size_t> have = logs.back()->points();
    if (i == 0) {
      done = have;
    } else {
      std::set<size_t> both;
      std::set_intersection(done.begin(), done.end(), have.begin(), have.end(),
                            std::inserter(both, both.begin()));
      done = both;
    }
  }
  for (auto& log : logs) {
    if (Status s = log->open(done); !s.ok()) return s;
  }
  report.steps_resumed = done.size();

  for (uint8_t s : options.sensors) {
    if (Status st = link.configure_bins(s, options.bin_samples); !st.ok()) return st;
  }
  if (Status s = link.home_all(plan.motors); !s.ok()) return s;

  const Clock::time_point t0 = Clock::now();
  Progress progress;
  progress.total = plan.steps.size();
  progress.resumed = done.size();
  progress.done = done.size();
  if (options.progress) options.progress(progress);
  for (size_t k = 0; k < plan.steps.size(); ++k) {
    if (done.count(k)) continue;
    if ((options.stop && options.stop->load()) ||
        (options.max_steps && report.steps_done_now >= options.max_steps)) {
      report.stopped = true;
      break;
    }
    const PlanStep& step = plan.steps[k];
    if (Status s = link.move_and_settle(plan.motors, step.targets); !s.ok()) return s;
    auto bins = link.read_static(options.sensors);
    if (!bins.ok()) return bins.status();
    std::vector<std::string> motor_pos;
    for (uint8_t m : plan.motors) {
      auto st = link.motor_status(m);
      if (!st.ok()) return st.status();
      motor_pos.push_back(std::to_string(st->position));
    }
    std::optional<protocol::SkyPositionRad> sky;
    if (plan.astrometry) {
      auto r = link.sky_position(*plan.astrometry);
      if (!r.ok()) return r.status();
      sky = r.value();
    }
    for (size_t i = 0; i < options.sensors.size(); ++i) {
      const protocol::Bin& b = bins.value()[i];
      const protocol::BinStats st = protocol::bin_stats(b);
      std::vector<std::string> f = {std::to_string(k)};
      f.insert(f.end(), step.extra.begin(), step.extra.end());
      for (int a = 0; a < 3; ++a) f.push_back(num(st.mean_g[a]));
      for (int a = 0; a < 3; ++a) f.push_back(num(st.stddev_g[a]));
      f.push_back(std::to_string(b.n));
      f.push_back(num(0.5 * (st.temp_lo_c + st.temp_hi_c)));
      f.push_back(num(st.temp_lo_c));
      f.push_back(num(st.temp_hi_c));
      f.push_back(std::to_string(b.seq));
      f.insert(f.end(), motor_pos.begin(), motor_pos.end());
      if (sky) {
        f.push_back(num(sky->ha_rad * 180 / std::numbers::pi));
        f.push_back(num(sky->dec_rad * 180 / std::numbers::pi));
      }
      if (options.truth) {
        std::optional<BinTruth> t;
        for (int tries = 0; tries < 200 && !t; ++tries) {
          t = options.truth(options.sensors[i], b.seq);
          if (!t) pause_ms(1);
        }
        if (!t) {
          return Status(StatusCode::kInternal, "no truth recorded for node " +
                                                   std::to_string(options.sensors[i]) + " bin " +
                                                   std::to_string(b.seq));
        }
        // The force at the bin's end: the rig is at rest for the whole sync bin, while the
        // "start" sample may predate the sync-start (the partial bin it discarded).
        const Eigen::RowVector3d g = t->f_end_g;
        for (int a = 0; a < 3; ++a) f.push_back(num(g[a]));
        if (plan.astrometry) {
          f.push_back(num(t->ha_end_rad * 180 / std::numbers::pi));
          f.push_back(num(t->dec_end_rad * 180 / std::numbers::pi));
        }
      }
      if (Status s = logs[i]->append(AppendLog::join(f) + "\n"); !s.ok()) return s;
    }
    ++report.steps_done_now;
    progress.done = done.size() + report.steps_done_now;
    progress.elapsed_s = seconds_since(t0);
    const size_t left = progress.total - progress.done;
    progress.eta_s = progress.elapsed_s / report.steps_done_now * left;
    if (options.progress) options.progress(progress);
  }
  return report;
}

}  // namespace plumb::campaign

namespace plumb::campaign {

void write_pointing_obs(const std::string& stem, uint8_t tube, uint8_t hour,
                        const std::string& out_path) {
  const io::CsvTable a = io::read_csv(campaign_file(stem, tube));
  const io::CsvTable h = io::read_csv(campaign_file(stem, hour));
  std::map<long, size_t> hour_rows;
  const size_t hp = h.require("point");
  for (size_t r = 0; r < h.rows(); ++r) hour_rows[std::lround(h.number(r, hp))] = r;
  const bool truth = a.find("true_ha_deg").has_value();
  std::vector<std::string> cols = {"point", "ha_deg", "dec_deg", "ax",   "ay",   "az",
                                   "hx",    "hy",     "hz",      "temp", "htemp"};
  if (truth) {
    cols.push_back("true_ha_deg");
    cols.push_back("true_dec_deg");
  }
  io::CsvWriter w(out_path, cols);
  w.comment("pointing observations from " + campaign_file(stem, tube) + " and " +
            campaign_file(stem, hour));
  const size_t ap = a.require("point"), ha = a.require("ha_deg"), dec = a.require("dec_deg");
  const size_t ax = a.require("x"), at = a.require("temp");
  const size_t hx = h.require("x"), ht = h.require("temp");
  for (size_t r = 0; r < a.rows(); ++r) {
    auto it = hour_rows.find(std::lround(a.number(r, ap)));
    if (it == hour_rows.end()) continue;  // an incomplete last point
    std::vector<std::string> f = {a.text(r, ap), a.text(r, ha), a.text(r, dec)};
    for (size_t k = 0; k < 3; ++k) f.push_back(a.text(r, ax + k));
    for (size_t k = 0; k < 3; ++k) f.push_back(h.text(it->second, hx + k));
    f.push_back(a.text(r, at));
    f.push_back(h.text(it->second, ht));
    if (truth) {
      f.push_back(a.text(r, a.require("true_ha_deg")));
      f.push_back(a.text(r, a.require("true_dec_deg")));
    }
    w.row(f);
  }
  w.commit();
}

}  // namespace plumb::campaign

namespace plumb::campaign {

Result<SlewReport> run_slew(Link& link, const std::vector<SlewLeg>& legs, const SlewOptions& o) {
  PLUMB_CHECK(o.motors.size() == 2 && o.sensors.size() == 2);
  if (legs.empty()) return Status(StatusCode::kInvalidInput, "no slew legs given");
  std::vector<protocol::MotorConfig> configs;
  for (uint8_t m : o.motors) {
    auto c = link.motor_config(m);
    if (!c.ok()) return c.status();
    configs.push_back(c.value());
  }
  for (uint8_t s : o.sensors) {
    if (Status st = link.configure_bins(s, o.bin_samples); !st.ok()) return st;
  }
  if (Status s = link.home_all(o.motors); !s.ok()) return s;
  auto targets = [&](double ha, double dec) {
    return std::vector<int32_t>{steps_for(ha, configs[0]), steps_for(dec, configs[1])};
  };
  if (Status s = link.move_and_settle(o.motors, targets(legs[0].ha_rad, legs[0].dec_rad));
      !s.ok()) {
    return s;
  }

  // Bins from the sync on, per sensor, with the phase during which each was downloaded.
  std::vector<uint16_t> cursor(2);
  for (size_t i = 0; i < 2; ++i) {
    auto q = link.queue_status(o.sensors[i]);
    if (!q.ok()) return q.status();
    cursor[i] = q->next_seq;
  }
  if (Status s = link.sync_start(); !s.ok()) return s;
  std::vector<std::vector<protocol::Bin>> bins(2);
  std::vector<std::vector<std::string>> phase(2);
  std::vector<bool> synced(2, false);
  auto drain = [&](const std::string& label) -> Status {
    for (size_t i = 0; i < 2; ++i) {
      while (true) {
        auto got = link.download(o.sensors[i], cursor[i]);
        if (!got.ok()) return got.status();

        for (const protocol::Bin& b : got.value()) {
          cursor[i] = static_cast<uint16_t>(b.seq + 1);
          if (!synced[i] && !(b.status & protocol::kBinSync)) continue;
          synced[i] = true;
          bins[i].push_back(b);
          phase[i].push_back(label);
        }
        if (got->size() < protocol::kMaxBinsPerReply) break;
      }
    }
    return Status::Ok();
  };
  auto set_speed = [&](size_t axis, uint32_t speed) -> Status {
    protocol::MotorConfig c = configs[axis];
    c.max_speed = std::max<uint32_t>(1, speed);
    auto r = link.motor_configure(o.motors[axis], c);
    return r.ok() ? Status::Ok() : r.status();
  };
  auto run_until_rest = [&](const std::string& label) -> Status {
    while (true) {
      if (Status s = drain(label); !s.ok()) return s;
      bool moving = false;
      for (uint8_t m : o.motors) {
        auto st = link.motor_status(m);
        if (!st.ok()) return st.status();
        if (st->flags & protocol::kMotorMoving) moving = true;
      }
      if (!moving) return Status::Ok();
      pause_ms(10);
    }
  };
  const double steps_rev0 = protocol::motor_steps_per_output_rev(configs[0]);
  const double steps_rev1 = protocol::motor_steps_per_output_rev(configs[1]);
  const uint32_t sidereal = static_cast<uint32_t>(std::lround(steps_rev0 / 86164.0905));
  for (size_t k = 0; k < legs.size(); ++k) {
    const SlewLeg& leg = legs[k];
    if (k > 0) {
      if (Status s = set_speed(0, static_cast<uint32_t>(o.slew_deg_s / 360 * steps_rev0));
          !s.ok()) {
        return s;
      }
      if (Status s = set_speed(1, static_cast<uint32_t>(o.slew_deg_s / 360 * steps_rev1));
          !s.ok()) {
        return s;
      }
      const auto t = targets(leg.ha_rad, leg.dec_rad);
      for (size_t a = 0; a < 2; ++a) {
        auto r = link.motor_move(o.motors[a], t[a]);
        if (!r.ok()) return r.status();
      }
      if (Status s = run_until_rest("slew"); !s.ok()) return s;
    }
    if (leg.track_s > 0) {
      if (Status s = set_speed(0, sidereal); !s.ok()) return s;
      auto st = link.motor_status(o.motors[0]);
      if (!st.ok()) return st.status();
      const int32_t end = st->position + static_cast<int32_t>(std::lround(sidereal * leg.track_s));
      auto r = link.motor_move(o.motors[0], end);
      if (!r.ok()) return r.status();
      if (Status s = run_until_rest("track"); !s.ok()) return s;
    }
  }
  for (size_t a = 0; a < 2; ++a) {
    auto r = link.motor_configure(o.motors[a], configs[a]);
    if (!r.ok()) return r.status();
  }
  pause_ms(50);
  if (Status s = drain("track"); !s.ok()) return s;

  std::vector<std::string> cols = {"t_s", "phase", "ax", "ay",   "az",
                                   "hx",  "hy",    "hz", "temp", "htemp"};
  if (o.truth) {
    cols.push_back("true_ha_deg");
    cols.push_back("true_dec_deg");
    if (o.true_model) cols.push_back("true_alt_deg");
  }
  io::CsvWriter w(o.out, cols);
  w.comment("slew session: tube node " + std::to_string(o.sensors[0]) + ", hour-axis node " +
            std::to_string(o.sensors[1]) + ", bins of " + std::to_string(o.bin_samples) +
            " samples");
  SlewReport report;
  const size_t n = std::min(bins[0].size(), bins[1].size());
  if (n == 0) {
    return Status(StatusCode::kUnavailable,
                  "slew session: no bins after sync-start (tube " + std::to_string(bins[0].size()) +
                      ", hour axis " + std::to_string(bins[1].size()) + ", cursors " +
                      std::to_string(cursor[0]) + "/" + std::to_string(cursor[1]) +
                      "); are the sensors sampling?");
  }
  const double bin_s = o.bin_samples / 800.0;
  constexpr double kDeg = 180 / std::numbers::pi;
  for (size_t j = 0; j < n; ++j) {
    const protocol::BinStats a = protocol::bin_stats(bins[0][j]);
    const protocol::BinStats h = protocol::bin_stats(bins[1][j]);
    std::vector<std::string> f = {num((j + 1) * bin_s), phase[0][j]};
    for (int c = 0; c < 3; ++c) f.push_back(num(a.mean_g[c]));
    for (int c = 0; c < 3; ++c) f.push_back(num(h.mean_g[c]));
    f.push_back(num(0.5 * (a.temp_lo_c + a.temp_hi_c)));
    f.push_back(num(0.5 * (h.temp_lo_c + h.temp_hi_c)));
    if (o.truth) {
      std::optional<BinTruth> t = o.truth(o.sensors[0], bins[0][j].seq);
      if (!t || !t->has_pose) {
        ++report.rows_without_truth;
        continue;
      }
      const double ha = 0.5 * (t->ha_start_rad + t->ha_end_rad);
      const double dec = 0.5 * (t->dec_start_rad + t->dec_end_rad);
      f.push_back(num(ha * kDeg));
      f.push_back(num(dec * kDeg));
      if (o.true_model) f.push_back(num(mount::altitude(*o.true_model, ha, dec) * kDeg));
    }
    w.row(f);
    ++report.rows;
  }
  w.commit();
  return report;
}

}  // namespace plumb::campaign
