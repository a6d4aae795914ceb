#include "mount/average.h"

#include <cmath>

#include "core/status.h"

namespace plumb::mount {

ReadingAverager::ReadingAverager(const AverageOptions& options) : options_(options) {
  PLUMB_CHECK(options.window_s >= 0);
}

ReadingAverage ReadingAverager::mean() const {
  ReadingAverage m;
  double tube2 = 0, hour2 = 0;
  for (const Entry& e : window_) {
    m.tube_g += e.tube_g;
    m.hour_g += e.hour_g;
    m.t_mid_s += e.t_s;
    tube2 += e.tube_white2;
    hour2 += e.hour_white2;
  }
  const double n = static_cast<double>(window_.size());
  m.count = window_.size();
  m.tube_g /= n;
  m.hour_g /= n;
  m.t_mid_s /= n;
  m.tube_white_g = std::sqrt(tube2) / n;
  m.hour_white_g = has_hour_ ? std::sqrt(hour2) / n : 0;
  m.white_g = has_hour_ ? std::sqrt((tube2 + hour2) / 2) / n : m.tube_white_g;
  m.has_hour = has_hour_;
  return m;
}

ReadingAverage ReadingAverager::add(const LiveReading& r) {
  const double hour_white = r.hour_white_g < 0 ? r.white_g : r.hour_white_g;
  PLUMB_CHECK(r.white_g >= 0 && std::isfinite(r.white_g) && std::isfinite(hour_white));
  const bool has_hour = r.hour_g != nullptr;
  Entry e{r.t_s, r.tube_g, has_hour ? *r.hour_g : Eigen::RowVector3d::Zero(), r.white_g * r.white_g,
          has_hour ? hour_white * hour_white : 0};
  bool restart = window_.empty() || has_hour != has_hour_ || r.t_s < window_.back().t_s;
  if (!restart) {
    // The difference to the mean has the new reading's variance and the mean's, per sensor.
    const ReadingAverage m = mean();
    double chi2 = 0;
    bool moved = false;  // noise-free readings (a spread of 0): any difference is motion
    auto add_sensor = [&](const Eigen::RowVector3d& d, double var) {
      if (var > 0) {
        chi2 += d.squaredNorm() / var;
      } else {
        moved = moved || d.squaredNorm() > 0;
      }
    };
    add_sensor(e.tube_g - m.tube_g, e.tube_white2 + m.tube_white_g * m.tube_white_g);
    if (has_hour) {
      add_sensor(e.hour_g - m.hour_g, e.hour_white2 + m.hour_white_g * m.hour_white_g);
    }
    restart = moved || chi2 > (has_hour ? options_.restart_chi2_6 : options_.restart_chi2_3);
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
