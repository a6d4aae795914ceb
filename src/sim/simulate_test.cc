#include "sim/simulate.h"

#include <gtest/gtest.h>

#include <cmath>

#include "sim/profile_check.h"

namespace plumb::sim {
namespace {

std::vector<Eigen::RowVector3d> vectors(const Table& t, const char* x, const char* y,
                                        const char* z) {
  std::vector<Eigen::RowVector3d> v;
  const size_t cx = t.column(x), cy = t.column(y), cz = t.column(z);
  for (const auto& row : t.rows) v.emplace_back(row[cx], row[cy], row[cz]);
  return v;
}

SimulationRequest request(RigKind kind, int points, uint64_t seed) {
  SimulationRequest r;
  r.kind = kind;
  r.points = points;
  r.seed = seed;
  return r;
}

TEST(Simulate, SphereHasTheDocumentedColumnsAndRows) {
  Result<Simulation> s = simulate(request(RigKind::kSphere, 50, 1));
  ASSERT_TRUE(s.ok()) << s.status().message();
  EXPECT_EQ(s->data.columns, (std::vector<std::string>{"point", "x", "y", "z", "sx", "sy", "sz",
                                                       "n", "temp", "temp_lo", "temp_hi"}));
  EXPECT_EQ(s->truth.columns, (std::vector<std::string>{"point", "gx", "gy", "gz", "temp_true",
                                                        "gear1_deg", "gear2_deg", "outlier"}));
  ASSERT_EQ(s->data.rows.size(), 50u);
  ASSERT_EQ(s->truth.rows.size(), 50u);
  for (size_t r = 0; r < 50; ++r) {
    EXPECT_EQ(s->data.at(r, "n"), 400);
    EXPECT_EQ(s->data.at(r, "point"), static_cast<double>(r));
    EXPECT_DOUBLE_EQ(s->data.at(r, "temp"),
                     0.5 * (s->data.at(r, "temp_lo") + s->data.at(r, "temp_hi")));
    EXPECT_NEAR(std::hypot(s->truth.at(r, "gx"), s->truth.at(r, "gy"), s->truth.at(r, "gz")), 1.0,
                1e-12);
    // Raw readings are close to the truth: the uncalibrated unit is off by ~0.02–0.05 g.
    const Eigen::RowVector3d raw(s->data.at(r, "x"), s->data.at(r, "y"), s->data.at(r, "z"));
    const Eigen::RowVector3d g(s->truth.at(r, "gx"), s->truth.at(r, "gy"), s->truth.at(r, "gz"));
    EXPECT_LT((raw - g).norm(), 0.08);
    EXPECT_NEAR(s->truth.at(r, "temp_true"), 20.0, 0.16);
  }
}

TEST(Simulate, GeodesicMeshTakesTheNearestDomeSize) {
  SimulationRequest r = request(RigKind::kSphere, 1000, 1);
  r.mesh = Mesh::kGeodesic;
  const auto s = simulate(r);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->data.rows.size(), 1002u);  // ν = 10
  r.points = 10000;
  r.bin_samples = 1;
  const auto big = simulate(r);
  ASSERT_TRUE(big.ok());
  EXPECT_EQ(big->data.rows.size(), 10242u);  // ν = 32
}

TEST(Simulate, DeterministicForASeedAndOneUnitAcrossKinds) {
  const auto a = simulate(request(RigKind::kCircles, 10, 3));
  const auto b = simulate(request(RigKind::kCircles, 10, 3));
  const auto c = simulate(request(RigKind::kCircles, 10, 4));
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  EXPECT_EQ(a->data.rows, b->data.rows);
  EXPECT_EQ(a->truth.rows, b->truth.rows);
  EXPECT_NE(a->data.rows, c->data.rows);
  // One seed = one unit, whatever the rig or temperature; the noise differs.
  SimulationRequest cold = request(RigKind::kSphere, 10, 3);
  cold.temp_c = 8.88;
  const auto d = simulate(cold);
  ASSERT_TRUE(d.ok());
  EXPECT_EQ(d->unit.offset_g, a->unit.offset_g);
  EXPECT_EQ(d->unit.scale, a->unit.scale);
  SimulationRequest warm = cold;
  warm.temp_c = 22.86;
  const auto e = simulate(warm);
  ASSERT_TRUE(e.ok());
  EXPECT_NE(e->data.at(0, "x") - e->truth.at(0, "gx"), d->data.at(0, "x") - d->truth.at(0, "gx"));
}

// The paper's headline figures, measured on the simulated bins: raw RMS of |r| − 1 ≈ 0.021,
// and after the best affine fit ≈ 0.0021 (noise 2e-4 adds in quadrature).
TEST(Simulate, PaperProfileSphereMatchesThePaper) {
  const auto s = simulate(request(RigKind::kSphere, 3000, 11));
  ASSERT_TRUE(s.ok());
  const auto raw = vectors(s->data, "x", "y", "z");
  EXPECT_NEAR(rms_norm_error(raw), 0.021, 0.001);
  const AffineCorrection fit = fit_affine(raw);
  std::vector<Eigen::RowVector3d> fixed;
  for (const auto& r : raw) fixed.push_back(fit.apply(r));
  EXPECT_NEAR(rms_norm_error(fixed), 0.0021, 0.0004);
  // Per-sample spread ≈ 1.02 LSB; standard error of a bin mean ≈ 2.0e-4 g.
  double sx = 0;
  for (size_t r = 0; r < s->data.rows.size(); ++r) sx += s->data.at(r, "sx");
  sx /= s->data.rows.size();
  EXPECT_NEAR(sx / std::sqrt(400.0), 2.0e-4, 0.1e-4);
}

// Every row's bin mean is the unit's noise-free response to the row's true force at its true
// temperature, within the bin's own standard error.
TEST(Simulate, DataIsTheUnitsResponseToTheTruth) {
  for (RigKind kind : {RigKind::kSphere, RigKind::kCircles}) {
    const auto s = simulate(request(kind, 200, 9));
    ASSERT_TRUE(s.ok());
    const SensorSimulator exact(s->unit, 0);
    double chi2 = 0;
    int terms = 0;
    for (size_t r = 0; r < s->data.rows.size(); ++r) {
      const Eigen::RowVector3d g(s->truth.at(r, "gx"), s->truth.at(r, "gy"), s->truth.at(r, "gz"));
      const Eigen::RowVector3d v = exact.expected_g(g, s->truth.at(r, "temp_true"));
      const double n = s->data.at(r, "n");
      for (int i = 0; i < 3; ++i) {
        const char* axis[] = {"x", "y", "z"};
        const char* spread[] = {"sx", "sy", "sz"};
        const double z =
            (s->data.at(r, axis[i]) - v[i]) / (s->data.at(r, spread[i]) / std::sqrt(n));
        EXPECT_LT(std::abs(z), 5.5) << "row " << r << " axis " << i;
        chi2 += z * z;
        ++terms;
      }
    }
    // White noise: reduced χ² ≈ 1 (±3σ for 600–2400 terms).
    EXPECT_NEAR(chi2 / terms, 1.0, 3.0 * std::sqrt(2.0 / terms));
  }
}

TEST(Simulate, CirclesHaveFourRunsWithTheirOwnPlanes) {
  const auto s = simulate(request(RigKind::kCircles, 90, 2));
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->data.columns.front(), "run");
  ASSERT_EQ(s->data.rows.size(), 360u);
  for (int run = 1; run <= 4; ++run) {
    int count = 0;
    for (size_t r = 0; r < s->data.rows.size(); ++r) count += s->data.at(r, "run") == run;
    EXPECT_EQ(count, 90);
  }
  EXPECT_EQ(s->truth.at(0, "run"), 1);
  EXPECT_EQ(s->truth.at(359, "run"), 4);
  EXPECT_EQ(s->truth.at(359, "point"), 89);
}

