// Scene truth files (write, read while being written, wrap, damage), the scope's kinematic
// acceleration (physical invariants of a constant-rate slew), and scenes of a bad shape refused.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "campaign/motor_node.h"
#include "campaign/scene.h"
#include "campaign/truth_file.h"
#include "core/units.h"
#include "io/csv.h"
#include "mount/rotation.h"
#include "protocol/master.h"
#include "protocol/motor.h"

namespace plumb::campaign {
namespace {

constexpr double kG0 = 9.80665;
using plumb::units::kDeg;

// A scratch directory for this process, removed when the test program exits.
struct ScratchDir {
  std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("plumb-scene-test-" + std::to_string(getpid()));
  ~ScratchDir() {
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }
};

std::string temp_path(const std::string& name) {
  static ScratchDir scratch;
  std::filesystem::create_directories(scratch.dir);
  return (scratch.dir / name).string();
}

BinTruth sample_truth(double k, bool pose) {
  BinTruth t;
  t.f_start_g = {0.1 * k, -0.2, 0.97};
  t.f_end_g = {0.1 * k + 1e-9, -0.2 + 1.0 / 3, 0.97};
  t.t_end_s = 12.5 + k;
  t.temp_c = 20.123456789;
  if (pose) {
    t.has_pose = true;
    t.ha_start_rad = 0.2 + k * 1e-3;
    t.dec_start_rad = -0.7;
    t.ha_end_rad = 0.2 + k * 1e-3 + 1e-7;
    t.dec_end_rad = -0.70001;
  }
  return t;
}

// The reader's answer, which must not be an error.
std::optional<BinTruth> found(TruthReader& r, uint8_t node, uint16_t seq) {
  auto t = r.find(node, seq);
  EXPECT_TRUE(t.ok()) << t.status().message();
  return t.ok() ? t.value() : std::nullopt;
}

const mount::MountModel* model_of(TruthReader& r) {
  auto m = r.model();
  EXPECT_TRUE(m.ok()) << m.status().message();
  return m.ok() ? m.value() : nullptr;
}

TEST(TruthFile, RoundTripWhileBeingWritten) {
  const std::string path = temp_path("truth.csv");
  mount::MountModel m;
  m.latitude_rad = 0.83;
  m.terms[mount::kTermB] = 1e-3;
  m.has_hour_sensor = true;
  auto w = TruthWriter::create(path, "test", &m);
  ASSERT_TRUE(w.ok()) << w.status().message();
  TruthReader r(path);
  ASSERT_NE(model_of(r), nullptr);
  EXPECT_DOUBLE_EQ(model_of(r)->latitude_rad, 0.83);
  EXPECT_DOUBLE_EQ(model_of(r)->terms[mount::kTermB], 1e-3);
  EXPECT_FALSE(found(r, 11, 0).has_value());
  for (int k = 0; k < 5; ++k) {
    w.value()->write(11, static_cast<uint16_t>(k), sample_truth(k, true));
    // Each row is readable as soon as write() returns (flushed), in another reader too.
    auto t = found(r, 11, static_cast<uint16_t>(k));
    ASSERT_TRUE(t.has_value()) << k;
    const BinTruth e = sample_truth(k, true);
    EXPECT_EQ(t->f_end_g, e.f_end_g);
    EXPECT_EQ(t->f_start_g, e.f_start_g);
    EXPECT_DOUBLE_EQ(t->t_end_s, e.t_end_s);
    EXPECT_DOUBLE_EQ(t->temp_c, e.temp_c);
    ASSERT_TRUE(t->has_pose);
    EXPECT_NEAR(t->ha_start_rad, e.ha_start_rad, 1e-15);
    EXPECT_NEAR(t->dec_end_rad, e.dec_end_rad, 1e-15);
  }
  w.value()->write(12, 3, sample_truth(9, false));
  auto h = found(r, 12, 3);
  ASSERT_TRUE(h.has_value());
  EXPECT_FALSE(h->has_pose);
  EXPECT_EQ(r.rows_read(), 6u);
  // The altitude column is that of the true model.
  const io::CsvTable t = io::read_csv(path);
  EXPECT_NEAR(
      t.number(0, t.require("alt_end_deg")),
      mount::altitude(m, sample_truth(0, true).ha_end_rad, sample_truth(0, true).dec_end_rad) /
          kDeg,
      1e-12);
}

TEST(TruthFile, LatestRowWinsAfterTheSeqWrapsAndATornLineWaits) {
  const std::string path = temp_path("wrap.csv");
  auto w = TruthWriter::create(path, "test", nullptr);
  ASSERT_TRUE(w.ok());
  TruthReader r(path);
  EXPECT_EQ(model_of(r), nullptr);
  w.value()->write(11, 7, sample_truth(1, false));
  ASSERT_NEAR(found(r, 11, 7)->t_end_s, 13.5, 1e-12);
  w.value()->write(11, 7, sample_truth(2, false));  // the same seq, 65536 bins later
  EXPECT_NEAR(found(r, 11, 7)->t_end_s, 14.5, 1e-12);
  // A line still being written is not read until it is complete.
  {
    std::ofstream f(path, std::ios::app);
    f << "11,8,99";
  }
  EXPECT_FALSE(found(r, 11, 8).has_value());
  {
    std::ofstream f(path, std::ios::app);
    f << ",20,0,0,1,0,0,1,,,,,,\n";
  }
  ASSERT_TRUE(found(r, 11, 8).has_value());
  EXPECT_DOUBLE_EQ(found(r, 11, 8)->t_end_s, 99);
  // A new simulator run truncates the file: read again from the start.
  w = TruthWriter::create(path, "again", nullptr);
  ASSERT_TRUE(w.ok());
  w.value()->write(11, 1, sample_truth(0, false));
  EXPECT_TRUE(found(r, 11, 1).has_value());
  EXPECT_FALSE(found(r, 11, 7).has_value());
}

TEST(TruthFile, DamageIsReportedWithFileAndLine) {
  const std::string path = temp_path("bad.csv");
  {
    std::ofstream f(path);
    f << "# plumb sim scene truth\n"
         "node,seq,t_end_s,temp_c,fx_start,fy_start,fz_start,fx_end,fy_end,fz_end,ha_start_deg,"
         "dec_start_deg,ha_end_deg,dec_end_deg,alt_start_deg,alt_end_deg\n"
         "11,1,2,20,0,0,1,0,0,1,,,,,,\n"
         "11,2,abc,20,0,0,1,0,0,1,,,,,,\n";
  }
  TruthReader r(path);
  auto got = r.find(11, 1);
  ASSERT_FALSE(got.ok());
  EXPECT_EQ(got.status().code(), StatusCode::kInvalidInput);
  const std::string& message = got.status().message();
  EXPECT_NE(message.find(path + ":4:"), std::string::npos) << message;
  EXPECT_NE(message.find("t_end_s"), std::string::npos) << message;
  EXPECT_NE(message.find("run plumb sim again"), std::string::npos) << message;
  // The bad line is not skipped: asked again, the reader stops at it again.
  got = r.find(11, 1);
  ASSERT_FALSE(got.ok());
  EXPECT_NE(got.status().message().find(path + ":4:"), std::string::npos);
  TruthReader missing(temp_path("none.csv"));
  auto none = missing.find(1, 1);
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.status().code(), StatusCode::kUnavailable);
  EXPECT_NE(none.status().message().find("none.csv: cannot read the truth file"), std::string::npos)
      << none.status().message();
  EXPECT_FALSE(missing.model().ok());
}

mount::MountModel level_mount() {
  mount::MountModel m;
  m.latitude_rad = 47.5 * kDeg;
  m.has_hour_sensor = true;
  return m;
}

// The north celestial pole, world frame (x0 south, y0 east, z0 zenith): the polar axis of a
// mount without misalignment.
Eigen::RowVector3d polar_axis(double phi) { return {-std::cos(phi), 0, std::sin(phi)}; }

TEST(ScopeKinematics, AtRestOnlyGravity) {
  mount::MountModel m = level_mount();
  m.terms[mount::kTermD] = 1e-3;
  m.tube_attitude = mount::exp_so3(Eigen::Vector3d(0.3, -0.2, 1.1));
  auto still = [](double) { return std::make_pair(0.4, 0.2); };
  const Eigen::RowVector3d f =
      scope_sensor_force(m, 0, Eigen::RowVector3d(0.3, 0.05, 0), still, 10.0, 1.0);
  EXPECT_LT((f - mount::tube_reading(m, 0.4, 0.2)).norm(), 1e-15);
  const Eigen::RowVector3d h =
      scope_sensor_force(m, 1, Eigen::RowVector3d(0.1, 0, 0), still, 10.0, 0.999);
  EXPECT_LT((h - 0.999 * mount::hour_reading(m, 0.4)).norm(), 1e-15);
}

TEST(ScopeKinematics, ConstantRateHourSlewIsCentripetalOmegaSquaredRPerp) {
  const mount::MountModel m = level_mount();
  const double omega = 3 * kDeg;  // rad/s, the demo's slew speed
  const double dec = 25 * kDeg;
  const Eigen::RowVector3d r(0.3, 0.02, -0.04);  // optical frame, m
  auto slew = [&](double t) { return std::make_pair(-0.5 + omega * t, dec); };
  const double t = 7.0;
  const auto [tau, d] = slew(t);
  const Eigen::RowVector3d f = scope_sensor_force(m, 0, r, slew, t, 1.0);
  const Eigen::RowVector3d g = mount::tube_reading(m, tau, d);
  // The sensor's point in the world frame, and its distance from the polar axis.
  const Eigen::Matrix3d R =
      mount::latitude_matrix(m.latitude_rad) * mount::hour_matrix(tau) * mount::dec_matrix(d);
  const Eigen::RowVector3d x = r * R.transpose();
  const Eigen::RowVector3d n = polar_axis(m.latitude_rad);
  const Eigen::RowVector3d perp = x - x.dot(n) * n;
  const double expected = omega * omega * perp.norm() / kG0;  // ≈ 7.5e-5 g
  EXPECT_NEAR((f - g).norm(), expected, 1e-3 * expected);
  // Pointing at the axis: the force seen is the centripetal one, back in the world frame.
  const Eigen::RowVector3d k_world = (f - g) * R.transpose();
  EXPECT_GT(-k_world.normalized().dot(perp.normalized()), 0.999);
  // The hour-axis sensor: its lever arm 0.1 m off the polar axis.
  const Eigen::RowVector3d fh = scope_sensor_force(m, 1, Eigen::RowVector3d(0.1, 0, 0), slew, t, 1);
  EXPECT_NEAR((fh - mount::hour_reading(m, tau)).norm(), omega * omega * 0.1 / kG0,
              1e-3 * omega * omega * 0.1 / kG0);
}

TEST(ScopeKinematics, ConstantRateDecSlewAndTangentialAcceleration) {
  const mount::MountModel m = level_mount();
  const Eigen::RowVector3d r(0.3, 0, 0);  // on the optical axis, 0.3 m from the dec axis
  const double omega = 5 * kDeg;
  auto dec_slew = [&](double t) { return std::make_pair(0.3, -0.2 + omega * t); };
  const auto [tau, d] = dec_slew(4.0);
  const Eigen::RowVector3d f = scope_sensor_force(m, 0, r, dec_slew, 4.0, 1.0);
  EXPECT_NEAR((f - mount::tube_reading(m, tau, d)).norm(), omega * omega * 0.3 / kG0,
              2e-3 * omega * omega * 0.3 / kG0);
  // Starting from rest with angular acceleration α: at small t the tangential α r dominates
  // (|α r| = 0.1 m/s² here against ω² r = α² t² r).
  const double alpha = 0.349;  // rad/s², the scope's motor acceleration
  auto start = [&](double t) { return std::make_pair(0.3, -0.2 + 0.5 * alpha * t * t); };
  const double t = 0.01;
  const auto [tau2, d2] = start(t);
  const Eigen::RowVector3d k =
      scope_sensor_force(m, 0, r, start, t, 1.0) - mount::tube_reading(m, tau2, d2);
  const double w = alpha * t;
  EXPECT_NEAR(k.norm(), std::hypot(alpha * 0.3, w * w * 0.3) / kG0, 2e-3 * alpha * 0.3 / kG0);
  // Tangential: along the optical frame's z axis (the direction the tube turns about ey).
  EXPECT_GT(std::fabs(k.normalized()[2]), 0.999);
}

// The scope scene's nodes on a bus of their own: every node is advanced to each instant in
// the order the scene made them (as bus::SimBus::step_nodes does), requests reach the motor
// nodes word by word at 115200 baud, replies are dropped. `jump_every` / `jump_s`: one bus
// step in every `jump_every` is `jump_s` long, as when the simulator's thread is held up on a
// loaded machine (at 20x real time, 4 ms of real time are 80 ms of simulated time).
class ScopeBench {
 public:
  ScopeBench(SceneOptions o, int jump_every, double jump_s)
      : scene_(std::move(make_scene(o)).value()),
        nodes_(scene_->take_nodes()),
        jump_every_(jump_every),
        jump_s_(jump_s) {
    for (auto& n : nodes_) {
      if (auto* m = dynamic_cast<MotorNode*>(n.get())) motors_.push_back(m);
    }
    scene_->set_force_probe([this](size_t k, double t, const Eigen::RowVector3d& f) {
      if (k != 0) return;
      if (recording_) samples_.push_back({t, f});
      for (const MotorNode* m : motors_) motors_ahead_s_ = std::max(motors_ahead_s_, m->now() - t);
    });
  }
  void step_to(double t) {
    for (auto& n : nodes_) n->advance_to(t);
    for (auto& n : nodes_) n->take_output();
    now_ = t;
  }
  void send(const protocol::Request& r) {
    for (uint16_t w : r.words()) {
      step_to(now_ + 11.0 / 115200);
      for (auto& n : nodes_) n->on_word(w, now_);
    }
  }
  void run_for(double dt) {
    const double end = now_ + dt;
    while (now_ < end) step_to(now_ + (++steps_ % jump_every_ == 0 ? jump_s_ : 1e-3));
  }
  bool moving() const {
    for (const MotorNode* m : motors_) {
      if (m->status().flags & (protocol::kMotorMoving | protocol::kMotorHoming)) return true;
    }
    return false;
  }
  void run_until_still(double limit_s) {
    const double t0 = now_;
    while (moving() && now_ - t0 < limit_s) run_for(0.01);
    ASSERT_FALSE(moving()) << "the motors did not stop within " << limit_s << " s";
  }

