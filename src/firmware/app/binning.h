// Integer binning of accelerometer samples: count, per-axis sums and sums of squares.
//
// Exact: a bin of n <= kMaxBinSamples (16383) samples in [-512, 511] counts keeps every sum in
// 24 bits and every sum of squares in 32 bits, so nothing is rounded on the node. The host
// rebuilds mean = sum / n and variance = (n*sumsq - sum^2) / (n*(n-1)) (protocol::bin_stats).
#pragma once

#include <stdint.h>

#include "protocol/wire.h"

namespace plumb {
namespace firmware {

struct BinAccumulator {
  uint16_t n;
  uint16_t flags;  // protocol::BinStatus bits gathered while collecting
  int32_t sum[3];
  uint32_t sumsq[3];
};

void bin_reset(BinAccumulator* a, uint16_t flags);
// One sample of the three axes, 10-bit counts. Flags saturation at -512 and +511.
void bin_add(BinAccumulator* a, const int16_t counts[3]);
// Decodes the MMA8453Q's six output bytes (OUT_X_MSB .. OUT_Z_LSB, 10-bit left-justified
// two's complement) into counts.
void mma8453q_decode(const uint8_t raw[6], int16_t counts[3]);

}  // namespace firmware
}  // namespace plumb