TEST(Simulate, ShaftShiftFaultIsFlaggedInTheTruth) {
  SimulationRequest r = request(RigKind::kCircles, 40, 2);
  r.shaft_shift_rad = 0.01;
  r.shaft_shift_run = 3;
  const auto s = simulate(r);
  ASSERT_TRUE(s.ok());
  int shifted = 0;
  for (size_t k = 0; k < s->truth.rows.size(); ++k) {
    if (s->truth.at(k, "shifted") == 1) {
      EXPECT_EQ(s->truth.at(k, "run"), 3);
      ++shifted;
    }
  }
  EXPECT_EQ(shifted, 20);
}

TEST(Simulate, StreamIsATimeSeriesWithStaticFlags) {
  SimulationRequest r = request(RigKind::kStream, 4, 5);
  r.stream_rate_hz = 100;
  const auto s = simulate(r);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->data.columns, (std::vector<std::string>{"t", "x", "y", "z", "temp"}));
  EXPECT_EQ(s->truth.columns, (std::vector<std::string>{"t", "gx", "gy", "gz", "static"}));
  ASSERT_GT(s->data.rows.size(), 100u * (4 * 2.5 + 3 * 0.8) - 1);
  int transitions = 0;
  for (size_t k = 1; k < s->data.rows.size(); ++k) {
    EXPECT_NEAR(s->data.at(k, "t") - s->data.at(k - 1, "t"), 0.01, 1e-12);
    transitions += s->truth.at(k, "static") != s->truth.at(k - 1, "static");
  }
  EXPECT_EQ(s->truth.at(0, "static"), 1);
  EXPECT_EQ(transitions, 6);  // 4 poses, 3 moves
  // Raw rows: 800 Hz.
  r.stream_rate_hz = 800;
  const auto raw = simulate(r);
  ASSERT_TRUE(raw.ok());
  EXPECT_NEAR(raw->data.at(1, "t") - raw->data.at(0, "t"), 1.0 / 800, 1e-12);
  // x is counts / 256 at the raw rate.
  const double counts = raw->data.at(5, "x") * 256;
  EXPECT_EQ(counts, std::round(counts));
}

