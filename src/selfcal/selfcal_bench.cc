// The self-calibration's accuracy on the simulated scope (issue 14): on held-out poses, the
// on-sky error after `plumb calibrate --mount` (selfcal/selfcal.h) against the error after the
// rig calibrations of the same two units on the same scope with the same plate-solved
// references, and the ratio of the predicted to the true error.
//
// Campaigns are simulated at the poses of the campaign's own plan (selfcal/sim_campaign.h: the
// simulated telescope's kinematics and sensors, not the bus, which adds nothing at rest).
// Rig calibrations: the two-axis rig's 1500-point sphere and the single-axis rig's circles (4
// runs of 360 steps), as the full demo runs them. Pointing: both fits use the plate solves of
// the same campaign rows (the rig-calibrated one with both sensors, as `plumb pointing fit
// --cal-hour`). Held out: 200 random poses above 25°, one 0.5 s bin of each sensor, and the
// same poses averaged over 10 bins (5 s).
//
// Goals (exit 1 when one is missed): self-calibrated RMS error ≤ 1.2 × the rig-calibrated one
// (paper unit and the MMA8451Q), and predicted/true RMS within 0.67–1.5. Then a table of plan
// length against arcseconds (the plan's own options), and the latitude sweep 10°–70°.
//
//   build/bench/selfcal_bench [--quick]
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <string>
#include <utility>
#include <vector>

#include "campaign/mount_plan.h"
#include "core/units.h"
#include "mount/fit.h"
#include "mount/solve.h"
#include "selfcal/selfcal.h"
#include "selfcal/sim_campaign.h"
#include "sensor/fit.h"
#include "sensor/sim_readings.h"

