// Motor-controller nodes on the plumb bus (node type kNodeTypeMotor, commands 0x40..0x6F).
//
// A motor node drives one stepper motor through a timing-pulley reduction: a calibration rig's
// gear, a telescope mount's hour or declination axis, or the single-axis rig's holder. It
// speaks the same frames as a sensor node (wire.h: addr len cmd seq payload crc, every reply
// payload starting with a status byte) and also answers Identify (node_type = 2). Positions are
// signed microstep counts of the motor since homing; the output angle is
//   angle_rad = 2π · position / (microsteps_per_rev · reduction_x100 / 100).
// docs/protocol-motor.md describes the same byte by byte with worked examples (the tests use
// them as vectors).
//
//   Request r = make_motor_move(7, seq, target_steps);      // start a move
//   ... r = make_motor_status(7, seq) until !(status.flags & kMotorMoving|kMotorSettling)
//   Result<MotorStatus> s = parse_motor_status(reply);
//
// Commands:
//   0x40 motor-status     —                      -> MotorStatus (12)
//   0x41 motor-move       target i32             -> MotorStatus (12); status 3 when not homed
//   0x42 motor-home       —                      -> MotorStatus (12), homing started
//   0x43 motor-configure  MotorConfig (16)       -> MotorConfig (16) now in force
//   0x44 motor-get-config —                      -> MotorConfig (16)
//   0x45 motor-stop       —                      -> MotorStatus (12), decelerating to rest
// and, for an astrometry node (node type 3: a guide camera with a plate solver; in simulation
// the scene's truth plus noise), in the same range:
//   0x50 sky-position     —                      -> SkyPosition (8)
#pragma once

#include <cstddef>
#include <cstdint>

#include "core/status.h"
#include "protocol/master.h"
#include "protocol/wire.h"

namespace plumb::protocol {

enum MotorCommand : uint8_t {
  kCmdMotorStatus = 0x40,
  kCmdMotorMove = 0x41,
  kCmdMotorHome = 0x42,
  kCmdMotorConfigure = 0x43,
  kCmdMotorGetConfig = 0x44,
  kCmdMotorStop = 0x45,
  kCmdSkyPosition = 0x50,
};

constexpr uint8_t kNodeTypeAstrometry = 0x03;

// MotorStatus.flags bits.
enum MotorFlag : uint16_t {
  kMotorMoving = 1u << 0,    // the motor is stepping (a move, a stop ramp or homing)
  kMotorSettling = 1u << 1,  // at rest since less than settle_ms: the load may still ring
  kMotorHomed = 1u << 2,     // position counts from the home switch
  kMotorHoming = 1u << 3,    // a home run is in progress
  kMotorApproach = 1u << 4,  // on the anti-backlash approach leg of a move
};

struct MotorStatus {
  int32_t position;  // microsteps since the home switch (the motor's own count)
  int32_t target;    // microsteps; equals position at rest
  uint16_t flags;    // MotorFlag bits
  uint16_t moves;    // completed moves since power-up (mod 2^16)
};
constexpr uint8_t kMotorStatusSize = 12;

struct MotorConfig {
  uint16_t microsteps_per_rev;  // motor microsteps per motor revolution, >= 1 (200 × 16 = 3200)
  uint16_t reduction_x100;  // motor revolutions per output revolution × 100, >= 1 (60:20 = 300)
  uint32_t max_speed;       // microsteps per second, >= 1
  uint32_t accel;           // microsteps per second², >= 1
  uint16_t settle_ms;       // time at rest before the settling flag clears
  uint16_t approach_steps;  // anti-backlash: every move ends moving upwards by at least this
                            // many microsteps (0 = off)
};
constexpr uint8_t kMotorConfigSize = 16;
bool motor_config_valid(const MotorConfig& c);

// Microsteps per output revolution (microsteps_per_rev · reduction_x100 / 100).
double motor_steps_per_output_rev(const MotorConfig& c);
// The microstep position nearest to an output angle, radians.
int32_t motor_steps_for(double angle_rad, const MotorConfig& c);

void encode_motor_status(const MotorStatus& v, uint8_t* out);
bool decode_motor_status(const uint8_t* in, size_t len, MotorStatus* out);
void encode_motor_config(const MotorConfig& v, uint8_t* out);
bool decode_motor_config(const uint8_t* in, size_t len, MotorConfig* out);

// The mechanical hour angle and declination of the optical axis when the image was taken.
struct SkyPosition {
  int32_t ha_1e8rad;   // τ, 1e-8 rad, west positive, (−π, π]
  int32_t dec_1e8rad;  // δ, 1e-8 rad, (−π, π] (|δ| > π/2: the other side of the pier)
};
constexpr uint8_t kSkyPositionSize = 8;
void encode_sky_position(const SkyPosition& v, uint8_t* out);
bool decode_sky_position(const uint8_t* in, size_t len, SkyPosition* out);

// Master side.
Request make_motor_status(uint8_t address, uint8_t seq);
Request make_motor_move(uint8_t address, uint8_t seq, int32_t target_steps);
Request make_motor_home(uint8_t address, uint8_t seq);
Request make_motor_configure(uint8_t address, uint8_t seq, const MotorConfig& config);
Request make_motor_get_config(uint8_t address, uint8_t seq);
Request make_motor_stop(uint8_t address, uint8_t seq);
Request make_sky_position(uint8_t address, uint8_t seq);

// Replies to status, move, home and stop. kInvalidInput naming the node and the command for a
// refusal (status byte not ok: "not homed" for move, status 3) or a malformed payload.
Result<MotorStatus> parse_motor_status(const ReplyFrame& reply);
// Replies to configure and get-config.
Result<MotorConfig> parse_motor_config(const ReplyFrame& reply);
// Reply to sky-position: (τ, δ) in radians. Status 4 (no data): no image solved yet.
struct SkyPositionRad {
  double ha_rad;
  double dec_rad;
};
Result<SkyPositionRad> parse_sky_position(const ReplyFrame& reply);

}  // namespace plumb::protocol
