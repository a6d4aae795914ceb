// The MMA8451Q model against its datasheet's figures: the white noise of a sample and of a
// 0.1 s bin from 99 µg/√Hz, the 14-bit ±2 g converter, and the offsets and their drift
// within the stated spreads across units.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "sim/mma8451q.h"
#include "sim/sensor.h"

namespace plumb::sim {
namespace {

// With the errors off but the noise on, the spread of 0.1 s bin means (80 samples at 800 Hz)
// is the density over √(2 × 0.1 s): 99e-6 × √5 = 2.21e-4 g, and a sample's spread 1.98e-3 g.
TEST(Mma8451q, BinNoiseFollowsTheNoiseDensity) {
  SensorParams p = mma8451q_profile(3);
  SensorParams quiet = ideal_profile();
  quiet.counts_per_g = p.counts_per_g;
  quiet.count_min = p.count_min;
  quiet.count_max = p.count_max;
  quiet.noise_lsb = p.noise_lsb;
  SensorSimulator unit(quiet, 11);
  const Eigen::RowVector3d f(0.3, -0.5, 0.81);
  const int bins = 600;
  Eigen::RowVector3d s1 = Eigen::RowVector3d::Zero(), s2 = Eigen::RowVector3d::Zero();
  double spread = 0;
  for (int k = 0; k < bins; ++k) {
    Bin b = unit.bin(f, 20.0, 80);
    s1 += b.mean_g;
    s2 += b.mean_g.cwiseProduct(b.mean_g);
    spread += b.spread_g.mean();
  }
  const double expected_bin = kMma8451qNoiseDensityGPerRootHz * std::sqrt(1.0 / (2 * 0.1));
  for (int i = 0; i < 3; ++i) {
    const double mean = s1[i] / bins;
    const double sd = std::sqrt(s2[i] / bins - mean * mean);
    RecordProperty("bin_noise_g_axis" + std::to_string(i), std::to_string(sd));
    // 600 bins: the sample standard deviation is within ±3 × 2.9 % of the truth.
    EXPECT_NEAR(sd, expected_bin, 0.09 * expected_bin) << "axis " << i;
  }
  EXPECT_NEAR(spread / bins, mma8451q_sample_noise_g(800), 0.03 * mma8451q_sample_noise_g(800));
  EXPECT_NEAR(mma8451q_sample_noise_g(800), 1.98e-3, 1e-5);
}

TEST(Mma8451q, FourteenBitConverterAtTwoG) {
  SensorSimulator unit(mma8451q_profile(5), 2);
  RawSample s = unit.sample(Eigen::RowVector3d(0, 0, 1), 20.0);
  EXPECT_NEAR(s.counts[2], 4096, 150);  // 1 g, within the offset and gain spreads
  RawSample top = unit.sample(Eigen::RowVector3d(3, -3, 0), 20.0);
  EXPECT_EQ(top.counts[0], 8191);
  EXPECT_EQ(top.counts[1], -8192);
}

// Across units, the offsets and their temperature coefficients have the datasheet's spreads.
TEST(Mma8451q, OffsetsAndDriftHaveTheDatasheetSpreads) {
  double o2 = 0, d2 = 0;
  const int units = 400;
  for (int u = 0; u < units; ++u) {
    SensorParams p = mma8451q_profile(1000 + u);
    o2 += p.offset_g.squaredNorm();
    d2 += p.offset_drift_g_per_k.squaredNorm();
  }
  EXPECT_NEAR(std::sqrt(o2 / (3 * units)), 17e-3, 0.1 * 17e-3);
  EXPECT_NEAR(std::sqrt(d2 / (3 * units)), 0.15e-3, 0.1 * 0.15e-3);
}

}  // namespace
}  // namespace plumb::sim
