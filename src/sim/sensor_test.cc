#include "sim/sensor.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "sim/profile_check.h"
#include "sim/random.h"
#include "sim/rigs.h"

namespace plumb::sim {
namespace {

SensorParams noiseless_ideal() {
  SensorParams p = ideal_profile();
  p.noise_lsb.setZero();
  p.thermo_noise_c = 0.0;
  return p;
}

TEST(Rng, IsDeterministicAndHasUnitNormalMoments) {
  Rng a(42), b(42), c(43);
  EXPECT_EQ(a.next_u64(), b.next_u64());
  EXPECT_NE(a.next_u64(), c.next_u64());
  Rng r(7);
  const int n = 200000;
  double sum = 0, sum2 = 0;
  for (int i = 0; i < n; ++i) {
    const double x = r.normal();
    sum += x;
    sum2 += x * x;
  }
  EXPECT_NEAR(sum / n, 0.0, 4.0 / std::sqrt(n));
  EXPECT_NEAR(sum2 / n, 1.0, 4.0 * std::sqrt(2.0 / n));
}

TEST(Sensor, SameSeedSameSamplesOtherSeedOtherSamples) {
  const SensorParams unit = paper_profile(5);
  SensorSimulator a(unit, 11), b(unit, 11), c(unit, 12);
  const Eigen::RowVector3d f(0.3, -0.4, 0.866);
  const Bin ba = a.bin(f, 21.0, 400), bb = b.bin(f, 21.0, 400), bc = c.bin(f, 21.0, 400);
  EXPECT_EQ(ba.mean_g, bb.mean_g);
  EXPECT_EQ(ba.spread_g, bb.spread_g);
  EXPECT_EQ(ba.temp_lo_c, bb.temp_lo_c);
  EXPECT_NE(ba.mean_g, bc.mean_g);
  // The unit itself is a function of its seed only.
  EXPECT_EQ(paper_profile(5).offset_g, unit.offset_g);
  EXPECT_NE(paper_profile(6).offset_g, unit.offset_g);
}

TEST(Sensor, QuantisesTo256CountsPerGAndSaturatesAtTwoG) {
  SensorSimulator node(noiseless_ideal(), 1);
  // 0.5 g = 128 counts; −0.25 g = −64; 1.001 g = 256.256 → 256.
  RawSample s = node.sample(Eigen::RowVector3d(0.5, -0.25, 1.001), 20.0);
  EXPECT_EQ(s.counts[0], 128);
  EXPECT_EQ(s.counts[1], -64);
  EXPECT_EQ(s.counts[2], 256);
  // Half an LSB rounds away from the lower code: 1.5/256 g → 2 counts.
  s = node.sample(Eigen::RowVector3d(1.5 / 256, -2.6 / 256, 0.0), 20.0);
  EXPECT_EQ(s.counts[0], 2);
  EXPECT_EQ(s.counts[1], -3);
  // ±2 g range of a 10-bit converter: [−512, 511].
  s = node.sample(Eigen::RowVector3d(2.5, -2.5, 1.999), 20.0);
  EXPECT_EQ(s.counts[0], 511);
  EXPECT_EQ(s.counts[1], -512);
  EXPECT_EQ(s.counts[2], 511);  // 511.74 rounds to 512, saturates
  s = node.sample(Eigen::RowVector3d(-2.0, 1.996, -1.998), 20.0);
  EXPECT_EQ(s.counts[0], -512);
  EXPECT_EQ(s.counts[1], 511);
  EXPECT_EQ(s.counts[2], -511);
}

TEST(Sensor, SaturationClipsTheNoisyDistribution) {
  // Near full scale, the bin mean of a noisy channel is pulled inwards by the clipping.
  SensorSimulator node(ideal_profile(), 3);
  const Bin b = node.bin(Eigen::RowVector3d(511.0 / 256, 0.0, 0.0), 20.0, 2000);
  EXPECT_LT(b.mean_g[0], 511.0 / 256 - 0.2 / 256);
  EXPECT_LE(b.mean_g[0], 511.0 / 256);
}

TEST(BinAccumulator, IntegerSumsGiveMeanAndSampleSpread) {
  BinAccumulator acc(256.0);
  acc.add_counts({1, -512, 300});
  acc.add_counts({2, -512, 300});
  acc.add_counts({3, -512, 301});
  acc.add_counts({4, -512, 303});
  acc.add_temps(20.0, 19.9);
  acc.add_temps(20.5, 20.3);
  EXPECT_EQ(acc.sums()[1], -2048);
  EXPECT_EQ(acc.sums_of_squares()[1], 4u * 512 * 512);
  const Bin b = acc.finish();
  EXPECT_EQ(b.n, 4);
  EXPECT_DOUBLE_EQ(b.mean_g[0], 2.5 / 256);
  EXPECT_DOUBLE_EQ(b.mean_g[1], -2.0);
  EXPECT_NEAR(b.spread_g[0], std::sqrt(5.0 / 3.0) / 256, 1e-15);  // {1,2,3,4}: var 5/3
  EXPECT_DOUBLE_EQ(b.spread_g[1], 0.0);
  EXPECT_NEAR(b.spread_g[2], std::sqrt(2.0) / 256, 1e-15);  // {300,300,301,303}: var 2
  EXPECT_DOUBLE_EQ(b.temp_lo_c, 20.25);
  EXPECT_DOUBLE_EQ(b.temp_hi_c, 20.1);
  EXPECT_DOUBLE_EQ(b.temp_c(), 20.175);
}

// The spread of raw samples is the analog noise plus the quantiser's 1/12 LSB², and the scatter
// of bin means over many bins is that spread / √n (white noise).
TEST(Sensor, BinnedNoiseIsOneLsbOverRootN) {
  SensorSimulator node(ideal_profile(), 99);
  const int n = 400, bins = 400;
  // A force between codes so the quantisation is exercised.
  const Eigen::RowVector3d f(0.3127, -0.5731, 0.7589);
  Eigen::RowVector3d sum = Eigen::RowVector3d::Zero(), sum2 = Eigen::RowVector3d::Zero();
  Eigen::RowVector3d spread = Eigen::RowVector3d::Zero();
  for (int k = 0; k < bins; ++k) {
    const Bin b = node.bin(f, 20.0, n);
    sum += b.mean_g;
    sum2 += b.mean_g.cwiseProduct(b.mean_g);
    spread += b.spread_g;
  }
  const double sigma_lsb = std::sqrt(0.98 * 0.98 + 1.0 / 12.0);  // ≈ 1.022 LSB
  for (int i = 0; i < 3; ++i) {
    const double mean = sum[i] / bins;
    const double scatter = std::sqrt(sum2[i] / bins - mean * mean);
    const double mean_spread = spread[i] / bins;
    EXPECT_NEAR(mean_spread * 256, sigma_lsb, 0.01);
    // Standard error of a standard deviation from 400 bins: 1/√(2·400) ≈ 3.5 %; allow 4σ.
    EXPECT_NEAR(scatter / (mean_spread / std::sqrt(n)), 1.0, 0.14) << "axis " << i;
    // Dithered quantisation: the mean is unbiased to far below the noise of the mean.
    EXPECT_NEAR(mean, f[i], 5.0 * scatter / std::sqrt(bins));
  }
  // ≈ 2.0e-4 g per axis for 400 samples (0.5 s at 800 Hz), the paper's binned white noise.
  EXPECT_NEAR(sigma_lsb / 256 / std::sqrt(n), 2.0e-4, 0.05e-4);
}

TEST(Sensor, NonlinearityActsOnEachChannelsOwnValue) {
  SensorParams p = paper_profile(3);
  p.scale.setZero();
  p.misalignment.setIdentity();
  p.offset_g.setZero();
  const SensorSimulator node(p, 0);
  const Eigen::RowVector3d a = node.expected_g(Eigen::RowVector3d(0.41, 0.2, 0.7), 20.0);
  const Eigen::RowVector3d b = node.expected_g(Eigen::RowVector3d(0.41, -0.6, 0.1), 20.0);
  EXPECT_DOUBLE_EQ(a[0], b[0]);
  EXPECT_DOUBLE_EQ(a[0], 0.41 + p.nonlinearity[0](0.41));
  EXPECT_NE(a[1], 0.2);
}

TEST(Sensor, ExpectedOutputMatchesTheLinearModelWithoutNonlinearity) {
  SensorParams p = paper_profile(4);
  for (auto& nl : p.nonlinearity) nl = Nonlinearity{};
  const SensorSimulator node(p, 0);
  const Eigen::RowVector3d f(0.1, 0.7, -0.7);
  const double t = 30.0;
  const Eigen::RowVector3d expected =
      f * p.misalignment * (Eigen::Matrix3d::Identity() + p.scale + 10.0 * p.scale_drift_per_k) +
      p.offset_g + 10.0 * p.offset_drift_g_per_k;
  EXPECT_LT((node.expected_g(f, t) - expected).norm(), 1e-15);
}

// The thermal slope measured from simulated bins (noise and quantisation included) agrees
// with the unit's drift parameters.
TEST(Sensor, ThermalDriftSlopeOfBinMeans) {
  const SensorParams p = paper_profile(8);
  SensorSimulator node(p, 5);
  const Eigen::RowVector3d f(0.577, -0.577, 0.577);
  const int n = 4000;  // σ(mean) ≈ 6.4e-5 g per bin
  const Bin cold = node.bin(f, 0.0, n), warm = node.bin(f, 40.0, n);
  const Eigen::RowVector3d slope = (warm.mean_g - cold.mean_g) / 40.0;
  const SensorSimulator exact(p, 0);
  const Eigen::RowVector3d want = (exact.expected_g(f, 40.0) - exact.expected_g(f, 0.0)) / 40.0;
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(slope[i], want[i], 4.0 * 9e-5 / 40.0);
  // Drift of order 13e-5 /K.
  EXPECT_GT(want.norm(), 3e-5);
  EXPECT_LT(want.norm(), 6e-4);
}

TEST(Sensor, ThermometersReadTheGradientAndResolution) {
  SensorParams p = ideal_profile();
  p.thermo_gradient_c = -0.11;
  SensorSimulator node(p, 21);
  double lo = 0, hi = 0;
  const int n = 20000;
  for (int k = 0; k < n; ++k) {
    const auto [l, h] = node.read_thermometers(22.86);
    // On the 0.0625 °C grid.
    EXPECT_NEAR(l / 0.0625, std::round(l / 0.0625), 1e-9);
    lo += l;
    hi += h;
  }
  lo /= n;
  hi /= n;
  // 0.01 °C of noise dithers a 0.0625 °C step only partly: the means carry a bias of up to
  // a fraction of a step, as real readings do.
  EXPECT_NEAR(hi - lo, -0.11, 0.02);
  EXPECT_NEAR(0.5 * (hi + lo), 22.86, 0.03);
}

TEST(Sensor, LocalGravityScalesTheReading) {
  SensorSimulator node(ideal_profile(), 8);
  const Eigen::RowVector3d dir = Eigen::RowVector3d(1, 2, -2) / 3.0;
  const double gamma = 1.0 + 3e-4;  // 1 km lower, or ~600 km further north
  const Bin b = node.bin(gamma * dir, 20.0, 16000);
  // σ of the norm ≈ 1.02/256/√16000 ≈ 3.2e-5.
  EXPECT_NEAR(b.mean_g.norm(), gamma, 1.3e-4);
}

// Paper Sec. 3.1, 3.1.2, 3.3.1, measured on the noise-free output over a uniform sphere with
// an independent affine fit (profile_check.cc).
TEST(PaperProfile, MatchesThePapersStatistics) {
  for (uint64_t seed : {1u, 2u, 3u, 17u}) {
    const ProfileStats s = measure_profile(paper_profile(seed), 4000, 20.0);
    EXPECT_NEAR(s.raw_rms, 0.021, 0.001) << "seed " << seed;
    EXPECT_NEAR(s.affine_rms, 0.0021, 0.0004) << "seed " << seed;
    EXPECT_NEAR(s.thermal_rms_per_k, 13e-5, 1.5e-5) << "seed " << seed;
  }
  const SensorParams p = paper_profile(1);
  // Affine terms of the paper's magnitudes.
  EXPECT_GT(p.offset_g.norm(), 0.02);
  EXPECT_LT(p.offset_g.norm(), 0.05);
  EXPECT_NEAR(p.scale.diagonal().cwiseAbs().maxCoeff(), 0.006783, 1e-12);
  // The misalignment is a proper rotation of ~1e-3 rad.
  EXPECT_NEAR(p.misalignment.determinant(), 1.0, 1e-12);
  EXPECT_LT((p.misalignment * p.misalignment.transpose() - Eigen::Matrix3d::Identity()).norm(),
            1e-12);
  EXPECT_LT((p.misalignment - Eigen::Matrix3d::Identity()).norm(), 1e-2);
}

// "This specific MEMS accelerometer chip ... needs 2N_inter = 200 interpolation intervals"
// (Sec. 3.1.2): with 100 the table cannot follow the fine structure to well below the 2e-4
// noise; with 200 it can.
TEST(PaperProfile, FineStructureNeedsTwoHundredIntervals) {
  for (uint64_t seed : {1u, 2u}) {
    const SensorParams p = paper_profile(seed);
    double v100 = 0, v200 = 0;
    for (const auto& nl : p.nonlinearity) {
      v100 += table_error_variance(nl, 100);
      v200 += table_error_variance(nl, 200);
    }
    EXPECT_GT(std::sqrt(v100), 4e-5) << "seed " << seed;
    EXPECT_LT(std::sqrt(v200), 3e-5) << "seed " << seed;
  }
}

TEST(PaperProfile, IdealUnitHasNoSystematicError) {
  const ProfileStats s = measure_profile(ideal_profile(), 1000, 35.0);
  EXPECT_LT(s.raw_rms, 1e-15);
  EXPECT_LT(s.affine_rms, 1e-12);
}

}  // namespace
}  // namespace plumb::sim