namespace {

using namespace plumb;
using namespace plumb::selfcal;
using units::kArcsec;
using units::kDeg;

campaign::SafeRegion region_at(double lat_deg) {
  campaign::SafeRegion region;
  region.latitude_rad = lat_deg * kDeg;
  region.min_alt_rad = 20 * kDeg;
  region.forbidden.push_back({100 * kDeg, 140 * kDeg, 0, 35 * kDeg});
  return region;
}

const protocol::MotorConfig kScopeMotor = {3200, 14400, 25600, 25600, 600, 0};

double sem(const sensor::Reading& r) { return std::sqrt(r.sigma.squaredNorm() / 3); }

struct Score {
  double rms_rad = 0;        // true on-sky error, RMS
  double predicted_rad = 0;  // RMS of the predicted σ
  int n = 0, flagged = 0, uncovered = 0;
};

Score score_selfcal(const SelfCalibration& s, const std::vector<HeldOut>& held) {
  SelfCalSolver solver(s.tube, s.pointing.model, s.hour, s.systematic_g);
  Score out;
  double ss = 0, pp = 0;
  for (const HeldOut& h : held) {
    const SelfCalSolution x =
        solver.solve(h.tube.raw, h.tube.temp_c, sem(h.tube), h.hour.raw, sem(h.hour));
    if (!x.covered) ++out.uncovered;
    if (x.solution.flag != mount::Flag::kOk) {
      ++out.flagged;
      continue;
    }
    const double e = sky_error_rad(x.solution.ha_rad, x.solution.dec_rad, h.tau_rad, h.delta_rad);
    ss += e * e;
    pp += x.solution.sigma_rad * x.solution.sigma_rad;
    ++out.n;
  }
  out.rms_rad = std::sqrt(ss / std::max(1, out.n));
  out.predicted_rad = std::sqrt(pp / std::max(1, out.n));
  return out;
}

struct RigCal {
  sensor::Calibration tube, hour;
  mount::FitResult pointing;
  bool ok = false;
};

sensor::Calibration rig_calibrate(sim::Profile profile, uint64_t seed) {
  const sim::Simulation sphere =
      sensor::simulate_or_die(sim::RigKind::kSphere, profile, 1500, 20, seed);
  const sim::Simulation circles =
      sensor::simulate_or_die(sim::RigKind::kCircles, profile, 360, 20, seed);
  sensor::FitInput in;
  in.sphere = sensor::sim_readings(sphere.data, false);
  in.circles = sensor::sim_readings(circles.data, true);
  auto r = sensor::fit_calibration(in, sensor::FitOptions{});
  if (!r.ok()) {
    std::fprintf(stderr, "rig calibration failed: %s\n", r.status().message().c_str());
    std::exit(2);
  }
  return r->calibration;
}

// The same references the self-calibration used: plate-solved rows, a dwell pose's solve for
// all its bins.
RigCal rig_pointing(const MountCampaign& c, const SimScope& scope) {
  RigCal out;
  out.tube = rig_calibrate(scope.profile, scope.tube_seed);
  out.hour = rig_calibrate(scope.profile, scope.hour_seed);
  std::map<int, std::pair<double, double>> dwell;
  for (const PoseRow& p : c.rows)
    if (p.tube.kind == PoseKind::kDwell && p.tube.has_solved)
      dwell[p.tube.group] = {p.tube.solved_tau_rad, p.tube.solved_delta_rad};
  std::vector<mount::Observation> obs;
  for (const PoseRow& p : c.rows) {
    mount::Observation o;
    if (p.tube.has_solved) {
      o.tau_rad = p.tube.solved_tau_rad;
      o.delta_rad = p.tube.solved_delta_rad;
    } else if (p.tube.kind == PoseKind::kDwell && dwell.count(p.tube.group)) {
      o.tau_rad = dwell[p.tube.group].first;
      o.delta_rad = dwell[p.tube.group].second;
    } else {
      continue;
    }
    o.tube_g = out.tube.apply(p.tube.reading.raw, p.tube.reading.temp_c);
    o.has_hour = true;
    o.hour_g = out.hour.apply(p.hour.raw, p.hour.temp_c);
    obs.push_back(o);
  }
  mount::FitOptions po;
  po.latitude_rad = c.latitude_rad;
  auto f = mount::fit_pointing(obs, po);
  if (!f.ok()) {
    std::fprintf(stderr, "rig pointing fit failed: %s\n", f.status().message().c_str());
    std::exit(2);
  }
  out.pointing = f.value();
  out.ok = true;
  return out;
}

Score score_rig(const RigCal& rig, const std::vector<HeldOut>& held) {
  const mount::Solver solver(rig.pointing.model);
  Score out;
  double ss = 0, pp = 0;
  for (const HeldOut& h : held) {
    const Eigen::RowVector3d t = rig.tube.apply(h.tube.raw, h.tube.temp_c);
    const Eigen::RowVector3d a = rig.hour.apply(h.hour.raw, h.hour.temp_c);
    const double white =
        std::sqrt(0.5 *
                  (std::pow(rig.tube.reading_noise_rad(h.tube.raw, h.tube.temp_c,
                                                       Eigen::RowVector3d::Constant(sem(h.tube))),
                            2) +
                   std::pow(rig.hour.reading_noise_rad(h.hour.raw, h.hour.temp_c,
                                                       Eigen::RowVector3d::Constant(sem(h.hour))),
                            2)) /
                  2);
    const double noise = std::hypot(white, rig.pointing.model.noise_g);
    const mount::Solution x = solver.solve(t, &a, nullptr, noise);
    if (x.flag != mount::Flag::kOk) {
      ++out.flagged;
      continue;
    }
    const double e = sky_error_rad(x.ha_rad, x.dec_rad, h.tau_rad, h.delta_rad);
    ss += e * e;
    pp += x.sigma_rad * x.sigma_rad;
    ++out.n;
  }
  out.rms_rad = std::sqrt(ss / std::max(1, out.n));
  out.predicted_rad = std::sqrt(pp / std::max(1, out.n));
  return out;
}

struct Run {
  SelfCalibration cal;
  MountCampaign campaign;
  double fit_s = 0;
  double mount_h = 0;
  size_t steps = 0;
};

Run run_selfcal(const campaign::SafeRegion& region, const campaign::MountPlanOptions& plan,
                const SimScope& scope, uint64_t noise_seed) {
  const campaign::MountMotion motion = campaign::mount_motion(kScopeMotor, kScopeMotor);
  auto tour = campaign::make_mount_tour(region, motion, plan);
  if (!tour.ok()) {
    std::fprintf(stderr, "plan: %s\n", tour.status().message().c_str());
    std::exit(2);
  }
  Run r;
  r.steps = tour->poses.size();
  r.mount_h = campaign::mount_time(tour.value(), motion, scope.bin_samples, 20).total_s() / 3600;
  r.campaign = simulate_campaign(tour.value(), scope, noise_seed);
  const auto t0 = std::chrono::steady_clock::now();
  auto s = fit_self_calibration(r.campaign, SelfCalOptions{});
  r.fit_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!s.ok()) {
    std::fprintf(stderr, "self-calibration failed: %s\n", s.status().message().c_str());
    std::exit(2);
  }
  r.cal = std::move(s).value();
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::strcmp(argv[1], "--quick") == 0;
  bool ok = true;
  std::printf(
      "| scope | sensor | bins | self-cal RMS, arcsec | rig-cal RMS | ratio (goal <= 1.2) | "
      "self-cal predicted / true (goal 0.67-1.5) | rig predicted / true | flagged, "
      "uncovered | N_inter, hour K | fit, s |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
  const std::vector<sim::Profile> profiles = {sim::Profile::kPaper, sim::Profile::kMma8451q};
  const char* names[] = {"mma8453q (paper)", "mma8451q"};
  const int scopes = quick ? 1 : 2;
  for (size_t pi = 0; pi < profiles.size(); ++pi) {
    for (int sc = 0; sc < scopes; ++sc) {
      const SimScope scope = make_sim_scope(profiles[pi], 47.5 * kDeg, 100 + sc);
      Run r = run_selfcal(region_at(47.5), campaign::MountPlanOptions{}, scope, 7 + sc);
      const RigCal rig = rig_pointing(r.campaign, scope);
      for (int bins : {1, 10}) {
        const std::vector<HeldOut> held = simulate_heldout(scope, 200, 25 * kDeg, 900 + sc, bins);
        const Score s = score_selfcal(r.cal, held);
        const Score g = score_rig(rig, held);
        const double ratio = s.rms_rad / g.rms_rad;
        const double pr = s.predicted_rad / s.rms_rad;
        std::printf(
            "| %d | %s | %d | %.1f | %.1f | %.2f | %.2f | %.2f | %d, %d | %d, %d | %.1f |\n", sc,
            names[pi], bins, s.rms_rad / kArcsec, g.rms_rad / kArcsec, ratio, pr,
            g.predicted_rad / g.rms_rad, s.flagged, s.uncovered, r.cal.tube.n_inter(),
            r.cal.hour.order, r.fit_s);
        if (ratio > 1.2) {
          std::printf("FAILED: self-calibrated error %.2f x the rig-calibrated one (goal 1.2)\n",
                      ratio);
          ok = false;
        }
        if (pr < 0.67 || pr > 1.5) {
          std::printf("FAILED: predicted / true error %.2f outside 0.67-1.5\n", pr);
          ok = false;
        }
        std::fflush(stdout);
      }
    }
  }
  // Plan length against arcseconds: the default plan and shorter ones from the plan's own
  // options (mount_plan_bench's presets), the paper unit on scope 0.
  std::printf(
      "\n| plan | steps | solves | mount time at 20 deg/s, min | self-cal RMS 1 bin / 10 "
      "bins, arcsec | rig-cal 1 / 10 | predicted / true (1 bin) "
      "|\n|---|---|---|---|---|---|---|\n");
  {
    struct Preset {
      const char* name;
      campaign::MountPlanOptions o;
    };
    std::vector<Preset> plans;
    campaign::MountPlanOptions d;
    plans.push_back({"default: 24x3 poses, 8+4 sweeps, 10 deg", d});
    campaign::MountPlanOptions coarse = d;
    coarse.sweep_step_rad = 20 * kDeg;
    plans.push_back({"sweep step 20 deg", coarse});
    campaign::MountPlanOptions fewer = coarse;
    fewer.tau_sweep_dec_rad = {50 * kDeg, 85 * kDeg};
    fewer.dec_sweep_ha_rad = {-45 * kDeg, 45 * kDeg};
    plans.push_back({"4+2 sweeps, step 20 deg", fewer});
    campaign::MountPlanOptions finer = d;
    finer.sweep_step_rad = 5 * kDeg;
    plans.push_back({"sweep step 5 deg", finer});
    const SimScope scope = make_sim_scope(sim::Profile::kPaper, 47.5 * kDeg, 100);
    const std::vector<HeldOut> held1 = simulate_heldout(scope, 200, 25 * kDeg, 900, 1);
    const std::vector<HeldOut> held10 = simulate_heldout(scope, 200, 25 * kDeg, 900, 10);
    for (size_t i = 0; i < plans.size(); ++i) {
      if (quick && i == 3) break;
      Run r = run_selfcal(region_at(47.5), plans[i].o, scope, 7);
      const RigCal rig = rig_pointing(r.campaign, scope);
      const Score s1 = score_selfcal(r.cal, held1), s10 = score_selfcal(r.cal, held10);
      const Score g1 = score_rig(rig, held1), g10 = score_rig(rig, held10);
      int solves = 0;
      for (const PoseRow& p : r.campaign.rows) solves += p.tube.solve;
      std::printf("| %s | %zu | %d | %.0f | %.1f / %.1f | %.1f / %.1f | %.2f |\n", plans[i].name,
                  r.steps, solves, r.mount_h * 60, s1.rms_rad / kArcsec, s10.rms_rad / kArcsec,
                  g1.rms_rad / kArcsec, g10.rms_rad / kArcsec, s1.predicted_rad / s1.rms_rad);
      std::fflush(stdout);
    }
  }
  if (!quick) {
    // Latitude: the band narrows as cos φ; the region and plan as at 47.5°.
    std::printf(
        "\n| latitude | band cos phi | steps | self-cal RMS 1 bin, arcsec | rig-cal | ratio | "
        "predicted / true |\n|---|---|---|---|---|---|---|\n");
    for (double lat = 10; lat <= 70; lat += 10) {
      const campaign::MountMotion motion = campaign::mount_motion(kScopeMotor, kScopeMotor);
      campaign::MountPlanOptions o;
      if (!campaign::make_mount_tour(region_at(lat), motion, o).ok()) o.home_delta_rad = 90 * kDeg;
      if (!campaign::make_mount_tour(region_at(lat), motion, o).ok()) {
        std::printf("| %.0f | %.2f | refused by the planner |\n", lat, std::cos(lat * kDeg));
        continue;
      }
      const SimScope scope = make_sim_scope(sim::Profile::kPaper, lat * kDeg, 100);
      Run r = run_selfcal(region_at(lat), o, scope, 7);
      const RigCal rig = rig_pointing(r.campaign, scope);
      const std::vector<HeldOut> held = simulate_heldout(scope, 200, 25 * kDeg, 900, 1);
      const Score s = score_selfcal(r.cal, held), g = score_rig(rig, held);
      std::printf("| %.0f%s | %.2f | %zu | %.1f | %.1f | %.2f | %.2f |\n", lat,
                  o.home_delta_rad != 0 ? " (home at the pole)" : "", std::cos(lat * kDeg), r.steps,
                  s.rms_rad / kArcsec, g.rms_rad / kArcsec, s.rms_rad / g.rms_rad,
                  s.predicted_rad / s.rms_rad);
      std::fflush(stdout);
    }
  }
  return ok ? 0 : 1;
}
