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

void bin_add(BinAccumulator* a, const int16_t counts[3]) {
  for (uint8_t i = 0; i < 3; ++i) {
    const int16_t v = counts[i];
    if (v <= -512 || v >= 511) a->flags |= protocol::kBinSaturated;
    a->sum[i] += v;
    a->sumsq[i] += static_cast<uint32_t>(static_cast<int32_t>(v) * v);
  }
  ++a->n;
}

void mma8453q_decode(const uint8_t raw[6], int16_t counts[3]) {
  for (uint8_t i = 0; i < 3; ++i) {
    const uint16_t u = static_cast<uint16_t>((raw[2 * i] << 8) | raw[2 * i + 1]);
    // Arithmetic right shift of the left-justified 10-bit value, written portably.
    int16_t v = static_cast<int16_t>(u >> 6);
    if (v & 0x200) v = static_cast<int16_t>(v - 0x400);
    counts[i] = v;
  }
}

}  // namespace firmware
}  // namespace plumb
