#include "mount/average.h"

#include <cmath>

#include "core/status.h"

namespace plumb::mount {

ReadingAverager::ReadingAverager(const AverageOptions& options) : options_(options) {
  PLUMB_CHECK(options.window_s >= 0);
}

ReadingAverage ReadingAverager::mean() const {
  ReadingAverage m;
  double white2 = 0;
  for (const Entry& e : window_) {
    m.tube_g += e.tube_g;
    m.hour_g += e.hour_g;
    m.t_mid_s += e.t_s;
    white2 += e.white2;
  }
  const double n = static_cast<double>(window_.size());
  m.count = window_.size();
  m.tube_g /= n;
  m.hour_g /= n;
  m.t_mid_s /= n;
  m.white_g = std::sqrt(white2) / n;
  m.has_hour = has_hour_;
  return m;
}

ReadingAverage ReadingAverager::add(const LiveReading& r) {
  PLUMB_CHECK(r.white_g >= 0 && std::isfinite(r.white_g));
  const bool has_hour = r.hour_g != nullptr;
  Entry e{r.t_s, r.tube_g, has_hour ? *r.hour_g : Eigen::RowVector3d::Zero(),
          r.white_g * r.white_g};
  bool restart = window_.empty() || has_hour != has_hour_ || r.t_s < window_.back().t_s;
  if (!restart) {
    // The difference to the mean has the new reading's variance and the mean's.
    const ReadingAverage m = mean();
    const double var = e.white2 + m.white_g * m.white_g;
    double d2 = (e.tube_g - m.tube_g).squaredNorm();
    if (has_hour) d2 += (e.hour_g - m.hour_g).squaredNorm();
    // Noise-free readings (a spread of 0): any difference is motion.
    restart = var > 0 ? d2 / var > (has_hour ? options_.restart_chi2_6 : options_.restart_chi2_3)
                      : d2 > 0;
  }
  if (restart) window_.clear();
  has_hour_ = has_hour;
  window_.push_back(e);
  // The readings of the last window_s seconds (the newest always; 1e-6 s for rounding, so
  // that ten 0.1 s bins make a 1 s window).
  while (window_.size() > 1 && r.t_s - window_.front().t_s >= options_.window_s - 1e-6) {
    window_.pop_front();
  }
  ReadingAverage m = mean();
  m.restarted = restart;
  return m;
}

}  // namespace plumb::mount
