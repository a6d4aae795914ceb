// What the node's horizon interlock costs in accuracy (make bench; docs/interlock.md, "The
// accuracy cost"), against the simulator's truth.
//
// For simulated units of several designs, each calibrated with sensor::fit_calibration on
// simulated sphere + circles data (20 °C, plus a sphere at 8 °C for the thermal term), it
// prints the altitude error of the node's integer arithmetic against the truth, of the full
// calibration against the truth, and of the node against the full calibration and against the
// same subset in double precision (the rounding), over held-out attitudes with |h| ≤ 60° at
// 6–26 °C; then one bin's noise in the altitude (80 and 400 samples) and the margin
// max |node − truth| + 3σ(one bin of 80). It exits non-zero when the rounding exceeds 1″ or a
// margin exceeds the one docs/interlock.md states (kDocMargin).
// `--quick` runs smaller fits and lattices.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "core/units.h"
#include "interlock/convert.h"
#include "interlock/sim_accuracy.h"
#include "protocol/wire.h"
#include "sensor/calibration.h"
#include "sim/sensor.h"

namespace {

namespace il = plumb::interlock;
namespace sim = plumb::sim;
using plumb::units::kArcmin;
using plumb::units::kArcsec;
using plumb::units::kDeg;

// The margin docs/interlock.md states for the paper's unit and the default 80-sample bins.
constexpr double kDocMarginArcmin = 45.0;

// `cal` with its tables resampled on a coarser grid of n_inter intervals (what a node with a
// small table per axis would apply; double precision).
plumb::sensor::Calibration coarse_tables(const plumb::sensor::Calibration& cal, int n_inter) {
  plumb::sensor::Calibration out = cal;
  out.set_tables(n_inter, cal.order());
  const Eigen::VectorXd p = cal.parameters();
  Eigen::VectorXd q = Eigen::VectorXd::Zero(out.parameter_count());
  q.head(9) = p.head(9);
  const int n = cal.n_inter();
  for (int k = 0; k < 3 && n > 0; ++k)
    for (int m = -n_inter; m <= n_inter; ++m) {
      const double pos = (1.0 * m / n_inter + 1) * n;
      const int left = std::min(static_cast<int>(pos), 2 * n - 1);
      const double f = pos - left;
      const auto& t = cal.tables()[k];
      q(9 + k * out.table_size() + m + n_inter) = (1 - f) * t[left] + f * t[left + 1];
    }
  if (cal.thermal()) q.tail(9) = p.segment(cal.thermal_offset(), 9);
  out.set_parameters(q);
  out.sigma.resize(0);
  out.covariance.resize(0, 0);
  return out;
}

struct Stat {
  double rms = 0, max = 0;
};
Stat stat(const std::vector<double>& v) {
  Stat s;
  for (double x : v) {
    s.rms += x * x;
    s.max = std::max(s.max, std::fabs(x));
  }
  s.rms = v.empty() ? 0 : std::sqrt(s.rms / v.size());
  return s;
}

std::string fmt(const Stat& s) {
  char b[64];
  std::snprintf(b, sizeof b, "%6.1f/%6.1f", s.rms / kArcsec, s.max / kArcsec);
  return b;
}

struct Unit {
  const char* name;
  sim::Profile profile;
  uint64_t seed;
  uint8_t range_code;
  bool paper;  // held to kDocMarginArcmin
};

}  // namespace

