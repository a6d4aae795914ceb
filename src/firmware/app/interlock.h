// The node's horizon interlock: from one closed bin, is the tube above the limit altitude?
//
// The tube node applies a subset of the calibration (offsets, the affine matrix of Eq. 3 and a
// linear thermal term, Eq. 17; not the per-axis tables of Eqs. 8–12) in 32/64-bit integers and
// compares the altitude of the optical axis with a limit, with hysteresis, without a square
// root or a division beyond the bin mean (docs/interlock.md has the derivation):
//
//   m  = sum / n                                  bin mean, counts, Q16 (two divisions per axis)
//   τ  = t_lo + t_hi − 2·T0                       temperature − T0, 1/256 °C
//   x  = m − o                                    counts, Q16
//   a  = x·(M + τ·Ṁ) + τ·ḋ                        specific force, units of 2^-22 g (Eq. 2, 3, 17)
//   p  = a·ô  (ô: the optical axis in the sensor frame, Q30)   so sin h = p / |a| (Eq. 50)
//   above the limit h0  ⇔  p·|p| > s0·|s0|·|a|²   (s0 = sin h0; sin is monotonic on [−90°, 90°])
//
// Fail-safe: the output reads "stop" from power-up (interlock_init) until a valid reading is
// above limit + hysteresis; it goes back to "stop" on a reading below the limit, on no valid
// configuration (bad CRC, version, range), on a sensor fault (I²C error, saturation, overrun,
// a fault the caller reports: WHO_AM_I, data stuck), without a thermometer when the
// configuration has a thermal term, and when |a| is outside the configured window around 1 g
// (moving or broken). A "go" needs a valid reading above the clearing altitude.
//
// The configuration is never held in RAM: it is read field by field from its EEPROM record
// (or, in tests and host tools, from a byte array) through InterlockRecord. RAM cost: the
// InterlockState (2 bytes) plus the stack of interlock_update, or, for the node's stepped
// arithmetic, an InterlockWork (61 bytes on the AVR) and a shallower stack.
//
// Freestanding C++14 (avr-g++ 5.4): no heap, exceptions, STL or floating point.
#pragma once

#include <stdint.h>

#include "firmware/app/hal.h"

