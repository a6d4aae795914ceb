#include "sensor/calibration.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <random>

#include "core/units.h"
#include "sensor/gravity.h"

namespace plumb::sensor {
namespace {

using plumb::units::kDeg;
using plumb::units::kPi;

// A calibration with every part switched on and non-trivial parameters.
Calibration busy_calibration(TableOrder order, bool thermal) {
  Calibration c;
  c.set_prescale({0.02, -0.01, 0.005}, {1.01, 0.99, 1.003});
  c.set_tables(7, order);
  c.set_thermal(thermal, 21.5);
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0, 1);
  Eigen::VectorXd p(c.parameter_count());
  for (int i = 0; i < p.size(); ++i) p(i) = 3e-3 * n(rng);
  if (thermal) p.tail(9) *= 0.05;
  c.set_parameters(p);
  return c;
}

TEST(Calibration, IdentityByDefault) {
  Calibration c;
  Eigen::RowVector3d r(0.3, -0.4, 0.866);
  EXPECT_LT((c.apply(r, 20) - r).norm(), 1e-15);
}

TEST(Calibration, ParametersRoundTrip) {
  Calibration c = busy_calibration(TableOrder::kBeforeAffine, true);
  Eigen::VectorXd p = c.parameters();
  Calibration d = c;
  d.set_parameters(p);
  EXPECT_EQ((d.parameters() - p).norm(), 0);
  EXPECT_EQ(static_cast<int>(c.parameter_names().size()), c.parameter_count());
  EXPECT_EQ(c.parameter_names()[9], "C_x[-7]");
}

// Eqs. 8–12: a table with one non-zero node is a hat function of height C around m·Δ.
TEST(Calibration, TableIsPiecewiseLinearAsEq8) {
  Calibration c;
  c.set_tables(4, TableOrder::kAfterAffine);  // Δ = 0.25
  Eigen::VectorXd p = c.parameters();
  p(c.table_offset() + 4 + 2) = 0.01;  // C_x[+2], node at x = 0.5
  c.set_parameters(p);
  EXPECT_NEAR(c.apply({0.5, 0, 0}, 0)(0), 0.51, 1e-15);
  EXPECT_NEAR(c.apply({0.625, 0, 0}, 0)(0), 0.625 + 0.005, 1e-15);
  EXPECT_NEAR(c.apply({0.25, 0, 0}, 0)(0), 0.25, 1e-15);
  EXPECT_NEAR(c.apply({0.8, 0, 0}, 0)(0), 0.8, 1e-15);
}

void check_jacobian(const Calibration& c, double temp) {
  Eigen::RowVector3d raw(0.37, -0.52, 0.77);
  Eigen::MatrixXd J;
  Eigen::RowVector3d a = c.apply_with_jacobian(raw, temp, &J);
  EXPECT_LT((a - c.apply(raw, temp)).norm(), 1e-15);
  Eigen::VectorXd p = c.parameters();
  for (int i = 0; i < p.size(); ++i) {
    const double h = 1e-6;
    Calibration cp = c, cm = c;
    Eigen::VectorXd q = p;
    q(i) += h;
    cp.set_parameters(q);
    q(i) -= 2 * h;
    cm.set_parameters(q);
    Eigen::RowVector3d num = (cp.apply(raw, temp) - cm.apply(raw, temp)) / (2 * h);
    EXPECT_LT((num.transpose() - J.col(i)).norm(), 1e-8) << c.parameter_names()[i];
  }
}

TEST(Calibration, JacobianMatchesFiniteDifferencesTablesAfterAffine) {
  check_jacobian(busy_calibration(TableOrder::kAfterAffine, true), 9.0);
}

TEST(Calibration, JacobianMatchesFiniteDifferencesTablesBeforeAffine) {
  check_jacobian(busy_calibration(TableOrder::kBeforeAffine, true), 30.0);
  check_jacobian(busy_calibration(TableOrder::kBeforeAffine, false), 30.0);
}

TEST(Calibration, JacobianAtTableEdges) {
  Calibration c = busy_calibration(TableOrder::kAfterAffine, false);
  Eigen::MatrixXd J;
  // Beyond ±1 the outermost interval extrapolates: still linear in the parameters.
  for (double x : {-1.2, -1.0, 1.0, 1.3}) {
    Eigen::RowVector3d raw(x, 0.1, -0.2);
    c.apply_with_jacobian(raw, 20, &J);
    EXPECT_TRUE(J.allFinite());
  }
}

// The covered region (a self-calibration on the mount): beyond an interval's edge the table
// keeps its edge value (a second method: the same calibration without the region, evaluated
// at the edge), inside nothing changes; covers() follows the intervals and the bands.
TEST(Calibration, CoveredRegionHoldsTheTablesAndFlagsReadingsOutside) {
  const Calibration open = busy_calibration(TableOrder::kBeforeAffine, false);
  Calibration held = open;
  const std::array<Calibration::Interval, 3> table = {{{-0.9, 0.8}, {-1, 1}, {-1, -0.1}}};
  held.set_covered(table, {});
  const Eigen::RowVector3d inside(0.3 * 1.01 + 0.02, -0.2, -0.5);
  EXPECT_LT((held.apply(inside, 20) - open.apply(inside, 20)).norm(), 1e-15);
  EXPECT_TRUE(held.covers(inside, 20));
  // z's table input 0.4 lies above the edge −0.1: held at −0.1, the linear parts unchanged.
  const Eigen::RowVector3d beyond(0.3, -0.2, 0.4 * 1.003 + 0.005);
  const Eigen::RowVector3d at_edge(0.3, -0.2, -0.1 * 1.003 + 0.005);
  EXPECT_FALSE(held.covers(beyond, 20));
  // Tables before the affine step: w = (u + T(u))·(I + A) + d, so with T held at the edge,
  // held(beyond) − open(at_edge) = (u_beyond − u_edge)·(I + A).
  const double tz_edge = open.table_input(at_edge)(2), tz_beyond = open.table_input(beyond)(2);
  EXPECT_NEAR(tz_edge, -0.1, 1e-12);
  EXPECT_NEAR(tz_beyond, 0.4, 1e-12);
  const Eigen::Matrix3d ia = Eigen::Matrix3d::Identity() + open.affine_matrix();
  const Eigen::RowVector3d expected =
      open.apply(at_edge, 20) + Eigen::RowVector3d(0, 0, tz_beyond - tz_edge) * ia;
  EXPECT_LT((held.apply(beyond, 20) - expected).norm(), 1e-14);
  EXPECT_GT((held.apply(beyond, 20) - open.apply(beyond, 20)).norm(), 1e-6);  // visible
  // The Jacobian stays consistent with finite differences where the table is held.
  Eigen::MatrixXd jac;
  held.apply_with_jacobian(beyond, 20, &jac);
  Eigen::VectorXd p = held.parameters();
  for (int i = 0; i < p.size(); ++i) {
    Calibration cp = held, cm = held;
    Eigen::VectorXd q = p;
    q(i) += 1e-6;
    cp.set_parameters(q);
    q(i) -= 2e-6;
    cm.set_parameters(q);
    const Eigen::RowVector3d num = (cp.apply(beyond, 20) - cm.apply(beyond, 20)) / 2e-6;
    EXPECT_LT((num.transpose() - jac.col(i)).norm(), 1e-8) << held.parameter_names()[i];
  }
  // A band on the calibrated direction.
  Calibration banded = open;
  Calibration::Band band;
  band.axis = Eigen::RowVector3d(1, 1, 0).normalized();
  band.range = {-0.5, 0.5};
  banded.set_covered(std::nullopt, {band});
  EXPECT_TRUE(banded.covers(Eigen::RowVector3d(0.02, -0.01, 1.0), 20));
  EXPECT_FALSE(banded.covers(Eigen::RowVector3d(0.7, 0.7, 0.1), 20));
  EXPECT_TRUE(open.covers(Eigen::RowVector3d(5, 5, 5), 20));  // none recorded: all covered
}

TEST(CalibrationJson, CoveredRegionRoundTripAndFilesWithoutIt) {
  Calibration c = busy_calibration(TableOrder::kBeforeAffine, false);
  Calibration::Band band;
  band.axis = Eigen::RowVector3d(0, 0.6, 0.8);
  band.range = {-0.676, 0.676};
  c.set_covered(std::array<Calibration::Interval, 3>{{{-0.9, 0.8}, {-1, 1}, {-1, -0.1}}}, {band});
  auto back = parse_calibration_json(calibration_to_json(c));
  ASSERT_TRUE(back.ok()) << back.status().message();
  ASSERT_TRUE(back->covered().has_value());
  EXPECT_EQ((*back->covered())[2][1], -0.1);
  ASSERT_EQ(back->covered_bands().size(), 1u);
  EXPECT_LT((back->covered_bands()[0].axis - band.axis).norm(), 1e-15);
  const Eigen::RowVector3d beyond(0.3, -0.2, 0.4);
  EXPECT_LT((back->apply(beyond, 20) - c.apply(beyond, 20)).norm(), 1e-15);
  EXPECT_FALSE(back->covers(beyond, 20));
  // A file without the key (every rig calibration, every older file): all covered.
  auto plain = parse_calibration_json(
      calibration_to_json(busy_calibration(TableOrder::kBeforeAffine, false)));
  ASSERT_TRUE(plain.ok());
  EXPECT_FALSE(plain->covered().has_value());
  EXPECT_TRUE(plain->covers(beyond, 20));
  // A malformed region is refused naming the key.
  std::string text = calibration_to_json(c);
  const size_t at = text.find("\"table_input\"");
  ASSERT_NE(at, std::string::npos);
  text.insert(at, "\"bands\": 3, ");
  auto bad = parse_calibration_json(text);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("covered"), std::string::npos) << bad.status().message();
}

