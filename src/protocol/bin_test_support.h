// Test support (not in any library): a wire bin with a known mean, for the host-side tests of
// the pipeline and the INDI sources.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <optional>

#include "protocol/wire.h"

namespace plumb::protocol {

// A bin of `n` 10-bit samples (±2 g range, 256 counts/g) whose mean is `g`: each sample is
// round(g·256 + dither) with a deterministic dither spread over one count, as a converter with
// ~1 LSB of noise would produce. Thermometers in °C; an absent one reads kTempInvalid.
inline Bin make_dithered_bin(const Eigen::RowVector3d& g, uint16_t seq, int n, double temp_lo_c,
                             std::optional<double> temp_hi_c) {
  Bin b{};
  b.seq = seq;
  b.n = static_cast<uint16_t>(n);
  for (int a = 0; a < 3; ++a) {
    int64_t sum = 0, sumsq = 0;
    for (int i = 0; i < n; ++i) {
      const double dither = (i + 0.5) / n - 0.5 + 0.37 * std::sin(1.7 * i + a);
      const int c = static_cast<int>(std::lround(g[a] * 256 + dither));
      sum += c;
      sumsq += int64_t(c) * c;
    }
    b.sum[a] = static_cast<int32_t>(sum);
    b.sumsq[a] = static_cast<uint32_t>(sumsq);
  }
  b.temp_lo = static_cast<int16_t>(std::lround(temp_lo_c * 128));
  b.temp_hi = temp_hi_c ? static_cast<int16_t>(std::lround(*temp_hi_c * 128)) : kTempInvalid;
  b.status = bin_status_with_config(0, kRange2g, kOdr800Hz);
  return b;
}

}  // namespace plumb::protocol