namespace plumb {
namespace firmware {

// ---- The configuration record (docs/interlock.md, "The record"), little-endian ----
constexpr uint8_t kInterlockVersion = 1;
constexpr uint8_t kIlVersion = 0;  // u8 kInterlockVersion
constexpr uint8_t kIlFlags = 1;    // u8: bits 0-1 range code, bit 2 thermal term in use
constexpr uint8_t kIlOffset = 2;   // i32[3] o, counts Q16
constexpr uint8_t kIlMatrix =
    14;  // i32[9] M row-major (M[j][k]: input j, output k), g per count · 2^36
constexpr uint8_t kIlMatrixDot = 50;  // i32[9] Ṁ, M's units per 2^-16 · (1/256 °C): M + τ·Ṁ/2^16
constexpr uint8_t kIlOffsetDot = 86;  // i32[3] ḋ, 2^-22 g per 2^-16 · (1/256 °C): + τ·ḋ/2^16
constexpr uint8_t kIlT0 = 98;         // i16 T0, 1/128 °C (the TMP117's LSB)
constexpr uint8_t kIlAxis = 100;      // i32[3] ô, unit vector, Q30
constexpr uint8_t kIlSinTrip = 112;   // i32 sin(trip altitude), Q30
constexpr uint8_t kIlSinClear = 116;  // i32 sin(clearing altitude = trip + hysteresis), Q30
constexpr uint8_t kIlNormLo = 120;    // u32 smallest accepted |a|², g², Q28
constexpr uint8_t kIlNormHi = 124;    // u32 largest accepted |a|², g², Q28
constexpr uint8_t kIlCrc = 128;       // u16 CRC-16 (protocol/crc16.h) of bytes 0..127
constexpr uint8_t kInterlockRecordSize = 130;
constexpr uint8_t kIlFlagThermal = 1u << 2;

// Where the record is read from: `ram` when not null, else the EEPROM through `hal` at
// `ee_addr`. No function pointers (the stack analysis, tools/avr_stack.py, rejects them).
struct InterlockRecord {
  const uint8_t* ram;
  HalContext* hal;
  uint16_t ee_addr;
};

// True when the record's CRC matches, its version is kInterlockVersion and its values are
// coherent (range code valid, |ô|² within 2^-10 of 1, −1 ≤ sin trip ≤ sin clear ≤ 1,
// norm_lo < norm_hi < 2^30, i.e. |a| < 2 g). Reads all 130 bytes (about 1 ms of EEPROM reads
// at 7.37 MHz).
bool interlock_record_valid(const InterlockRecord& r);

// The record's contents as a struct (host tools and tests; the node reads the record in place).
struct InterlockConfig {
  uint8_t range_code;     // protocol::RangeCode the offsets and matrix are for
  bool thermal;           // the thermal term is in use: a bin needs a thermometer
  int32_t offset[3];      // o
  int32_t matrix[9];      // M
  int32_t matrix_dot[9];  // Ṁ
  int32_t offset_dot[3];  // ḋ
  int16_t t0;             // T0
  int32_t axis[3];        // ô
  int32_t sin_trip;
  int32_t sin_clear;
  uint32_t norm_lo;
  uint32_t norm_hi;
};
// The 130-byte record of `c`, CRC included.
void interlock_encode(const InterlockConfig& c, uint8_t out[kInterlockRecordSize]);
// The record's contents; false (and `out` untouched) when interlock_record_valid fails.
bool interlock_decode(const uint8_t record[kInterlockRecordSize], InterlockConfig* out);

// ---- The arithmetic ----
// One closed bin as the node has it: the wire-scale sums (10-bit counts, firmware/binning.h)
// and the two thermometers (1/128 °C, protocol::kTempInvalid when absent).
struct InterlockBin {
  uint16_t n;
  int32_t sum[3];
  int16_t temp_lo;
  int16_t temp_hi;
  uint16_t status;  // protocol::BinStatus with the range code
};

// Why the output reads what it reads (for `interlock show` and the tests).
enum InterlockReason : uint8_t {
  kIlPowerUp = 0,      // no reading since power-up or reset
  kIlNoConfig = 1,     // the record is invalid, or for another range than the bin's
  kIlSensorFault = 2,  // the bin is flagged (I²C, saturation, overrun) or the caller's fault
  kIlNoTemp = 3,       // thermal term configured, no thermometer in this bin
  kIlBadNorm = 4,      // |a| outside the window: moving or broken
  kIlBelow = 5,        // valid, below the limit (or not yet above limit + hysteresis)
  kIlAbove = 6,        // valid, above: the output reads "go"
};

// What one bin computes, before the decision (the host bench turns it into an altitude:
// sin h = p / sqrt(norm)).
struct InterlockReading {
  int32_t a[3];      // calibrated specific force, 2^-22 g
  int32_t p;         // a·ô, 2^-22 g
  uint32_t norm;     // |a|², g², Q28 (each |a_k| ≤ 2 g, else kIlBadNorm)
  uint8_t reason;    // kIlSensorFault, kIlNoTemp or kIlBadNorm when invalid, else kIlBelow
  bool above_trip;   // p·|p| > sin_trip·|sin_trip|·|a|²
  bool above_clear;  // p·|p| > sin_clear·|sin_clear|·|a|²
};

// The arithmetic of one bin against a record already known to be valid. `fault`: a sensor
// fault the caller knows of (WHO_AM_I failed, data stuck). Returns the reading; reason is
// kIlBelow for a valid reading (the above_* flags then hold), else why it is invalid.
void interlock_measure(const InterlockRecord& r, const InterlockBin& bin, bool fault,
                       InterlockReading* out);

// The same arithmetic in steps, for a node that must keep reading its accelerometer: the whole
// takes about 18000 cycles (30 64-bit products of about 430 cycles, six 32-bit divisions of
// 650; measured under simavr), 1.1 ms on a 16 MHz ATmega328P and 2.4 ms on a 7.37 MHz
// ATmega16A, against a sample period of 1.25 ms at 800 Hz. So the node runs one step per
// main-loop pass, 15 in all, each at most 3 products or two divisions (under 0.2 ms at
// 7.37 MHz): the mean of one axis (τ with the first); one term of an output axis; |a|²; the
// comparison for the trip, then the clearing altitude. Five steps (all means in one, an output
// axis in one) made the ATmega16A overrun samples under simavr, ten steps did under a busy bus.
//   interlock_measure_begin(&w, bin, fault);
//   while (interlock_measure_step(r, &w)) { ... sample ... }   // then w.out as above
struct InterlockWork {
  InterlockBin bin;
  bool fault;
  uint8_t step;  // 0..2: mean of axis step (τ with 0); 3..11: one term of a; 12: |a|²; 13, 14: s
  int32_t x[3];  // sum / n − o, counts Q16
  int32_t tau;   // temperature − T0, 1/256 °C
  InterlockReading out;
};
void interlock_measure_begin(InterlockWork* w, const InterlockBin& bin, bool fault);
// One step; true while steps remain (then w->out is complete).
bool interlock_measure_step(const InterlockRecord& r, InterlockWork* w);

// ---- The decision ----
struct InterlockState {
  uint8_t go;      // 1: the output reads "go" (above the limit); 0: "stop"
  uint8_t reason;  // InterlockReason of the last update
};

// Power-up, watchdog reset: "stop", kIlPowerUp.
void interlock_init(InterlockState* s);
// One closed bin: validates the record (`record_ok`, from interlock_record_valid, which the
// caller may cache until the record is rewritten), measures and decides with hysteresis.
// Returns the new output (true: go).
bool interlock_update(InterlockState* s, const InterlockRecord& r, bool record_ok,
                      const InterlockBin& bin, bool fault);
// The decision alone, from a reading (interlock_measure, or the steps): returns the new output.
bool interlock_decide(InterlockState* s, const InterlockReading& m);

}  // namespace firmware
}  // namespace plumb
