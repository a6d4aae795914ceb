#include "campaign/motor_node.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "protocol/wire.h"

namespace plumb::campaign {
namespace {

constexpr double kTickHz = 115200.0;  // FrameReceiver ticks, as in the sensor firmware
constexpr double kHistoryS = 0.05;

}  // namespace

uint16_t receiver_ticks(double t_s) {
  return static_cast<uint16_t>(static_cast<uint64_t>(t_s * kTickHz) & 0xFFFF);
}

void init_receiver(protocol::FrameReceiver* rx, uint8_t* buffer, uint8_t max_payload,
                   uint8_t address, double baud) {
  const double char_ticks = 11.0 * kTickHz / baud;
  rx->init(buffer, max_payload, address, static_cast<uint16_t>(std::ceil(2 * char_ticks)),
           static_cast<uint16_t>(0.02 * kTickHz));
}

void queue_reply(uint8_t address, uint8_t cmd, uint8_t seq, uint8_t status, const uint8_t* payload,
                 uint8_t len, double t_s, double delay_s, double baud, double* tx_free_s,
                 std::vector<bus::TimedWord>* out) {
  uint8_t body[protocol::kMaxPayload];
  PLUMB_CHECK(len < protocol::kMaxPayload);
  body[0] = status;
  std::copy(payload, payload + len, body + 1);
  uint8_t frame[protocol::kMaxPayload + protocol::kFrameOverhead];
  const size_t n = protocol::encode_frame(address, cmd | protocol::kReplyFlag, seq, body,
                                          static_cast<uint8_t>(len + 1), frame);
  const double char_s = 11.0 / baud;
  double t = std::max(t_s + delay_s, *tx_free_s);
  for (size_t i = 0; i < n; ++i) {
    t += char_s;
    out->push_back({t, protocol::data_word(frame[i])});
  }
  *tx_free_s = t;
}

std::vector<bus::TimedWord> take_words_until(std::vector<bus::TimedWord>* out, double now_s) {
  auto split = std::partition_point(out->begin(), out->end(),
                                    [now_s](const bus::TimedWord& w) { return w.end_s <= now_s; });
  std::vector<bus::TimedWord> ready(out->begin(), split);
  out->erase(out->begin(), split);
  return ready;
}

MotorNode::MotorNode(const MotorNodeParams& params) : params_(params), config_(params.config) {
  PLUMB_CHECK(protocol::motor_config_valid(config_));
  init_receiver(&rx_, rx_buf_, 32, params_.address, params_.baud);
  motor_rad_ = params_.start_rad;
  output_rad_ = params_.start_rad;
  zero_rad_ = params_.start_rad;
  history_.push_back({0.0, output_rad_});
}

double MotorNode::step_rad() const {
  return 2 * std::numbers::pi / protocol::motor_steps_per_output_rev(config_);
}

protocol::MotorStatus MotorNode::status() const {
  protocol::MotorStatus s{};
  s.position = static_cast<int32_t>(std::lround(pos_steps_));
  s.target = at_rest_ ? s.position : static_cast<int32_t>(std::lround(final_target_));
  uint16_t f = 0;
  if (!at_rest_) f |= protocol::kMotorMoving;
  if (at_rest_ && now_s_ - rest_since_s_ < config_.settle_ms * 1e-3) f |= protocol::kMotorSettling;
  if (homed_) f |= protocol::kMotorHomed;
  if (homing_ != Homing::kIdle) f |= protocol::kMotorHoming;
  if (approach_leg_) f |= protocol::kMotorApproach;
  s.flags = f;
  s.moves = moves_;
  return s;
}

void MotorNode::start_leg(double target_steps, double speed) {
  target_ = target_steps;
  leg_speed_ = speed;
  at_rest_ = false;
}

double MotorNode::latch_speed() const {
  // Braking from it at `accel` takes a quarter of a microstep: the homed axis rests on the
  // count 0 (lround), a quarter step at most beyond the switch.
  return std::min(params_.homing_speed, 0.5 * std::sqrt(2.0 * config_.accel));
}

void MotorNode::integrate(double dt) {
  if (at_rest_) return;
  const double a = config_.accel;
  bool leg_done = false;
  // The homing's runs at a set speed (all but kReturn, a trapezoidal leg): the speed ramps to
  // it at `accel`, reversing through zero if need be, as every move does.
  double run_speed = 0;
  bool run = true;
  switch (homing_) {
    case Homing::kClear:
      run_speed = params_.homing_speed;
      break;
    case Homing::kSeek:
      run_speed = -params_.homing_speed;
      break;
    case Homing::kLatch:
      run_speed = latch_speed();
      break;
    case Homing::kLatchStop:
      run_speed = 0;
      break;
    case Homing::kIdle:
    case Homing::kReturn:
      run = false;
      break;
  }
  if (run) {
    velocity_ += std::clamp(run_speed - velocity_, -a * dt, a * dt);
    pos_steps_ += velocity_ * dt;
  } else {
    const double d = target_ - pos_steps_;
    if (std::abs(d) <= std::abs(velocity_) * dt + 1e-9 &&
        std::abs(velocity_) <= std::sqrt(2 * a * std::abs(d)) + a * dt) {
      pos_steps_ = target_;
      velocity_ = 0;
      leg_done = true;
    } else {
      const double want = std::copysign(std::min(leg_speed_, std::sqrt(2 * a * std::abs(d))), d);
      // Speeding up is limited by the acceleration; braking follows the exact braking curve
      // v = sqrt(2 a d), so that the move ends on its target without overshooting (which
      // would reverse the motor and take up the backlash the other way). Only towards the
      // target: a leg that starts at or behind a moving motor (homing's return leg) brakes and
      // reverses at `accel`, never by a step in speed.
      if (std::abs(want) < std::abs(velocity_) && want * velocity_ > 0) {
        velocity_ = want;
      } else {
        velocity_ += std::clamp(want - velocity_, -a * dt, a * dt);
      }
      pos_steps_ += velocity_ * dt;
      if ((target_ - pos_steps_) * d < 0) {  // crossed the target within this step
        pos_steps_ = target_;
        velocity_ = 0;
        leg_done = true;
      }
    }
  }
  motor_rad_ = zero_rad_ + pos_steps_ * step_rad();
  // Backlash: the load follows the motor through a dead band of backlash_rad.
  const double half = 0.5 * params_.backlash_rad;
  output_rad_ = motor_rad_ - std::clamp(motor_rad_ - output_rad_, -half, half);

  const bool closed = output_rad_ <= params_.home_switch_rad;
  switch (homing_) {
    case Homing::kClear:
      if (!closed) homing_ = Homing::kSeek;
      break;
    case Homing::kSeek:
      if (closed) {
        // Back up to where the switch closed (the motor's count knows it): the load is then
        // still on the switch by the backlash, which the latch run takes up slowly.
        homing_ = Homing::kReturn;
        start_leg(pos_steps_, params_.homing_speed);
      }
      break;
    case Homing::kReturn:
      if (leg_done) {
        homing_ = Homing::kLatch;
        leg_done = false;
      }
      break;
    case Homing::kLatch:
      if (!closed) {
        homing_ = Homing::kLatchStop;
        homed_ = true;
        zero_rad_ = motor_rad_;
        pos_steps_ = 0;
      }
      break;
    case Homing::kLatchStop:
      if (velocity_ == 0) {
        homing_ = Homing::kIdle;
        target_ = final_target_ = std::round(pos_steps_);
        leg_done = true;
      }
      break;
    case Homing::kIdle:
      break;
  }
  if (leg_done) {
    if (approach_leg_) {
      approach_leg_ = false;
      start_leg(final_target_, config_.max_speed);
      return;
    }
    at_rest_ = true;
    rest_since_s_ = now_s_ + dt;
    ring_start_s_ = now_s_ + dt;
    ++moves_;
  }
}

void MotorNode::brake() {
  approach_leg_ = false;
  homing_ = Homing::kIdle;
  const double d = velocity_ * velocity_ / (2.0 * config_.accel);
  final_target_ = std::round(pos_steps_ + std::copysign(d, velocity_));
  if (velocity_ == 0) final_target_ = std::round(pos_steps_);
  start_leg(final_target_, config_.max_speed);
}

void MotorNode::set_stop_input(bool stop) {
  if (stop == stop_input_) return;
  stop_input_ = stop;
  tripped_dir_ = 0;
  if (!stop || at_rest_) return;
  tripped_dir_ = velocity_ > 0 ? 1 : velocity_ < 0 ? -1 : (target_ > pos_steps_ ? 1 : -1);
  brake();
}

double MotorNode::ring_at(double t_s) const {
  const double u = t_s - ring_start_s_;
  if (u <= 0 || params_.ring_rad == 0) return 0;
  return params_.ring_rad * std::exp(-u / params_.ring_tau_s) *
         std::sin(2 * std::numbers::pi * params_.ring_hz * u);
}

void MotorNode::advance_to(double t_s) {
  if (!driven_) drive_to(t_s);
}

void MotorNode::drive_to(double t_s) {
  // The history must reach kHistoryS before the node's clock at the start of this call, not
  // before its end: the sensor nodes are advanced over the same interval after the motors, and
  // sample every instant in it (plus the scene's 4 ms of second differences). A bus step can
  // be long (a simulator thread held up for 4 ms of real time is 80 ms simulated at 20x);
  // trimming to the end of the step gave those samples the oldest kept angle, a pose frozen
  // in the past whose edge the second differences turned into several g.
  const double keep_from_s = now_s_ - kHistoryS;
  while (now_s_ + kStepDt <= t_s) {
    integrate(kStepDt);
    now_s_ += kStepDt;
    history_.push_back({now_s_, output_rad_});
    if (rx_.poll(receiver_ticks(now_s_))) handle_frame(now_s_);
  }
  while (history_.size() > 2 && history_.front().t < keep_from_s) history_.pop_front();
}

double MotorNode::output_angle_at(double t_s) const {
  double base = history_.back().angle;
  if (t_s > history_.back().t && history_.size() >= 2) {
    // After the last integration step (the bus time lies up to one step beyond it, and a
    // host sensor node handed a word with a future end runs ahead to it): carry on at the
    // load's last rate. Holding the last angle there put a kink into the path, which the
    // scene's second differences turned into up to 0.3 g (within a step) and several g (a
    // word ahead) of spurious acceleration at 20 deg/s: saturated tube bins that tripped the
    // interlock. The error left is the acceleration's, a·Δt²/2.
    const Sample& lo = history_[history_.size() - 2];
    const Sample& hi = history_.back();
    base += (hi.angle - lo.angle) / (hi.t - lo.t) * (t_s - hi.t);
  } else if (t_s < history_.back().t) {
    auto it = std::lower_bound(history_.begin(), history_.end(), t_s,
                               [](const Sample& s, double t) { return s.t < t; });
    if (it == history_.begin()) {
      base = it->angle;
    } else {
      const Sample& hi = *it;
      const Sample& lo = *(it - 1);
      base = lo.angle + (hi.angle - lo.angle) * (t_s - lo.t) / (hi.t - lo.t);
    }
  }
  return base + ring_at(t_s);
}

void MotorNode::on_word(bus::Word w, double end_s) { rx_.push(w, receiver_ticks(end_s)); }

std::vector<bus::TimedWord> MotorNode::take_output() { return take_words_until(&out_, now_s_); }

void MotorNode::handle_frame(double t_s) {
  using namespace protocol;
  const uint8_t cmd = rx_.frame_cmd();
  const uint8_t seq = rx_.frame_seq();
  const uint8_t len = rx_.frame_len();
  const uint8_t* p = rx_.frame_payload();
  const bool multicast = rx_.frame_is_multicast();
  uint8_t out[32];
  uint8_t status = kStatusOk;
  uint8_t out_len = 0;
  rx_.release();
  switch (cmd) {
    case kCmdIdentify: {
      if (len != 0) {
        status = kStatusBadLength;
        break;
      }
      IdentifyReply id{};
      id.node_type = kNodeTypeMotor;
      id.protocol_version = kProtocolVersion;
      id.fw_major = 1;
      id.uid = params_.uid;
      id.max_request_payload = 32;
      encode_identify(id, out);
      out_len = kIdentifySize;
      break;
    }
    case kCmdMotorStatus:
    case kCmdMotorMove:
    case kCmdMotorHome:
    case kCmdMotorStop: {
      const uint8_t want = cmd == kCmdMotorMove ? 4 : 0;
      if (len != want) {
        status = kStatusBadLength;
        break;
      }
      if (cmd == kCmdMotorMove) {
        if (!homed_ || homing_ != Homing::kIdle) {
          status = kStatusBadValue;
          break;
        }
        const double target = static_cast<int32_t>(get_u32(p));
        const bool down = target < std::lround(pos_steps_) || (!at_rest_ && target < pos_steps_);
        if (stop_input_) {
          // The reverse-only override: only against the direction the input stopped.
          const bool reverse = tripped_dir_ != 0 && (down ? -1 : 1) == -tripped_dir_ &&
                               target != std::lround(pos_steps_);
          if (!reverse) {
            ++refused_moves_;
            encode_motor_status(this->status(), out);
            out_len = kMotorStatusSize;
            break;
          }
          final_target_ = target;
          approach_leg_ = false;
          start_leg(target, config_.max_speed);
          encode_motor_status(this->status(), out);
          out_len = kMotorStatusSize;
          break;
        }
        final_target_ = target;
        approach_leg_ = config_.approach_steps > 0 && down;
        start_leg(approach_leg_ ? target - config_.approach_steps : target, config_.max_speed);
      } else if (cmd == kCmdMotorHome && stop_input_) {
        ++refused_moves_;
      } else if (cmd == kCmdMotorHome) {
        approach_leg_ = false;
        homed_ = false;
        homing_ = output_rad_ <= params_.home_switch_rad ? Homing::kClear : Homing::kSeek;
        at_rest_ = false;
      } else if (cmd == kCmdMotorStop && !at_rest_) {
        brake();
      }
      encode_motor_status(this->status(), out);
      out_len = kMotorStatusSize;
      break;
    }
    case kCmdMotorConfigure: {
      MotorConfig c;
      if (len != kMotorConfigSize) {
        status = kStatusBadLength;
      } else if (!decode_motor_config(p, len, &c) || !at_rest_) {
        status = kStatusBadValue;
      } else {
        // The count keeps its meaning in output angle: rescale it to the new step size.
        const double rad = pos_steps_ * step_rad();
        config_ = c;
        pos_steps_ = std::round(rad / step_rad());
        zero_rad_ = motor_rad_ - pos_steps_ * step_rad();
        encode_motor_config(config_, out);
        out_len = kMotorConfigSize;
      }
      break;
    }
    case kCmdMotorGetConfig:
      if (len != 0) {
        status = kStatusBadLength;
        break;
      }
      encode_motor_config(config_, out);
      out_len = kMotorConfigSize;
      break;
    default:
      status = kStatusUnknownCommand;
      break;
  }
  if (multicast) return;
  queue_reply(params_.address, cmd, seq, status, out, status == kStatusOk ? out_len : 0, t_s,
              params_.reply_delay_s, params_.baud, &tx_free_s_, &out_);
}

}  // namespace plumb::campaign
