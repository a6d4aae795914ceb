// Simulated mount campaigns for the tests and the benchmark of this module (they link
// plumb_sim and plumb_campaign; the library does not). The rows are what `plumb campaign mount
// --sim scope` writes, built without the bus: at each pose of a MountTour (the campaign's own
// plan), the simulated telescope's own kinematics (sim::Telescope, not src/mount's equations)
// give the true specific force in each sensor's frame, and the simulated sensors (sim/sensor.h,
// sim/adxl355.h) turn it into the bins a node reports. The plate solves are the true
// mechanical (τ, δ) plus white noise, as the scope scene's astrometry node answers.
//
//   SimScope scope = make_sim_scope(sim::Profile::kPaper, 47.5 * kDeg, 3);
//   MountCampaign c = simulate_campaign(tour, scope, 11);
//   std::vector<HeldOut> h = simulate_heldout(scope, 100, 20 * kDeg, 12);
#pragma once

#include <cmath>
#include <functional>
#include <memory>
#include <vector>

#include "campaign/mount_plan.h"
#include "core/rotation.h"
#include "core/units.h"
#include "mount/model.h"
#include "selfcal/campaign.h"
#include "sensor/fit.h"
#include "sim/adxl355.h"
#include "sim/random.h"
#include "sim/sensor.h"
#include "sim/simulate.h"
#include "sim/telescope.h"

