#include "selfcal/selfcal.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <map>
#include <utility>

#include "core/rotation.h"
#include "core/units.h"

namespace plumb::selfcal {
namespace {

using units::kArcsec;

// A plate solve's 1σ per coordinate: what a real solver's centre is good to on a small field.
constexpr double kPlateSigmaRad = 2 * kArcsec;

double temp_or(const sensor::Reading& r, const sensor::Calibration& cal) {
  return std::isfinite(r.temp_c) ? r.temp_c : cal.t0_c();
}

// The bin's standard error per axis (raw units), RMS over the axes.
double sem_of(const sensor::Reading& r) {
  return r.sigma.allFinite() ? std::sqrt(r.sigma.squaredNorm() / 3) : 0.0;
}

// The white noise of one calibrated bin, g per axis.
double white_g(const sensor::Calibration& cal, const sensor::Reading& r) {
  const double s = sem_of(r);
  return cal.reading_noise_rad(r.raw, temp_or(r, cal), Eigen::RowVector3d::Constant(s)) /
         std::sqrt(2.0);
}

// The per-axis 1σ of a calibrated tube reading, g: its white noise, the calibration's own
// error at it (Calibration::direction_sigma_rad, two perpendicular components) and the
// systematic part, in quadrature.
double tube_noise_g(const sensor::Calibration& cal, const Eigen::RowVector3d& raw, double temp_c,
                    double sem, double systematic_g) {
  const double white =
      cal.reading_noise_rad(raw, temp_c, Eigen::RowVector3d::Constant(sem)) / std::sqrt(2.0);
  const double c = cal.direction_sigma_rad(raw, temp_c);
  const double cal_g = std::isfinite(c) ? c / std::sqrt(2.0) : 0.0;
  return std::sqrt(white * white + cal_g * cal_g + systematic_g * systematic_g);
}

}  // namespace

double sky_error_rad(double tau_a, double delta_a, double tau_b, double delta_b) {
  const double dt = wrap_pi(tau_a - tau_b) * std::cos(0.5 * (delta_a + delta_b));
  const double dd = wrap_pi(delta_a - delta_b);
  return std::hypot(dt, dd);
}

SelfCalSolver::SelfCalSolver(sensor::Calibration tube, const mount::MountModel& model,
                             HourModel hour, double systematic_g)
    : tube_(std::move(tube)), solver_(model), hour_(std::move(hour)), systematic_g_(systematic_g) {}

SelfCalSolution SelfCalSolver::solve(const Eigen::RowVector3d& tube_raw, double tube_temp_c,
                                     double tube_sem, const Eigen::RowVector3d& hour_raw,
                                     double hour_sem) const {
  SelfCalSolution out;
  out.covered = tube_.covers(tube_raw, tube_temp_c);
  const Eigen::RowVector3d a = tube_.apply(tube_raw, tube_temp_c);
  const double noise = tube_noise_g(tube_, tube_raw, tube_temp_c, tube_sem, systematic_g_);
  out.hour = hour_.estimate(hour_raw, hour_sem);
  out.tube_only = solver_.solve(a, nullptr, &out.hour.tau_rad, noise);
  out.solution = out.tube_only;
  const mount::Solution& t = out.tube_only;
  // mount::Solver leaves a covariance of (2π)² where it has none to give (seen at the pole's
  // side of a δ sweep, flagged ok): no position there.
  if (t.flag == mount::Flag::kOk && !(t.covariance.diagonal().maxCoeff() < 1)) {
    out.solution.flag = mount::Flag::kNearPole;
    return out;
  }
  if (t.flag == mount::Flag::kOffStripe || !(out.hour.sigma_rad > 0)) return out;
  // Fuse: information of the tube's (τ, δ) plus the hour sensor's τ.
  Eigen::Matrix2d info = t.covariance.inverse();
  if (!info.allFinite()) return out;
  const double wh = 1 / (out.hour.sigma_rad * out.hour.sigma_rad);
  Eigen::Matrix2d post = info;
  post(0, 0) += wh;
  const Eigen::Matrix2d cov = post.inverse();
  const double dtau = wrap_pi(out.hour.tau_rad - t.ha_rad);
  const Eigen::Vector2d step = cov * Eigen::Vector2d(wh * dtau, 0);
  mount::Solution& s = out.solution;
  s.ha_rad = wrap_pi(t.ha_rad + step(0));
  s.dec_rad = wrap_pi(t.dec_rad + step(1));
  s.covariance = cov;
  const double c = std::cos(s.dec_rad);
  s.sigma_rad = std::sqrt(std::max(0.0, cov(0, 0) * c * c + cov(1, 1)));
  s.alt_rad = mount::altitude(solver_.model(), s.ha_rad, s.dec_rad);
  // The two sensors disagree beyond their σ: χ² with one degree of freedom at 1e-6.
  const double chi2 = dtau * dtau / (out.hour.sigma_rad * out.hour.sigma_rad + t.covariance(0, 0));
  s.chi2 = t.chi2 + chi2;
  s.dof = t.dof + 1;
  if (s.flag == mount::Flag::kOk && chi2 > 23.93) s.flag = mount::Flag::kInconsistent;
  return out;
}

Result<SelfCalibration> fit_self_calibration(const MountCampaign& campaign,
                                             const SelfCalOptions& options) {
  SelfCalibration out;
  // 1. The tube sensor: spherical constraints everywhere, a plane per sweep.
  std::vector<sensor::Reading> sphere, circles;
  std::vector<int> sphere_pose;
  std::vector<long> index_of_row;  // ≥ 0: in sphere; < 0: −1 − its index in circles
  for (size_t i = 0; i < campaign.rows.size(); ++i) {
    const NodeRow& r = campaign.rows[i].tube;
    if (r.kind == PoseKind::kTauSweep || r.kind == PoseKind::kDecSweep) {
      sensor::Reading g = r.reading;
      g.run = 2 * r.group + (r.kind == PoseKind::kDecSweep ? 1 : 0);
      index_of_row.push_back(-1 - static_cast<long>(circles.size()));
      circles.push_back(g);
    } else {
      index_of_row.push_back(static_cast<long>(sphere.size()));
      sphere.push_back(r.reading);
      sphere_pose.push_back(r.kind == PoseKind::kDwell ? r.group : 100000 + r.point);
    }
  }
  // fit_tube's reading index of each campaign row: sphere first, then circles.
  std::vector<size_t> reading_of_row;
  for (long k : index_of_row)
    reading_of_row.push_back(k >= 0 ? static_cast<size_t>(k)
                                    : sphere.size() + static_cast<size_t>(-1 - k));
  if (circles.empty())
    return Status(StatusCode::kInsufficientData,
                  "the campaign has no sweep (tau_sweep or dec_sweep rows): the planar "
                  "constraints are missing; run the default plan of `plumb campaign mount`");
  Result<TubeFitReport> tube = fit_tube(sphere, sphere_pose, circles, options.tube);
  if (!tube.ok())
    return Status(tube.status().code(), "the tube sensor's fit: " + tube.status().message());
  out.tube_report = std::move(tube).value();
  out.tube = out.tube_report.calibration;
  out.tube.sensor = campaign.tube_sensor;
  for (const std::string& m : out.tube_report.messages) out.messages.push_back("tube fit: " + m);

  // 2. The pointing model from the plate solves (a dwell pose's solve for all its bins).
  std::map<int, std::pair<double, double>> dwell_solve;
  for (const PoseRow& p : campaign.rows)
    if (p.tube.kind == PoseKind::kDwell && p.tube.has_solved)
      dwell_solve[p.tube.group] = {p.tube.solved_tau_rad, p.tube.solved_delta_rad};
  std::vector<mount::Observation> obs;
  std::vector<size_t> obs_row;
  double white_ss = 0;
  auto build_obs = [&] {
    obs.clear();
    obs_row.clear();
    white_ss = 0;
    for (size_t i = 0; i < campaign.rows.size(); ++i) {
      const NodeRow& r = campaign.rows[i].tube;
      double tau = 0, delta = 0;
      if (r.has_solved) {
        tau = r.solved_tau_rad;
        delta = r.solved_delta_rad;
      } else if (r.kind == PoseKind::kDwell && dwell_solve.count(r.group)) {
        std::tie(tau, delta) = dwell_solve[r.group];
      } else {
        continue;
      }
      mount::Observation o;
      o.tau_rad = tau;
      o.delta_rad = delta;
      o.tube_g = out.tube.apply(r.reading.raw, temp_or(r.reading, out.tube));
      obs.push_back(o);
      obs_row.push_back(i);
      const double w = white_g(out.tube, r.reading);
      const double c = out.tube.direction_sigma_rad(r.reading.raw, temp_or(r.reading, out.tube));
      white_ss += w * w + (std::isfinite(c) ? 0.5 * c * c : 0.0);
    }
  };
  build_obs();
  if (obs.size() < 6)
    return Status(StatusCode::kInsufficientData,
                  "the campaign has " + std::to_string(obs.size()) +
                      " plate-solved readings; the pointing model needs at least 6 (run it with "
                      "an astrometry source and --solve-every > 0)");
  mount::FitOptions po = options.pointing;
  po.latitude_rad = campaign.latitude_rad;
  auto fit_model = [&]() -> Status {
    Result<mount::FitResult> pointing = mount::fit_pointing(obs, po);
    if (!pointing.ok())
      return Status(pointing.status().code(), "the pointing fit: " + pointing.status().message());
    out.pointing = std::move(pointing).value();
    return Status();
  };
  if (Status st = fit_model(); !st.ok()) return st;
  // The systematic part of a reading's error from this first fit, whose references the
  // calibration has not seen: after the rounds below they are in the tube fit too, and their
  // residuals understate the error at any other pose.
  const double first_noise2 = out.pointing.noise_g * out.pointing.noise_g;
  const double first_white2 = white_ss / static_cast<double>(obs.size());
  // Then the two in turn (a block-coordinate approach to the joint fit): each plate-solved
  // reading's direction through the model constrains the tube calibration where the sphere
  // cannot (along the sphere), the calibration refitted with them (its grid and smoothness
  // kept), and the model refitted on the new calibration.
  for (int round = 0; round < options.joint_rounds; ++round) {
    std::vector<DirectionTarget> targets;
    for (size_t k = 0; k < obs.size(); ++k) {
      if (std::find(out.pointing.excluded.begin(), out.pointing.excluded.end(),
                    static_cast<int>(k)) != out.pointing.excluded.end())
        continue;
      targets.push_back(
          {reading_of_row[obs_row[k]],
           mount::tube_reading(out.pointing.model, obs[k].tau_rad, obs[k].delta_rad)});
    }
    TubeFitOptions one = options.tube;
    one.n_inter = {out.tube.n_inter()};
    one.smoothness = {out.tube.stats.smoothness};
    Result<TubeFitReport> again = fit_tube(sphere, sphere_pose, circles, one, targets);
    if (!again.ok())
      return Status(again.status().code(),
                    "the tube sensor's fit with the plate solves: " + again.status().message());
    const std::vector<sensor::FitStats::Candidate> validation = out.tube.stats.validation;
    const std::string selection = out.tube.stats.selection;
    out.tube_report = std::move(again).value();
    out.tube = out.tube_report.calibration;
    out.tube.sensor = campaign.tube_sensor;
    out.tube.stats.validation = validation;
    out.tube.stats.selection = selection + "; refitted with " + std::to_string(targets.size()) +
                               " plate-solved directions (" + std::to_string(round + 1) + " of " +
                               std::to_string(options.joint_rounds) + ")";
    build_obs();
    if (Status st = fit_model(); !st.ok()) return st;
  }
  out.references = static_cast<int>(obs.size() - out.pointing.excluded.size());
  {
    const double n_obs = static_cast<double>(obs.size() - out.pointing.excluded.size());
    const double p = static_cast<double>(out.pointing.free.size());
    out.systematic_g =
        std::sqrt(std::max(0.0, first_noise2 - first_white2) + first_noise2 * p / (3 * n_obs));
  }
  // The covered region: the span of each table input, and of the reading along the
  // declination axis and the optical axis (in the sensor's frame, from the pointing model:
  // d_s = e_y·T·A, o_s = e_x·A), over every bin, widened by three times a bin's typical white
  // noise so that the campaign's own poses read again stay inside.
  {
    double sem2 = 0;
    for (const PoseRow& p : campaign.rows) sem2 += std::pow(white_g(out.tube, p.tube.reading), 2);
    const double margin = 3 * std::sqrt(sem2 / static_cast<double>(campaign.rows.size()));
    const Eigen::Matrix3d a = out.pointing.model.tube_attitude;
    const Eigen::Matrix3d t = out.pointing.model.T();
    std::vector<sensor::Calibration::Band> bands(2);
    bands[0].axis = Eigen::RowVector3d::UnitY() * t * a;
    bands[1].axis = Eigen::RowVector3d::UnitX() * a;
    std::array<sensor::Calibration::Interval, 3> table;
    for (auto& c : table) c = {INFINITY, -INFINITY};
    for (auto& b : bands) b.range = {INFINITY, -INFINITY};
    for (const PoseRow& p : campaign.rows) {
      const sensor::Reading& r = p.tube.reading;
      const Eigen::RowVector3d u = out.tube.table_input(r.raw);
      const Eigen::RowVector3d g = out.tube.apply(r.raw, temp_or(r, out.tube)).normalized();
      for (int k = 0; k < 3; ++k)
        table[k] = {std::min(table[k][0], u(k)), std::max(table[k][1], u(k))};
      for (auto& b : bands) {
        const double c = g.dot(b.axis);
        b.range = {std::min(b.range[0], c), std::max(b.range[1], c)};
      }
    }
    // The table input is about the calibrated value in g (pre-scale and I + A near 1).
    for (auto& c : table) c = {c[0] - margin, c[1] + margin};
    for (auto& b : bands)
      b.range = {std::max(-1.0, b.range[0] - margin), std::min(1.0, b.range[1] + margin)};
    out.tube.set_covered(table, bands);
  }
  if (!out.pointing.excluded.empty())
    out.messages.push_back("pointing fit: " + std::to_string(out.pointing.excluded.size()) +
                           " plate-solved readings left out as outliers");

  // 3. The hour-axis sensor's τ model against the tube's τ (and the plate solves).
  SelfCalSolver tube_solver(out.tube, out.pointing.model, HourModel{}, out.systematic_g);
  std::vector<HourSample> samples;
  int skipped = 0;
  for (size_t i = 0; i < campaign.rows.size(); ++i) {
    const PoseRow& p = campaign.rows[i];
    HourSample s;
    s.raw = p.hour.raw;
    s.raw_sem = sem_of(p.hour);
    s.group = p.tube.kind == PoseKind::kDwell ? p.tube.group : 100000 + p.tube.point;
    if (p.tube.has_solved) {
      s.tau_rad = p.tube.solved_tau_rad;
      s.tau_sigma_rad = kPlateSigmaRad;
    } else {
      const double temp = temp_or(p.tube.reading, out.tube);
      const Eigen::RowVector3d a = out.tube.apply(p.tube.reading.raw, temp);
      const double hint = wrap_pi(p.tube.cmd_tau_rad);
      const mount::Solution t =
          tube_solver.solver().solve(a, nullptr, &hint,
                                     tube_noise_g(out.tube, p.tube.reading.raw, temp,
                                                  sem_of(p.tube.reading), out.systematic_g));
      if (t.flag != mount::Flag::kOk || !(t.covariance(0, 0) > 0)) {
        ++skipped;
        continue;
      }
      s.tau_rad = t.ha_rad;
      s.tau_sigma_rad = std::sqrt(t.covariance(0, 0));
    }
    samples.push_back(s);
  }
  if (skipped)
    out.messages.push_back("hour model: " + std::to_string(skipped) +
                           " bins left out (the tube's solution was flagged: near the pole, "
                           "ambiguous or inconsistent)");
  Result<HourModel> hour = fit_hour_model(samples, options.hour);
  if (!hour.ok()) return Status(hour.status().code(), "the hour model: " + hour.status().message());
  out.hour = std::move(hour).value();
  out.hour_samples = static_cast<int>(samples.size());

  // 4. The predicted error over the campaign's own poses.
  SelfCalSolver solver(out.tube, out.pointing.model, out.hour, out.systematic_g);
  double ss = 0;
  int n = 0;
  for (const PoseRow& p : campaign.rows) {
    const SelfCalSolution s = solver.solve(p.tube.reading.raw, temp_or(p.tube.reading, out.tube),
                                           sem_of(p.tube.reading), p.hour.raw, sem_of(p.hour));
    if (s.solution.flag != mount::Flag::kOk) continue;
    ss += s.solution.sigma_rad * s.solution.sigma_rad;
    ++n;
  }
  out.predicted_sky_rms_rad = n ? std::sqrt(ss / n) : 0;
  return out;
}

}  // namespace plumb::selfcal
