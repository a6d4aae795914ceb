// The self-calibration against the simulator's truth: a short simulated mount campaign
// (selfcal/sim_campaign.h: the simulated telescope's kinematics and sensors at the poses of
// the campaign's own plan) is fitted, and held-out poses are solved and compared with the true
// (τ, δ); the covered region flags a reading the mount cannot give; malformed files are
// refused with their place; a change of units or of the declared noise does not change the
// answer.
#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "campaign/mount_plan.h"
#include "core/units.h"
#include "selfcal/campaign.h"
#include "selfcal/hour_model.h"
#include "selfcal/selfcal.h"
#include "selfcal/sim_campaign.h"
#include "sim/telescope.h"

namespace plumb::selfcal {
namespace {

using units::kArcsec;
using units::kDeg;

const protocol::MotorConfig kMotor = {3200, 14400, 25600, 25600, 600, 0};

campaign::MountTour short_tour() {
  campaign::SafeRegion region;
  region.latitude_rad = 47.5 * kDeg;
  region.min_alt_rad = 20 * kDeg;
  campaign::MountPlanOptions o;
  o.dwell_poses = 16;
  o.dwell_bins = 2;
  o.tau_sweep_dec_rad = {50 * kDeg, 85 * kDeg};
  o.dec_sweep_ha_rad = {-45 * kDeg, 45 * kDeg};
  o.sweep_step_rad = 15 * kDeg;
  o.solve_every = 2;
  auto tour = campaign::make_mount_tour(region, campaign::mount_motion(kMotor, kMotor), o);
  EXPECT_TRUE(tour.ok()) << tour.status().message();
  return tour.value();
}

// A fast fit: one table grid and smoothness, no selection.
SelfCalOptions fast_options() {
  SelfCalOptions o;
  o.tube.n_inter = {16};
  o.tube.smoothness = {3000};
  o.hour.order = 8;
  return o;
}

double sem(const sensor::Reading& r) { return std::sqrt(r.sigma.squaredNorm() / 3); }

struct Fixture {
  SimScope scope = make_sim_scope(sim::Profile::kPaper, 47.5 * kDeg, 5);
  campaign::MountTour tour = short_tour();
  MountCampaign campaign = simulate_campaign(tour, scope, 17);
};

TEST(SelfCal, RecoversTheTruthWithinItsPredictedErrorOnHeldOutPoses) {
  Fixture f;
  auto s = fit_self_calibration(f.campaign, fast_options());
  ASSERT_TRUE(s.ok()) << s.status().message();
  const SelfCalSolver solver(s->tube, s->pointing.model, s->hour, s->systematic_g);
  const std::vector<HeldOut> held = simulate_heldout(f.scope, 60, 25 * kDeg, 99);
  double z2 = 0, e2 = 0, p2 = 0;
  int n = 0, beyond3 = 0;
  for (const HeldOut& h : held) {
    const SelfCalSolution x =
        solver.solve(h.tube.raw, h.tube.temp_c, sem(h.tube), h.hour.raw, sem(h.hour));
    if (x.solution.flag != mount::Flag::kOk) continue;
    const double e = sky_error_rad(x.solution.ha_rad, x.solution.dec_rad, h.tau_rad, h.delta_rad);
    z2 += std::pow(e / x.solution.sigma_rad, 2);
    e2 += e * e;
    p2 += std::pow(x.solution.sigma_rad, 2);
    beyond3 += e > 3 * x.solution.sigma_rad;
    ++n;
  }
  ASSERT_GE(n, 50);  // few flagged
  // The on-sky error has two components: |e|²/σ² has mean 2 when σ is right; the RMS error
  // against the RMS prediction within the bench's goal, and few beyond 3σ.
  const double ratio = std::sqrt(p2 / e2);
  EXPECT_GT(ratio, 0.67) << "RMS error " << std::sqrt(e2 / n) / kArcsec << " arcsec";
  EXPECT_LT(ratio, 1.5) << "RMS error " << std::sqrt(e2 / n) / kArcsec << " arcsec";
  EXPECT_LT(beyond3, n / 10) << "mean z2 " << z2 / n;
  // No gross failure (a wrong branch, a gauge gone wrong, the raw readings' 1–2 % errors
  // uncalibrated: degrees): this short plan's fit measured 545″ RMS, the default plan's
  // ~100″ (selfcal_bench).
  EXPECT_LT(std::sqrt(e2 / n), 900 * kArcsec);
}

TEST(SelfCal, FlagsAReadingOutsideTheCoveredBand) {
  Fixture f;
  auto s = fit_self_calibration(f.campaign, fast_options());
  ASSERT_TRUE(s.ok()) << s.status().message();
  ASSERT_TRUE(s->tube.covered().has_value());
  // Every campaign reading is inside by construction.
  for (const PoseRow& p : f.campaign.rows)
    EXPECT_TRUE(s->tube.covers(p.tube.reading.raw, p.tube.reading.temp_c));
  // Gravity along the declination axis: a direction the tube sensor never sees at rest on an
  // equatorial mount (|a·d_s| ≤ cos φ): from the simulator's own frames, not the fit's.
  const sim::TelescopeFrames fr = sim::telescope_frames(f.scope.truth, 0.3, 0.4);
  const Eigen::RowVector3d dec_axis_world = fr.declination.col(1).transpose();
  const Eigen::RowVector3d in_sensor = dec_axis_world * fr.tube_sensor;
  SimNode node = make_sim_node(f.scope.profile, f.scope.tube_seed, 3);
  for (double sign : {1.0, -1.0}) {
    const Eigen::RowVector3d raw = node.expected(sign * in_sensor, 20);
    EXPECT_FALSE(s->tube.covers(raw, 20)) << "sign " << sign;
    const SelfCalSolution x = SelfCalSolver(s->tube, s->pointing.model, s->hour, s->systematic_g)
                                  .solve(raw, 20, 1e-4, f.campaign.rows[0].hour.raw, 1e-4);
    EXPECT_FALSE(x.covered);
  }
}

TEST(SelfCal, ScalingTheUnitsOrTheDeclaredNoiseDoesNotChangeTheAnswer) {
  Fixture f;
  const SelfCalOptions o = fast_options();
  auto base = fit_self_calibration(f.campaign, o);
  ASSERT_TRUE(base.ok()) << base.status().message();
  // Counts instead of g (×1024) for both sensors, and every declared σ ×3.
  MountCampaign counts = f.campaign, noisy = f.campaign;
  for (PoseRow& p : counts.rows) {
    for (sensor::Reading* r : {&p.tube.reading, &p.hour}) {
      r->raw *= 1024;
      r->sigma *= 1024;
      r->spread *= 1024;
    }
  }
  for (PoseRow& p : noisy.rows) {
    p.tube.reading.sigma *= 3;
    p.hour.sigma *= 3;
  }
  auto in_counts = fit_self_calibration(counts, o);
  auto in_noisy = fit_self_calibration(noisy, o);
  ASSERT_TRUE(in_counts.ok()) << in_counts.status().message();
  ASSERT_TRUE(in_noisy.ok()) << in_noisy.status().message();
  const std::vector<HeldOut> held = simulate_heldout(f.scope, 20, 25 * kDeg, 98);
  const SelfCalSolver a(base->tube, base->pointing.model, base->hour, base->systematic_g);
  const SelfCalSolver b(in_counts->tube, in_counts->pointing.model, in_counts->hour,
                        in_counts->systematic_g);
  const SelfCalSolver c(in_noisy->tube, in_noisy->pointing.model, in_noisy->hour,
                        in_noisy->systematic_g);
  for (const HeldOut& h : held) {
    const SelfCalSolution xa =
        a.solve(h.tube.raw, h.tube.temp_c, sem(h.tube), h.hour.raw, sem(h.hour));
    const SelfCalSolution xb = b.solve(h.tube.raw * 1024, h.tube.temp_c, 1024 * sem(h.tube),
                                       h.hour.raw * 1024, 1024 * sem(h.hour));
    const SelfCalSolution xc =
        c.solve(h.tube.raw, h.tube.temp_c, 3 * sem(h.tube), h.hour.raw, 3 * sem(h.hour));
    const double sigma = xa.solution.sigma_rad;
    EXPECT_LT(sky_error_rad(xa.solution.ha_rad, xa.solution.dec_rad, xb.solution.ha_rad,
                            xb.solution.dec_rad),
              0.01 * sigma);
    EXPECT_LT(sky_error_rad(xa.tube_only.ha_rad, xa.tube_only.dec_rad, xc.tube_only.ha_rad,
                            xc.tube_only.dec_rad),
              0.05 * sigma);
  }
}

TEST(SelfCal, RefusesACampaignWithoutPlateSolvesOrSweeps) {
  Fixture f;
  MountCampaign none = f.campaign;
  for (PoseRow& p : none.rows) p.tube.has_solved = false;
  auto s = fit_self_calibration(none, fast_options());
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("plate-solved"), std::string::npos) << s.status().message();
  MountCampaign dwell_only = f.campaign;
  std::erase_if(dwell_only.rows, [](const PoseRow& p) { return p.tube.kind != PoseKind::kDwell; });
  s = fit_self_calibration(dwell_only, fast_options());
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("no sweep"), std::string::npos) << s.status().message();
}

