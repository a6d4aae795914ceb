// Pointing figures against the simulated telescope's truth (make bench).
//
//   1. Accuracy of one binned reading and of 1 s of readings (10 bins), held-out random
//      positions on both sides of the pier above 15° altitude, next to the Cramér-Rao bound
//      computed from the noise and the true model's Jacobian (numerical, independent of the
//      solver's). Tube alone (branch from a rough hint) and both sensors; solved with the true
//      model (the estimator itself) and with a model fitted to 23 observations (everything).
//   2. The paper-style fit (φ = 47.9°, Eq. 34, Eqs. 39-44, 23 positions, noise 2.5e-4) repeated
//      over independent noise: how often each term is within 2σ of the truth, the residual
//      against the noise, and the fit time (wall clock, and CPU time of the thread, which a
//      machine shared with builds does not inflate).
//   3. The same with 3, 7 or 9 of the 23 references spoiled (a direction error of 5′-30′,
//      6-35σ: a knock; or of 1-3°: a wrong reference), for each robust loss and without
//      rejection: the terms against the truth, outliers found and good references left out.
//   4. Solve throughput on one core.
#include <Eigen/LU>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <vector>

#include "core/units.h"
#include "mount/fit.h"
#include "mount/rotation.h"
#include "mount/solve.h"
#include "sim/telescope.h"

