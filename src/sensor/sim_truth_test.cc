// The calibration against the simulator's ground truth: the moving-bin cut on rigs with
// spoiled bins, and the predicted per-reading error against the measured one.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "core/units.h"
#include "mount/rotation.h"
#include "sensor/calibration.h"
#include "sensor/fit.h"
#include "sensor/sim_readings.h"
#include "sim/rigs.h"
#include "sim/sensor.h"
#include "sim/simulate.h"

namespace plumb::sensor {
namespace {

using plumb::units::kArcsec;

sim::Simulation simulate(sim::RigKind kind, int points, uint64_t seed, double outliers) {
  sim::SimulationRequest req;
  req.kind = kind;
  req.points = points;
  req.seed = seed;
  req.outlier_fraction = outliers;
  Result<sim::Simulation> s = sim::simulate(req);
  EXPECT_TRUE(s.ok()) << s.status().message();
  return std::move(s).value();
}

// Sphere and circle rigs of one unit, and their fit.
struct Rigs {
  sim::Simulation sphere, circles;
  Result<FitReport> fit;
};

Rigs fit_rigs(int sphere_points, int circle_points, uint64_t seed, double outliers,
              const FitOptions& opt) {
  Rigs rigs{simulate(sim::RigKind::kSphere, sphere_points, seed, outliers),
            simulate(sim::RigKind::kCircles, circle_points, seed, outliers),
            Status(StatusCode::kInvalidInput, "not fitted")};
  FitInput in;
  in.sphere = sim_readings(rigs.sphere.data, false);
  in.circles = sim_readings(rigs.circles.data, true);
  rigs.fit = fit_calibration(in, opt);
  return rigs;
}

struct Cut {
  int spoiled = 0, spoiled_moving = 0, spoiled_used = 0;
  int clean = 0, clean_moving = 0;
};

Cut tally(const sim::Table& truth, const std::vector<bool>& moving, const std::vector<bool>& used) {
  Cut c;
  for (size_t r = 0; r < truth.rows.size(); ++r) {
    if (truth.at(r, "outlier") != 0) {
      ++c.spoiled;
      c.spoiled_moving += moving[r];
      c.spoiled_used += used[r];
    } else {
      ++c.clean;
      c.clean_moving += moving[r];
    }
  }
  return c;
}

TEST(MovingCut, FindsSwingingAndKnockedBinsAndKeepsTheStaticOnes) {
  FitOptions opt;
  opt.n_inter = 25;
  const Rigs rigs = fit_rigs(2000, 300, 5, 0.05, opt);
  const Result<FitReport>& r = rigs.fit;
  ASSERT_TRUE(r.ok()) << r.status().message();
  const Cut s = tally(rigs.sphere.truth, r->sphere_moving, r->sphere_used);
  const Cut c = tally(rigs.circles.truth, r->circles_moving, r->circles_used);
  ASSERT_GT(s.spoiled, 60);
  ASSERT_GT(c.spoiled, 30);
  // Every swing of ≥ 0.02 rad and every knock of ≥ 0.3 g raises the spread far above 5 σ of a
  // static bin's scatter (≈ 4 % for 400 samples); static bins stay below it. A flagged bin is
  // kept only when its excess spread adds less than the noise model allows a static bin and
  // its residuals are within 2σ: then it is used, and it is a minority of the spoiled bins.
  EXPECT_EQ(s.spoiled_moving + s.spoiled_used, s.spoiled);
  EXPECT_EQ(c.spoiled_moving + c.spoiled_used, c.spoiled);
  // With N_inter = 25 the model error is several noise σ, and most swings stay within it;
  // the knocks do not (calibration_bench measures the effect at N_inter 100: 0.1″).
  EXPECT_GE(s.spoiled_moving + c.spoiled_moving, (s.spoiled + c.spoiled) / 5);
  EXPECT_LE(s.clean_moving + c.clean_moving, 1);
  EXPECT_EQ(r->calibration.stats.points_rejected_moving,
            s.spoiled_moving + s.clean_moving + c.spoiled_moving + c.clean_moving);
  EXPECT_EQ(r->calibration.stats.points_restored_moving, s.spoiled_used + c.spoiled_used);
  ASSERT_FALSE(r->messages.empty());
  EXPECT_NE(r->messages.front().find("flagged as moving"), std::string::npos);

  // With the cut disabled nothing is rejected as moving.
  opt.moving_sigma = 0;
  const Result<FitReport> none = fit_rigs(2000, 300, 5, 0.05, opt).fit;
  ASSERT_TRUE(none.ok()) << none.status().message();
  EXPECT_EQ(none->calibration.stats.points_rejected_moving, 0);
}

// Measured error against truth on held-out noise-free directions, after the one global
// rotation that no calibration can see (Kabsch), with the predicted 1σ of each.
struct Check {
  double rms_measured = 0, rms_predicted = 0, rms_z = 0;
  double measured_top = 0, measured_bottom = 0;  // RMS where the prediction is largest/smallest
};

Check check(const Calibration& cal, const sim::SensorParams& unit, int n) {
  std::vector<std::pair<double, double>> pairs;  // (predicted, measured)
  Check c;
  for (const HeldOutPoint& p : heldout_errors(cal, unit, {20.0}, n)) {
    const double e = p.error_rad, sigma = cal.direction_sigma_rad(p.raw, p.temp_c);
    c.rms_measured += e * e;
    c.rms_predicted += sigma * sigma;
    c.rms_z += std::pow(e / sigma, 2);
    pairs.push_back({sigma, e});
  }
  c.rms_measured = std::sqrt(c.rms_measured / n);
  c.rms_predicted = std::sqrt(c.rms_predicted / n);
  c.rms_z = std::sqrt(c.rms_z / n);
  std::sort(pairs.begin(), pairs.end());
  const size_t tenth = pairs.size() / 10;
  for (size_t i = 0; i < tenth; ++i) {
    c.measured_bottom += pairs[i].second * pairs[i].second;
    c.measured_top += std::pow(pairs[pairs.size() - 1 - i].second, 2);
  }
  c.measured_bottom = std::sqrt(c.measured_bottom / tenth);
  c.measured_top = std::sqrt(c.measured_top / tenth);
  return c;
}

// The paper-profile unit, fitted as in the benchmark (10,000 sphere points, 4 circles of 720,
// N_inter = 100), predicts 18″ where 17.5″ is measured (docs/calibration.md). Per reading, the
// error normalised by its prediction has an RMS of 1.00 and 0.99 (seeds 3, 4); the test allows a
// factor 4/3 either way. The prediction is per reading, not a global figure: the tenth of the
// readings it ranks worst measure almost twice the error of the tenth it ranks best.
TEST(PredictedError, MatchesTheErrorAgainstTruthOnHeldOutReadings) {
  for (uint64_t seed : {3, 4}) {
    FitOptions opt;
    opt.n_inter = 100;
    const Rigs rigs = fit_rigs(10000, 720, seed, 0, opt);
    ASSERT_TRUE(rigs.fit.ok()) << rigs.fit.status().message();
    const Check c = check(rigs.fit->calibration, rigs.sphere.unit, 3000);
    SCOPED_TRACE("seed " + std::to_string(seed) + ": measured " +
                 std::to_string(c.rms_measured / kArcsec) + "\" RMS, predicted " +
                 std::to_string(c.rms_predicted / kArcsec) + "\", RMS of the ratio " +
                 std::to_string(c.rms_z));
    EXPECT_GT(c.rms_z, 0.75);
    EXPECT_LT(c.rms_z, 4.0 / 3.0);
    EXPECT_GT(c.rms_measured / c.rms_predicted, 0.75);
    EXPECT_LT(c.rms_measured / c.rms_predicted, 4.0 / 3.0);
    EXPECT_GT(c.measured_top, 1.4 * c.measured_bottom);
  }
}

}  // namespace
}  // namespace plumb::sensor

