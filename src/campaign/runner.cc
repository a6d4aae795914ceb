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
#include "rig/mesh.h"
#include "rig/two_axis.h"
#include "sensor/fit.h"

namespace plumb::campaign {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

void pause_ms(int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }

std::string num(double v) { return io::format_number(v); }

// An append-only CSV file of one sensor: a "# plan: <signature>" comment, the header, then rows.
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

namespace {

// The error for the first sensor in `sensors` whose bin `got` still lacks after timeout_s.
Status no_bin_yet(const std::vector<uint8_t>& sensors,
                  const std::vector<std::optional<protocol::Bin>>& got, double timeout_s) {
  for (size_t i = 0; i < sensors.size(); ++i) {
    if (!got[i]) {
      return Status(StatusCode::kUnavailable, "node " + std::to_string(sensors[i]) +
                                                  ": no bin after sync-start within " +
                                                  std::to_string(static_cast<int>(timeout_s)) +
                                                  " s; is it a sensor node and sampling?");
    }
  }
  return Status::Ok();
}

}  // namespace

Result<protocol::ReplyFrame> Link::call(protocol::Request request) {
  Status last;
  ++calls_;
  for (int attempt = 0; attempt <= retries_; ++attempt) {
    // Back off a little more after each failure (a busy host, a node that was away).
    if (attempt > 0) {
      ++retries_done_;
      pause_ms(20 * attempt);
    }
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

Status Link::start_moves(const std::vector<uint8_t>& motors, const std::vector<int32_t>& targets) {
  PLUMB_CHECK(motors.size() == targets.size());
  for (size_t i = 0; i < motors.size(); ++i) {
    auto s = motor_move(motors[i], targets[i]);
    if (!s.ok()) return s.status();
  }
  return Status::Ok();
}

Status Link::move_and_settle(const std::vector<uint8_t>& motors,
                             const std::vector<int32_t>& targets, double timeout_s) {
  if (Status s = start_moves(motors, targets); !s.ok()) return s;
  return wait_settled(motors, timeout_s);
}

Status Link::wait_settled(const std::vector<uint8_t>& motors, double timeout_s) {
  return wait_clear(motors, protocol::kMotorMoving | protocol::kMotorSettling, 5000, timeout_s);
}

Status Link::wait_clear(const std::vector<uint8_t>& motors, uint8_t flags, int poll_us,
                        double timeout_s, std::vector<int32_t>* positions) {
  const Clock::time_point t0 = Clock::now();
  if (positions) positions->assign(motors.size(), 0);
  std::vector<size_t> pending(motors.size());
  for (size_t i = 0; i < pending.size(); ++i) pending[i] = i;
  while (true) {
    std::vector<size_t> still;
    for (size_t i : pending) {
      auto s = motor_status(motors[i]);
      if (!s.ok()) return s.status();
      if (positions) (*positions)[i] = s->position;
      if (s->flags & flags) still.push_back(i);
    }
    if (still.empty()) return Status::Ok();
    if (seconds_since(t0) > timeout_s) {
      return Status(StatusCode::kUnavailable,
                    "node " + std::to_string(motors[still.front()]) + ": still moving after " +
                        std::to_string(static_cast<int>(timeout_s)) +
                        " s; check the mechanics and the motor configuration");
    }
    pending = still;
    std::this_thread::sleep_for(std::chrono::microseconds(poll_us));
  }
}

Result<std::vector<protocol::Bin>> Link::read_sync_bins(const std::vector<uint8_t>& sensors,
                                                        std::vector<uint16_t>* cursors, int poll_us,
                                                        double timeout_s) {
  PLUMB_CHECK(!sensors.empty());
  if (cursors->size() != sensors.size()) {
    cursors->assign(sensors.size(), 0);
    for (size_t i = 0; i < sensors.size(); ++i) {
      auto q = queue_status(sensors[i]);
      if (!q.ok()) return q.status();
      (*cursors)[i] = q->next_seq;
      // Release what the queue holds (e.g. the bins of the homing): a full queue would drop
      // the sync bin if this node's first download came late.
      auto d = download(sensors[i], q->next_seq);
      if (!d.ok()) return d.status();
    }
  }
  // After the multicast the line stays quiet for a moment: a request right behind it can
  // reach a node of a loaded simulated bus within its frame gap. The bin takes far longer.
  auto sync = [&]() -> Status {
    Status s = sync_start();
    std::this_thread::sleep_for(std::chrono::microseconds(std::max(poll_us, 2000)));
    return s;
  };
  if (Status s = sync(); !s.ok()) return s;
  std::vector<std::optional<protocol::Bin>> got(sensors.size());
  std::vector<int> unsynced(sensors.size(), 0);  // bins without the flag since the sync-start
  const Clock::time_point t0 = Clock::now();
  bool resynced = false;
  // Every sensor in turn, so that each queue (8 bins) is drained of the move's bins before
  // the sync bin closes: a full queue drops new bins.
  while (true) {
    bool all = true, again_now = false, missed = false;
    for (size_t i = 0; i < sensors.size(); ++i) {
      if (got[i]) continue;
      uint16_t& cursor = (*cursors)[i];
      auto bins = download(sensors[i], cursor);
      if (!bins.ok()) return bins.status();
      for (const protocol::Bin& b : bins.value()) {
        if (protocol::seq_before(b.seq, cursor)) continue;
        // Every bin before the sync bin closed during the move: release it.
        cursor = static_cast<uint16_t>(b.seq + 1);
        if (b.status & protocol::kBinSync) {
          got[i] = b;
          break;
        }
        // Twice as many bins without the flag as the queue holds: most closed after the
        // sync-start, so the node missed it (a multicast has no reply to retry on) or lost
        // the sync bin to a full queue.
        if (++unsynced[i] > 16) missed = true;
      }
      if (!got[i]) all = false;
      // A full reply may hide more bins behind it: ask again at once.
      if (!got[i] && bins->size() == protocol::kMaxBinsPerReply) again_now = true;
    }
    if (all) break;
    if (missed) {
      ++resyncs_;
      resynced = true;
      if (Status s = sync(); !s.ok()) return s;
      std::fill(unsynced.begin(), unsynced.end(), 0);
      continue;
    }
    if (seconds_since(t0) > timeout_s) {
      if (Status s = no_bin_yet(sensors, got, timeout_s); !s.ok()) return s;
    }
    if (!again_now) std::this_thread::sleep_for(std::chrono::microseconds(poll_us));
  }
  // After a repeated sync-start a node may hold a second bin flagged sync, from this pose:
  // the next call must not take it, so it asks for the queue positions again.
  if (resynced) cursors->clear();
  std::vector<protocol::Bin> out;
  for (auto& g : got) out.push_back(*g);
  return out;
}

// ---- Plans ----------------------------------------------------------------------------------

std::vector<size_t> sphere_tour(const std::vector<Eigen::RowVector3d>& mesh) {
  const size_t n = mesh.size();
  std::vector<size_t> order(n);
  for (size_t k = 0; k < n; ++k) order[k] = k;
  if (n < 3) return order;
  // Rig angles of every point; bands of θ with about the mesh spacing as height.
  std::vector<double> theta(n), psi(n);
  for (size_t k = 0; k < n; ++k) {
    const rig::TiltRoll a = rig::tilt_roll(rig::gear_angles_for(mesh[k]));
    theta[k] = a.tilt_rad;
    psi[k] = a.roll_rad;
  }
  const double spacing = std::sqrt(4 * std::numbers::pi / static_cast<double>(n));
  const int bands = std::max(1, static_cast<int>(std::lround(std::numbers::pi / spacing)));
  auto band_of = [&](size_t k) {
    const double u = (theta[k] + std::numbers::pi / 2) / std::numbers::pi;  // 0..1
    return std::clamp(static_cast<int>(u * bands), 0, bands - 1);
  };
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    const int ba = band_of(a), bb = band_of(b);
    if (ba != bb) return ba < bb;
    // Even bands sweep ψ upwards, odd ones downwards; ties by index keep the sort strict.
    if (psi[a] != psi[b]) return (ba % 2 == 0) ? psi[a] < psi[b] : psi[a] > psi[b];
    return a < b;
  });
  return order;
}

double plan_travel_steps(const Plan& plan) {
  double total = 0;
  for (size_t k = 1; k < plan.steps.size(); ++k) {
    double most = 0;
    for (size_t m = 0; m < plan.steps[k].targets.size(); ++m) {
      most = std::max(most, std::abs(static_cast<double>(plan.steps[k].targets[m]) -
                                     plan.steps[k - 1].targets[m]));
    }
    total += most;
  }
  return total;
}

Plan sphere_plan(const std::vector<Eigen::RowVector3d>& mesh_in, const std::vector<uint8_t>& motors,
                 const std::vector<protocol::MotorConfig>& configs, bool tour) {
  PLUMB_CHECK(motors.size() == 2 && configs.size() == 2);
  std::vector<Eigen::RowVector3d> mesh;
  if (tour) {
    for (size_t k : sphere_tour(mesh_in)) mesh.push_back(mesh_in[k]);
  } else {
    mesh = mesh_in;
  }
  Plan p;
  p.kind = "sphere";
  p.motors = motors;
  p.columns = {"dir_x", "dir_y", "dir_z", "gear1_deg", "gear2_deg"};
  for (const Eigen::RowVector3d& d : mesh) {
    const rig::GearAngles a = rig::gear_angles_for(d);
    PlanStep s;
    s.targets = {protocol::motor_steps_for(a.gear1_rad, configs[0]),
                 protocol::motor_steps_for(a.gear2_rad, configs[1])};
    s.extra = {num(d.x()), num(d.y()), num(d.z()), num(a.gear1_rad * 180 / std::numbers::pi),
               num(a.gear2_rad * 180 / std::numbers::pi)};
    p.steps.push_back(std::move(s));
  }
  p.signature = "sphere points=" + std::to_string(mesh.size()) +
                " motors=" + std::to_string(motors[0]) + "," + std::to_string(motors[1]) +
                (tour ? " order=tour" : "");
  return p;
}

Plan circles_plan(int steps_per_circle, const std::vector<uint8_t>& motors,
                  const std::vector<protocol::MotorConfig>& configs) {
  PLUMB_CHECK((motors.size() == 1 || motors.size() == 2) && configs.size() == motors.size() &&
              steps_per_circle >= 3);
  const bool manual = motors.size() == 1;
  Plan p;
  p.kind = "circles";
  p.motors = motors;
  p.columns = {"run", "step", "shaft_deg"};
  for (int run = 1; run <= 4; ++run) {
    for (int k = 0; k < steps_per_circle; ++k) {
      const double shaft = 2 * std::numbers::pi * k / steps_per_circle;
      PlanStep s;
      s.targets = {protocol::motor_steps_for(shaft, configs[0])};
      if (!manual) s.targets.push_back(run - 1);
      s.extra = {std::to_string(run), std::to_string(k), num(shaft * 180 / std::numbers::pi)};
      if (manual) {
        s.operator_prompt = "turn the holder to attitude " + std::to_string(run) +
                            " of 4 (a face not used before), fix it, and keep hands off the rig";
      }
      p.steps.push_back(std::move(s));
    }
  }
  p.signature = "circles steps=" + std::to_string(steps_per_circle) +
                " motors=" + std::to_string(motors[0]) +
                (manual ? " holder=manual" : "," + std::to_string(motors[1]));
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
    s.targets = {protocol::motor_steps_for(tau, configs[0]),
                 protocol::motor_steps_for(delta, configs[1])};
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
  for (const Eigen::RowVector3d& v : rig::fibonacci_sphere(40 * std::max(count, 1))) {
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
  if (!options.operator_action) {
    for (const PlanStep& st : plan.steps) {
      if (!st.operator_prompt.empty()) {
        return Status(StatusCode::kInvalidInput, "this campaign needs an operator at the rig (" +
                                                     st.operator_prompt + "), but none was given");
      }
    }
  }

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

  CampaignTiming& timing = report.timing;
  const uint64_t calls0 = link.calls(), retries0 = link.retries(), resyncs0 = link.resyncs();
  auto sim_now = [&] { return options.sim_clock ? options.sim_clock() : 0.0; };
  // Adds the time since (*real, *sim) to `phase` and restarts the clocks.
  auto lap = [&](PhaseTime* phase, Clock::time_point* real, double* sim) {
    const Clock::time_point r = Clock::now();
    const double s = sim_now();
    phase->real_s += std::chrono::duration<double>(r - *real).count();
    phase->sim_s += s - *sim;
    *real = r;
    *sim = s;
  };
  const double sim0 = sim_now();
  auto start_move = [&](size_t k) { return link.start_moves(plan.motors, plan.steps[k].targets); };
  // The next step still to measure after k (plan.steps.size() if none, or if the run stops
  // after k: then no move is started that nobody reads).
  auto next_step = [&](size_t k) {
    if (options.max_steps && report.steps_done_now + 1 >= options.max_steps) {
      return plan.steps.size();
    }
    for (size_t j = k + 1; j < plan.steps.size(); ++j) {
      if (!done.count(j)) return j;
    }
    return plan.steps.size();
  };
  std::vector<uint16_t> cursors;
  std::string confirmed;  // the operator prompt last done (none yet in this run)
  bool moving = false;    // the current step's move was started during the previous step
  Clock::time_point lap_real = Clock::now();
  double lap_sim = sim0;
  for (size_t k = 0; k < plan.steps.size(); ++k) {
    if (done.count(k)) continue;
    if ((options.stop && options.stop->load()) ||
        (options.max_steps && report.steps_done_now >= options.max_steps)) {
      report.stopped = true;
      break;
    }
    const PlanStep& step = plan.steps[k];
    if (!step.operator_prompt.empty() && step.operator_prompt != confirmed) {
      PLUMB_CHECK(!moving);  // no overlapping move across a prompt (below)
      lap(&timing.record, &lap_real, &lap_sim);
      if (Status s = options.operator_action(step.operator_prompt); !s.ok()) return s;
      confirmed = step.operator_prompt;
      lap_real = Clock::now();  // the operator's time is no phase of the rig
      lap_sim = sim_now();
    }
    if (!moving) {
      lap(&timing.record, &lap_real, &lap_sim);
      if (Status s = start_move(k); !s.ok()) return s;
    }
    moving = false;
    // Wait for the motors: first until none moves, then until none settles. The positions
    // at rest are the last status of each motor.
    std::vector<int32_t> position;
    for (int phase = 0; phase < 2; ++phase) {
      const uint8_t flags =
          phase == 0 ? protocol::kMotorMoving : (protocol::kMotorMoving | protocol::kMotorSettling);
      const uint64_t calls_before = link.calls();
      Status s = link.wait_clear(plan.motors, flags, options.poll_us, 600, &position);
      timing.polls += link.calls() - calls_before;
      if (!s.ok()) return s;
      lap(phase == 0 ? &timing.move : &timing.settle, &lap_real, &lap_sim);
    }
    const uint64_t calls_before = link.calls();
    auto bins = link.read_sync_bins(options.sensors, &cursors, options.poll_us);
    if (!bins.ok()) return bins.status();
    timing.polls += link.calls() - calls_before - 1;  // all but the sync-start
    std::optional<protocol::SkyPositionRad> sky;
    if (plan.astrometry) {
      auto r = link.sky_position(*plan.astrometry);
      if (!r.ok()) return r.status();
      sky = r.value();
    }
    lap(&timing.bin, &lap_real, &lap_sim);
    // The bins are in hand: the next move can start while they are written.
    if (options.overlap) {
      const size_t next = next_step(k);
      if (next < plan.steps.size() && !(options.stop && options.stop->load()) &&
          plan.steps[next].operator_prompt == step.operator_prompt) {
        if (Status s = start_move(next); !s.ok()) return s;
        moving = true;
      }
    }
    std::vector<std::string> motor_pos;
    for (int32_t p : position) motor_pos.push_back(std::to_string(p));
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
    // With `overlap` the writing overlaps the next move: the move phase absorbs it.
    if (!moving) lap(&timing.record, &lap_real, &lap_sim);
  }
  // A move started for a step that was not measured (stopped meanwhile): let it finish.
  if (moving) {
    if (Status s = link.wait_settled(plan.motors, 600); !s.ok()) return s;
  }
  timing.total.real_s = seconds_since(t0);
  timing.total.sim_s = sim_now() - sim0;
  timing.calls = link.calls() - calls0;
  timing.retries = link.retries() - retries0;
  timing.resyncs = link.resyncs() - resyncs0;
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
  io::CsvWriter w(out_path, cols,
                  {"pointing observations from " + campaign_file(stem, tube) + " and " +
                   campaign_file(stem, hour)});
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
    return std::vector<int32_t>{protocol::motor_steps_for(ha, configs[0]),
                                protocol::motor_steps_for(dec, configs[1])};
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
    // Release the bins of the moves so far: a full queue (8 bins) would drop the sync bin
    // (measured: 2 sessions of 3 without a single bin at 50x before this).
    auto d = link.download(o.sensors[i], cursor[i]);
    if (!d.ok()) return d.status();
  }
  if (Status s = link.sync_start(); !s.ok()) return s;
  pause_ms(2);  // the line quiet after the multicast (see Link::read_sync_bins)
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

  std::vector<std::string> cols = {"t_s", "phase", "ax",   "ay",    "az",   "hx",
                                   "hy",  "hz",    "temp", "htemp", "asem", "hsem"};
  if (o.truth) {
    cols.push_back("true_ha_deg");
    cols.push_back("true_dec_deg");
    if (o.true_model) cols.push_back("true_alt_deg");
  }
  io::CsvWriter w(
      o.out, cols,
      {"slew session: tube node " + std::to_string(o.sensors[0]) + ", hour-axis node " +
       std::to_string(o.sensors[1]) + ", bins of " + std::to_string(o.bin_samples) + " samples"});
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
    // The standard error of each bin mean, RMS over the axes (its white noise; while the
    // mount moves the spread also holds the motion within the bin).
    auto sem = [](const protocol::BinStats& st, int n) {
      return sensor::bin_mean_sem({st.stddev_g[0], st.stddev_g[1], st.stddev_g[2]}, n);
    };
    f.push_back(num(sem(a, bins[0][j].n)));
    f.push_back(num(sem(h, bins[1][j].n)));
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
