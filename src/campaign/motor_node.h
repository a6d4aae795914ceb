// MotorNode: a simulated stepper-motor controller on the simulated bus (a bus::SimNode).
//
// It answers the motor commands of protocol/motor.h (and Identify, node type 2) like the
// firmware of a real controller would, and models the mechanics behind it so that the scene
// (campaign/scene.h) can ask for the true output angle at any simulated time:
//   - a trapezoidal speed profile (max_speed, accel of MotorConfig), integrated every
//     kStepDt = 0.2 ms of simulated time; a move ends exactly on its target microstep;
//   - the timing-pulley reduction: output angle = motor angle / (reduction_x100 / 100);
//   - backlash: the output follows the motor through a dead band of `backlash_rad` (output
//     radians), so the output angle depends on the direction of the last approach unless the
//     anti-backlash approach (approach_steps > 0: every move ends upwards) is configured;
//   - settling: every stop excites a damped oscillation of the load, amplitude ring_rad,
//     time constant ring_tau_s, frequency ring_hz; the node reports kMotorSettling until
//     settle_ms after the stop;
//   - homing: at power-up the output sits at `start_rad` and the position count means nothing
//     (kMotorHomed clear; motor-move is refused with status 3). motor-home finds the home
//     switch (closed while the output angle is <= home_switch_rad) as a real controller does,
//     with every speed change ramped at `accel` like a move (no step in speed anywhere): up
//     off the switch at homing_speed if it starts closed; down at homing_speed until it
//     closes (braking carries the axis past it); back up to where it closed (a trapezoidal
//     leg); then up at the latch speed, min(homing_speed, √(2·accel)/2) microsteps/s, until
//     it opens, where the count is set to 0; the axis then brakes to rest within a quarter of
//     a microstep (the count reads 0). Afterwards output angle = home_switch_rad + 2π ·
//     position / steps_per_output_rev (for an upward approach). The scope's axes (20°/s,
//     20°/s², switch 11–17° below the start) take about 4 s.
//   - a stop input (set_stop_input), as a real mount's limit input or motor enable, wired by a
//     scene to a sensor node's interlock pin (SceneOptions::interlock_stop). When it turns to
//     stop, a moving axis brakes to rest at `accel` (as motor-stop does) and remembers the
//     direction it was moving in; homing is abandoned (the axis stays unhomed, as motor-home left
//     it). While it reads stop the axis runs only the reverse-only override: a
//     motor-move whose target lies against the remembered direction runs (without the
//     anti-backlash approach leg, which would first go the forbidden way); any other move, and
//     every move of an axis that was at rest when the input turned to stop, and motor-home,
//     are answered as usual (status ok, the status reply) but do not run: the reply's target is
//     the position. refused_moves() counts them. The input turning back to go forgets the
//     direction; nothing that was refused starts by itself.
// Deterministic: no random draws; everything follows from the parameters.
//
//   MotorNodeParams p;  p.address = 21;
//   auto motor = std::make_unique<MotorNode>(p);
//   double angle = motor->output_angle_at(t);   // truth, for the scene's sensors
#pragma once

#include <cstdint>
#include <deque>
#include <vector>

#include "bus/sim_bus.h"
#include "protocol/frame.h"
#include "protocol/motor.h"

namespace plumb::campaign {

struct MotorNodeParams {
  uint8_t address = 20;
  uint32_t uid = 0x4D540000;
  double baud = 115200;
  protocol::MotorConfig config = {3200, 300, 48000, 96000, 400, 0};  // 16 × 200 steps, 3:1
  // Mechanics (not visible on the wire).
  double backlash_rad = 2e-3;     // dead band of the output, radians at the output
  double ring_rad = 1e-3;         // oscillation amplitude after a stop, output radians
  double ring_tau_s = 0.06;       // its damping time constant
  double ring_hz = 9.0;           // its frequency
  double start_rad = 0.3;         // output angle at power-up (unhomed)
  double home_switch_rad = 0.0;   // the switch is closed while output angle <= this
  double homing_speed = 6000;     // microsteps per second while homing
  double reply_delay_s = 300e-6;  // from the end of the request to the first reply word
};

// Appends a reply frame (status byte + payload) from node `address` to `out` as time-stamped
// words: the first starts at max(t_s + delay_s, *tx_free_s), the rest follow back to back;
// *tx_free_s becomes the end of the last one. Shared by the scene's simple nodes.
void queue_reply(uint8_t address, uint8_t cmd, uint8_t seq, uint8_t status, const uint8_t* payload,
                 uint8_t len, double t_s, double delay_s, double baud, double* tx_free_s,
                 std::vector<bus::TimedWord>* out);
// The words of `out` whose stop bit ended by now_s, removed from it.
std::vector<bus::TimedWord> take_words_until(std::vector<bus::TimedWord>* out, double now_s);
// FrameReceiver ticks (1/115200 s, 16 bits) at simulated time t_s.
uint16_t receiver_ticks(double t_s);
void init_receiver(protocol::FrameReceiver* rx, uint8_t* buffer, uint8_t max_payload,
                   uint8_t address, double baud);

class MotorNode final : public bus::SimNode {
 public:
  explicit MotorNode(const MotorNodeParams& params);