TEST(Simulate, OutliersSpoilOnlyTheirOwnBins) {
  SimulationRequest clean = request(RigKind::kSphere, 400, 6);
  SimulationRequest dirty = clean;
  dirty.outlier_fraction = 0.1;
  const auto a = simulate(clean), b = simulate(dirty);
  ASSERT_TRUE(a.ok() && b.ok());
  int outliers = 0;
  for (size_t r = 0; r < a->data.rows.size(); ++r) {
    // The truth is the static force either way; only the flag differs.
    for (const char* c : {"gx", "gy", "gz", "temp_true"})
      EXPECT_EQ(a->truth.at(r, c), b->truth.at(r, c)) << r;
    EXPECT_EQ(a->truth.at(r, "outlier"), 0);
    if (b->truth.at(r, "outlier") == 0) {
      EXPECT_EQ(a->data.rows[r], b->data.rows[r]) << r;
      continue;
    }
    ++outliers;
    // A swing or a knock moves the mean by ≥ 3.5 noise σ or widens the spread.
    const Eigen::RowVector3d da(a->data.at(r, "x"), a->data.at(r, "y"), a->data.at(r, "z"));
    const Eigen::RowVector3d db(b->data.at(r, "x"), b->data.at(r, "y"), b->data.at(r, "z"));
    const double spread_a = a->data.at(r, "sx") + a->data.at(r, "sy") + a->data.at(r, "sz");
    const double spread_b = b->data.at(r, "sx") + b->data.at(r, "sy") + b->data.at(r, "sz");
    EXPECT_TRUE((da - db).norm() > 7e-4 || spread_b > 1.2 * spread_a) << r;
  }
  // 10 % of 400 bins: 40 ± 6.
  EXPECT_GT(outliers, 20);
  EXPECT_LT(outliers, 60);
}

TEST(Simulate, LocalGravityIsTheTrueMagnitude) {
  SimulationRequest r = request(RigKind::kSphere, 20, 1);
  r.gravity = 1.00005;
  const auto s = simulate(r);
  ASSERT_TRUE(s.ok());
  for (const auto& g : vectors(s->truth, "gx", "gy", "gz")) EXPECT_NEAR(g.norm(), 1.00005, 1e-12);
}

TEST(Simulate, RejectsOutOfRangeRequests) {
  auto message = [](SimulationRequest r) {
    const auto s = simulate(r);
    EXPECT_FALSE(s.ok());
    EXPECT_EQ(s.status().code(), StatusCode::kInvalidInput);
    return s.ok() ? std::string() : s.status().message();
  };
  EXPECT_EQ(message(request(RigKind::kSphere, 0, 1)),
            "points must be in 1..1000000 for this kind, got 0");
  EXPECT_EQ(message(request(RigKind::kCircles, 2, 1)),
            "points must be in 3..1000000 for this kind, got 2");
  SimulationRequest r = request(RigKind::kSphere, 10, 1);
  r.bin_samples = 20000;
  EXPECT_EQ(message(r), "samples per bin must be in 1..16383 (the node's 32-bit sums)");
  r = request(RigKind::kStream, 3, 1);
  r.stream_rate_hz = 300;
  EXPECT_NE(message(r).find("stream rate must be 800 Hz divided by a whole number"),
            std::string::npos);
  r = request(RigKind::kSphere, 10, 1);
  r.outlier_fraction = 0.7;
  EXPECT_EQ(message(r), "outlier fraction must be in 0..0.5");
  r = request(RigKind::kSphere, 10, 1);
  r.temp_c = 120;
  EXPECT_NE(message(r).find("temperature must be in -40..85"), std::string::npos);
  r.temp_c = 20;
  r.gravity = 2;
  EXPECT_NE(message(r).find("gravity"), std::string::npos);
}

}  // namespace
}  // namespace plumb::sim
