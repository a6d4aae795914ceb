#include "campaign/scene.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <set>

#include "campaign/motor_node.h"
#include "core/rotation.h"
#include "protocol/motor.h"
#include "rig/two_axis.h"
#include "sim/random.h"
#include "sim/rigs.h"
#include "sim/sensor.h"
#include "sim/telescope.h"
#include "simnode/sensor_node.h"

namespace plumb::campaign {
namespace {

Eigen::Matrix3d small_rotation(sim::Rng& rng, double sigma_rad) {
  return exp_so3(Eigen::Vector3d(rng.normal() * sigma_rad, rng.normal() * sigma_rad,
                                 rng.normal() * sigma_rad));
}

// The astrometry node: answers sky-position with the two axes' true angles plus noise.
class AstrometryNode final : public bus::SimNode {
 public:
  AstrometryNode(uint8_t address, const MotorNode* ha, const MotorNode* dec, double sigma_rad,
                 uint64_t seed, double baud)
      : address_(address), ha_(ha), dec_(dec), sigma_(sigma_rad), rng_(seed), baud_(baud) {
    init_receiver(&rx_, rx_buf_, 8, address, baud);
  }
  uint8_t address() const override { return address_; }
  void advance_to(double t_s) override {
    now_s_ = t_s;
    if (!rx_.poll(receiver_ticks(t_s))) return;
    using namespace protocol;
    const uint8_t cmd = rx_.frame_cmd(), seq = rx_.frame_seq(), len = rx_.frame_len();
    const bool multicast = rx_.frame_is_multicast();
    rx_.release();
    if (multicast) return;
    uint8_t out[kIdentifySize];
    uint8_t status = kStatusOk, out_len = 0;
    if (len != 0 && (cmd == kCmdIdentify || cmd == kCmdSkyPosition)) {
      status = kStatusBadLength;
    } else if (cmd == kCmdIdentify) {
      IdentifyReply id{};
      id.node_type = kNodeTypeAstrometry;
      id.protocol_version = kProtocolVersion;
      id.fw_major = 1;
      id.uid = 0x41530000u + address_;
      id.max_request_payload = 8;
      encode_identify(id, out);
      out_len = kIdentifySize;
    } else if (cmd == kCmdSkyPosition) {
      const double ha = wrap_pi(ha_->output_angle_at(t_s) + sigma_ * rng_.normal());
      const double dec = wrap_pi(dec_->output_angle_at(t_s) + sigma_ * rng_.normal());
      encode_sky_position({static_cast<int32_t>(std::lround(ha * 1e8)),
                           static_cast<int32_t>(std::lround(dec * 1e8))},
                          out);
      out_len = kSkyPositionSize;
    } else {
      status = kStatusUnknownCommand;
    }
    queue_reply(address_, cmd, seq, status, out, status == kStatusOk ? out_len : 0, t_s, 2e-3,
                baud_, &tx_free_s_, &out_);
  }
  void on_word(bus::Word w, double end_s) override { rx_.push(w, receiver_ticks(end_s)); }
  std::vector<bus::TimedWord> take_output() override { return take_words_until(&out_, now_s_); }

