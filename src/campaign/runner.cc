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
    request.seq = seq_++;
    Result<protocol::ReplyFrame> r = client_.call(request);
    if (r.ok() || r.status().code() != StatusCode::kUnavailable) return r;
    last = r.status();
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
        const Eigen::RowVector3d g = 0.5 * (t->f_start_g + t->f_end_g);
        for (int a = 0; a < 3; ++a) f.push_back(num(g[a]));
        if (plan.astrometry) {
          f.push_back(num(0.5 * (t->ha_start_rad + t->ha_end_rad) * 180 / std::numbers::pi));
          f.push_back(num(0.5 * (t->dec_start_rad + t->dec_end_rad) * 180 / std::numbers::pi));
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
