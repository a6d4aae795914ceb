#include "mount/average.h"

#include <cmath>

#include "core/status.h"

namespace plumb::mount {

ReadingAverager::ReadingAverager(const AverageOptions& options) : options_(options) {
  PLUMB_CHECK(options.window_s >= 0);
}

Eigen::RowVector3d ReadingAverager::Window::mean() const {
  Eigen::RowVector3d m = Eigen::RowVector3d::Zero();
  for (const Entry& e : entries) m += e.g;
  return entries.empty() ? m : Eigen::RowVector3d(m / static_cast<double>(entries.size()));
}

double ReadingAverager::Window::white() const {
  double w2 = 0;
  for (const Entry& e : entries) w2 += e.white2;
  return entries.empty() ? 0 : std::sqrt(w2) / static_cast<double>(entries.size());
}

void ReadingAverager::Window::trim(double t_now_s, double window_s) {
  // The readings of the last window_s seconds (the newest always; 1e-6 s for rounding, so
  // that ten 0.1 s bins make a 1 s window).
  while (entries.size() > 1 && t_now_s - entries.front().t_s >= window_s - 1e-6) {
    entries.pop_front();
  }
}

ReadingAverage ReadingAverager::mean() const {
  ReadingAverage m;
  m.tube_g = tube_.mean();
  m.count = tube_.entries.size();
  for (const Entry& e : tube_.entries) m.t_mid_s += e.t_s;
  if (m.count > 0) m.t_mid_s /= static_cast<double>(m.count);
  m.tube_white_g = tube_.white();
  m.has_hour = has_hour_;
  if (has_hour_) {
    m.hour_g = hour_.mean();
    m.hour_count = hour_.entries.size();
    m.hour_white_g = hour_.white();
  }
  m.white_g =
      has_hour_ ? std::sqrt((m.tube_white_g * m.tube_white_g + m.hour_white_g * m.hour_white_g) / 2)
                : m.tube_white_g;
  return m;
}

ReadingAverage ReadingAverager::add(const LiveReading& r) {
  const double hour_white = r.hour_white_g < 0 ? r.white_g : r.hour_white_g;
  PLUMB_CHECK(r.white_g >= 0 && std::isfinite(r.white_g) && std::isfinite(hour_white));
  const bool has_hour = r.hour_g != nullptr;
  const bool hour_new = has_hour && (r.hour_new || hour_.entries.empty());
  const Entry tube{r.t_s, r.tube_g, r.white_g * r.white_g};
  const Entry hour{r.t_s, has_hour ? *r.hour_g : Eigen::RowVector3d::Zero(),
                   hour_white * hour_white};
  bool restart = tube_.entries.empty() || has_hour != has_hour_ || r.t_s < tube_.entries.back().t_s;
  if (!restart) {
    // The difference to the mean has the new reading's variance and the mean's, per sensor;
    // an hour reading already averaged is not tested again.
    double chi2 = 0;
    int channels = 0;
    bool moved = false;  // noise-free readings (a spread of 0): any difference is motion
    auto test = [&](const Entry& e, const Window& w) {
      const double w_mean = w.white();
      const double var = e.white2 + w_mean * w_mean;
      const double d2 = (e.g - w.mean()).squaredNorm();
      if (var > 0) {
        chi2 += d2 / var;
      } else {
        moved = moved || d2 > 0;
      }
      channels += 3;
    };
    test(tube, tube_);
    if (hour_new) test(hour, hour_);
    restart = moved || chi2 > (channels == 6 ? options_.restart_chi2_6 : options_.restart_chi2_3);
  }
  if (restart) reset();
  has_hour_ = has_hour;
  tube_.entries.push_back(tube);
  if (has_hour && (hour_new || restart)) hour_.entries.push_back(hour);
  tube_.trim(r.t_s, options_.window_s);
  hour_.trim(r.t_s, options_.window_s);
  ReadingAverage m = mean();
  m.restarted = restart;
  return m;
}

}  // namespace plumb::mount