 private:
  uint8_t address_;
  const MotorNode* ha_;
  const MotorNode* dec_;
  double sigma_;
  sim::Rng rng_;
  double baud_;
  protocol::FrameReceiver rx_;
  uint8_t rx_buf_[16] = {};
  std::vector<bus::TimedWord> out_;
  double tx_free_s_ = 0;
  double now_s_ = 0;
};

// The tube node when its interlock pin is the motors' stop input: it runs the motor nodes in
// step with itself, in slices of at most kSliceS, so that a change of the pin reaches the
// motors within a slice of the firmware's decision however long the bus's step is. (Advanced
// by the bus one after the other, the motors ran the whole step before the sensor node
// decided: on a loaded machine a step can be 0.3 s of simulated time at 50x, and the full
// demo's stop came 0.33 s after the true crossing.) The bus advances every node to the same
// time before it hands any of them a word or takes their output, so the motors are there in
// time for both.
class LockstepNode final : public bus::SimNode {
 public:
  static constexpr double kSliceS = 1e-3;
  LockstepNode(std::unique_ptr<bus::SimNode> inner, std::vector<MotorNode*> motors)
      : inner_(std::move(inner)), motors_(std::move(motors)) {
    for (MotorNode* m : motors_) m->set_driven(true);
  }
  uint8_t address() const override { return inner_->address(); }
  void advance_to(double t_s) override {
    while (now_s_ < t_s) {
      now_s_ = std::min(t_s, now_s_ + kSliceS);
      for (MotorNode* m : motors_) m->drive_to(now_s_);
      inner_->advance_to(now_s_);
    }
  }
  void on_word(bus::Word w, double end_s) override { inner_->on_word(w, end_s); }
  bool takes_words_early() const override { return inner_->takes_words_early(); }
  std::vector<bus::TimedWord> take_output() override { return inner_->take_output(); }

 private:
  std::unique_ptr<bus::SimNode> inner_;
  std::vector<MotorNode*> motors_;
  double now_s_ = 0;
};

MotorNodeParams motor_params(uint8_t address, const SceneOptions& o, double start_rad) {
  MotorNodeParams p;
  p.address = address;
  p.uid = 0x4D540000u + address;
  p.baud = o.baud;
  p.start_rad = start_rad;
  return p;
}

class Rig2Scene final : public Scene {
 public:
  explicit Rig2Scene(const SceneOptions& o) : Scene(o), rig_({}, sim::mix_seed(o.seed, 11)) {
    sim::Rng rng(sim::mix_seed(o.seed, 12));
    for (size_t k = 0; k < o.sensors.size(); ++k) {
      mounts_.push_back(k == 0 ? rig_.mount() : small_rotation(rng, 1e-2) * rig_.mount());
    }
    add_motor(o.motors[0], motor_params(o.motors[0], o, 0.4));
    add_motor(o.motors[1], motor_params(o.motors[1], o, -0.2));
    add_sensors();
  }
  Eigen::RowVector3d force(size_t k, double t) const override {
    const rig::GearAngles a{motors_[0]->output_angle_at(t), motors_[1]->output_angle_at(t)};
    const Eigen::RowVector3d f0 = rig_.specific_force(a, options_.gravity);
    return k == 0 ? f0 : Eigen::RowVector3d(f0 * rig_.mount().transpose() * mounts_[k]);
  }

 private:
  sim::TwoAxisRig rig_;
  std::vector<Eigen::Matrix3d> mounts_;
};

class Rig1Scene final : public Scene {
 public:
  explicit Rig1Scene(const SceneOptions& o) : Scene(o) {
    for (uint8_t a : o.sensors)
      rigs_.emplace_back(sim::SingleAxisRigParams{}, sim::mix_seed(o.seed, a));
    add_motor(o.motors[0], motor_params(o.motors[0], o, 0.25));
    MotorNodeParams holder = motor_params(o.motors[1], o, 0.0);
    // Position k = attitude k + 1: one "microstep" per attitude, turned slowly (a hand or a
    // small servo), no backlash or ringing that the shaft would not also have.
    holder.config = {4, 100, 1, 2, 200, 0};
    holder.backlash_rad = 0;
    holder.ring_rad = 0;
    holder.homing_speed = 1;
    add_motor(o.motors[1], holder);
    add_sensors();
  }
  Eigen::RowVector3d force(size_t k, double t) const override {
    const int run = std::clamp(motors_[1]->status().position, 0, 3) + 1;
    return rigs_[k].specific_force(run, motors_[0]->output_angle_at(t), options_.gravity, false);
  }

