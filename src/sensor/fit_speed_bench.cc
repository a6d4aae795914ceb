// The calibration fit's speed (make bench): issue 12's goal of 10,000 sphere + 4 × 720 circle
// points, model selection included, in at most 0.5 s of one core.
//
// calibration_bench times each variant once, on a machine that may be busy; this one repeats
// the fit of one data set (the paper-profile unit, seed 7) and prints the fastest and the median
// of the thread's CPU time and of the wall time, so that a change of the solver can be measured
// against another build on the same machine. The goal is checked on the fastest wall time (the
// fit's own cost; a busy machine only adds to it). It exits non-zero when the goal is missed.
//
//   fit_speed_bench [--repeat N] [--n-inter N] [--order before|after] [--sequential]
//                   [--fine-ripple]
//
// --sequential: the paper's sequential procedure (calibration_bench: with --n-inter 100
// --order after).
//
// --fine-ripple fits the fine-ripple design instead (its ladder reaches N_inter 400; no goal).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <string>
#include <vector>

#include "sensor/fit.h"
#include "sensor/sim_readings.h"

namespace {

using plumb::sensor::FitInput;
using plumb::sensor::FitOptions;

double thread_cpu_s() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  int repeat = 5;
  FitOptions opt;
  plumb::sim::Profile profile = plumb::sim::Profile::kPaper;
  for (int i = 1; i < argc; ++i) {
    const bool more = i + 1 < argc;
    if (std::strcmp(argv[i], "--repeat") == 0 && more) {
      repeat = std::max(1, std::atoi(argv[++i]));
    } else if (std::strcmp(argv[i], "--n-inter") == 0 && more) {
      opt.n_inter = std::atoi(argv[++i]);
    } else if (std::strcmp(argv[i], "--sequential") == 0) {
      opt.sequential = true;
    } else if (std::strcmp(argv[i], "--fine-ripple") == 0) {
      profile = plumb::sim::Profile::kFineRipple;
    } else if (std::strcmp(argv[i], "--order") == 0 && more) {
      const std::string o = argv[++i];
      opt.order = o == "after" ? FitOptions::Order::kAfterAffine : FitOptions::Order::kBeforeAffine;
    } else {
      std::fprintf(stderr,
                   "fit_speed_bench: unknown option %s; give --repeat N, --n-inter N, "
                   "--order before|after, --sequential, --fine-ripple\n",
                   argv[i]);
      return 2;
    }
  }
  using plumb::sensor::simulate_or_die;
  const auto sphere = simulate_or_die(plumb::sim::RigKind::kSphere, profile, 10000, 20, 7);
  const auto circles = simulate_or_die(plumb::sim::RigKind::kCircles, profile, 720, 20, 7);
  FitInput in;
  in.sphere = plumb::sensor::sim_readings(sphere.data, false);
  in.circles = plumb::sensor::sim_readings(circles.data, true);
  std::vector<double> cpu, wall;
  int n_inter = 0;
  for (int r = 0; r < repeat; ++r) {
    const double c0 = thread_cpu_s();
    const auto t0 = std::chrono::steady_clock::now();
    auto fit = plumb::sensor::fit_calibration(in, opt);
    wall.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    cpu.push_back(thread_cpu_s() - c0);
    if (!fit.ok()) {
      std::printf("fit failed: %s\n", fit.status().message().c_str());
      return 1;
    }
    n_inter = fit->calibration.n_inter();
  }
  std::printf(
      "calibration fit, %s unit, seed 7, 10000 sphere + 4 x 720 circle points, N_inter %d (%s), "
      "%d runs:\n"
      "  thread CPU: fastest %.3f s, median %.3f s\n  wall:       fastest %.3f s, median %.3f s\n",
      profile == plumb::sim::Profile::kPaper ? "paper" : "fine-ripple", n_inter,
      opt.n_inter < 0 ? "chosen" : "given", repeat, *std::min_element(cpu.begin(), cpu.end()),
      median(cpu), *std::min_element(wall.begin(), wall.end()), median(wall));
  const double best = *std::min_element(wall.begin(), wall.end());
  if (profile == plumb::sim::Profile::kPaper && opt.n_inter < 0 && best > 0.5) {
    std::printf("MISSED: the fastest default fit took %.3f s wall (goal 0.5 s)\n", best);
    return 1;
  }
  return 0;
}