namespace {

using namespace plumb;
using plumb::units::kArcmin;
using plumb::units::kArcsec;
using plumb::units::kDeg;

std::vector<mount::Observation> observe(sim::Telescope& scope, sim::Rng& rng, int count,
                                        bool hour) {
  return sim::random_observations(scope, rng, count, 20 * kDeg, hour);
}

// Expected squared pointing error (Δτ cos δ)² + Δδ² at the Cramér-Rao bound.
double crb_pointing_var(const mount::MountModel& truth, double tau, double delta, double sigma,
                        bool hour) {
  const double h = 1e-6;
  const Eigen::RowVector3d dt =
      (mount::tube_reading(truth, tau + h, delta) - mount::tube_reading(truth, tau - h, delta)) /
      (2 * h);
  const Eigen::RowVector3d dd =
      (mount::tube_reading(truth, tau, delta + h) - mount::tube_reading(truth, tau, delta - h)) /
      (2 * h);
  Eigen::Matrix2d F;
  F << dt.squaredNorm(), dt.dot(dd), dt.dot(dd), dd.squaredNorm();
  if (hour) {
    const Eigen::RowVector3d dh =
        (mount::hour_reading(truth, tau + h) - mount::hour_reading(truth, tau - h)) / (2 * h);
    F(0, 0) += dh.squaredNorm();
  }
  const Eigen::Matrix2d C = sigma * sigma * F.inverse();
  const double c = std::cos(delta);
  return C(0, 0) * c * c + C(1, 1);
}

struct Accuracy {
  double rms_ha_arcsec = 0, rms_dec_arcsec = 0, rms_arcsec = 0, crb_arcsec = 0;
  int flagged = 0;
  // The same over the well-conditioned positions only: those whose bound is below 3× the median
  // bound (the tube alone loses τ near the edge of its stripe, where Eq. 46's branches meet).
  double cond_rms_arcsec = 0, cond_crb_arcsec = 0, cond_fraction = 0;
  double median_arcsec = 0, median_crb_arcsec = 0;
};

Accuracy measure(const mount::Solver& solver, sim::Telescope& scope, bool hour, int bins, int count,
                 uint64_t seed) {
  sim::Rng rng(seed);
  Accuracy a;
  double s_ha = 0, s_dec = 0, s_crb = 0;
  int used = 0;
  std::vector<std::pair<double, double>> per;  // (error², bound²) per position
  const double sigma = scope.config().tube_noise_g / std::sqrt(static_cast<double>(bins));
  for (int k = 0; k < count; ++k) {
    double tau, delta;
    sim::random_position(scope, rng, 15 * kDeg, &tau, &delta);
    if (std::abs(std::cos(delta)) < std::sin(2 * kDeg)) continue;  // hour angle undefined
    const sim::TelescopeReading r = scope.read_mean(tau, delta, bins);
    const double hint = tau + rng.uniform(-10, 10) * kDeg;  // a rough encoder
    const mount::Solution s =
        hour ? solver.solve(r.tube_g, &r.hour_g) : solver.solve(r.tube_g, nullptr, &hint);
    if (s.flag != mount::Flag::kOk) {
      ++a.flagged;
      continue;
    }
    const double eh = mount::wrap_pi(s.ha_rad - tau) * std::cos(delta);
    const double ed = mount::wrap_pi(s.dec_rad - delta);
    s_ha += eh * eh;
    s_dec += ed * ed;
    const double crb = crb_pointing_var(scope.config().truth, tau, delta, sigma, hour);
    s_crb += crb;
    per.push_back({eh * eh + ed * ed, crb});
    ++used;
  }
  a.rms_ha_arcsec = std::sqrt(s_ha / used) / kArcsec;
  a.rms_dec_arcsec = std::sqrt(s_dec / used) / kArcsec;
  a.rms_arcsec = std::sqrt((s_ha + s_dec) / used) / kArcsec;
  a.crb_arcsec = std::sqrt(s_crb / used) / kArcsec;
  std::vector<double> bounds, errors;
  for (const auto& [e2, c2] : per) {
    bounds.push_back(c2);
    errors.push_back(e2);
  }
  std::nth_element(bounds.begin(), bounds.begin() + bounds.size() / 2, bounds.end());
  std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
  const double median_bound = bounds[bounds.size() / 2];
  a.median_crb_arcsec = std::sqrt(median_bound) / kArcsec;
  a.median_arcsec = std::sqrt(errors[errors.size() / 2]) / kArcsec;
  double ce = 0, cc = 0;
  int cn = 0;
  for (const auto& [e2, c2] : per)
    if (c2 < 9 * median_bound) {
      ce += e2;
      cc += c2;
      ++cn;
    }
  a.cond_rms_arcsec = std::sqrt(ce / cn) / kArcsec;
  a.cond_crb_arcsec = std::sqrt(cc / cn) / kArcsec;
  a.cond_fraction = static_cast<double>(cn) / used;
  return a;
}

void print_accuracy(const char* what, const Accuracy& a) {
  std::printf(
      "  %-44s HA·cosδ %7.2f\"  dec %7.2f\"  total %7.2f\"  CRB %7.2f\"  ratio %.3f  "
      "flagged %d\n",
      what, a.rms_ha_arcsec, a.rms_dec_arcsec, a.rms_arcsec, a.crb_arcsec,
      a.rms_arcsec / a.crb_arcsec, a.flagged);
  std::printf(
      "  %-44s well-conditioned %.1f%% of positions: total %7.2f\"  CRB %7.2f\"  ratio "
      "%.3f; median %.2f\" (bound %.2f\")\n",
      "", 100 * a.cond_fraction, a.cond_rms_arcsec, a.cond_crb_arcsec,
      a.cond_rms_arcsec / a.cond_crb_arcsec, a.median_arcsec, a.median_crb_arcsec);
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

double thread_cpu_seconds() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

// The paper-style fit repeated over `trials` noise realisations, with `spoiled` references
// whose tube reading is turned by min_arcmin-max_arcmin in a random direction.
struct PaperTrials {
  int trials = 0, failures = 0;
  int within[6] = {0, 0, 0, 0, 0, 0};  // a, b, d, e', g, i within 2σ of the truth
  double noise_sum = 0;
  int found = 0, missed = 0, good_left_out = 0, runs_with_good_left_out = 0;
  std::vector<double> wall_s, cpu_s;
};

PaperTrials paper_trials(const mount::FitOptions& base, int trials, int spoiled, double min_arcmin,
                         double max_arcmin) {
  const sim::TelescopeConfig paper = sim::paper_telescope();
  Eigen::Matrix3d A34;
  A34 << 0.6307, -0.7759, -0.0135, -0.3365, -0.2577, -0.9057, 0.6993, 0.5758, -0.4237;
  PaperTrials out;
  out.trials = trials;
  for (int t = 0; t < trials; ++t) {
    sim::Telescope s(paper, 100 + t);
    sim::Rng rng(1000 + t);
    std::vector<mount::Observation> obs = observe(s, rng, 23, false);
    std::vector<bool> bad(obs.size(), false);
    for (int k = 0; k < spoiled;) {
      const size_t j = rng.below(obs.size());
      if (bad[j]) continue;
      bad[j] = true;
      ++k;
      Eigen::RowVector3d d(rng.normal(), rng.normal(), rng.normal());
      const Eigen::RowVector3d a = obs[j].tube_g.normalized();
      d = (d - d.dot(a) * a).normalized();
      obs[j].tube_g =
          (obs[j].tube_g + rng.uniform(min_arcmin, max_arcmin) * kArcmin * d).normalized();
    }
    mount::FitOptions opt = base;
    opt.latitude_rad = paper.truth.latitude_rad;
    opt.reference_attitude = A34;
    const auto t0 = std::chrono::steady_clock::now();
    const double c0 = thread_cpu_seconds();
    Result<mount::FitResult> f = mount::fit_pointing(obs, opt);
    out.cpu_s.push_back(thread_cpu_seconds() - c0);
    out.wall_s.push_back(seconds_since(t0));
    if (!f.ok()) {
      ++out.failures;
      continue;
    }
    auto term = [&](const char* name) {
      for (const mount::ParameterEstimate& e : f->free)
        if (e.name == name) return e;
      return mount::ParameterEstimate{};
    };
    const mount::ParameterEstimate a = term("a"), b = term("b"), d = term("d");
    out.within[0] += std::abs(a.value + 0.00091) < 2 * a.sigma;
    out.within[1] += std::abs(b.value - 0.00019) < 2 * b.sigma;
    out.within[2] += std::abs(d.value + 0.00011) < 2 * d.sigma;
    out.within[3] += std::abs(f->e_prime - 0.00975) < 2 * f->e_prime_sigma;
    out.within[4] += std::abs(f->g - 0.00082) < 2 * f->g_sigma;
    out.within[5] += std::abs(f->i + 0.00070) < 2 * f->i_sigma;
    out.noise_sum += f->noise_g;
    int good_out = 0;
    for (size_t k = 0; k < obs.size(); ++k) {
      const bool flagged = f->residuals[k].outlier;
      out.found += bad[k] && flagged;
      out.missed += bad[k] && !flagged;
      good_out += !bad[k] && flagged;
    }
    out.good_left_out += good_out;
    out.runs_with_good_left_out += good_out > 0;
  }
  std::sort(out.wall_s.begin(), out.wall_s.end());
  std::sort(out.cpu_s.begin(), out.cpu_s.end());
  return out;
}

double percent_within(const PaperTrials& p, int k) {
  return 100.0 * p.within[k] / (p.trials - p.failures);
}

}  // namespace

int main() {
  // --- 1. accuracy against truth
  sim::TelescopeConfig cfg = sim::paper_telescope();
  cfg.tube_noise_g = cfg.hour_noise_g = 2e-4;  // per binned reading
  cfg.truth.noise_g = 2e-4;
  sim::Telescope scope(cfg, 1);
  sim::Rng fit_rng(2);
  std::vector<mount::Observation> train = observe(scope, fit_rng, 23, true);
  mount::FitOptions fopt;
  fopt.latitude_rad = cfg.truth.latitude_rad;
  Result<mount::FitResult> fitted = mount::fit_pointing(train, fopt);
  if (!fitted.ok()) {
    std::printf("fit failed: %s\n", fitted.status().message().c_str());
    return 1;
  }
  mount::MountModel truth_tube = cfg.truth;
  truth_tube.has_hour_sensor = false;
  mount::MountModel fit_tube = fitted->model;
  fit_tube.has_hour_sensor = false;
  mount::SolveOptions so;
  so.noise_g = 2e-4;
  const mount::Solver true_both(cfg.truth, so), true_tube(truth_tube, so);
  const mount::Solver fit_both(fitted->model, so), fit_tube_solver(fit_tube, so);
  so.noise_g = 2e-4 / std::sqrt(10.0);
  const mount::Solver true_both_1s(cfg.truth, so), true_tube_1s(truth_tube, so);
  const mount::Solver fit_both_1s(fitted->model, so);
  const int n = 20000;
  std::printf(
      "pointing accuracy vs truth (%d held-out positions, noise 2e-4 g per axis per bin; "
      "RMS)\n",
      n);
  print_accuracy("true model, tube + hint, 1 bin", measure(true_tube, scope, false, 1, n, 10));
  print_accuracy("true model, both sensors, 1 bin", measure(true_both, scope, true, 1, n, 11));
  print_accuracy("true model, tube + hint, 1 s (10 bins)",
                 measure(true_tube_1s, scope, false, 10, n, 12));
  print_accuracy("true model, both sensors, 1 s (10 bins)",
                 measure(true_both_1s, scope, true, 10, n, 13));
  print_accuracy("fitted model (23 obs), tube + hint, 1 bin",
                 measure(fit_tube_solver, scope, false, 1, n, 14));
  print_accuracy("fitted model (23 obs), both sensors, 1 bin",
                 measure(fit_both, scope, true, 1, n, 15));
  print_accuracy("fitted model (23 obs), both sensors, 1 s",
                 measure(fit_both_1s, scope, true, 10, n, 16));

  // --- 2. the paper-style fit, repeated
  const int trials = 200;
  const PaperTrials clean = paper_trials(mount::FitOptions{}, trials, 0, 0, 0);
  std::printf(
      "paper-style fit (phi 47.9 deg, Eq. 34, Eqs. 39-44, 23 positions, noise 2.5e-4), "
      "%d trials, %d failed:\n",
      trials, clean.failures);
  const char* names[] = {"a", "b", "d", "e'", "g", "i"};
  std::printf("  within 2 sigma of truth (expect ~95%%):");
  for (int k = 0; k < 6; ++k) std::printf(" %s %.1f%%", names[k], percent_within(clean, k));
  const int ok = trials - clean.failures;
  std::printf("\n  mean noise estimate %.4g g (truth 2.5e-4: ratio %.3f)\n", clean.noise_sum / ok,
              clean.noise_sum / ok / 2.5e-4);
  std::printf(
      "  fit time for 23 observations: median %.2f ms, max %.2f ms (thread CPU: median %.2f "
      "ms)\n",
      1e3 * clean.wall_s[clean.wall_s.size() / 2], 1e3 * clean.wall_s.back(),
      1e3 * clean.cpu_s[clean.cpu_s.size() / 2]);

  // --- 3. outliers, by loss
  std::printf(
      "outliers: the same fit, clean and with 3, 7 or 9 of 23 references spoiled by 5'-30' "
      "(6-35 sigma) or by 1-3 deg (a wrong reference), %d trials each\n",
      trials);
  std::printf("  %-20s %-8s %-35s %6s %8s %7s %9s %7s\n", "rejection", "refs",
              "within 2 sigma: a b d e' g i [%]", "noise", "found", "missed", "good out", "CPU ms");
  struct Mode {
    const char* name;
    bool reject;
    mount::FitOptions::Loss loss;
  } modes[] = {{"none (flag only)", false, mount::FitOptions::Loss::kNone},
               {"clipping, no loss", true, mount::FitOptions::Loss::kNone},
               {"Huber 2.8 sigma_r", true, mount::FitOptions::Loss::kHuber},
               {"Cauchy 2.8 sigma_r", true, mount::FitOptions::Loss::kCauchy}};
  struct Spoil {
    const char* name;
    int count;
    double min_arcmin, max_arcmin;
  } spoils[] = {{"clean", 0, 0, 0},       {"3 x 5-30'", 3, 5, 30}, {"3 x 1-3d", 3, 60, 180},
                {"7 x 1-3d", 7, 60, 180}, {"9 x 5-30'", 9, 5, 30}, {"9 x 1-3d", 9, 60, 180}};
  for (const Mode& m : modes)
    for (const Spoil& sp : spoils) {
      mount::FitOptions opt;
      opt.reject_outliers = m.reject;
      opt.loss = m.loss;
      const PaperTrials p = paper_trials(opt, trials, sp.count, sp.min_arcmin, sp.max_arcmin);
      const int n_ok = p.trials - p.failures;
      char within[64];
      std::snprintf(within, sizeof within, "%5.1f %5.1f %5.1f %5.1f %5.1f %5.1f",
                    percent_within(p, 0), percent_within(p, 1), percent_within(p, 2),
                    percent_within(p, 3), percent_within(p, 4), percent_within(p, 5));
      std::printf("  %-20s %-8s %-35s %6.3f %4d/%-3d %7d %4d (%2d) %7.2f%s\n", m.name, sp.name,
                  within, p.noise_sum / n_ok / 2.5e-4, p.found, sp.count * p.trials, p.missed,
                  p.good_left_out, p.runs_with_good_left_out, 1e3 * p.cpu_s[p.cpu_s.size() / 2],
                  p.failures ? "  FAILED FITS" : "");
    }
  std::printf(
      "  (noise: mean estimate / truth; good out: good references flagged (in how many "
      "trials))\n");

  // --- 4. throughput
  std::vector<sim::TelescopeReading> readings;
  std::vector<double> hints;
  sim::Rng rng(77);
  for (int k = 0; k < 4096; ++k) {
    double tau, delta;
    sim::random_position(scope, rng, 15 * kDeg, &tau, &delta);
    readings.push_back(scope.read(tau, delta));
    hints.push_back(tau + 0.1);
  }
  const int reps = 2000000;
  double sink = 0;
  auto t0 = std::chrono::steady_clock::now();
  for (int k = 0; k < reps; ++k) {
    const sim::TelescopeReading& r = readings[k & 4095];
    sink += true_tube.solve(r.tube_g, nullptr, &hints[k & 4095]).ha_rad;
  }
  const double tube_rate = reps / seconds_since(t0);
  t0 = std::chrono::steady_clock::now();
  for (int k = 0; k < reps; ++k) {
    const sim::TelescopeReading& r = readings[k & 4095];
    sink += true_both.solve(r.tube_g, &r.hour_g).ha_rad;
  }
  const double both_rate = reps / seconds_since(t0);
  std::printf(
      "solve throughput, one core: tube only %.3g /s (target 1e6), both sensors %.3g /s "
      "(target 2e5)  [checksum %.3g]\n",
      tube_rate, both_rate, sink);
  return 0;
}
