// The real Xsens recording (../shared/data/xsens-static, README there) through the stream
// path: static intervals, an affine calibration, and IMU-TK's reference values.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <filesystem>

#include "io/csv.h"
#include "sensor/fit.h"
#include "sensor/static_intervals.h"

namespace plumb::sensor {
namespace {

// ../shared/ next to the repository (the project's shared data).
const char* kPath = PLUMB_SOURCE_DIR "/../shared/data/xsens-static/xsens_acc.csv";

TEST(Xsens, StreamPathMatchesTheReferenceValues) {
  if (!std::filesystem::exists(kPath)) GTEST_SKIP() << kPath << " not present";
  io::CsvTable t = io::read_csv(kPath);
  Stream s;
  size_t ct = t.require("t"), cx = t.require("x"), cy = t.require("y"), cz = t.require("z");
  for (size_t r = 0; r < t.rows(); ++r) {
    s.t_s.push_back(t.number(r, ct));
    s.raw.push_back({t.number(r, cx), t.number(r, cy), t.number(r, cz)});
  }
  auto iv = find_static_intervals(s, {});
  ASSERT_TRUE(iv.ok()) << iv.status().message();
  // README: the initial ≈50 s static span plus about 37 poses.
  EXPECT_GE(iv->size(), 34u);
  EXPECT_LE(iv->size(), 42u);
  EXPECT_LT(iv->front().t_start_s, 2.0);
  EXPECT_GT(iv->front().t_end_s - iv->front().t_start_s, 40.0);

  FitInput all, half;
  std::vector<Reading> test;
  for (size_t i = 0; i < iv->size(); ++i) {
    all.sphere.push_back(iv.value()[i].reading);
    (i % 2 ? test : half.sphere).push_back(iv.value()[i].reading);
  }
  FitOptions o;  // model size chosen automatically: with ~38 points it must stay affine
  Result<FitReport> r = fit_calibration(all, o);
  ASSERT_TRUE(r.ok()) << r.status().message();
  const Calibration& c = r->calibration;
  EXPECT_EQ(c.n_inter(), 0);
  // Offsets: the raw reading that calibrates to zero. Reference (IMU-TK): 33123 / 33276 / 32360.
  Eigen::Matrix3d IA = Eigen::Matrix3d::Identity() + c.affine_matrix();
  Eigen::RowVector3d u0 = -c.affine_offset() * IA.inverse();
  Eigen::RowVector3d zero = c.raw_offset() + u0.cwiseProduct(c.raw_scale());
  EXPECT_NEAR(zero(0), 33123, 20);
  EXPECT_NEAR(zero(1), 33276, 20);
  EXPECT_NEAR(zero(2), 32360, 20);
  // Scales ≈ 415 / 413 / 415 counts per m/s² with g = 9.81744 m/s²: counts per g.
  const double ref[3] = {415, 413, 415};
  for (int k = 0; k < 3; ++k) {
    double counts_per_g = c.raw_scale()(k) / IA(k, k);
    EXPECT_NEAR(counts_per_g / (ref[k] * 9.81744), 1, 0.01) << "axis " << k;
  }
  EXPECT_LT(c.stats.residual_rms_g, 1.5e-4);

  // Held-out: fit on every other interval, check the rest; README: a plain ellipsoid ≈ 1.4e-4.
  Result<FitReport> h = fit_calibration(half, o);
  ASSERT_TRUE(h.ok()) << h.status().message();
  EXPECT_LT(sphere_rms(h->calibration, test), 1.5e-4);
}

}  // namespace
}  // namespace plumb::sensor
