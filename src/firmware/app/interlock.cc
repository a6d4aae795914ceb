#include "firmware/app/interlock.h"

#include "protocol/crc16.h"
#include "protocol/wire.h"

namespace plumb {
namespace firmware {

// The protocol carries the record and the reasons as they are (wire.h, "Horizon interlock").
static_assert(kInterlockRecordSize == protocol::kInterlockRecordBytes, "record size");
constexpr bool same_code(int firmware, int wire) { return firmware == wire; }
static_assert(same_code(kIlPowerUp, protocol::kIlReasonPowerUp) &&
                  same_code(kIlNoConfig, protocol::kIlReasonNoConfig) &&
                  same_code(kIlSensorFault, protocol::kIlReasonSensorFault) &&
                  same_code(kIlNoTemp, protocol::kIlReasonNoTemp) &&
                  same_code(kIlBadNorm, protocol::kIlReasonBadNorm) &&
                  same_code(kIlBelow, protocol::kIlReasonBelow) &&
                  same_code(kIlAbove, protocol::kIlReasonAbove),
              "reason codes");

namespace {

uint8_t rd8(const InterlockRecord& r, uint8_t off) {
  return r.ram ? r.ram[off] : hal_eeprom_read(r.hal, static_cast<uint16_t>(r.ee_addr + off));
}

uint32_t rd32(const InterlockRecord& r, uint8_t off) {
  uint32_t v = 0;
  for (uint8_t i = 4; i-- > 0;) v = (v << 8) | rd8(r, static_cast<uint8_t>(off + i));
  return v;
}

int32_t rds32(const InterlockRecord& r, uint8_t off) { return static_cast<int32_t>(rd32(r, off)); }

// round(a·b / 2^s), 1 ≤ s ≤ 62, as floor((floor(a·b / 2^(s−1)) + 1) / 2), which is the same
// integer. The only 64-bit arithmetic of the interlock: kept out of line so that avr-gcc emits
// it once (one __mulsidi3 and one variable shift). Measured under simavr (atmega16): 434
// cycles a call; adding a 64-bit 2^(s−1) before one shift by s took 647 and 156 B more.
__attribute__((noinline)) int32_t mul_shift(int32_t a, int32_t b, uint8_t s) {
  const int64_t p = static_cast<int64_t>(a) * b;
  return static_cast<int32_t>(((p >> (s - 1)) + 1) >> 1);
}

int32_t abs32(int32_t v) { return v < 0 ? -v : v; }

constexpr uint16_t kFaultFlags =
    protocol::kBinI2cError | protocol::kBinSaturated | protocol::kBinSampleOverrun;

}  // namespace

bool interlock_record_valid(const InterlockRecord& r) {
  uint16_t crc = protocol::kCrcInit;
  for (uint8_t i = 0; i < kIlCrc; ++i) crc = protocol::crc16_update(crc, rd8(r, i));
  if (static_cast<uint16_t>(rd8(r, kIlCrc) | (rd8(r, kIlCrc + 1) << 8)) != crc) return false;
  if (rd8(r, kIlVersion) != kInterlockVersion) return false;
  if ((rd8(r, kIlFlags) & 0x3) > protocol::kRange8g) return false;
  int32_t axis2 = 0;  // |ô|², Q30
  for (uint8_t k = 0; k < 3; ++k) {
    const int32_t o = rds32(r, static_cast<uint8_t>(kIlAxis + 4 * k));
    axis2 += mul_shift(o, o, 30);
  }
  if (abs32(axis2 - (static_cast<int32_t>(1) << 30)) > (static_cast<int32_t>(1) << 20))
    return false;
  const int32_t trip = rds32(r, kIlSinTrip), clear = rds32(r, kIlSinClear);
  const int32_t q30 = static_cast<int32_t>(1) << 30;
  if (trip < -q30 || clear > q30 || trip > clear) return false;
  const uint32_t lo = rd32(r, kIlNormLo), hi = rd32(r, kIlNormHi);
  return lo < hi && hi < 0x40000000u;
}

void interlock_measure_begin(InterlockWork* w, const InterlockBin& bin, bool fault) {
  w->bin = bin;
  w->fault = fault;
  w->step = 0;
}

bool interlock_measure_step(const InterlockRecord& r, InterlockWork* w) {
  InterlockReading* out = &w->out;
  const InterlockBin& bin = w->bin;
  if (w->step == 0) {
    out->reason = kIlSensorFault;
    out->above_trip = out->above_clear = false;
    out->p = 0;
    out->norm = 0;
    const uint8_t flags = rd8(r, kIlFlags);
    if (protocol::bin_status_range(bin.status) != (flags & 0x3)) {
      out->reason = kIlNoConfig;  // a record for another range
      return false;
    }
    if (w->fault || bin.n == 0 || (bin.status & kFaultFlags)) return false;

    // τ = mean temperature − T0 in 1/256 °C (the mean of two 1/128 °C readings, doubled).
    w->tau = 0;
    if (flags & kIlFlagThermal) {
      const bool lo_ok = bin.temp_lo != protocol::kTempInvalid;
      const bool hi_ok = bin.temp_hi != protocol::kTempInvalid;
      if (!lo_ok && !hi_ok) {
        out->reason = kIlNoTemp;
        return false;
      }
      const int32_t t_lo = lo_ok ? bin.temp_lo : bin.temp_hi;
      const int32_t t_hi = hi_ok ? bin.temp_hi : bin.temp_lo;
      w->tau =
          t_lo + t_hi -
          2 * static_cast<int32_t>(static_cast<int16_t>(rd8(r, kIlT0) | (rd8(r, kIlT0 + 1) << 8)));
    }
  }
  if (w->step < 3) {
    // x_j = sum_j / n − o_j for j = step, counts Q16. |sum| < 2^23 and n < 2^14: |q| ≤ 2^9,
    // |rem·2^16| < 2^30.
    const uint8_t j = w->step;
    const int32_t q = bin.sum[j] / bin.n;
    const int32_t rem = bin.sum[j] - q * bin.n;
    w->x[j] = q * 65536 + rem * 65536 / bin.n - rds32(r, static_cast<uint8_t>(kIlOffset + 4 * j));
    ++w->step;
    return true;
  }
  if (w->step < 12) {
    // Output axis k = (step − 3) / 3, input axis j = (step − 3) % 3, one term a step (each
    // 64-bit product costs about 430 cycles): a_k = τ·ḋ_k + Σ_j x_j·(M_jk + τ·Ṁ_jk), 2^-22 g
    // (|a| < 2^23 within ±2 g); after the last term, its share of p = a·ô (2^-22 g).
    const uint8_t k = static_cast<uint8_t>((w->step - 3) / 3);
    const uint8_t j = static_cast<uint8_t>((w->step - 3) % 3);
    int32_t a =
        j ? out->a[k] : mul_shift(w->tau, rds32(r, static_cast<uint8_t>(kIlOffsetDot + 4 * k)), 16);
    const uint8_t e = static_cast<uint8_t>(4 * (3 * j + k));
    const int32_t m = rds32(r, static_cast<uint8_t>(kIlMatrix + e)) +
                      mul_shift(w->tau, rds32(r, static_cast<uint8_t>(kIlMatrixDot + e)), 16);
    a += mul_shift(w->x[j], m, 30);
    out->a[k] = a;
    ++w->step;
    if (j < 2) return true;
    if (abs32(a) > (static_cast<int32_t>(1) << 23)) {  // beyond 2 g: keeps |a|² in 32 bits
      out->reason = kIlBadNorm;
      return false;
    }
    out->p += mul_shift(a, rds32(r, static_cast<uint8_t>(kIlAxis + 4 * k)), 30);
    return true;
  }
  if (w->step == 12) {  // |a|² (g², Q28) and its window
    for (uint8_t k = 0; k < 3; ++k)
      out->norm += static_cast<uint32_t>(mul_shift(out->a[k], out->a[k], 16));
    if (out->norm < rd32(r, kIlNormLo) || out->norm > rd32(r, kIlNormHi)) {
      out->reason = kIlBadNorm;
      return false;
    }
    ++w->step;
    return true;
  }
  // Steps 13 and 14: p·|p| against s·|s|·|a|² for the trip, then the clearing altitude's s, both
  // g² Q28 (|p| ≤ |a| and norm < 2^30 by the window, so p·|p| >> 16 < 2^30; |s·|s|| ≤ 2^30).
  const bool clear = w->step == 14;
  const int32_t s = rds32(r, clear ? kIlSinClear : kIlSinTrip);
  const bool above = mul_shift(out->p, abs32(out->p), 16) >
                     mul_shift(mul_shift(s, abs32(s), 30), static_cast<int32_t>(out->norm), 30);
  if (!clear) {
    out->above_trip = above;
    ++w->step;
    return true;
  }
  out->above_clear = above;
  out->reason = kIlBelow;
  return false;
}

void interlock_measure(const InterlockRecord& r, const InterlockBin& bin, bool fault,
                       InterlockReading* out) {
  InterlockWork w;
  interlock_measure_begin(&w, bin, fault);
  while (interlock_measure_step(r, &w)) {
  }
  *out = w.out;
}

namespace {
void put32(uint8_t* out, uint8_t off, uint32_t v) {
  for (uint8_t i = 0; i < 4; ++i) out[off + i] = static_cast<uint8_t>(v >> (8 * i));
}
}  // namespace

void interlock_encode(const InterlockConfig& c, uint8_t out[kInterlockRecordSize]) {
  out[kIlVersion] = kInterlockVersion;
  out[kIlFlags] = static_cast<uint8_t>((c.range_code & 0x3) | (c.thermal ? kIlFlagThermal : 0));
  for (uint8_t k = 0; k < 3; ++k) {
    put32(out, static_cast<uint8_t>(kIlOffset + 4 * k), static_cast<uint32_t>(c.offset[k]));
    put32(out, static_cast<uint8_t>(kIlOffsetDot + 4 * k), static_cast<uint32_t>(c.offset_dot[k]));
    put32(out, static_cast<uint8_t>(kIlAxis + 4 * k), static_cast<uint32_t>(c.axis[k]));
  }
  for (uint8_t e = 0; e < 9; ++e) {
    put32(out, static_cast<uint8_t>(kIlMatrix + 4 * e), static_cast<uint32_t>(c.matrix[e]));
    put32(out, static_cast<uint8_t>(kIlMatrixDot + 4 * e), static_cast<uint32_t>(c.matrix_dot[e]));
  }
  out[kIlT0] = static_cast<uint8_t>(static_cast<uint16_t>(c.t0));
  out[kIlT0 + 1] = static_cast<uint8_t>(static_cast<uint16_t>(c.t0) >> 8);
  put32(out, kIlSinTrip, static_cast<uint32_t>(c.sin_trip));
  put32(out, kIlSinClear, static_cast<uint32_t>(c.sin_clear));
  put32(out, kIlNormLo, c.norm_lo);
  put32(out, kIlNormHi, c.norm_hi);
  const uint16_t crc = protocol::crc16(out, kIlCrc);
  out[kIlCrc] = static_cast<uint8_t>(crc);
  out[kIlCrc + 1] = static_cast<uint8_t>(crc >> 8);
}

bool interlock_decode(const uint8_t record[kInterlockRecordSize], InterlockConfig* out) {
  const InterlockRecord r = {record, nullptr, 0};
  if (!interlock_record_valid(r)) return false;
  out->range_code = record[kIlFlags] & 0x3;
  out->thermal = (record[kIlFlags] & kIlFlagThermal) != 0;
  for (uint8_t k = 0; k < 3; ++k) {
    out->offset[k] = rds32(r, static_cast<uint8_t>(kIlOffset + 4 * k));
    out->offset_dot[k] = rds32(r, static_cast<uint8_t>(kIlOffsetDot + 4 * k));
    out->axis[k] = rds32(r, static_cast<uint8_t>(kIlAxis + 4 * k));
  }
  for (uint8_t e = 0; e < 9; ++e) {
    out->matrix[e] = rds32(r, static_cast<uint8_t>(kIlMatrix + 4 * e));
    out->matrix_dot[e] = rds32(r, static_cast<uint8_t>(kIlMatrixDot + 4 * e));
  }
  out->t0 = static_cast<int16_t>(record[kIlT0] | (record[kIlT0 + 1] << 8));
  out->sin_trip = rds32(r, kIlSinTrip);
  out->sin_clear = rds32(r, kIlSinClear);
  out->norm_lo = rd32(r, kIlNormLo);
  out->norm_hi = rd32(r, kIlNormHi);
  return true;
}

void interlock_init(InterlockState* s) {
  s->go = 0;
  s->reason = kIlPowerUp;
}

bool interlock_update(InterlockState* s, const InterlockRecord& r, bool record_ok,
                      const InterlockBin& bin, bool fault) {
  if (!record_ok) {
    s->go = 0;
    s->reason = kIlNoConfig;
    return false;
  }
  InterlockReading m;
  interlock_measure(r, bin, fault, &m);
  return interlock_decide(s, m);
}

bool interlock_decide(InterlockState* s, const InterlockReading& m) {
  if (m.reason != kIlBelow) {
    s->go = 0;
    s->reason = m.reason;
    return false;
  }
  s->go = s->go ? m.above_trip : m.above_clear;
  s->reason = s->go ? kIlAbove : kIlBelow;
  return s->go;
}

}  // namespace firmware
}  // namespace plumb