namespace plumb::selfcal {

// One simulated sensor node: bin(f, temp, n) of whichever device the profile needs.
struct SimNode {
  std::function<sim::Bin(const Eigen::RowVector3d&, double, int)> bin;
  std::function<Eigen::RowVector3d(const Eigen::RowVector3d&, double)> expected;
};

inline SimNode make_sim_node(sim::Profile profile, uint64_t unit_seed, uint64_t noise_seed) {
  SimNode n;
  if (profile == sim::Profile::kAdxl355) {
    auto d = std::make_shared<sim::Adxl355>(sim::adxl355_unit(unit_seed), noise_seed);
    n.bin = [d](const Eigen::RowVector3d& f, double t, int k) { return d->bin(f, t, k); };
    n.expected = [d](const Eigen::RowVector3d& f, double t) { return d->expected_g(f, t); };
  } else {
    sim::SimulationRequest req;
    req.profile = profile;
    req.seed = unit_seed;
    auto d = std::make_shared<sim::SensorSimulator>(sim::unit_for(req), noise_seed);
    n.bin = [d](const Eigen::RowVector3d& f, double t, int k) { return d->bin(f, t, k); };
    n.expected = [d](const Eigen::RowVector3d& f, double t) { return d->expected_g(f, t); };
  }
  return n;
}

// The simulated scope: the true mount (as the scope scene draws it: terms a..i of 2e-3 rad
// RMS, random sensor attitudes) and its two units. The unit seeds are sim::simulate's, so a rig
// run with the same seed and profile calibrates the very unit mounted here.
struct SimScope {
  mount::MountModel truth;
  sim::Profile profile = sim::Profile::kPaper;
  uint64_t tube_seed = 11, hour_seed = 12;
  double plate_sigma_rad = units::kArcsec;  // per coordinate
  int bin_samples = 400;
  // Chip temperature over the campaign: from temp_start_c at the first row to temp_end_c at
  // the last (a night's cooling; equal: constant).
  double temp_start_c = 20, temp_end_c = 20;
};

inline SimScope make_sim_scope(sim::Profile profile, double latitude_rad, uint64_t seed) {
  SimScope s;
  s.profile = profile;
  sim::Rng rng(sim::mix_seed(seed, 21));
  s.truth.latitude_rad = latitude_rad;
  for (int t = mount::kTermA; t <= mount::kTermI; ++t) s.truth.terms[t] = 2e-3 * rng.normal();
  s.truth.tube_attitude = sim::random_attitude(rng);
  s.truth.has_hour_sensor = true;
  s.truth.hour_attitude = sim::random_attitude(rng);
  s.tube_seed = sim::mix_seed(seed, 31);
  s.hour_seed = sim::mix_seed(seed, 32);
  return s;
}

inline sensor::Reading reading_of(const sim::Bin& b) {
  return sensor::bin_reading(b.mean_g, b.spread_g, b.n, b.temp_c());
}

// The campaign of `tour` on `scope`: one bin per pose and sensor, in tour order, the plate
// solves where the tour asks for them, the truth on every row.
inline MountCampaign simulate_campaign(const campaign::MountTour& tour, const SimScope& scope,
                                       uint64_t noise_seed) {
  sim::TelescopeConfig cfg;
  cfg.truth = scope.truth;
  const sim::Telescope telescope(cfg, 1);
  SimNode tube = make_sim_node(scope.profile, scope.tube_seed, sim::mix_seed(noise_seed, 1));
  SimNode hour = make_sim_node(scope.profile, scope.hour_seed, sim::mix_seed(noise_seed, 2));
  sim::Rng rng(sim::mix_seed(noise_seed, 3));
  MountCampaign c;
  c.plan = "mount simulated";
  c.latitude_rad = scope.truth.latitude_rad;
  const size_t n = tour.poses.size();
  for (size_t i = 0; i < n; ++i) {
    const campaign::MountPose& pose = tour.poses[i];
    const double temp = scope.temp_start_c + (scope.temp_end_c - scope.temp_start_c) *
                                                 (n > 1 ? static_cast<double>(i) / (n - 1) : 0.0);
    PoseRow row;
    NodeRow& r = row.tube;
    r.point = static_cast<int>(i);
    r.kind = static_cast<PoseKind>(static_cast<int>(pose.kind));
    r.group = pose.group;
    r.index = pose.index;
    r.side = pose.delta_rad > 0.5 * M_PI ? 1 : 0;
    r.cmd_tau_rad = pose.tau_rad;
    r.cmd_delta_rad = pose.delta_rad;
    r.solve = pose.solve;
    r.true_tau_rad = wrap_pi(pose.tau_rad);
    r.true_delta_rad = wrap_pi(pose.delta_rad);
    r.truth_g = telescope.true_tube_gravity(pose.tau_rad, pose.delta_rad);
    r.has_truth = true;
    row.hour_truth_g = telescope.true_hour_gravity(pose.tau_rad);
    row.hour_has_truth = true;
    if (pose.solve) {
      r.has_solved = true;
      r.solved_tau_rad = wrap_pi(r.true_tau_rad + scope.plate_sigma_rad * rng.normal());
      r.solved_delta_rad = wrap_pi(r.true_delta_rad + scope.plate_sigma_rad * rng.normal());
    }
    r.reading = reading_of(tube.bin(r.truth_g, temp, scope.bin_samples));
    row.hour = reading_of(hour.bin(row.hour_truth_g, temp, scope.bin_samples));
    c.rows.push_back(row);
  }
  return c;
}

// Held-out poses: random positions above `min_alt_rad` on both sides of the pier, each read as
// `bins` bins of both sensors averaged (the mean of the bins' means; its standard error).
struct HeldOut {
  double tau_rad = 0, delta_rad = 0;  // true mechanical
  sensor::Reading tube, hour;
};

inline std::vector<HeldOut> simulate_heldout(const SimScope& scope, int count, double min_alt_rad,
                                             uint64_t noise_seed, int bins = 1,
                                             double temp_c = 20) {
  sim::TelescopeConfig cfg;
  cfg.truth = scope.truth;
  const sim::Telescope telescope(cfg, 1);
  SimNode tube = make_sim_node(scope.profile, scope.tube_seed, sim::mix_seed(noise_seed, 4));
  SimNode hour = make_sim_node(scope.profile, scope.hour_seed, sim::mix_seed(noise_seed, 5));
  sim::Rng rng(sim::mix_seed(noise_seed, 6));
  std::vector<HeldOut> out;
  for (int i = 0; i < count; ++i) {
    HeldOut h;
    sim::random_position(telescope, rng, min_alt_rad, &h.tau_rad, &h.delta_rad);
    auto mean_of = [&](SimNode& node, const Eigen::RowVector3d& f) {
      Eigen::RowVector3d sum = Eigen::RowVector3d::Zero(), spread2 = sum;
      double t = 0;
      int n = 0;
      for (int b = 0; b < bins; ++b) {
        const sim::Bin bin = node.bin(f, temp_c, scope.bin_samples);
        sum += bin.mean_g;
        spread2 += bin.spread_g.cwiseAbs2();
        t += bin.temp_c();
        n = bin.n;
      }
      return sensor::bin_reading(sum / bins, (spread2 / bins).cwiseSqrt(), n * bins, t / bins);
    };
    h.tube = mean_of(tube, telescope.true_tube_gravity(h.tau_rad, h.delta_rad));
    h.hour = mean_of(hour, telescope.true_hour_gravity(h.tau_rad));
    out.push_back(h);
  }
  return out;
}

}  // namespace plumb::selfcal
