// MotorNode: the wire protocol of protocol/motor.h and the mechanics behind it (homing,
// trapezoidal moves, backlash, settling), driven word by word without a bus.
#include "campaign/motor_node.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "protocol/master.h"
#include "protocol/motor.h"

namespace plumb::campaign {
namespace {

using namespace protocol;

class Bench {
 public:
  explicit Bench(MotorNodeParams p) : node_(p) {}

  // Sends the request word by word at the wire's pace, runs the node until the reply is
  // complete (or 50 ms pass) and returns it parsed.
  Result<ReplyFrame> call(const Request& r) {
    const double c = 11.0 / 115200;
    for (uint16_t w : r.words()) {
      t_ += c;
      node_.advance_to(t_);
      node_.on_word(w, t_);
    }
    ReplyAssembler as;
    const double give_up = t_ + 0.05;
    while (!as.complete() && t_ < give_up) {
      t_ += 1e-4;
      node_.advance_to(t_);
      for (const bus::TimedWord& w : node_.take_output()) as.add(static_cast<uint8_t>(w.word));
    }
    if (!as.complete()) return Status(StatusCode::kUnavailable, "no reply");
    return parse_reply(as.bytes());
  }
  MotorStatus status() {
    auto r = call(make_motor_status(node_.address(), seq_++));
    EXPECT_TRUE(r.ok());
    auto s = parse_motor_status(r.value());
    EXPECT_TRUE(s.ok()) << s.status().message();
    return s.value();
  }
  void run_for(double dt) {
    t_ += dt;
    node_.advance_to(t_);
  }
  // Runs until the node reports neither moving nor settling; returns the simulated time taken.
  double wait_idle(double limit_s = 60) {
    const double t0 = t_;
    while (t_ - t0 < limit_s) {
      run_for(0.01);
      if (!(status().flags & (kMotorMoving | kMotorSettling))) return t_ - t0;
    }
    ADD_FAILURE() << "motor did not come to rest";
    return t_ - t0;
  }
  void home() {
    auto r = call(make_motor_home(node_.address(), seq_++));
    ASSERT_TRUE(r.ok());
    ASSERT_TRUE(parse_motor_status(r.value()).ok());
    wait_idle();
  }
  Status move(int32_t target) {
    auto r = call(make_motor_move(node_.address(), seq_++, target));
    if (!r.ok()) return r.status();
    auto s = parse_motor_status(r.value());
    return s.ok() ? Status::Ok() : s.status();
  }
  MotorNode& node() { return node_; }
  double now() const { return t_; }

