// The other sensor designs (sim/sensor.h; docs/simulator.md, "Other sensor designs"): each is
// checked against an expectation worked out here from what it was designed to be, measured on
// its output (noise-free or binned), plus the paper profile's samples, which the designs must
// leave bit for bit as they were.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <vector>

#include "sim/profile_check.h"
#include "sim/sensor.h"
#include "sim/simulate.h"

namespace plumb::sim {
namespace {

using Eigen::Matrix3d;
using Eigen::RowVector3d;

// Golden values printed by the code as it was before the designs were added (commit 8971de7),
// to the last bit (hexadecimal floating point).
TEST(PaperProfile, SamplesAreThoseOfTheCodeBeforeTheDesigns) {
  SensorSimulator node(paper_profile(7), 11);
  const RowVector3d f(0.3, -0.4, 0.866);
  const RawSample s = node.sample(f, 21.0);
  EXPECT_EQ(s.counts, (std::array<int16_t, 3>{81, -98, 226}));
  EXPECT_EQ(s.temp_lo_c, 21.0625);
  EXPECT_EQ(s.temp_hi_c, 20.9375);
  const Bin b = node.bin(f, 21.0, 400);
  EXPECT_EQ(b.mean_g, RowVector3d(0x1.44028f5c28f5cp-2, -0x1.898p-2, 0x1.c7cb851eb851fp-1));
  EXPECT_EQ(b.spread_g,
            RowVector3d(0x1.0e5a8b7d01961p-8, 0x1.ef88e542c99cdp-9, 0x1.078612ec1267ep-8));
  EXPECT_EQ(node.expected_g(f, 23.5),
            RowVector3d(0x1.43e49ec769da1p-2, -0x1.89a7eae9bf7e1p-2, 0x1.c77d0ac24c114p-1));

  // Whole runs, outliers included: the rigs' idle time (advance()) changes nothing for it.
  SimulationRequest r;
  r.kind = RigKind::kSphere;
  r.points = 40;
  r.seed = 7;
  r.outlier_fraction = 0.1;
  const Result<Simulation> sphere = simulate(r);
  ASSERT_TRUE(sphere.ok());
  EXPECT_EQ(sphere->data.at(3, "x"), 0x1.72428f5c28f5cp-2);
  EXPECT_EQ(sphere->data.at(3, "z"), -0x1.963ae147ae148p-1);
  EXPECT_EQ(sphere->data.at(3, "sx"), 0x1.ee9447a567218p-9);
  EXPECT_EQ(sphere->data.at(39, "y"), -0x1.0ceb851eb851fp-3);
  EXPECT_EQ(sphere->data.at(39, "temp"), 0x1.3ecp+4);
  r.kind = RigKind::kCircles;
  r.points = 30;
  const Result<Simulation> circles = simulate(r);
  ASSERT_TRUE(circles.ok());
  EXPECT_EQ(circles->data.at(119, "x"), 0x1.3a7ae147ae148p-5);
  EXPECT_EQ(circles->data.at(119, "z"), -0x1.641eb851eb852p-1);
  r.kind = RigKind::kStream;
  r.points = 2;
  r.outlier_fraction = 0.0;
  const Result<Simulation> stream = simulate(r);
  ASSERT_TRUE(stream.ok());
  EXPECT_EQ(stream->data.at(1000, "x"), 0x1.38p-3);
  EXPECT_EQ(stream->data.at(1000, "z"), 0x1.01p+0);
}

TEST(PaperProfile, IdleTimeChangesNothing) {
  SensorSimulator busy(paper_profile(3), 5), idle(paper_profile(3), 5);
  const RowVector3d f(0.6, 0.0, -0.8);
  for (int k = 0; k < 5; ++k) {
    idle.advance(100.0);
    const Bin a = busy.bin(f, 20.0, 400), b = idle.bin(f, 20.0, 400);
    EXPECT_EQ(a.mean_g, b.mean_g);
    EXPECT_EQ(a.spread_g, b.spread_g);
  }
  EXPECT_DOUBLE_EQ(busy.time_s(), 2.5);
  EXPECT_DOUBLE_EQ(idle.time_s(), 502.5);
}

struct Design {
  const char* name;
  SensorParams (*make)(uint64_t seed);
  Profile profile;
  double counts_per_g;
  int count_min;
  int count_max;
};

const Design kDesigns[] = {
    {"fine-ripple", fine_ripple_profile, Profile::kFineRipple, 1024, -2048, 2047},
    {"cross-axis", cross_axis_profile, Profile::kCrossAxis, 16384, -32768, 32767},
    {"sign-scale", sign_scale_profile, Profile::kSignScale, 2048, -8192, 8191},
    {"colored", colored_profile, Profile::kColored, 4096, -8192, 8191},
};

// What a different chip varies: the converter, and a unit per seed.
TEST(Designs, EachIsAUnitOfItsSeedWithItsOwnConverter) {
  for (const Design& d : kDesigns) {
    const SensorParams p = d.make(3);
    EXPECT_EQ(d.make(3).offset_g, p.offset_g) << d.name;
    EXPECT_NE(d.make(4).offset_g, p.offset_g) << d.name;
    SimulationRequest r;
    r.profile = d.profile;
    r.seed = 3;
    EXPECT_EQ(unit_for(r).offset_g, p.offset_g) << d.name;
    EXPECT_EQ(unit_for(r).counts_per_g, d.counts_per_g) << d.name;

    // Noise-free counts: the analog value at counts_per_g, saturating at the converter's codes.
    SensorParams quiet = p;
    quiet.noise_lsb.setZero();
    quiet.offset_wander.clear();
    SensorSimulator node(quiet, 1);
    const double full_scale = (d.count_max + 1) / d.counts_per_g;
    const RowVector3d f(1.2 * full_scale, -1.2 * full_scale, 0.4);
    const RawSample s = node.sample(f, 20.0);
    EXPECT_EQ(s.counts[0], d.count_max) << d.name;
    EXPECT_EQ(s.counts[1], d.count_min) << d.name;
    EXPECT_EQ(s.counts[2], std::round(d.counts_per_g * node.expected_g(f, 20.0)[2])) << d.name;

    // A proper small rotation, offsets of a few 1e-2 g.
    EXPECT_NEAR(p.misalignment.determinant(), 1.0, 1e-12) << d.name;
    EXPECT_LT((p.misalignment - Matrix3d::Identity()).norm(), 0.03) << d.name;
    EXPECT_LT(p.offset_g.norm(), 0.3) << d.name;
  }
}

// The paper's thermal drift (Sec. 3.3.1) in every design, so that thermal fits apply.
TEST(Designs, ThermalDriftIsThePapers) {
  for (const Design& d : kDesigns)
    for (uint64_t seed : {1u, 2u, 3u}) {
      const ProfileStats s = measure_profile(d.make(seed), 2000, 20.0);
      EXPECT_NEAR(s.thermal_rms_per_k, 13e-5, 1.5e-5) << d.name << " seed " << seed;
    }
}

// The fine structure leaves ≈ 1e-3 after an affine fit (three channels, uniform sphere), and a
// table with the paper's node spacing (200 intervals over ±1 g: 0.01 g) cannot follow waves of
// 0.008–0.04 g: a third to a half of it stays (2.7–4.9e-4), where the paper's unit keeps
// < 3e-5 (sensor_test.cc). Ripple this short and large is steep (its slope reaches ±0.9), but
// the response stays monotonic.
TEST(FineRipple, LeavesAMilliGAfterAnAffineFitThatThePapersTableCannotFollow) {
  for (uint64_t seed : {1u, 2u, 3u, 4u}) {
    const SensorParams p = fine_ripple_profile(seed);
    const ProfileStats s = measure_profile(p, 4000, 20.0);
    EXPECT_NEAR(s.affine_rms, 1e-3, 1.2e-4) << "seed " << seed;
    double v200 = 0, v800 = 0;
    for (const Nonlinearity& nl : p.nonlinearity) {
      for (const Nonlinearity::Wave& w : nl.waves) {
        EXPECT_GE(w.wavelength_g, 0.008 - 1e-12);
        EXPECT_LE(w.wavelength_g, 0.04 + 1e-12);
      }
      v200 += table_error_variance(nl, 200);
      v800 += table_error_variance(nl, 800);
    }
    EXPECT_GT(std::sqrt(v200), 2.5e-4) << "seed " << seed;
    // A table four times as fine (0.0025 g, 3 nodes in the shortest wave) follows it.
    EXPECT_LT(std::sqrt(v800), 6e-5) << "seed " << seed;
    for (const Nonlinearity& nl : p.nonlinearity) {
      double least_slope = 2.0;
      for (double x = -1.05; x < 1.05; x += 1e-4)
        least_slope = std::min(least_slope, 1.0 + (nl(x + 1e-4) - nl(x)) / 1e-4);
      EXPECT_GT(least_slope, 0.05) << "seed " << seed;
    }
  }
}

// The mixing terms as designed, on a unit that has nothing else.
TEST(CrossAxis, ChannelsMixAsDesigned) {
  SensorParams p = ideal_profile();
  p.cross_product_per_g(0, 1) = 3e-4;
  p.cross_product_per_g(2, 0) = -5e-4;
  p.cross_square_per_g(0, 2) = 4e-4;
  p.cross_square_per_g(1, 0) = -2e-4;
  p.cross_product_per_g(1, 1) = 1.0;  // a diagonal is not used
  const SensorSimulator node(p, 0);
  const RowVector3d f(0.6, -0.48, 0.64);
  const RowVector3d v = node.expected_g(f, 20.0);
  EXPECT_NEAR(v[0], 0.6 + 3e-4 * 0.6 * -0.48 + 4e-4 * 0.64 * 0.64, 4e-16);
  EXPECT_NEAR(v[1], -0.48 - 2e-4 * 0.6 * 0.6, 4e-16);
  EXPECT_NEAR(v[2], 0.64 - 5e-4 * 0.64 * 0.6, 4e-16);
}

// Hessian of channel i of the noise-free output with respect to the force, by central
// differences (exact up to rounding for a polynomial of degree ≤ 3).
Matrix3d output_hessian(const SensorSimulator& node, const RowVector3d& f, int i, double h) {
  const auto v = [&](const RowVector3d& x) { return node.expected_g(x, 20.0)[i]; };
  Matrix3d hess;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) {
      const RowVector3d ea = h * RowVector3d::Unit(a), eb = h * RowVector3d::Unit(b);
      hess(a, b) = a == b ? (v(f + ea) - 2 * v(f) + v(f - ea)) / (h * h)
                          : (v(f + ea + eb) - v(f + ea - eb) - v(f - ea + eb) + v(f - ea - eb)) /
                                (4 * h * h);
    }
  return hess;
}

// The second largest |eigenvalue| of a symmetric matrix.
double second_curvature(const Matrix3d& hess) {
  Eigen::Vector3d e = Eigen::SelfAdjointEigenSolver<Matrix3d>(hess).eigenvalues().cwiseAbs();
  std::sort(e.data(), e.data() + 3);
  return e[1];
}

// Any per-axis model, an affine map followed by per-channel functions (what a calibration
// table can invert), gives channel i as φ(ℓ·f): a Hessian in f of rank one. The cross-axis
// unit's has rank three, the other two curvatures of the size of 2κ' (4e-4–1e-3). The waves
// of the per-axis part are left out here so that the differences are exact.
TEST(CrossAxis, NoPerAxisFunctionGivesItsCurvature) {
  const std::vector<RowVector3d> forces = {RowVector3d(0.0, 0.0, 1.0), RowVector3d(0.6, -0.8, 0.0),
                                           RowVector3d(-0.5, 0.5, 0.7071),
                                           RowVector3d(0.36, 0.48, -0.8)};
  for (uint64_t seed : {1u, 2u, 3u}) {
    SensorParams mixing = cross_axis_profile(seed), per_axis = paper_profile(seed);
    for (auto* p : {&mixing, &per_axis})
      for (Nonlinearity& nl : p->nonlinearity) nl.waves.clear();
    const SensorSimulator a(mixing, 0), b(per_axis, 0);
    for (const RowVector3d& f : forces)
      for (int i = 0; i < 3; ++i) {
        EXPECT_GT(second_curvature(output_hessian(a, f, i, 0.05)), 3e-4) << "seed " << seed;
        EXPECT_LT(second_curvature(output_hessian(a, f, i, 0.05)), 1.2e-3) << "seed " << seed;
        EXPECT_LT(second_curvature(output_hessian(b, f, i, 0.05)), 1e-10) << "seed " << seed;
      }
  }
}

TEST(CrossAxis, AffineResidualAndNoise) {
  for (uint64_t seed : {1u, 2u, 3u, 4u}) {
    const SensorParams p = cross_axis_profile(seed);
    const ProfileStats s = measure_profile(p, 4000, 20.0);
    EXPECT_GT(s.affine_rms, 3e-4) << "seed " << seed;
    EXPECT_LT(s.affine_rms, 9e-4) << "seed " << seed;
    // The mixing alone.
    SensorParams mixing = p;
    for (Nonlinearity& nl : mixing.nonlinearity) nl = Nonlinearity{};
    const double mixing_rms = measure_profile(mixing, 4000, 20.0).affine_rms;
    EXPECT_GT(mixing_rms, 8e-5) << "seed " << seed;
    EXPECT_LT(mixing_rms, 2.5e-4) << "seed " << seed;
    // One channel 1.5× noisier than the others (±10 % each).
    const double ratio = p.noise_lsb.maxCoeff() / p.noise_lsb.minCoeff();
    EXPECT_GT(ratio, 1.5 * 0.9 / 1.1) << "seed " << seed;
  }
}

// The slope of channel i's output along the force on axis i, on either side of the channel's
// zero: the one-sided difference quotients jump by (s⁺ − s⁻)·∂w_i/∂f_i at the kink, and
// nowhere else by more than the smooth part's curvature.
TEST(SignScale, SlopeJumpsAtZeroByTheDesignedAmount) {
  for (uint64_t seed : {1u, 2u, 3u}) {
    const SensorParams p = sign_scale_profile(seed);
    const SensorSimulator node(p, 0);
    for (int i = 0; i < 3; ++i) {
      const double designed = p.sign_scale_pos[i] - p.sign_scale_neg[i];
      EXPECT_GE(std::abs(designed), 1e-3);
      EXPECT_LE(std::abs(designed), 3e-3);
      // Along f_i, the other two axes at 0.7 g (their channels far from their own kinks).
      const RowVector3d rest = 0.7 * (RowVector3d::Ones() - RowVector3d::Unit(i));
      const double h = 1e-4;
      const int steps = 5000;  // f_i in ±0.25 g
      std::vector<double> slope(steps);
      for (int k = 0; k < steps; ++k) {
        const double t = -0.25 + k * h;
        slope[k] = (node.expected_g(rest + (t + h) * RowVector3d::Unit(i), 20.0)[i] -
                    node.expected_g(rest + t * RowVector3d::Unit(i), 20.0)[i]) /
                   h;
      }
      int kink = 1;
      for (int k = 1; k + 1 < steps; ++k)
        if (std::abs(slope[k + 1] - slope[k - 1]) > std::abs(slope[kink + 1] - slope[kink - 1]))
          kink = k;
      // ∂w_i/∂f_i = (Rmis·(I + S))_ii, within 3 % of 1 for these units.
      EXPECT_NEAR(slope[kink + 1] - slope[kink - 1], designed, 0.03 * std::abs(designed))
          << "seed " << seed << " axis " << i;
      for (int k = 1; k + 1 < steps; ++k)
        if (std::abs(k - kink) > 2) {
          ASSERT_LT(std::abs(slope[k + 1] - slope[k - 1]), 0.02 * std::abs(designed))
              << "seed " << seed << " axis " << i << " at " << k;
        }
    }
  }
}

// The same from noisy bins: a least-squares fit of a + b·t + c·t² + e·t³ + δ·max(t, 0) to bin
// means at f_i = t0 + t around the kink t0 gives δ = (s⁺ − s⁻)·∂w_i/∂f_i within 4 of its
// standard errors (the bins' own spread / √n) plus the 3 % of ∂w_i/∂f_i.
TEST(SignScale, BinsShowTheSlopeChange) {
  const SensorParams p = sign_scale_profile(2);
  SensorSimulator node(p, 17);
  for (int i = 0; i < 3; ++i) {
    const double designed = p.sign_scale_pos[i] - p.sign_scale_neg[i];
    const RowVector3d rest = 0.7 * (RowVector3d::Ones() - RowVector3d::Unit(i));
    // w_i = 0 where v_i = 0 (the smooth part has no constant term): bisect the noise-free
    // output.
    double lo = -0.3, hi = 0.3;
    for (int k = 0; k < 60; ++k) {
      const double mid = 0.5 * (lo + hi);
      (node.expected_g(rest + mid * RowVector3d::Unit(i), 20.0)[i] < 0 ? lo : hi) = mid;
    }
    const double t0 = 0.5 * (lo + hi);
    const int bins = 121, n = 16000;
    Eigen::MatrixXd a(bins, 5);
    Eigen::VectorXd y(bins);
    double spread = 0;
    for (int k = 0; k < bins; ++k) {
      const double t = -0.3 + 0.6 * k / (bins - 1);
      a.row(k) << 1.0, t, t * t, t * t * t, std::max(t, 0.0);
      const Bin b = node.bin(rest + (t0 + t) * RowVector3d::Unit(i), 20.0, n);
      y[k] = b.mean_g[i];
      spread += b.spread_g[i] / bins;
    }
    const Eigen::VectorXd c = a.colPivHouseholderQr().solve(y);
    const Eigen::MatrixXd cov = (a.transpose() * a).inverse();
    const double se = spread / std::sqrt(n) * std::sqrt(cov(4, 4));
    EXPECT_LT(se, 1e-4);
    EXPECT_NEAR(c[4], designed, 4 * se + 0.03 * std::abs(designed)) << "axis " << i;
  }
}

TEST(SignScale, AffineResidual) {
  for (uint64_t seed : {1u, 2u, 3u, 4u}) {
    const ProfileStats s = measure_profile(sign_scale_profile(seed), 4000, 20.0);
    EXPECT_GT(s.affine_rms, 1e-4) << "seed " << seed;
    EXPECT_LT(s.affine_rms, 6e-4) << "seed " << seed;
  }
}

struct Series {
  RowVector3d scatter_g;      // standard deviation of the bin means
  RowVector3d white_g;        // mean spread / √n: the white noise of one bin mean
  RowVector3d lag_one;        // autocorrelation of the bin means at one bin
  RowVector3d mean_spread_g;  // mean of the reported spreads
};

// Static bins of n samples every 2 s (a rig's 1.5 s move in between).
Series static_bins(const SensorParams& p, uint64_t noise_seed, int bins, int n) {
  SensorSimulator node(p, noise_seed);
  const RowVector3d f(0.48, -0.6, 0.64);
  std::vector<RowVector3d> means;
  Series s{RowVector3d::Zero(), RowVector3d::Zero(), RowVector3d::Zero(), RowVector3d::Zero()};
  for (int k = 0; k < bins; ++k) {
    node.advance(1.5);
    const Bin b = node.bin(f, 20.0, n);
    means.push_back(b.mean_g);
    s.mean_spread_g += b.spread_g / bins;
  }
  RowVector3d mean = RowVector3d::Zero();
  for (const RowVector3d& m : means) mean += m / bins;
  RowVector3d var = RowVector3d::Zero(), cov = RowVector3d::Zero();
  for (int k = 0; k < bins; ++k) {
    const RowVector3d d = means[k] - mean;
    var += d.cwiseProduct(d);
    if (k > 0) cov += d.cwiseProduct(means[k - 1] - mean);
  }
  s.scatter_g = (var / (bins - 1)).cwiseSqrt();
  s.white_g = s.mean_spread_g / std::sqrt(n);
  s.lag_one = cov.cwiseQuotient(var);
  return s;
}

// The wander dominates the scatter of static bin means (≈ 4× their white noise) and moves
// slowly (high correlation from one bin to the next, 2 s apart), while each bin's spread is the
// white noise alone: the wander is constant within a bin.
TEST(Colored, BinMeansWanderBeyondTheirWhiteNoise) {
  for (uint64_t seed : {1u, 2u}) {
    const SensorParams p = colored_profile(seed);
    SensorParams white = p;
    white.offset_wander.clear();
    const Series c = static_bins(p, 9, 1500, 400), w = static_bins(white, 9, 1500, 400);
    // 2 LSB of analog noise plus the quantiser's 1/12 LSB², at 4096 counts/g.
    const RowVector3d sigma_g = (p.noise_lsb.array().square() + 1.0 / 12).sqrt() / 4096;
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(c.mean_spread_g[i] / sigma_g[i], 1.0, 0.02) << "seed " << seed << " axis " << i;
      EXPECT_NEAR(c.mean_spread_g[i] / w.mean_spread_g[i], 1.0, 0.01) << "seed " << seed;
      EXPECT_GT(c.scatter_g[i], 3.0 * c.white_g[i]) << "seed " << seed << " axis " << i;
      EXPECT_GT(c.lag_one[i], 0.8) << "seed " << seed << " axis " << i;
      // Without the wander: white (scatter = spread/√n within the 4σ of 1500 bins, no
      // correlation).
      EXPECT_NEAR(w.scatter_g[i] / w.white_g[i], 1.0, 0.08) << "seed " << seed << " axis " << i;
      EXPECT_LT(std::abs(w.lag_one[i]), 0.12) << "seed " << seed << " axis " << i;
    }
    // The designed magnitudes: τ of 30–120 s, σ ≈ 1e-4 g, ≈ 4× a 400-sample bin's noise.
    ASSERT_EQ(p.offset_wander.size(), 3u);
    EXPECT_GE(p.offset_wander[0].time_constant_s, 30.0);
    EXPECT_LE(p.offset_wander[0].time_constant_s, 120.0);
    EXPECT_NEAR(p.offset_wander[0].sigma_g.mean() / (sigma_g.mean() / 20), 4.0, 1.0);
  }
}

