#include "sensor/fit.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <random>

#include "core/units.h"
#include "sensor/static_intervals.h"

namespace plumb::sensor {
namespace {

using plumb::units::kArcsec;
using plumb::units::kPi;

// Near-uniform unit vectors (golden-angle spiral), written here independently of the simulator.
std::vector<Eigen::RowVector3d> spiral(int n, double twist = 0) {
  std::vector<Eigen::RowVector3d> out;
  const double golden = kPi * (3 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    double z = 1 - (2 * i + 1.0) / n;
    double r = std::sqrt(1 - z * z);
    double phi = golden * i + twist;
    out.push_back({r * std::cos(phi), r * std::sin(phi), z});
  }
  return out;
}

// A known distortion: raw = f·M + o (M symmetric), then a per-channel cubic, then noise.
struct Truth {
  Eigen::Matrix3d M;
  Eigen::RowVector3d o;
  double cubic = 0;
  double counts_per_unit = 1;
  double counts_offset = 0;
  double drift_per_k = 0;  // scale drift of every channel, 1/K, about 20 °C
  Eigen::RowVector3d distort(const Eigen::RowVector3d& f, double temp_c) const {
    Eigen::RowVector3d w = f * M * (1 + drift_per_k * (temp_c - 20)) + o;
    for (int k = 0; k < 3; ++k) w(k) += cubic * w(k) * w(k) * w(k);
    return w * counts_per_unit + Eigen::RowVector3d::Constant(counts_offset);
  }
};

Truth paperlike() {
  Truth t;
  t.M << 1.0065, -0.0006, 0.0002, -0.0006, 0.9962, 0.0015, 0.0002, 0.0015, 0.9932;
  t.o << 0.0205, -0.0183, -0.0004;
  return t;
}

std::vector<Reading> readings(const Truth& t, const std::vector<Eigen::RowVector3d>& dirs,
                              double sigma, uint32_t seed, double temp_c = 20) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0, 1);
  std::vector<Reading> out;
  for (const auto& f : dirs) {
    Reading r;
    r.raw = t.distort(f, temp_c);
    for (int k = 0; k < 3; ++k) r.raw(k) += sigma * t.counts_per_unit * n(rng);
    r.sigma = Eigen::RowVector3d::Constant(sigma * t.counts_per_unit);
    r.spread = r.sigma.norm() * 20;  // as from 400 samples
    r.temp_c = temp_c;
    out.push_back(r);
  }
  return out;
}

// Largest angle between cal(distort(f)) and f over fresh directions, arcsec (no rotation
// removed: the symmetric gauge of Eq. 3 makes a symmetric distortion exactly recoverable).
double max_angle_arcsec(const Calibration& cal, const Truth& t, double temp_c = 20) {
  double worst = 0;
  for (const auto& f : spiral(500, 0.3)) {
    Eigen::RowVector3d a = cal.apply(t.distort(f, temp_c), temp_c);
    worst = std::max(worst, std::atan2(a.cross(f).norm(), a.dot(f)));
  }
  return worst / kArcsec;
}

TEST(FitEllipsoid, RecoversCentreAndShape) {
  Truth t = paperlike();
  std::vector<Eigen::RowVector3d> pts;
  for (const auto& f : spiral(200)) pts.push_back(t.distort(f, 20));
  Result<Ellipsoid> e = fit_ellipsoid(pts);
  ASSERT_TRUE(e.ok());
  // (r − c)·S = f·M·S must be a unit vector: S = M⁻¹ for symmetric M.
  EXPECT_LT((e->center - t.o).norm(), 1e-12);
  EXPECT_LT((e->shape - t.M.inverse()).norm(), 1e-10);
}