namespace plumb::sensor {
namespace {

// The same readings declared three ways (docs/formats.md allows each) and in other units.
enum class Declared { kAsRecorded, kSpreadsTimes20, kWithoutN, kCounts };

std::vector<Reading> declared(const std::vector<Reading>& in, Declared how) {
  std::vector<Reading> out;
  for (const Reading& r : in) {
    const Eigen::RowVector3d spread = r.sigma * std::sqrt(double(r.samples));
    Reading g = r;
    switch (how) {
      case Declared::kAsRecorded:
        break;
      case Declared::kSpreadsTimes20:
        g = bin_reading(r.raw, 20 * spread, r.samples, r.temp_c);
        break;
      case Declared::kWithoutN:  // as plumb calibrate reads x,y,z,sx,sy,sz without n
        g = bin_reading(r.raw, spread, 1, r.temp_c);
        g.samples = 0;
        break;
      case Declared::kCounts:  // 16-bit counts centred at 32768, 4096 per g
        g = bin_reading(Eigen::RowVector3d::Constant(32768) + 4096 * r.raw, 4096 * spread,
                        r.samples, r.temp_c);
        break;
    }
    g.run = r.run;
    out.push_back(g);
  }
  return out;
}

// Multiplying every spread by 20, dropping n, or changing the units changes nothing that the
// data can tell: the calibrated directions stay within 1″ RMS, the chosen model is the same,
// and the predicted error follows the data, not the declaration (issue 12).
TEST(NoiseDeclaration, ScalingOrDroppingTheNoiseDoesNotChangeTheCalibration) {
  const sim::Simulation sphere = simulate(sim::RigKind::kSphere, 4000, 5, 0);
  const sim::Simulation circles = simulate(sim::RigKind::kCircles, 360, 5, 0);
  const std::vector<Reading> s0 = sim_readings(sphere.data, false);
  const std::vector<Reading> c0 = sim_readings(circles.data, true);
  std::vector<Calibration> cals;
  for (Declared how :
       {Declared::kAsRecorded, Declared::kSpreadsTimes20, Declared::kWithoutN, Declared::kCounts}) {
    FitInput in;
    in.sphere = declared(s0, how);
    in.circles = declared(c0, how);
    Result<FitReport> r = fit_calibration(in, FitOptions{});
    ASSERT_TRUE(r.ok()) << r.status().message();
    cals.push_back(r->calibration);
  }
  const Calibration& ref = cals[0];
  EXPECT_GT(ref.n_inter(), 0);
  EXPECT_NEAR(ref.stats.declared_ratio, 1, 0.1) << ref.stats.diagnosis;
  EXPECT_LT(cals[1].stats.declared_ratio, 0.1);
  EXPECT_NE(cals[1].stats.diagnosis.find("n missing"), std::string::npos);
  for (size_t k = 1; k < cals.size(); ++k) {
    SCOPED_TRACE("declaration " + std::to_string(k));
    EXPECT_EQ(cals[k].n_inter(), ref.n_inter());
    double sum = 0;
    int n = 0;
    for (const Eigen::RowVector3d& d : sim::fibonacci_sphere(2000)) {
      const Eigen::RowVector3d raw = sim::SensorSimulator(sphere.unit, 1).expected_g(d, 20);
      const Eigen::RowVector3d in_units =
          k == 3 ? Eigen::RowVector3d(Eigen::RowVector3d::Constant(32768) + 4096 * raw) : raw;
      const Eigen::RowVector3d a = ref.apply(raw, 20).normalized();
      const Eigen::RowVector3d b = cals[k].apply(in_units, 20).normalized();
      const double ang = std::atan2(a.cross(b).norm(), a.dot(b));
      sum += ang * ang;
      ++n;
    }
    const double rms = std::sqrt(sum / n) / kArcsec;
    EXPECT_LT(rms, 1.0) << "calibrated directions moved by " << rms << "\" RMS";
  }
  // The predicted error follows the data, not the declaration: the recorded noise explains
  // the residual (no model error), and the scaled noise gives the same prediction.
  EXPECT_EQ(ref.stats.model_sigma_g, 0) << ref.stats.diagnosis;
  for (size_t k = 1; k < cals.size(); ++k)
    EXPECT_NEAR(cals[k].stats.predicted_angle_rms_rad / ref.stats.predicted_angle_rms_rad, 1, 0.02);
}

}  // namespace
}  // namespace plumb::sensor
