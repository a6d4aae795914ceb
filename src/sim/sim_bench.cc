// Figures of the simulator: the paper profile's statistics over many units (measured on
// noise-free readings of a uniform sphere with the reference affine fit), the noise of
// simulated bins, and the speed of the simulation.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <vector>

#include "sim/profile_check.h"
#include "sim/simulate.h"

namespace {

using plumb::sim::Table;

struct MeanSd {
  double mean, sd, min, max;
};

MeanSd stats(const std::vector<double>& v) {
  double s = 0, s2 = 0, lo = v[0], hi = v[0];
  for (double x : v) {
    s += x;
    s2 += x * x;
    lo = std::min(lo, x);
    hi = std::max(hi, x);
  }
  const double m = s / v.size();
  return {m, std::sqrt(std::max(0.0, s2 / v.size() - m * m)), lo, hi};
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int main() {
  using namespace plumb::sim;
  std::printf(
      "paper profile over 20 units (seeds 1..20), noise-free, 10,000-point uniform sphere\n");
  std::vector<double> raw, affine, thermal;
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    const ProfileStats s = measure_profile(paper_profile(seed), 10000, 20.0);
    raw.push_back(s.raw_rms);
    affine.push_back(s.affine_rms);
    thermal.push_back(s.thermal_rms_per_k);
  }
  const auto pr = [](const char* what, const std::vector<double>& v, const char* paper) {
    const MeanSd m = stats(v);
    std::printf("  %-34s mean %.3e  sd %.1e  range %.3e..%.3e  (paper %s)\n", what, m.mean, m.sd,
                m.min, m.max, paper);
  };
  pr("raw RMS |r|-1", raw, "0.021");
  pr("RMS after 9-parameter affine fit", affine, "0.0021");
  pr("thermal RMS d|r|/dT per K", thermal, "13e-5");

  // Simulated bins (noise and quantisation included), and the time it takes.
  SimulationRequest req;
  req.kind = RigKind::kSphere;
  req.points = 10000;
  req.seed = 7;
  auto t0 = std::chrono::steady_clock::now();
  const auto sphere = simulate(req);
  const double t_sphere = seconds_since(t0);
  if (!sphere.ok()) return 1;
  std::vector<Eigen::RowVector3d> bins;
  double sx = 0;
  for (size_t r = 0; r < sphere->data.rows.size(); ++r) {
    bins.emplace_back(sphere->data.at(r, "x"), sphere->data.at(r, "y"), sphere->data.at(r, "z"));
    sx += sphere->data.at(r, "sx") / std::sqrt(sphere->data.at(r, "n"));
  }
  const AffineCorrection fit = fit_affine(bins);
  std::vector<Eigen::RowVector3d> fixed;
  for (const auto& b : bins) fixed.push_back(fit.apply(b));
  std::printf("simulated sphere, seed 7, 10,000 bins of 400 samples\n");
  std::printf("  raw RMS |r|-1 %.4f; after affine fit %.5f; mean sx/sqrt(n) %.3e g (paper 2e-4)\n",
              rms_norm_error(bins), rms_norm_error(fixed), sx / bins.size());
  std::printf("  wall time %.2f s (%.1f M raw samples/s)\n", t_sphere,
              10000.0 * 400 / t_sphere / 1e6);

  req.kind = RigKind::kCircles;
  req.points = 720;
  t0 = std::chrono::steady_clock::now();
  const auto circles = simulate(req);
  std::printf("simulated circles, 4 x 720 bins: wall time %.2f s\n", seconds_since(t0));
  if (!circles.ok()) return 1;

  req.kind = RigKind::kStream;
  req.points = 30;
  t0 = std::chrono::steady_clock::now();
  const auto stream = simulate(req);
  std::printf("simulated stream, 30 poses at 800 Hz: %zu rows, wall time %.2f s\n",
              stream.ok() ? stream->data.rows.size() : 0, seconds_since(t0));
  return stream.ok() ? 0 : 1;
}