TEST(HourModel, JsonRoundTripGivesTheSameTau) {
  Fixture f;
  std::vector<HourSample> samples;
  for (const PoseRow& p : f.campaign.rows)
    samples.push_back({p.hour.raw, sem(p.hour), p.tube.true_tau_rad, 30 * kArcsec, p.tube.point});
  HourFitOptions o;
  auto m = fit_hour_model(samples, o);
  ASSERT_TRUE(m.ok()) << m.status().message();
  auto back = parse_hour_model_json(hour_model_to_json(m.value()));
  ASSERT_TRUE(back.ok()) << back.status().message();
  for (const HourSample& s : samples) {
    const HourEstimate e1 = m->estimate(s.raw, s.raw_sem), e2 = back->estimate(s.raw, s.raw_sem);
    EXPECT_NEAR(e1.tau_rad, e2.tau_rad, 1e-12);
    EXPECT_NEAR(e1.sigma_rad, e2.sigma_rad, 1e-12);
  }
  EXPECT_FALSE(parse_hour_model_json("{\"format\": \"plumb-calibration\"}").ok());
  auto bad = parse_hour_model_json("{\"format\": \"plumb-hour-model\", \"version\": 1}");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("'center'"), std::string::npos);
}

// --- the campaign files

std::string file_text(const std::string& plan, const std::string& header,
                      const std::vector<std::string>& rows) {
  std::string t = "# plan: " + plan + "\n# sensor: mma8453q\n" + header + "\n";
  for (const auto& r : rows) t += r + "\n";
  return t;
}