int main(int argc, char** argv) {
  bool quick = false;
  for (int i = 1; i < argc; ++i)
    if (!std::strcmp(argv[i], "--quick")) quick = true;
  const il::SimFitSize size = quick ? il::SimFitSize{2000, 180, 600} : il::SimFitSize{};
  const int n_dirs = quick ? 600 : 2000;
  const std::vector<double> temps = {6, 11, 16, 21, 26};
  const Unit units[] = {
      {"paper seed 7", sim::Profile::kPaper, 7, plumb::protocol::kRange2g, true},
      {"paper seed 8", sim::Profile::kPaper, 8, plumb::protocol::kRange2g, true},
      {"paper seed 9", sim::Profile::kPaper, 9, plumb::protocol::kRange2g, true},
      {"fine-ripple 7", sim::Profile::kFineRipple, 7, plumb::protocol::kRange2g, false},
      {"colored 7", sim::Profile::kColored, 7, plumb::protocol::kRange2g, false},
      {"sign-scale 7", sim::Profile::kSignScale, 7, plumb::protocol::kRange4g, false},
  };
  std::printf(
      "== node interlock altitude vs truth, |h| <= 60°, 6-26 °C, 3 optical axes; RMS/max in "
      "arcsec\n");
  std::printf("%-14s %-15s %-15s %-15s %-15s %-9s %-9s %s\n", "unit", "node-truth", "full-truth",
              "node-full", "node-subset", "s(80)\"", "s(400)\"", "margin(80)");
  int rc = 0;
  for (const Unit& u : units) {
    auto fit = il::fit_sim_unit(u.profile, u.seed, size);
    if (!fit.ok()) {
      std::printf("%-14s FIT FAILED: %s\n", u.name, fit.status().message().c_str());
      rc = 1;
      continue;
    }
    il::InterlockOptions opt;
    opt.limit_rad = 10 * kDeg;
    opt.hysteresis_rad = 0.5 * kDeg;
    opt.range_code = u.range_code;
    const il::AltitudeErrors e = il::altitude_errors(fit.value(), opt, temps, n_dirs, 60 * kDeg);
    const Stat nt = stat(e.node_truth), ft = stat(e.full_truth), nf = stat(e.node_full),
               ns = stat(e.node_subset);
    const double s80 = il::bin_noise_rad(fit.value(), opt, 80, 20, quick ? 100 : 300);
    const double s400 = il::bin_noise_rad(fit.value(), opt, 400, 20, quick ? 100 : 300);
    const double margin = nt.max + 3 * s80;
    std::printf("%-14s %-15s %-15s %-15s %-15s %-9.1f %-9.1f %.1f' (%.0f\")\n", u.name,
                fmt(nt).c_str(), fmt(ft).c_str(), fmt(nf).c_str(), fmt(ns).c_str(), s80 / kArcsec,
                s400 / kArcsec, margin / kArcmin, margin / kArcsec);
    {
      const il::AltitudeErrors e20 = il::altitude_errors(fit.value(), opt, {20}, n_dirs, 60 * kDeg);
      std::printf("    T0 = %.2f °C; at 20 °C node-subset max %.2f\"\n", fit->cal.t0_c(),
                  stat(e20.node_subset).max / kArcsec);
    }
    if (ns.max > 1 * kArcsec) {
      std::printf("  MISSED: %s: the node's rounding costs %.2f\" (goal < 1\")\n", u.name,
                  ns.max / kArcsec);
      rc = 1;
    }
    if (u.paper && margin > kDocMarginArcmin * kArcmin) {
      std::printf("  MISSED: %s: margin %.2f' above docs/interlock.md's %.1f'\n", u.name,
                  margin / kArcmin, kDocMarginArcmin);
      rc = 1;
    }
    if (u.seed == 7 && u.profile == sim::Profile::kPaper) {
      // Per temperature, and the per-axis thermal variant.
      for (double t : temps) {
        const il::AltitudeErrors et = il::altitude_errors(fit.value(), opt, {t}, n_dirs, 60 * kDeg);
        std::printf("    at %4.1f °C: node-truth %s, full-truth %s, node-subset max %.2f\"\n", t,
                    fmt(stat(et.node_truth)).c_str(), fmt(stat(et.full_truth)).c_str(),
                    stat(et.node_subset).max / kArcsec);
      }
      il::InterlockOptions per_axis = opt;
      per_axis.per_axis_thermal = true;
      const il::AltitudeErrors ep =
          il::altitude_errors(fit.value(), per_axis, temps, n_dirs, 60 * kDeg);
      std::printf("    per-axis thermal gain only (no cross terms): node-truth %s\n",
                  fmt(stat(ep.node_truth)).c_str());
      std::vector<double> near;
      for (size_t i = 0; i < e.h_true.size(); ++i)
        if (std::fabs(e.h_true[i] - opt.limit_rad) < 5 * kDeg) near.push_back(e.node_truth[i]);
      for (int nc : {4, 8, 16, 32}) {
        const il::UnitFit coarse{fit->unit, coarse_tables(fit->cal, nc)};
        const il::AltitudeErrors ec = il::altitude_errors(coarse, opt, temps, n_dirs, 60 * kDeg);
        std::printf(
            "    the tables resampled at N_inter = %2d (%2d values per axis, double): vs truth "
            "%s\n",
            nc, 2 * nc + 1, fmt(stat(ec.full_truth)).c_str());
      }
      std::printf("    within 5° of the 10° limit: node-truth %s (%zu points)\n",
                  fmt(stat(near)).c_str(), near.size());
    }
  }
  return rc;
}