  struct Sample {
    double t_s;
    Eigen::RowVector3d f_g;
  };
  Scene& scene() { return *scene_; }
  MotorNode& motor(size_t k) { return *motors_[k]; }
  std::vector<Sample>& samples() { return samples_; }
  void record(bool on) { recording_ = on; }
  // How far the motors' clock was ahead of the tube node's samples, at most, seconds.
  double motors_ahead_s() const { return motors_ahead_s_; }
  double now() const { return now_; }

 private:
  std::unique_ptr<Scene> scene_;
  std::vector<std::unique_ptr<bus::SimNode>> nodes_;
  std::vector<MotorNode*> motors_;
  int jump_every_;
  double jump_s_;
  long steps_ = 0;
  double now_ = 0;
  bool recording_ = false;
  std::vector<Sample> samples_;
  double motors_ahead_s_ = 0;
};

SceneOptions scope_options() {
  SceneOptions o;
  o.kind = "scope";
  o.motors = {25, 26};
  o.sensors = {11, 12};
  o.seed = 4;
  o.bin_samples = 80;
  return o;
}

// What the tube sensor may feel besides gravity, g, on a two-axis mount whose axes each turn
// at most at ω and accelerate at most at α (rad/s, rad/s²; the commanded profile), for a
// sensor at r from the axes' intersection: |Ω| <= 2ω and |dΩ/dt| <= 2α + ω² (the declination
// axis is carried by the hour axis: the cross term ω_τ ω_δ), so
// |Ω×(Ω×x) + dΩ/dt×x| <= r (4ω² + 2α + ω²). The settling oscillation (amplitude A, 2πf, decay
// 1/τ) adds to ω at most A (2πf + 1/τ) and to α at most A (2πf + 1/τ)². Two velocity steps of
// the motor model come on top, each seen through the scene's second differences over h as at
// most r Δω / h: the oscillation's onset (Δω = A 2πf) and, when a move sets off against the
// last direction, the backlash taken up (the load, left behind by the dead band b, is caught
// at the motor's speed √(2 α b)).
struct ForceBound {
  double kinematic_g = 0, ring_onset_g = 0, backlash_g = 0;
};
ForceBound force_bound(const MotorNode& m, double r_m) {
  const MotorNodeParams& p = m.params();
  const double step_rad = 2 * units::kPi / protocol::motor_steps_per_output_rev(m.config());
  const double ring_w = 2 * units::kPi * p.ring_hz + 1 / p.ring_tau_s;
  const double w = m.config().max_speed * step_rad + p.ring_rad * ring_w;
  const double alpha = m.config().accel * step_rad;
  const double a = alpha + p.ring_rad * ring_w * ring_w;
  constexpr double kH = 2e-3;  // scope_sensor_force's default
  ForceBound b;
  b.kinematic_g = r_m * (5 * w * w + 2 * a) / kG0;
  b.ring_onset_g = r_m * p.ring_rad * 2 * units::kPi * p.ring_hz / kH / kG0;
  b.backlash_g = r_m * std::sqrt(2 * alpha * p.backlash_rad) / kH / kG0;
  return b;
}

// Worst | |f| − 1 | (g) over the samples, and where.
std::pair<double, double> worst_excess(const std::vector<ScopeBench::Sample>& samples) {
  double worst = 0, at = 0;
  for (const ScopeBench::Sample& s : samples) {
    const double e = std::abs(s.f_g.norm() - 1.0);
    if (e > worst) worst = e, at = s.t_s;
  }
  return {worst, at};
}

// Homing, a two-axis goto at the motors' top speed (20°/s, 20°/s²) and one back, at every
// sample the tube node's firmware takes: nothing beyond the mount's own motion. Once with
// 1 ms bus steps, once with an 80 ms step in every 40 (a simulator held up on a loaded
// machine). Before the motor nodes kept their history from the start of a bus step, the long
// steps gave several g (saturated bins, sensor-fault stops of the interlock); before the
// homing was ramped it gave 4.9 g.
//
// With the tube node's pin wired to the motors' stop input (interlock_stop) the tube node
// runs the motors in step with itself: their clock is never more than a 1 ms slice (and a
// sample period) ahead of its samples, however long the bus's step (so a change of the pin
// reaches them within a slice of the firmware's decision). Unwired, the bus runs them the
// whole step first.
TEST(ScopeKinematics, HomingAndTwoAxisGotosFeelOnlyTheMountsOwnMotionAtEverySample) {
  for (const auto& [wired, jump_every] :
       {std::pair{false, 1 << 30}, std::pair{false, 40}, std::pair{true, 40}}) {
    SCOPED_TRACE(std::string(wired ? "wired" : "unwired") + ", an 80 ms bus step every " +
                 std::to_string(jump_every));
    SceneOptions o = scope_options();
    o.interlock_stop = wired;
    ScopeBench bench(o, jump_every, 0.08);
    const double r = bench.scene().options().tube_lever_m.norm();
    const ForceBound b = force_bound(bench.motor(0), r);
    const protocol::MotorConfig& c = bench.motor(0).config();
    uint8_t seq = 1;
    auto check = [&](const char* what, double bound_g) {
      ASSERT_GT(bench.samples().size(), 1000u) << what;
      const auto [worst, at] = worst_excess(bench.samples());
      std::printf("%s: worst | |f| - 1 | %.4f g over %zu samples (bound %.4f g)\n", what, worst,
                  bench.samples().size(), bound_g);
      EXPECT_LT(worst, bound_g) << what << ": | |f| - 1 | = " << worst << " g at t = " << at
                                << " s over " << bench.samples().size() << " samples";
      bench.samples().clear();
    };
    // Homing reverses both axes (down past the switch, back up): the backlash is taken up.
    bench.record(true);
    bench.send(protocol::make_motor_home(25, seq++));
    bench.send(protocol::make_motor_home(26, seq++));
    bench.run_for(0.2);
    bench.run_until_still(30);
    bench.run_for(0.5);
    check("homing", b.kinematic_g + b.ring_onset_g + b.backlash_g);
    ASSERT_TRUE(bench.motor(0).status().flags & protocol::kMotorHomed);
    ASSERT_TRUE(bench.motor(1).status().flags & protocol::kMotorHomed);
    // Up on both axes, as the homing left them: 1 s up to 20°/s, cruising, 1 s down.
    bench.send(protocol::make_motor_move(25, seq++, protocol::motor_steps_for(70 * kDeg, c)));
    bench.send(protocol::make_motor_move(26, seq++, protocol::motor_steps_for(55 * kDeg, c)));
    bench.run_for(0.2);
    bench.run_until_still(10);
    bench.run_for(0.5);
    check("goto up", b.kinematic_g + b.ring_onset_g);
    // And back, against the last direction.
    bench.send(protocol::make_motor_move(25, seq++, protocol::motor_steps_for(-20 * kDeg, c)));
    bench.send(protocol::make_motor_move(26, seq++, protocol::motor_steps_for(-10 * kDeg, c)));
    bench.run_for(0.2);
    bench.run_until_still(10);
    bench.run_for(0.5);
    check("goto back", b.kinematic_g + b.ring_onset_g + b.backlash_g);
    if (wired) {
      // A slice, plus up to one sample period (800 Hz) that a sample waits in the
      // accelerometer before the firmware reads it.
      EXPECT_LE(bench.motors_ahead_s(), 1e-3 + 1.25e-3);
    } else if (jump_every == 40) {
      EXPECT_GT(bench.motors_ahead_s(), 0.05) << "the unwired motors run the bus's whole step";
    }
  }
}

TEST(Scenes, RefuseBadShapes) {
  SceneOptions s;
  s.kind = "rig2";
  s.motors = {21};
  s.sensors = {11, 12};
  s.bin_samples = 200;
  auto r = make_scene(s);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("needs 2 motor"), std::string::npos);
  s.motors = {21, 22};
  s.sensors = {11, 21};
  r = make_scene(s);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("used twice"), std::string::npos);
  s.kind = "moon";
  EXPECT_FALSE(make_scene(s).ok());
  // The interlock's stop wiring is the scope's alone.
  s.kind = "rig2";
  s.sensors = {11, 12};
  s.interlock_stop = true;
  r = make_scene(s);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("interlock"), std::string::npos) << r.status().message();
  s.kind = "scope";
  s.motors = {25, 26};
  EXPECT_TRUE(make_scene(s).ok());
}

}  // namespace
}  // namespace plumb::campaign