// The wander is a random process of the noise stream, not part of the noise-free truth: the
// mean of many independent units' noise streams at one instant is expected_g().
TEST(Colored, ExpectedOutputIsWithoutTheWander) {
  const SensorParams p = colored_profile(5);
  const RowVector3d f(0.0, 0.6, 0.8);
  RowVector3d sum = RowVector3d::Zero();
  const int streams = 400;
  for (int k = 0; k < streams; ++k) {
    SensorSimulator node(p, 1000 + k);
    node.advance(60.0);
    sum += node.bin(f, 20.0, 400).mean_g;
  }
  const SensorSimulator exact(p, 0);
  // σ of the mean ≈ 1.3e-4 / √400 = 6.5e-6 per axis.
  EXPECT_LT((sum / streams - exact.expected_g(f, 20.0)).cwiseAbs().maxCoeff(), 3e-5);
}

// Through simulate(): the sphere rig's bins minus their noise-free truth wander as the static
// bins do (the rig's moves count as time).
TEST(Colored, SphereRunCarriesTheWander) {
  SimulationRequest r;
  r.profile = Profile::kColored;
  r.points = 600;
  r.seed = 4;
  const Result<Simulation> s = simulate(r);
  ASSERT_TRUE(s.ok());
  const SensorSimulator exact(s->unit, 0);
  std::vector<double> e;
  double white = 0;
  for (size_t k = 0; k < s->data.rows.size(); ++k) {
    const RowVector3d g(s->truth.at(k, "gx"), s->truth.at(k, "gy"), s->truth.at(k, "gz"));
    e.push_back(s->data.at(k, "x") - exact.expected_g(g, s->truth.at(k, "temp_true"))[0]);
    white += s->data.at(k, "sx") / std::sqrt(s->data.at(k, "n")) / s->data.rows.size();
  }
  double mean = 0, var = 0, cov = 0;
  for (double x : e) mean += x / e.size();
  for (size_t k = 0; k < e.size(); ++k) {
    var += (e[k] - mean) * (e[k] - mean);
    if (k > 0) cov += (e[k] - mean) * (e[k - 1] - mean);
  }
  EXPECT_GT(std::sqrt(var / (e.size() - 1)), 3.0 * white);
  EXPECT_GT(cov / var, 0.8);
}

}  // namespace
}  // namespace plumb::sim