 private:
  MotorNode node_;
  double t_ = 0;
  uint8_t seq_ = 1;
};

MotorNodeParams params() {
  MotorNodeParams p;
  p.address = 21;
  p.start_rad = 0.3;
  p.home_switch_rad = 0.05;
  return p;
}

double rad_per_step(const MotorConfig& c) {
  return 2 * std::numbers::pi / motor_steps_per_output_rev(c);
}

TEST(MotorProtocol, StatusAndConfigRoundTrip) {
  MotorStatus s{-123456, 7890123, kMotorHomed | kMotorSettling, 65535};
  uint8_t b[kMotorStatusSize];
  encode_motor_status(s, b);
  // Little-endian layout of docs/protocol-motor.md.
  EXPECT_EQ(b[0], 0xC0);
  EXPECT_EQ(b[1], 0x1D);
  EXPECT_EQ(b[2], 0xFE);
  EXPECT_EQ(b[3], 0xFF);
  MotorStatus back{};
  ASSERT_TRUE(decode_motor_status(b, sizeof b, &back));
  EXPECT_EQ(back.position, s.position);
  EXPECT_EQ(back.target, s.target);
  EXPECT_EQ(back.flags, s.flags);
  EXPECT_EQ(back.moves, s.moves);
  EXPECT_FALSE(decode_motor_status(b, sizeof b - 1, &back));

  MotorConfig c{3200, 300, 48000, 96000, 400, 64};
  uint8_t cb[kMotorConfigSize];
  encode_motor_config(c, cb);
  MotorConfig cback{};
  ASSERT_TRUE(decode_motor_config(cb, sizeof cb, &cback));
  EXPECT_EQ(cback.reduction_x100, 300);
  EXPECT_EQ(cback.approach_steps, 64);
  c.accel = 0;
  encode_motor_config(c, cb);
  EXPECT_FALSE(decode_motor_config(cb, sizeof cb, &cback)) << "accel 0 must be refused";
}

TEST(MotorProtocol, MoveFrameBytes) {
  // motor-move to 1000 (0x3E8) at node 0x15, seq 0x02: payload E8 03 00 00.
  Request r = make_motor_move(0x15, 0x02, 1000);
  std::vector<uint8_t> b = r.bytes();
  ASSERT_EQ(b.size(), 10u);
  EXPECT_EQ(b[0], 0x15);
  EXPECT_EQ(b[1], 4);
  EXPECT_EQ(b[2], kCmdMotorMove);
  EXPECT_EQ(b[3], 0x02);
  EXPECT_EQ(b[4], 0xE8);
  EXPECT_EQ(b[5], 0x03);
  EXPECT_TRUE(check_frame(b.data(), b.size()));
  EXPECT_EQ(r.words()[0], 0x115);
}

TEST(MotorNode, IdentifiesAsMotorNode) {
  Bench bench(params());
  auto r = bench.call(make_identify(21, 9));
  ASSERT_TRUE(r.ok()) << r.status().message();
  auto id = parse_identify(r.value());
  ASSERT_TRUE(id.ok()) << id.status().message();
  EXPECT_EQ(id->node_type, kNodeTypeMotor);
  EXPECT_EQ(r->seq, 9);
  EXPECT_EQ(r->address, 21);
}

TEST(MotorNode, RefusesToMoveBeforeHoming) {
  Bench bench(params());
  EXPECT_FALSE(bench.status().flags & kMotorHomed);
  Status s = bench.move(1000);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("not homed"), std::string::npos) << s.message();
  EXPECT_NEAR(bench.node().output_angle_at(bench.now()), 0.3, 1e-12) << "refused move moved";
}

TEST(MotorNode, HomingZeroesAtTheSwitchFromEitherSide) {
  for (double start : {0.3, -0.2}) {
    MotorNodeParams p = params();
    p.start_rad = start;
    Bench bench(p);
    bench.home();
    MotorStatus s = bench.status();
    EXPECT_TRUE(s.flags & kMotorHomed);
    EXPECT_EQ(s.position, 0);
    // The switch opens on the way up: the output stands just above it (one integration step).
    const double step = p.homing_speed * MotorNode::kStepDt * rad_per_step(p.config);
    EXPECT_NEAR(bench.node().output_angle_at(bench.now()), p.home_switch_rad, step + 1e-9)
        << "start " << start;
    // Afterwards an upward move lands at switch + steps × step angle.
    ASSERT_TRUE(bench.move(2400).ok());
    bench.wait_idle();
    EXPECT_EQ(bench.status().position, 2400);
    EXPECT_NEAR(bench.node().output_angle_at(bench.now()),
                p.home_switch_rad + 2400 * rad_per_step(p.config), step + 1e-6);
  }
}

// Homing ramps every change of speed at `accel`, as a move does: the speed never changes by
// more than a move's own integration steps do, it does reach the homing speed, and the axis ends
// homed on count 0 just above the switch, whichever side it started on. (Before, it started,
// reversed and stopped at the full homing speed: 4.9 g on the scope's tube sensor.)
TEST(MotorNode, HomingIsRampedLikeAMove) {
  for (double start : {0.3, -0.2}) {
    SCOPED_TRACE("start " + std::to_string(start));
    MotorNodeParams p = params();
    p.start_rad = start;
    Bench bench(p);
    auto r = bench.call(make_motor_home(21, 1));
    ASSERT_TRUE(r.ok());
    const double step = rad_per_step(p.config);
    // rad/s per step: accel × kStepDt, and 4× that at the end of a leg, whose last step lands
    // on the target microstep from up to (√2 + √6)²/4 ≈ 3.7 accel·kStepDt, as every move does.
    // (The unramped homing jumped by the whole homing speed, 312 accel·kStepDt here.)
    const double dv_max = 4 * p.config.accel * MotorNode::kStepDt * step;
    double v_prev = bench.node().output_rate(), worst_dv = 0, v_top = 0;
    bool reversed = false;
    for (int i = 0; i < 100000 && (bench.node().status().flags & kMotorHoming); ++i) {
      bench.run_for(MotorNode::kStepDt);
      const double v = bench.node().output_rate();
      worst_dv = std::max(worst_dv, std::abs(v - v_prev));
      v_top = std::max(v_top, std::abs(v));
      if (v * v_prev < 0) reversed = true;
      v_prev = v;
    }
    EXPECT_FALSE(bench.node().status().flags & kMotorHoming) << "homing did not end";
    EXPECT_LE(worst_dv, dv_max * (1 + 1e-9)) << "a step in speed";
    EXPECT_NEAR(v_top, p.homing_speed * step, 1e-9) << "never reached the homing speed";
    EXPECT_TRUE(reversed) << "the switch is found from above, then left upwards";
    EXPECT_EQ(bench.node().output_rate(), 0.0);
    bench.wait_idle();
    const MotorStatus s = bench.status();
    EXPECT_TRUE(s.flags & kMotorHomed);
    EXPECT_EQ(s.position, 0);
    // The zero is where the switch opened; braking from the latch speed adds a quarter step.
    const double out = bench.node().output_angle_at(bench.now());
    EXPECT_GT(out, p.home_switch_rad - 1e-5);
    EXPECT_LT(out, p.home_switch_rad + 0.3 * step + 1e-5);
  }
}

TEST(MotorNode, TrapezoidalMoveTakesTheProfileTime) {
  MotorNodeParams p = params();
  p.config.settle_ms = 0;
  p.ring_rad = 0;
  Bench bench(p);
  bench.home();
  const double t0 = bench.now();
  ASSERT_TRUE(bench.move(96000).ok());
  // v = 48000, a = 96000: 0.5 s up, 0.5 s down (12000 steps each), 72000 steps cruising 1.5 s.
  double t_end = 0;
  for (int i = 0; i < 400; ++i) {
    bench.run_for(0.01);
    if (!(bench.status().flags & kMotorMoving)) {
      t_end = bench.now() - t0;
      break;
    }
  }
  EXPECT_NEAR(t_end, 2.5, 0.03);
  EXPECT_EQ(bench.status().position, 96000);
}

TEST(MotorNode, BacklashDependsOnApproachUnlessCompensated) {
  for (uint16_t approach : {0, 200}) {
    MotorNodeParams p = params();
    p.config.approach_steps = approach;
    Bench bench(p);
    bench.home();
    ASSERT_TRUE(bench.move(5000).ok());
    bench.wait_idle();
    const double from_below = bench.node().output_angle_at(bench.now());
    ASSERT_TRUE(bench.move(9000).ok());
    bench.wait_idle();
    ASSERT_TRUE(bench.move(5000).ok());
    bench.wait_idle();
    const double from_above = bench.node().output_angle_at(bench.now());
    EXPECT_EQ(bench.status().position, 5000);
    if (approach == 0) {
      EXPECT_NEAR(from_above - from_below, p.backlash_rad, 1e-6);
    } else {
      EXPECT_NEAR(from_above - from_below, 0.0, 1e-6);
    }
  }
}

TEST(MotorNode, SettlingFlagCoversTheRinging) {
  MotorNodeParams p = params();
  Bench bench(p);
  bench.home();
  ASSERT_TRUE(bench.move(20000).ok());
  // Wait for the end of the motion itself.
  while (bench.status().flags & kMotorMoving) bench.run_for(0.002);
  MotorStatus s = bench.status();
  EXPECT_TRUE(s.flags & kMotorSettling);
  // The angle it comes to rest at (homing leaves the count's zero within one integration step
  // of the switch, so take it from the node itself, much later).
  double worst_early = 0;
  std::vector<double> early;
  for (int i = 0; i < 20; ++i) {
    bench.run_for(0.005);
    early.push_back(bench.node().output_angle_at(bench.now()));
  }
  const double waited = bench.wait_idle();
  const double at_clear = bench.node().output_angle_at(bench.now());
  bench.run_for(3.0);
  const double rest = bench.node().output_angle_at(bench.now());
  for (double a : early) worst_early = std::max(worst_early, std::abs(a - rest));
  EXPECT_GT(worst_early, 0.3 * p.ring_rad) << "no ringing right after the stop";
  EXPECT_NEAR(waited + 0.1, p.config.settle_ms * 1e-3, 0.03);
  // Once the flag clears the load is within e^-(settle/tau) of the ringing amplitude.
  const double bound = p.ring_rad * std::exp(-p.config.settle_ms * 1e-3 / p.ring_tau_s) * 1.2;
  EXPECT_LT(std::abs(at_clear - rest), bound + 1e-9);
}

TEST(MotorNode, StopDeceleratesToRest) {
  MotorNodeParams p = params();
  Bench bench(p);
  bench.home();
  ASSERT_TRUE(bench.move(400000).ok());
  bench.run_for(0.6);  // cruising at 48000 steps/s
  auto r = bench.call(make_motor_stop(21, 40));
  ASSERT_TRUE(r.ok());
  ASSERT_TRUE(parse_motor_status(r.value()).ok());
  const int32_t at_stop = bench.status().position;
  bench.wait_idle();
  const int32_t end = bench.status().position;
  // Braking distance v²/2a = 12000 steps.
  EXPECT_NEAR(end - at_stop, 12000, 600);
  EXPECT_LT(end, 400000);
}

TEST(MotorNode, StopInputBrakesAndAllowsOnlyTheReverse) {
  MotorNodeParams p = params();
  p.config.settle_ms = 0;
  Bench bench(p);
  bench.home();
  ASSERT_TRUE(bench.move(400000).ok());
  bench.run_for(0.6);  // cruising upwards at 48000 steps/s
  const int32_t at_stop = bench.status().position;
  bench.node().set_stop_input(true);
  EXPECT_EQ(bench.node().tripped_direction(), 1);
  bench.wait_idle();
  // Braked at accel, as motor-stop does: v²/2a = 12000 steps (the status call's few ms too).
  const int32_t rest = bench.status().position;
  EXPECT_NEAR(rest - at_stop, 12000, 1000);
  // The same direction is acknowledged but does not run; the reply's target is the position.
  ASSERT_TRUE(bench.move(rest + 20000).ok());
  EXPECT_EQ(bench.node().refused_moves(), 1u);
  bench.run_for(0.5);
  MotorStatus s = bench.status();
  EXPECT_EQ(s.position, rest);
  EXPECT_EQ(s.target, rest);
  EXPECT_FALSE(s.flags & kMotorMoving);
  // Homing is refused too (it may lead anywhere).
  auto h = bench.call(make_motor_home(21, 50));
  ASSERT_TRUE(h.ok());
  bench.run_for(0.2);
  EXPECT_EQ(bench.status().position, rest);
  EXPECT_TRUE(bench.status().flags & kMotorHomed);
  EXPECT_EQ(bench.node().refused_moves(), 2u);
  // The reverse-only override: back down runs, while the input still reads stop.
  ASSERT_TRUE(bench.move(rest - 30000).ok());
  bench.wait_idle();
  EXPECT_EQ(bench.status().position, rest - 30000);
  EXPECT_TRUE(bench.node().stop_input());
  // Go again: everything runs.
  bench.node().set_stop_input(false);
  EXPECT_EQ(bench.node().tripped_direction(), 0);
  ASSERT_TRUE(bench.move(rest).ok());
  bench.wait_idle();
  EXPECT_EQ(bench.status().position, rest);
}

TEST(MotorNode, StopInputAtRestHoldsEveryMove) {
  MotorNodeParams p = params();
  Bench bench(p);
  bench.home();
  bench.node().set_stop_input(true);
  EXPECT_EQ(bench.node().tripped_direction(), 0);
  for (int32_t target : {5000, -5000}) {
    ASSERT_TRUE(bench.move(target).ok());
    bench.run_for(0.3);
    EXPECT_EQ(bench.status().position, 0) << target;
  }
  EXPECT_EQ(bench.node().refused_moves(), 2u);
}

TEST(MotorNode, ConfigureAndBadLengths) {
  Bench bench(params());
  MotorConfig c{1600, 500, 8000, 16000, 100, 32};
  auto r = bench.call(make_motor_configure(21, 3, c));
  ASSERT_TRUE(r.ok());
  auto back = parse_motor_config(r.value());
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_EQ(back->reduction_x100, 500);
  auto g = bench.call(make_motor_get_config(21, 4));
  ASSERT_TRUE(g.ok());
  EXPECT_EQ(parse_motor_config(g.value())->approach_steps, 32);
  Request bad = make_motor_status(21, 5);
  bad.payload = {1, 2};
  auto rb = bench.call(bad);
  ASSERT_TRUE(rb.ok());
  EXPECT_EQ(rb->status, kStatusBadLength);
  Request unknown = make_motor_status(21, 6);
  unknown.cmd = 0x6E;
  auto ru = bench.call(unknown);
  ASSERT_TRUE(ru.ok());
  EXPECT_EQ(ru->status, kStatusUnknownCommand);
}

}  // namespace
}  // namespace plumb::campaign