const char* kPlan = "mount steps=2 motors=25,26 astrometry=30 lat=47.5 min_alt=20";
const char* kHeader =
    "point,kind,group,index,side,cmd_ha_deg,cmd_dec_deg,cmd_alt_deg,cmd_az_deg,solve,x,y,z,sx,"
    "sy,sz,n,temp,temp_lo,temp_hi,seq,motor25_steps,motor26_steps,ha_deg,dec_deg";
const char* kRow0 =
    "0,dwell,2,0,0,-1.38,-1.61,40.8,178.1,1,0.1,-0.82,-0.55,0.0043,0.0041,0.0042,400,20.01,20.07,"
    "19.96,12,-1769,-2063,-1.376,-1.604";
const char* kRow1 =
    "1,tau_sweep,0,2,0,-69.2,30,35.1,82.1,0,-0.53,-0.74,-0.36,0.0040,0.0040,0.0042,400,20.08,"
    "20.14,20.02,69,-88604,38400,,";

TEST(CampaignFile, ParsesTheRowsAndThePlan) {
  auto f = parse_node_file(file_text(kPlan, kHeader, {kRow0, kRow1}), "m-node11.csv");
  ASSERT_TRUE(f.ok()) << f.status().message();
  EXPECT_NEAR(f->latitude_rad, 47.5 * kDeg, 1e-15);
  EXPECT_EQ(f->sensor, sensor::SensorType::kMma8453q);
  ASSERT_EQ(f->rows.size(), 2u);
  EXPECT_TRUE(f->rows[0].has_solved);
  EXPECT_NEAR(f->rows[0].solved_tau_rad, -1.376 * kDeg, 1e-15);
  EXPECT_FALSE(f->rows[1].has_solved);
  EXPECT_EQ(f->rows[1].kind, PoseKind::kTauSweep);
  EXPECT_NEAR(f->rows[1].reading.sigma(0), 0.0040 / 20, 1e-15);
}

TEST(CampaignFile, RefusesMalformedInputNamingTheFileAndLine) {
  auto missing = parse_node_file(
      file_text(kPlan, std::string(kHeader).replace(std::string(kHeader).find("kind,"), 5, ""), {}),
      "m-node11.csv");
  ASSERT_FALSE(missing.ok());
  EXPECT_NE(missing.status().message().find("m-node11.csv"), std::string::npos);
  EXPECT_NE(missing.status().message().find("'kind'"), std::string::npos)
      << missing.status().message();
  std::string nan_row = kRow1;
  nan_row.replace(nan_row.find("-0.53"), 5, "nan");
  auto nan = parse_node_file(file_text(kPlan, kHeader, {kRow0, nan_row}), "m-node11.csv");
  ASSERT_FALSE(nan.ok());
  EXPECT_NE(nan.status().message().find("m-node11.csv:5"), std::string::npos)
      << nan.status().message();
  std::string kind_row = kRow1;
  kind_row.replace(kind_row.find("tau_sweep"), 9, "circle");
  auto kind = parse_node_file(file_text(kPlan, kHeader, {kind_row}), "m-node11.csv");
  ASSERT_FALSE(kind.ok());
  EXPECT_NE(kind.status().message().find("m-node11.csv:4: column 'kind'"), std::string::npos)
      << kind.status().message();
  auto sphere = parse_node_file(file_text("sphere points=2000 motors=21,22", kHeader, {kRow0}),
                                "s-node11.csv");
  ASSERT_FALSE(sphere.ok());
  EXPECT_NE(sphere.status().message().find("s-node11.csv: not a mount campaign file"),
            std::string::npos)
      << sphere.status().message();
}

TEST(CampaignFile, RefusesTheFilesOfTwoCampaigns) {
  auto a = parse_node_file(file_text(kPlan, kHeader, {kRow0, kRow1}), "a-node11.csv");
  auto b = parse_node_file(file_text(std::string(kPlan) + " zones=none", kHeader, {kRow0, kRow1}),
                           "b-node12.csv");
  ASSERT_TRUE(a.ok() && b.ok());
  auto j = join_campaign(a.value(), b.value());
  ASSERT_FALSE(j.ok());
  EXPECT_NE(j.status().message().find("a-node11.csv and b-node12.csv belong to different"),
            std::string::npos)
      << j.status().message();
  auto same = join_campaign(a.value(), a.value());
  ASSERT_TRUE(same.ok()) << same.status().message();
  EXPECT_EQ(same->rows.size(), 2u);
}

}  // namespace
}  // namespace plumb::selfcal