 private:
  std::vector<sim::SingleAxisRig> rigs_;
};

class ScopeScene final : public Scene {
 public:
  explicit ScopeScene(const SceneOptions& o) : Scene(o) {
    sim::Rng rng(sim::mix_seed(o.seed, 21));
    model_.latitude_rad = o.latitude_rad;
    for (int t = mount::kTermA; t <= mount::kTermI; ++t) model_.terms[t] = 2e-3 * rng.normal();
    model_.tube_attitude = sim::random_attitude(rng);
    model_.has_hour_sensor = true;
    model_.hour_attitude = sim::random_attitude(rng);
    MotorNodeParams ha = motor_params(o.motors[0], o, 0.2);
    MotorNodeParams dec = motor_params(o.motors[1], o, 0.3);
    // A worm-driven mount: 144:1 reduction; 25,600 microsteps/s of 460,800 per turn: 20 °/s at
    // most, 20 °/s² (campaign/mount_plan.h plans with these).
    for (MotorNodeParams* p : {&ha, &dec}) {
      p->config = {3200, 14400, 25600, 25600, 600, 0};
      p->backlash_rad = 1e-4;
      p->ring_rad = 3e-5;
      p->ring_tau_s = 0.1;
      p->ring_hz = 4;
      p->homing_speed = 25600;
    }
    MotorNode* m_ha = add_motor(o.motors[0], ha);
    MotorNode* m_dec = add_motor(o.motors[1], dec);
    add_sensors();
    nodes_.push_back(std::make_unique<AstrometryNode>(
        o.astrometry, m_ha, m_dec, o.astrometry_sigma_rad, sim::mix_seed(o.seed, 22), o.baud));
  }
  const mount::MountModel* scope_model() const override { return &model_; }
  void on_interlock(double t_s, bool go, uint8_t reason) override {
    if (go) armed_ = true;
    if (armed_) {
      for (MotorNode* m : motors_) m->set_stop_input(!go);
    }
    if (!interlock_sink_) return;
    InterlockEvent e;
    e.t_s = t_s;
    e.go = go;
    e.reason = reason;
    e.armed = armed_;
    e.ha_rad = motors_[0]->output_angle_at(t_s);
    e.dec_rad = motors_[1]->output_angle_at(t_s);
    e.alt_rad = mount::altitude(model_, e.ha_rad, e.dec_rad);
    e.ha_rate_rad_s = motors_[0]->output_rate();
    e.dec_rate_rad_s = motors_[1]->output_rate();
    interlock_sink_(e);
  }
  std::optional<std::pair<double, double>> pose(double t) const override {
    return std::make_pair(motors_[0]->output_angle_at(t), motors_[1]->output_angle_at(t));
  }
  Eigen::RowVector3d force(size_t k, double t) const override {
    const Eigen::RowVector3d lever = !options_.kinematics ? Eigen::RowVector3d::Zero()
                                     : k == 1             ? options_.hour_lever_m
                                                          : options_.tube_lever_m;
    return scope_sensor_force(
        model_, k, lever, [this](double s) { return *pose(s); }, t, options_.gravity);
  }

 private:
  mount::MountModel model_;
  bool armed_ = false;
};

class StaticScene final : public Scene {
 public:
  explicit StaticScene(const SceneOptions& o) : Scene(o) {
    sim::Rng rng(sim::mix_seed(o.seed, 31));
    for (size_t k = 0; k < o.sensors.size(); ++k) {
      forces_.push_back(o.gravity * Eigen::RowVector3d(0, 0, 1) * sim::random_attitude(rng));
    }
    add_sensors();
  }
  Eigen::RowVector3d force(size_t k, double) const override { return forces_[k]; }