TEST(CalibrationJson, RoundTripGivesTheSameReadings) {
  for (TableOrder order : {TableOrder::kAfterAffine, TableOrder::kBeforeAffine}) {
    Calibration c = busy_calibration(order, true);
    c.set_calibration_site(Site{0.83, 410});
    c.sigma = Eigen::VectorXd::Constant(c.parameter_count(), 1e-5);
    c.stats.points_used = 1234;
    std::string text = calibration_to_json(c);
    Result<Calibration> back = parse_calibration_json(text);
    ASSERT_TRUE(back.ok()) << back.status().message();
    EXPECT_EQ(back->order(), order);
    EXPECT_EQ(back->n_inter(), 7);
    EXPECT_TRUE(back->thermal());
    EXPECT_EQ(back->stats.points_used, 1234);
    ASSERT_EQ(back->sigma.size(), c.parameter_count());
    EXPECT_NEAR(back->calibration_site()->latitude_rad, 0.83, 1e-15);
    for (Eigen::RowVector3d raw :
         {Eigen::RowVector3d(0.1, 0.2, 0.97), Eigen::RowVector3d(-0.7, 0.7, 0.05)})
      EXPECT_LT((back->apply(raw, 12.5) - c.apply(raw, 12.5)).norm(), 1e-15);
    EXPECT_EQ(calibration_to_json(back.value()), text);
  }
}

