#include "firmware/app/binning.h"

namespace plumb {
namespace firmware {

void bin_reset(BinAccumulator* a, uint16_t flags) {
  a->n = 0;
  a->flags = flags;
  for (uint8_t i = 0; i < 3; ++i) {
    a->sum[i] = 0;
    a->sumsq[i] = 0;
  }
}

void bin_add(BinAccumulator* a, const int16_t counts[3], uint8_t bits) {
  const int16_t top = static_cast<int16_t>((1 << (bits - 1)) - 1);  // 511 or 8191
  for (uint8_t i = 0; i < 3; ++i) {
    const int16_t v = counts[i];
    if (v <= -top - 1 || v >= top) a->flags |= protocol::kBinSaturated;
    a->sum[i] += v;
    a->sumsq[i] += static_cast<uint32_t>(static_cast<int32_t>(v) * v);
  }
  ++a->n;
}

void mma845x_decode(const uint8_t raw[6], uint8_t bits, int16_t counts[3]) {
  const uint8_t shift = static_cast<uint8_t>(16 - bits);
  const int16_t sign = static_cast<int16_t>(1 << (bits - 1));
  for (uint8_t i = 0; i < 3; ++i) {
    const uint16_t u = static_cast<uint16_t>((raw[2 * i] << 8) | raw[2 * i + 1]);
    // Arithmetic right shift of the left-justified value, written portably.
    int16_t v = static_cast<int16_t>(u >> shift);
    if (v & sign) v = static_cast<int16_t>(v - 2 * sign);
    counts[i] = v;
  }
}

void bin_wire_sums(const BinAccumulator& a, WireSums* out) {
  for (uint8_t i = 0; i < 3; ++i) {
    out->sum[i] = a.sum[i];
    out->sumsq[i] = static_cast<uint32_t>(a.sumsq[i]);
  }
}

#if PLUMB_WITH_MMA8451Q
void bin_wire_sums_14bit(const BinAccumulator& a, WireSums* out) {
  const uint64_t n = a.n;
  for (uint8_t i = 0; i < 3; ++i) {
    const int32_t s = a.sum[i];
    // round(s / 16), halves away from zero (an arithmetic shift would bias negative sums).
    const int32_t s10 = s >= 0 ? (s + 8) / 16 : -((-s + 8) / 16);
    out->sum[i] = s10;
    const uint64_t abs_s = static_cast<uint64_t>(s >= 0 ? s : -s);
    const uint64_t abs_s10 = static_cast<uint64_t>(s10 >= 0 ? s10 : -s10);
    // n sumsq - sum^2 >= 0 (Cauchy-Schwarz): n x the sum of squared deviations, exact.
    const uint64_t spread = n * a.sumsq[i] - abs_s * abs_s;
    const uint64_t num = 256 * abs_s10 * abs_s10 + spread;
    const uint64_t den = 256 * n;
    uint64_t q = (num + den / 2) / den;
    // Rounded down below sum'^2 / n, the host's variance would be negative: round up instead.
    if (q * n < abs_s10 * abs_s10) ++q;
    out->sumsq[i] = q > 0xFFFFFFFFull ? 0xFFFFFFFFu : static_cast<uint32_t>(q);
  }
}
#endif

}  // namespace firmware
}  // namespace plumb