 private:
  std::vector<Eigen::RowVector3d> forces_;
};

}  // namespace

double scene_temperature_c(double t_s) {
  return 20.0 + 0.3 * std::sin(2 * std::numbers::pi * t_s / 900.0);
}

std::vector<std::unique_ptr<bus::SimNode>> Scene::take_nodes() { return std::move(nodes_); }

void Scene::add_sensors() {
  sensors_.resize(options_.sensors.size());
  for (size_t k = 0; k < options_.sensors.size(); ++k) {
    const uint8_t a = options_.sensors[k];
    simnode::SensorNodeOptions s;
    s.address = a;
    s.baud = options_.baud;
    s.bin_samples = options_.bin_samples;
    s.unit = sim::paper_profile(sim::mix_seed(sim::mix_seed(options_.units_seed, a), 1));
    s.noise_seed = sim::mix_seed(options_.seed, 100 + a);
    s.force_g = [this, k](double t) {
      const Eigen::RowVector3d f = force(k, t);
      if (force_probe_) force_probe_(k, t, f);
      return f;
    };
    s.temp_c = scene_temperature_c;
    // The pose must be taken when the bin starts: the motors keep only the recent past.
    s.on_bin_start = [this, k](double t) { sensors_[k].start_pose = pose(t); };
    s.on_bin = [this, k, a](const protocol::Bin& b, const simnode::BinSeen& seen) {
      BinTruth truth;
      truth.f_start_g = seen.f_first_g;
      truth.f_end_g = seen.f_last_g;
      truth.t_end_s = seen.t_close_s;
      truth.temp_c = scene_temperature_c(truth.t_end_s);
      const auto start_pose = sensors_[k].start_pose;
      const auto end_pose = pose(truth.t_end_s);
      if (start_pose && end_pose) {
        truth.has_pose = true;
        truth.ha_start_rad = start_pose->first;
        truth.dec_start_rad = start_pose->second;
        truth.ha_end_rad = end_pose->first;
        truth.dec_end_rad = end_pose->second;
      }
      record_bin(a, b.seq, truth);
    };
    if (k == 0 && options_.interlock_stop && options_.kind == "scope") {
      s.on_interlock = [this](double t, bool go, uint8_t why) { on_interlock(t, go, why); };
    }
    const bool drives_motors = static_cast<bool>(s.on_interlock);
    Result<std::unique_ptr<bus::SimNode>> node = simnode::make_sensor_node(std::move(s));
    PLUMB_CHECK(node.ok());  // the host build with both world callbacks cannot fail
    if (drives_motors) {
      nodes_.push_back(std::make_unique<LockstepNode>(std::move(node).value(), motors_));
    } else {
      nodes_.push_back(std::move(node).value());
    }
  }
}

MotorNode* Scene::add_motor(uint8_t address, const MotorNodeParams& params) {
  PLUMB_CHECK(params.address == address);
  auto node = std::make_unique<MotorNode>(params);
  MotorNode* raw = node.get();
  motors_.push_back(raw);
  nodes_.push_back(std::move(node));
  return raw;
}

void Scene::record_bin(uint8_t address, uint16_t seq, const BinTruth& truth) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto& m = truth_[address];
    m[seq] = truth;
    if (m.size() > 4096) m.erase(m.begin());
  }
  if (sink_) sink_(address, seq, truth);
}

