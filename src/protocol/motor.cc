#include "protocol/motor.h"

#include <cmath>
#include <numbers>
#include <string>
#include <utility>
#include <vector>

#include "protocol/reply_check.h"

namespace plumb::protocol {
namespace {

using detail::make_request;
using detail::payload_size_error;
using detail::reply_problem;

Status check_status(const ReplyFrame& r) {
  switch (r.status) {
    case kStatusOk:
      return Status::Ok();
    case kStatusUnknownCommand:
      return reply_problem(r, "refused as an unknown command; is this a motor node (type 2)?");
    case kStatusBadLength:
      return reply_problem(r, "refused: payload length does not match");
    case kStatusBadValue:
      return reply_problem(r, r.cmd == kCmdMotorMove
                                  ? "refused: the motor is not homed; send motor-home first"
                                  : "refused: a field is out of range");
    default:
      return reply_problem(r, "refused with status " + std::to_string(r.status));
  }
}

}  // namespace

bool motor_config_valid(const MotorConfig& c) {
  return c.microsteps_per_rev >= 1 && c.reduction_x100 >= 1 && c.max_speed >= 1 && c.accel >= 1;
}

double motor_steps_per_output_rev(const MotorConfig& c) {
  return c.microsteps_per_rev * (c.reduction_x100 / 100.0);
}

int32_t motor_steps_for(double angle_rad, const MotorConfig& c) {
  return static_cast<int32_t>(
      std::lround(angle_rad / (2 * std::numbers::pi) * motor_steps_per_output_rev(c)));
}

void encode_motor_status(const MotorStatus& v, uint8_t* out) {
  put_u32(out, static_cast<uint32_t>(v.position));
  put_u32(out + 4, static_cast<uint32_t>(v.target));
  put_u16(out + 8, v.flags);
  put_u16(out + 10, v.moves);
}

bool decode_motor_status(const uint8_t* in, size_t len, MotorStatus* out) {
  if (len != kMotorStatusSize) return false;
  out->position = static_cast<int32_t>(get_u32(in));
  out->target = static_cast<int32_t>(get_u32(in + 4));
  out->flags = get_u16(in + 8);
  out->moves = get_u16(in + 10);
  return true;
}

void encode_motor_config(const MotorConfig& v, uint8_t* out) {
  put_u16(out, v.microsteps_per_rev);
  put_u16(out + 2, v.reduction_x100);
  put_u32(out + 4, v.max_speed);
  put_u32(out + 8, v.accel);
  put_u16(out + 12, v.settle_ms);
  put_u16(out + 14, v.approach_steps);
}

bool decode_motor_config(const uint8_t* in, size_t len, MotorConfig* out) {
  if (len != kMotorConfigSize) return false;
  MotorConfig c;
  c.microsteps_per_rev = get_u16(in);
  c.reduction_x100 = get_u16(in + 2);
  c.max_speed = get_u32(in + 4);
  c.accel = get_u32(in + 8);
  c.settle_ms = get_u16(in + 12);
  c.approach_steps = get_u16(in + 14);
  if (!motor_config_valid(c)) return false;
  *out = c;
  return true;
}

void encode_sky_position(const SkyPosition& v, uint8_t* out) {
  put_u32(out, static_cast<uint32_t>(v.ha_1e8rad));
  put_u32(out + 4, static_cast<uint32_t>(v.dec_1e8rad));
}

bool decode_sky_position(const uint8_t* in, size_t len, SkyPosition* out) {
  if (len != kSkyPositionSize) return false;
  out->ha_1e8rad = static_cast<int32_t>(get_u32(in));
  out->dec_1e8rad = static_cast<int32_t>(get_u32(in + 4));
  return true;
}

Request make_sky_position(uint8_t address, uint8_t seq) {
  return make_request(address, kCmdSkyPosition, seq);
}

Result<SkyPositionRad> parse_sky_position(const ReplyFrame& reply) {
  if (reply.cmd != kCmdSkyPosition) return reply_problem(reply, "expected a reply to sky-position");
  if (reply.status == kStatusNoData) return reply_problem(reply, "no solved image yet; retry");
  if (Status s = check_status(reply); !s.ok()) return s;
  SkyPosition v;
  if (!decode_sky_position(reply.payload.data(), reply.payload.size(), &v)) {
    return payload_size_error(reply, kSkyPositionSize);
  }
  return SkyPositionRad{v.ha_1e8rad * 1e-8, v.dec_1e8rad * 1e-8};
}

Request make_motor_status(uint8_t address, uint8_t seq) {
  return make_request(address, kCmdMotorStatus, seq);
}

Request make_motor_move(uint8_t address, uint8_t seq, int32_t target_steps) {
  std::vector<uint8_t> p(4);
  put_u32(p.data(), static_cast<uint32_t>(target_steps));
  return make_request(address, kCmdMotorMove, seq, std::move(p));
}

Request make_motor_home(uint8_t address, uint8_t seq) {
  return make_request(address, kCmdMotorHome, seq);
}

Request make_motor_configure(uint8_t address, uint8_t seq, const MotorConfig& config) {
  std::vector<uint8_t> p(kMotorConfigSize);
  encode_motor_config(config, p.data());
  return make_request(address, kCmdMotorConfigure, seq, std::move(p));
}

Request make_motor_get_config(uint8_t address, uint8_t seq) {
  return make_request(address, kCmdMotorGetConfig, seq);
}

Request make_motor_stop(uint8_t address, uint8_t seq) {
  return make_request(address, kCmdMotorStop, seq);
}

Result<MotorStatus> parse_motor_status(const ReplyFrame& reply) {
  if (reply.cmd != kCmdMotorStatus && reply.cmd != kCmdMotorMove && reply.cmd != kCmdMotorHome &&
      reply.cmd != kCmdMotorStop) {
    return reply_problem(reply, "expected a reply to motor-status, -move, -home or -stop");
  }
  if (Status s = check_status(reply); !s.ok()) return s;
  MotorStatus v;
  if (!decode_motor_status(reply.payload.data(), reply.payload.size(), &v)) {
    return payload_size_error(reply, kMotorStatusSize);
  }
  return v;
}

Result<MotorConfig> parse_motor_config(const ReplyFrame& reply) {
  if (reply.cmd != kCmdMotorConfigure && reply.cmd != kCmdMotorGetConfig) {
    return reply_problem(reply, "expected a reply to motor-configure or motor-get-config");
  }
  if (Status s = check_status(reply); !s.ok()) return s;
  MotorConfig v;
  if (!decode_motor_config(reply.payload.data(), reply.payload.size(), &v)) {
    return reply_problem(reply, "malformed motor configuration (" +
                                    std::to_string(reply.payload.size()) + " bytes, expected " +
                                    std::to_string(kMotorConfigSize) + ", all fields >= 1)");
  }
  return v;
}

}  // namespace plumb::protocol
