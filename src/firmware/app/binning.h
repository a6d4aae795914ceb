// Integer binning of accelerometer samples: count, per-axis sums and sums of squares.
//
// Exact: a bin of n <= kMaxBinSamples (16383) samples in [-512, 511] counts keeps every sum in
// 24 bits and every sum of squares in 32 bits, so nothing is rounded on the node. The host
// rebuilds mean = sum / n and variance = (n*sumsq - sum^2) / (n*(n-1)) (protocol::bin_stats).
//
// 14-bit samples (MMA8451Q, [-8192, 8191]) do not fit the bin format: their squares reach 2^26,
// so the sum of squares overflows 32 bits beyond 63 samples at full scale (or 256 samples at
// 1 g on the ±2 g range: the 400-sample calibration bins), and the sum overflows 24 bits beyond
// 1023 samples. Where the MMA8451Q driver is built (PLUMB_WITH_MMA8451Q) the accumulator keeps
// 64-bit sums of squares, and bin_to_wire_scale() turns a 14-bit bin into the format's 10-bit
// scale (docs/firmware.md, "The MMA8451Q").
#pragma once

#include <stdint.h>

#include "firmware/app/build_config.h"
#include "protocol/wire.h"

namespace plumb {
namespace firmware {

#if PLUMB_WITH_MMA8451Q
typedef uint64_t SumSq;
#else
typedef uint32_t SumSq;
#endif

struct BinAccumulator {
  uint16_t n;
  uint16_t flags;  // protocol::BinStatus bits gathered while collecting
  int32_t sum[3];
  SumSq sumsq[3];
};

void bin_reset(BinAccumulator* a, uint16_t flags);
// One sample of the three axes, in counts of a converter of `bits` (10 or 14) bits. Flags
// saturation at either end of the range (-512 and +511 for 10 bits).
void bin_add(BinAccumulator* a, const int16_t counts[3], uint8_t bits);
// Decodes the six output bytes (OUT_X_MSB .. OUT_Z_LSB, left-justified two's complement) of an
// MMA845x converter of `bits` bits (10: MMA8453Q, 14: MMA8451Q) into counts.
void mma845x_decode(const uint8_t raw[6], uint8_t bits, int16_t counts[3]);

// The per-axis sums a bin carries on the wire (protocol::Bin: i24 sums, u32 sums of squares,
// 10-bit counts at 256 per g on the ±2 g range).
struct WireSums {
  int32_t sum[3];
  uint32_t sumsq[3];
};
// 10-bit samples: the sums as they are (exact).
void bin_wire_sums(const BinAccumulator& a, WireSums* out);
#if PLUMB_WITH_MMA8451Q
// 14-bit samples on the wire's 10-bit scale (1/16): sum' = round(sum / 16), so the host's mean
// is the samples' mean / 16 within 1/(2 n) count (24 µg at n = 80, a tenth of the MMA8451Q's
// white noise in such a bin); and sumsq' = round((256 sum'^2 + n sumsq - sum^2) / (256 n)) in
// exact 64-bit integers, so that the host's variance (n sumsq' - sum'^2) / (n (n - 1)) is the
// samples' variance / 256 within 1/(2 (n - 1)) count^2 (rounded up where rounding down would
// make it negative: then within 1/(n - 1)). For n <= kMaxBinSamples both fit their fields.
void bin_wire_sums_14bit(const BinAccumulator& a, WireSums* out);
#endif

}  // namespace firmware
}  // namespace plumb