// Version 2 keeps the parameter covariance (as σ and 5-decimal correlations): the predicted
// direction error survives the round trip; a version-1 file (no correlations) still loads.
TEST(CalibrationJson, CovarianceRoundTripAndVersionOneFiles) {
  Calibration c = busy_calibration(TableOrder::kBeforeAffine, true);
  const int np = c.parameter_count();
  // A positive-definite covariance with strong correlations: B·Bᵀ scaled to ~1e-5.
  Eigen::MatrixXd b = Eigen::MatrixXd::Zero(np, np);
  for (int i = 0; i < np; ++i)
    for (int j = 0; j <= i; ++j) b(i, j) = 1e-5 * std::cos(1.3 * i + 0.7 * j) / (1 + i - j);
  b.diagonal().array() += 1e-5;
  c.covariance = b * b.transpose();
  c.sigma = c.covariance.diagonal().cwiseSqrt();
  const std::string text = calibration_to_json(c);
  EXPECT_NE(text.find("\"version\": 3"), std::string::npos);
  Result<Calibration> back = parse_calibration_json(text);
  ASSERT_TRUE(back.ok()) << back.status().message();
  ASSERT_EQ(back->covariance.rows(), np);
  const Eigen::MatrixXd corr_err = c.sigma.cwiseInverse().asDiagonal() *
                                   (back->covariance - c.covariance) *
                                   c.sigma.cwiseInverse().asDiagonal();
  EXPECT_LE(corr_err.cwiseAbs().maxCoeff(), 0.5e-5 + 1e-12);
  for (Eigen::RowVector3d raw :
       {Eigen::RowVector3d(0.1, 0.2, 0.97), Eigen::RowVector3d(-0.7, 0.7, 0.05)}) {
    const double want = c.direction_sigma_rad(raw, 12.5);
    EXPECT_GT(want, 0);
    EXPECT_NEAR(back->direction_sigma_rad(raw, 12.5), want, 1e-3 * want);
  }
  EXPECT_EQ(calibration_to_json(back.value()), text);

  // The same file as version 1 without the correlations: loads, no per-reading error.
  std::string v1 = text;
  v1.replace(v1.find("\"version\": 3"), 12, "\"version\": 1");
  v1.erase(v1.find("  \"correlation\""), v1.find("\"fit\"") - v1.find("  \"correlation\""));
  Result<Calibration> old = parse_calibration_json(v1);
  ASSERT_TRUE(old.ok()) << old.status().message();
  EXPECT_EQ(old->covariance.size(), 0);
  EXPECT_TRUE(std::isnan(old->direction_sigma_rad(Eigen::RowVector3d(0, 0, 1), 20)));
  EXPECT_LT((old->apply(Eigen::RowVector3d(0.1, 0.2, 0.97), 12.5) -
             c.apply(Eigen::RowVector3d(0.1, 0.2, 0.97), 12.5))
                .norm(),
            1e-15);

  // A correlation row of the wrong length names the row.
  std::string short_row = text;
  const size_t row = short_row.find("[", short_row.find("\"correlation\"") + 16);
  short_row.erase(row + 1, short_row.find(',', row) - row);
  Result<Calibration> bad = parse_calibration_json(short_row);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("'correlation[0]' must be an array of"), std::string::npos)
      << bad.status().message();
}

