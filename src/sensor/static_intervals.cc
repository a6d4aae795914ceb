#include "sensor/static_intervals.h"

#include <algorithm>
#include <cmath>

namespace plumb::sensor {

Result<std::vector<StaticInterval>> find_static_intervals(const Stream& s,
                                                          const StaticOptions& opt) {
  const int n = static_cast<int>(s.t_s.size());
  PLUMB_CHECK(static_cast<int>(s.raw.size()) == n);
  PLUMB_CHECK(s.temp_c.empty() || static_cast<int>(s.temp_c.size()) == n);
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(s.t_s[i]) || !s.raw[i].allFinite() ||
        (!s.temp_c.empty() && !std::isfinite(s.temp_c[i])))
      return Status(StatusCode::kInvalidInput,
                    "sample " + std::to_string(i + 1) + ": a value is not finite");
    if (i > 0 && !(s.t_s[i] > s.t_s[i - 1]))
      return Status(StatusCode::kInvalidInput,
                    "sample " + std::to_string(i + 1) +
                        ": time does not increase; sort the stream by t and remove duplicates");
  }
  if (n < 20)
    return Status(StatusCode::kInsufficientData, "the stream has " + std::to_string(n) +
                                                     " samples; a static-interval search "
                                                     "needs a longer recording");
  std::vector<double> dts(n - 1);
  for (int i = 1; i < n; ++i) dts[i - 1] = s.t_s[i] - s.t_s[i - 1];
  std::nth_element(dts.begin(), dts.begin() + dts.size() / 2, dts.end());
  const double dt = dts[dts.size() / 2];
  const int half = std::max(2, static_cast<int>(std::lround(opt.window_s / dt / 2)));
  if (n < 4 * half)
    return Status(StatusCode::kInsufficientData, "the stream (" + std::to_string(n) +
                                                     " samples) is shorter than a few " +
                                                     std::to_string(opt.window_s) + " s windows");

  // Prefix sums of (r − r0) and its square, per axis (r0 = first sample, against cancellation).
  const Eigen::RowVector3d r0 = s.raw[0];
  std::vector<Eigen::RowVector3d> s1(n + 1, Eigen::RowVector3d::Zero()),
      s2(n + 1, Eigen::RowVector3d::Zero());
  for (int i = 0; i < n; ++i) {
    Eigen::RowVector3d d = s.raw[i] - r0;
    s1[i + 1] = s1[i] + d;
    s2[i + 1] = s2[i] + d.cwiseProduct(d);
  }
  const int first_centre = half, last_centre = n - 1 - half;
  std::vector<double> stat(n, -1);
  std::vector<double> vals;
  for (int i = first_centre; i <= last_centre; ++i) {
    int a = i - half, b = i + half + 1;
    double m = b - a;
    Eigen::RowVector3d mean = (s1[b] - s1[a]) / m;
    Eigen::RowVector3d var = (s2[b] - s2[a]) / m - mean.cwiseProduct(mean);
    stat[i] = std::sqrt(std::max(0.0, var.sum()));
    vals.push_back(stat[i]);
  }
  size_t k = static_cast<size_t>(opt.floor_percentile * (vals.size() - 1));
  std::nth_element(vals.begin(), vals.begin() + k, vals.end());
  const double floor = vals[k];
  const double limit = opt.threshold * std::max(floor, 1e-300);

  std::vector<StaticInterval> out;
  int i = first_centre;
  while (i <= last_centre) {
    if (stat[i] > limit) {
      ++i;
      continue;
    }
    int j = i;
    while (j + 1 <= last_centre && stat[j + 1] <= limit) ++j;
    if (s.t_s[j] - s.t_s[i] >= opt.min_duration_s) {
      StaticInterval iv;
      iv.first = i;
      iv.last = j;
      iv.t_start_s = s.t_s[i];
      iv.t_end_s = s.t_s[j];
      const int m = j - i + 1;
      Eigen::RowVector3d mean = (s1[j + 1] - s1[i]) / m;
      Eigen::RowVector3d var =
          ((s2[j + 1] - s2[i]) / m - mean.cwiseProduct(mean)) * m / std::max(1, m - 1);
      Eigen::RowVector3d sd = var.cwiseMax(0).cwiseSqrt();
      iv.reading = bin_reading(mean + r0, sd, m);
      if (!s.temp_c.empty()) {
        double t = 0;
        for (int q = i; q <= j; ++q) t += s.temp_c[q];
        iv.reading.temp_c = t / m;
      }
      out.push_back(iv);
    }
    i = j + 1;
  }
  return out;
}

}  // namespace plumb::sensor