  uint8_t address() const override { return params_.address; }
  // Runs the node to t_s, unless another node drives it (set_driven).
  void advance_to(double t_s) override;
  // Driven by another node (a scene whose sensor node's output is this node's stop input):
  // the bus's advance_to does nothing, and the driver runs the node with drive_to, in step
  // with itself, before the bus hands the node words or takes its output.
  void set_driven(bool driven) { driven_ = driven; }
  void drive_to(double t_s);
  void on_word(bus::Word w, double end_s) override;
  std::vector<bus::TimedWord> take_output() override;

  // True output angle (radians) at simulated time t_s, for t_s within the last 50 ms before
  // the current time or later than it (then the current angle carried on at the last step's
  // rate: the node's clock is the last step at or before the bus time, and a sensor node may
  // run a little ahead of the bus).
  // Includes backlash and ringing.
  double output_angle_at(double t_s) const;
  // Output angular speed now, rad/s (for the scene's centripetal term).
  double output_rate() const { return velocity_ * step_rad(); }
  double now() const { return now_s_; }
  const protocol::MotorConfig& config() const { return config_; }
  const MotorNodeParams& params() const { return params_; }
  protocol::MotorStatus status() const;
  // The stop input (see above); takes effect at the node's next integration step.
  void set_stop_input(bool stop);
  bool stop_input() const { return stop_input_; }
  // The direction (+1, -1) the axis was moving in when the input last turned to stop, 0 when it
  // was at rest or the input reads go.
  int tripped_direction() const { return tripped_dir_; }
  uint32_t refused_moves() const { return refused_moves_; }

  static constexpr double kStepDt = 2e-4;

 private:
  double step_rad() const;
  void integrate(double dt);
  void handle_frame(double t_s);
  void start_leg(double target_steps, double speed);
  double ring_at(double t_s) const;
  double latch_speed() const;
  void brake();

  MotorNodeParams params_;
  protocol::MotorConfig config_;
  protocol::FrameReceiver rx_;
  uint8_t rx_buf_[64] = {};
  std::vector<bus::TimedWord> out_;
  double tx_free_s_ = 0;

  double now_s_ = 0;
  double motor_rad_ = 0;   // motor-side angle, output radians (continuous)
  double output_rad_ = 0;  // load angle without ringing
  double zero_rad_ = 0;    // motor_rad_ at position 0
  double pos_steps_ = 0;   // (motor_rad_ - zero_rad_) / step_rad()
  double velocity_ = 0;    // microsteps per second
  double target_ = 0;      // microsteps, the current leg's target
  double final_target_ = 0;
  double leg_speed_ = 0;
  bool approach_leg_ = false;
  // motor-home's phases (see the header comment): off the switch if it starts closed, down
  // until it closes, back to that point, then slowly up until it opens (the zero), and stop.
  enum class Homing { kIdle, kClear, kSeek, kReturn, kLatch, kLatchStop } homing_ = Homing::kIdle;
  bool homed_ = false;
  bool at_rest_ = true;
  double rest_since_s_ = -1e9;
  double ring_start_s_ = -1e9;
  uint16_t moves_ = 0;
  bool driven_ = false;
  bool stop_input_ = false;
  int tripped_dir_ = 0;
  uint32_t refused_moves_ = 0;
  struct Sample {
    double t, angle;
  };
  std::deque<Sample> history_;
};

}  // namespace plumb::campaign