TEST(CalibrationJson, BadInputSaysWhatAndWhere) {
  Calibration c = busy_calibration(TableOrder::kAfterAffine, false);
  std::string good = calibration_to_json(c);
  auto bad = parse_calibration_json("{\"format\": \"plumb-calibration\", ");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("byte "), std::string::npos);

  std::string v2 = good;
  v2.replace(v2.find("\"version\": 3"), 12, "\"version\": 9");
  bad = parse_calibration_json(v2);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("unsupported 'version' 9"), std::string::npos);

  std::string short_table = good;
  size_t at = short_table.find("\"x\": [") + 6;
  short_table.erase(at, short_table.find(',', at) - at + 1);  // drop C_x[-7]
  bad = parse_calibration_json(short_table);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("'tables.x' must be an array of 2·n_inter+1 = 15"),
            std::string::npos)
      << bad.status().message();

  std::string no_d = good;
  no_d.replace(no_d.find("\"d\":"), 4, "\"e\":");
  bad = parse_calibration_json(no_d);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("missing key 'affine.d'"), std::string::npos)
      << bad.status().message();

  bad = parse_calibration_json("{\"format\": \"something-else\"}");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("not a plumb calibration file"), std::string::npos);
}

// Golden values: WGS-84 normal gravity on the ellipsoid at the equator and the pole
// (NIMA TR8350.2 Table 3.4: γe = 9.7803253359, γp = 9.8321849378 m/s²).
TEST(Gravity, SomiglianaGoldenValues) {
  EXPECT_NEAR(normal_gravity_on_ellipsoid(0), 9.7803253359, 1e-10);
  EXPECT_NEAR(normal_gravity_on_ellipsoid(kPi / 2), 9.8321849378, 1e-9);
  EXPECT_NEAR(normal_gravity_on_ellipsoid(-kPi / 2), 9.8321849378, 1e-9);
  // A second method: the series γe·(1 + 0.0053024 sin²φ − 0.0000058 sin²2φ) (International
  // Gravity Formula 1980), good to ~1e-6 relative.
  for (double deg : {15.0, 30.0, 45.0, 60.0, 75.0}) {
    double p = deg * kDeg;
    double series = 9.7803253359 * (1 + 0.0053024 * std::pow(std::sin(p), 2) -
                                    0.0000058 * std::pow(std::sin(2 * p), 2));
    EXPECT_NEAR(normal_gravity_on_ellipsoid(p), series, 2e-5) << deg;
  }
}

TEST(Gravity, FreeAirMatchesEq18ToFirstOrder) {
  double lat = 47.9 * kDeg;
  double g0 = normal_gravity(lat, 0), g1 = normal_gravity(lat, 100);
  // Eq. 18: Δg/g = −2Δh/R ≈ −3.1e-5 for 100 m.
  EXPECT_NEAR((g1 - g0) / g0, -2 * 100 / 6371000.0, 1.5e-7);
  // Sec. 3.3.3: going 100 km north gives ≈ +5e-5 "on average" (over latitudes 0–90°).
  double sum = 0;
  for (int d = 0; d < 90; ++d) {
    double p = (d + 0.5) * kDeg;
    sum += normal_gravity(p + 100e3 / 6371e3, 0) / normal_gravity(p, 0) - 1;
  }
  EXPECT_NEAR(sum / 90, 5e-5, 0.7e-5);
}

TEST(Gravity, RelocatedScalesByTheRatioOfNormalGravity) {
  Calibration c;
  EXPECT_FALSE(c.relocated(Site{0, 0}).ok());
  c.set_calibration_site(Site{47.9 * kDeg, 0});
  Result<Calibration> eq = c.relocated(Site{0, 0});
  ASSERT_TRUE(eq.ok());
  Eigen::RowVector3d r(0, 0, 1);
  // Gravity is weaker at the equator: the same force reads larger in local units there.
  double expect = normal_gravity(47.9 * kDeg, 0) / normal_gravity(0, 0);
  EXPECT_NEAR(eq->apply(r, 20).norm(), expect, 1e-15);
  EXPECT_GT(expect, 1.0);
}

}  // namespace
}  // namespace plumb::sensor