Eigen::RowVector3d scope_sensor_force(
    const mount::MountModel& m, size_t sensor, const Eigen::RowVector3d& lever_m,
    const std::function<std::pair<double, double>(double t_s)>& pose, double t_s, double gravity,
    double h_s) {
  constexpr double kStandardGravity = 9.80665;  // m/s²
  PLUMB_CHECK(sensor == 0 || m.has_hour_sensor);
  // The telescope's own kinematics (sim/telescope.h), world-from-body frames: the lever arm is
  // fixed in the optical frame (tube) or the hour axis's frame, a body-fixed r sits at r·Wᵀ.
  auto frames = [&](const std::pair<double, double>& p) {
    return sim::telescope_frames(m, p.first, p.second);
  };
  auto lever_frame = [sensor](const sim::TelescopeFrames& f) -> const Eigen::Matrix3d& {
    return sensor == 1 ? f.hour : f.optical;
  };
  const std::pair<double, double> p0 = pose(t_s);
  const sim::TelescopeFrames f0 = frames(p0);
  Eigen::RowVector3d up(0, 0, gravity);  // the specific force at rest, world frame
  if (lever_m.squaredNorm() > 0) {
    const std::pair<double, double> p1 = pose(t_s - h_s), p2 = pose(t_s - 2 * h_s);
    if (p1 != p0 || p2 != p0) {  // at rest the point does not accelerate
      const Eigen::RowVector3d x0 = lever_m * lever_frame(f0).transpose();
      const Eigen::RowVector3d x1 = lever_m * lever_frame(frames(p1)).transpose();
      const Eigen::RowVector3d x2 = lever_m * lever_frame(frames(p2)).transpose();
      up += (x0 - 2 * x1 + x2) / (h_s * h_s * kStandardGravity);
    }
  }
  return up * (sensor == 1 ? f0.hour_sensor : f0.tube_sensor);
}

std::optional<BinTruth> Scene::truth(uint8_t address, uint16_t seq) const {
  std::lock_guard<std::mutex> lock(mutex_);
  auto node = truth_.find(address);
  if (node == truth_.end()) return std::nullopt;
  auto it = node->second.find(seq);
  if (it == node->second.end()) return std::nullopt;
  return it->second;
}

Result<std::unique_ptr<Scene>> make_scene(const SceneOptions& o) {
  auto bad = [](const std::string& what) { return Status(StatusCode::kInvalidInput, what); };
  std::set<uint8_t> seen;
  std::vector<uint8_t> all = o.motors;
  all.insert(all.end(), o.sensors.begin(), o.sensors.end());
  if (o.kind == "scope") all.push_back(o.astrometry);
  for (uint8_t a : all) {
    if (!protocol::is_node_address(a)) {
      return bad("scene " + o.kind + ": node address " + std::to_string(a) + " is outside 1..239");
    }
    if (!seen.insert(a).second) {
      return bad("scene " + o.kind + ": node address " + std::to_string(a) +
                 " is used twice; give every motor, sensor and the astrometry node its own");
    }
  }
  if (o.interlock_stop && o.kind != "scope") {
    return bad("scene " + o.kind +
               ": the interlock stop wiring is the scope's (its tube node drives its motors)");
  }
  auto need = [&](size_t motors, size_t min_sensors, size_t max_sensors) -> Status {
    if (o.motors.size() != motors || o.sensors.size() < min_sensors ||
        o.sensors.size() > max_sensors) {
      return bad("scene " + o.kind + " needs " + std::to_string(motors) + " motor(s) and " +
                 (min_sensors == max_sensors ? std::to_string(min_sensors)
                                             : "at least " + std::to_string(min_sensors)) +
                 " sensor(s); got " + std::to_string(o.motors.size()) + " and " +
                 std::to_string(o.sensors.size()));
    }
    return Status::Ok();
  };
  if (o.kind == "rig2") {
    if (Status s = need(2, 1, 64); !s.ok()) return s;
    return std::unique_ptr<Scene>(new Rig2Scene(o));
  }
  if (o.kind == "rig1") {
    if (Status s = need(2, 1, 64); !s.ok()) return s;
    return std::unique_ptr<Scene>(new Rig1Scene(o));
  }
  if (o.kind == "scope") {
    if (Status s = need(2, 2, 2); !s.ok()) return s;
    return std::unique_ptr<Scene>(new ScopeScene(o));
  }
  if (o.kind == "static") {
    if (Status s = need(0, 1, 64); !s.ok()) return s;
    return std::unique_ptr<Scene>(new StaticScene(o));
  }
  return bad("unknown scene '" + o.kind + "'; use rig2, rig1, scope or static");
}

}  // namespace plumb::campaign
