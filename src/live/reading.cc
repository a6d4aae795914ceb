#include "live/reading.h"

#include <cmath>

#include "mount/solve.h"
#include "protocol/master.h"

namespace plumb::live {

Bin bin_from_protocol(const protocol::Bin& bin, int node, double t_s, double t_err_s,
                      double received_s) {
  const protocol::BinStats st = protocol::bin_stats(bin);
  Bin b;
  b.node = node;
  b.seq = bin.seq;
  b.t_s = t_s;
  b.t_err_s = t_err_s;
  b.received_s = received_s;
  const uint32_t mhz =
      protocol::odr_millihertz(static_cast<uint8_t>(protocol::bin_status_odr(bin.status)));
  b.period_s = mhz == 0 ? 0.0 : bin.n / (mhz * 1e-3);
  b.raw_g = Eigen::RowVector3d(st.mean_g[0], st.mean_g[1], st.mean_g[2]);
  b.spread_g = Eigen::RowVector3d(st.stddev_g[0], st.stddev_g[1], st.stddev_g[2]);
  b.samples = bin.n;
  b.temp_lo_c = st.temp_lo_c;
  b.temp_hi_c = st.temp_hi_c;
  return b;
}

Reading calibrate(const Bin& bin, const sensor::Calibration& cal) {
  Reading r;
  r.bin = bin;
  r.temp_c = cal.t0_c();
  const bool lo = std::isfinite(bin.temp_lo_c), hi = std::isfinite(bin.temp_hi_c);
  if (lo && hi) {
    r.temp_c = 0.5 * (bin.temp_lo_c + bin.temp_hi_c);
  } else if (lo) {
    r.temp_c = bin.temp_lo_c;
  } else if (hi) {
    r.temp_c = bin.temp_hi_c;
  }
  r.calibrated_g = cal.apply(bin.raw_g, r.temp_c);
  r.covered = cal.covers(bin.raw_g, r.temp_c);
  r.norm_error = r.calibrated_g.norm() - 1;
  r.cal_fit_rms_g = cal.stats.residual_rms_g;
  if (bin.samples > 0) r.white_g = mount::bins_white_g({{bin.spread_g, bin.samples}});
  return r;
}

}  // namespace plumb::live