TEST(FitCalibration, AffineRecoversAKnownDistortionExactly) {
  Truth t = paperlike();
  FitInput in;
  in.sphere = readings(t, spiral(400), 0, 1);
  for (auto& r : in.sphere) r.sigma.setConstant(1e-4);
  FitOptions o;
  o.n_inter = 0;
  Result<FitReport> r = fit_calibration(in, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_LT(max_angle_arcsec(r->calibration, t), 1e-3);
  EXPECT_LT(r->calibration.stats.residual_rms_g, 1e-10);
}

TEST(FitCalibration, NoisyAffineReachesTheNoiseAndReportsHonestSigmas) {
  Truth t = paperlike();
  FitInput in;
  in.sphere = readings(t, spiral(2000), 2e-4, 2);
  FitOptions o;
  o.n_inter = 0;
  Result<FitReport> r = fit_calibration(in, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  const Calibration& c = r->calibration;
  EXPECT_NEAR(c.stats.residual_rms_g / c.stats.noise_floor_g, 1.0, 0.05);
  EXPECT_NEAR(c.stats.reduced_chi2, 1.0, 0.1);
  // Offsets: the Fisher information of d_k is Σ (2a_k)² / (2σ)² = N/(3σ²), so
  // σ(d_k) = σ·√(3/N) = 7.7e-6 here; the fit's reported σ must agree, and the offset error
  // (apply(o) ≈ 0) must be within a few of them.
  const double expect = 2e-4 * std::sqrt(3.0 / 2000);
  Eigen::RowVector3d zero = c.apply(t.o, 20);
  for (int k = 0; k < 3; ++k) EXPECT_LT(std::abs(zero(k)), 5 * expect);
  for (int k = 6; k < 9; ++k) EXPECT_NEAR(c.sigma(k), expect, 0.15 * expect);
  EXPECT_LT(max_angle_arcsec(c, t), 60);
}

TEST(FitCalibration, RawCountsCalibrateWithoutRescaling) {
  Truth t = paperlike();
  t.counts_per_unit = 4070;
  t.counts_offset = 32768;
  FitInput in;
  in.sphere = readings(t, spiral(300), 0, 3);
  for (auto& r : in.sphere) r.sigma.setZero();  // no spreads given
  FitOptions o;
  o.n_inter = 0;
  Result<FitReport> r = fit_calibration(in, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_LT(max_angle_arcsec(r->calibration, t), 1e-2);
  EXPECT_EQ(r->calibration.stats.noise_floor_g, 0);  // unknown without spreads
}

TEST(FitCalibration, TablesRemoveAChannelNonlinearity) {
  Truth t = paperlike();
  t.cubic = 2e-3;
  FitInput in;
  in.sphere = readings(t, spiral(4000), 1e-4, 4);
  FitOptions affine;
  affine.n_inter = 0;
  Result<FitReport> a = fit_calibration(in, affine);
  FitOptions tables;
  tables.n_inter = 20;
  Result<FitReport> b = fit_calibration(in, tables);
  ASSERT_TRUE(a.ok() && b.ok());
  // The cubic leaves ~1e-3 after the affine fit; the tables bring it to the noise.
  EXPECT_GT(a->calibration.stats.residual_rms_g, 3e-4);
  EXPECT_LT(b->calibration.stats.residual_rms_g, 1.1e-4);
}

// With a strong cross-talk before a per-channel non-linearity (as in a real converter), the
// tables belong on the raw channels: held-out validation must pick that order.
TEST(FitCalibration, AutoOrderPicksTablesBeforeTheAffineStepWhenThatIsThePhysics) {
  Truth t = paperlike();
  t.M << 1.0, 0.12, -0.08, 0.12, 1.0, 0.1, -0.08, 0.1, 1.0;
  t.cubic = 4e-3;
  FitInput in;
  in.sphere = readings(t, spiral(3000), 1e-4, 12);
  FitOptions o;
  o.n_inter = 10;
  o.order = FitOptions::Order::kAuto;
  Result<FitReport> r = fit_calibration(in, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->calibration.order(), TableOrder::kBeforeAffine) << r->calibration.stats.order_choice;
  EXPECT_NE(r->calibration.stats.order_choice.find("held-out"), std::string::npos);
  EXPECT_LT(r->calibration.stats.residual_rms_g, 1.1e-4);
}

TEST(FitCalibration, FewPointsGiveTheAffineModelOnly) {
  Truth t = paperlike();
  t.cubic = 2e-3;
  FitInput in;
  in.sphere = readings(t, spiral(30), 2e-4, 5);
  Result<FitReport> r = fit_calibration(in, FitOptions{});
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->calibration.n_inter(), 0);
  EXPECT_EQ(r->calibration.parameter_count(), 9);
}

TEST(FitCalibration, OutliersAreRejectedAndCounted) {
  Truth t = paperlike();
  FitInput in;
  in.sphere = readings(t, spiral(1000), 2e-4, 6);
  // Radial bumps: a spherical constraint sees only the radial part of an error.
  auto dirs = spiral(1000);
  for (int i = 0; i < 1000; i += 100) in.sphere[i].raw += 0.01 * dirs[i];  // bumps: 50 σ
  in.sphere[501].spread *= 20;  // a noisy but static bin: its mean is fine, it is kept
  in.sphere[502].spread *= 20;  // a knock: the spread and a 100 σ error of the mean
  in.sphere[502].raw += 0.02 * dirs[502];
  FitOptions o;
  o.n_inter = 0;
  Result<FitReport> r = fit_calibration(in, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->calibration.stats.points_rejected_outlier, 10);
  EXPECT_EQ(r->calibration.stats.points_rejected_moving, 1);
  EXPECT_EQ(r->calibration.stats.points_restored_moving, 1);
  EXPECT_TRUE(r->sphere_used[501]);
  EXPECT_FALSE(r->sphere_used[502]);
  EXPECT_FALSE(r->sphere_used[100]);
  EXPECT_TRUE(r->sphere_used[101]);
  EXPECT_NEAR(r->calibration.stats.residual_rms_g / r->calibration.stats.noise_floor_g, 1, 0.08);
}

TEST(FitCalibration, OneHemisphereIsRejectedForPoorCoverage) {
  Truth t = paperlike();
  std::vector<Eigen::RowVector3d> upper;
  for (const auto& f : spiral(600))
    if (f(2) > 0.1) upper.push_back(f);
  FitInput in;
  in.sphere = readings(t, upper, 2e-4, 7);
  Result<FitReport> r = fit_calibration(in, FitOptions{});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInsufficientData);
  EXPECT_NE(r.status().message().find("coverage too poor"), std::string::npos)
      << r.status().message();
}

TEST(FitCalibration, TooFewPointsAndNonFiniteInput) {
  Truth t = paperlike();
  FitInput in;
  in.sphere = readings(t, spiral(8), 2e-4, 8);
  Result<FitReport> r = fit_calibration(in, FitOptions{});
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("too few readings"), std::string::npos);

  in.sphere = readings(t, spiral(100), 2e-4, 8);
  FitOptions big;
  big.n_inter = 50;
  r = fit_calibration(in, big);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("too few readings for N_inter = 50"), std::string::npos);

  in.sphere[17].raw(1) = NAN;
  r = fit_calibration(in, FitOptions{});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(r.status().message().find("sphere reading 18"), std::string::npos);
}

TEST(FitCalibration, ThermalTermFromTwoTemperatures) {
  Truth t = paperlike();
  t.drift_per_k = 1.3e-4;  // the paper's ≈13e-5 /K
  FitInput in;
  in.sphere = readings(t, spiral(1500), 2e-4, 9, 22.9);
  auto cold = readings(t, spiral(500, 0.1), 2e-4, 10, 8.9);
  in.sphere.insert(in.sphere.end(), cold.begin(), cold.end());
  FitOptions o;
  o.n_inter = 0;
  Result<FitReport> r = fit_calibration(in, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  ASSERT_TRUE(r->calibration.thermal());
  // The thermal term carries the calibration to temperatures it never saw.
  for (double temp : {6.0, 15.0, 26.0}) EXPECT_LT(max_angle_arcsec(r->calibration, t, temp), 60);
  // And the radius: 13e-5/K over 10 K is 1.3e-3 uncorrected.
  EXPECT_NEAR(r->calibration.apply(t.distort({0, 0, 1}, 30), 30).norm(), 1, 1e-4);
}

TEST(StaticIntervals, FindsThePosesOfASyntheticStream) {
  // 6 poses of 3 s at 100 Hz with 1 s moves between them, noise 1e-3.
  Stream s;
  std::mt19937 rng(11);
  std::normal_distribution<double> n(0, 1e-3);
  auto dirs = spiral(6);
  double t = 0;
  for (int p = 0; p < 6; ++p) {
    for (int i = 0; i < 300; ++i, t += 0.01)
      s.t_s.push_back(t), s.raw.push_back(dirs[p] + Eigen::RowVector3d(n(rng), n(rng), n(rng)));
    if (p == 5) break;
    for (int i = 0; i < 100; ++i, t += 0.01) {
      double a = i / 100.0;
      Eigen::RowVector3d d = ((1 - a) * dirs[p] + a * dirs[p + 1]).normalized();
      d(0) += 0.1 * std::sin(kPi * a);  // hand acceleration
      s.t_s.push_back(t), s.raw.push_back(d + Eigen::RowVector3d(n(rng), n(rng), n(rng)));
    }
  }
  auto iv = find_static_intervals(s, {});
  ASSERT_TRUE(iv.ok()) << iv.status().message();
  ASSERT_EQ(iv->size(), 6u);
  for (int p = 0; p < 6; ++p) {
    EXPECT_LT((iv.value()[p].reading.raw - dirs[p]).norm(), 3e-4);
    EXPECT_NEAR(iv.value()[p].reading.sigma(0),
                1e-3 / std::sqrt(iv.value()[p].last - iv.value()[p].first + 1), 2e-5);
  }
}

TEST(StaticIntervals, RejectsTimeThatDoesNotIncrease) {
  Stream s;
  for (int i = 0; i < 100; ++i) s.t_s.push_back(i * 0.01), s.raw.push_back({0, 0, 1});
  s.t_s[40] = s.t_s[39];
  auto iv = find_static_intervals(s, {});
  ASSERT_FALSE(iv.ok());
  EXPECT_NE(iv.status().message().find("sample 41: time does not increase"), std::string::npos);
}

}  // namespace
}  // namespace plumb::sensor
