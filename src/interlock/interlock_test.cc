// The host conversion (convert.h) and the node's arithmetic on a simulated unit: the optical
// axis against the mount model, the record against the same subset in double precision, the
// units check, and a limit crossing against the altitudes the subset gives.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "core/rotation.h"
#include "core/units.h"
#include "interlock/convert.h"
#include "interlock/sim_accuracy.h"
#include "mount/model.h"
#include "protocol/wire.h"

namespace plumb::interlock {
namespace {

using units::kArcsec;
using units::kDeg;

const UnitFit& paper_unit() {
  static const UnitFit u = [] {
    auto r = fit_sim_unit(sim::Profile::kPaper, 7, SimFitSize{1500, 180, 500});
    EXPECT_TRUE(r.ok()) << r.status().message();
    return r.value();
  }();
  return u;
}

InterlockOptions limit_10() {
  InterlockOptions o;
  o.limit_rad = 10 * kDeg;
  o.hysteresis_rad = 0.5 * kDeg;
  return o;
}

TEST(OpticalAxis, GivesTheAltitudeOfTheMountModel) {
  mount::MountModel m;
  m.latitude_rad = 47.9 * kDeg;
  m.terms[mount::kTermB] = 3e-3;
  m.terms[mount::kTermE] = -2e-3;
  m.terms[mount::kTermI] = 4e-3;
  m.tube_attitude = exp_so3(Eigen::Vector3d(0.3, -1.1, 0.7));
  const Eigen::RowVector3d o = optical_axis_in_sensor(m);
  EXPECT_NEAR(o.norm(), 1, 1e-12);
  for (double tau = -3; tau < 3; tau += 0.37)
    for (double delta = -1.5; delta < 3; delta += 0.41) {
      const Eigen::RowVector3d a = mount::tube_reading(m, tau, delta);
      EXPECT_NEAR(o.dot(a), std::sin(mount::altitude(m, tau, delta)), 1e-12);
    }
}

TEST(Conversion, NodeReproducesTheSubsetToASubArcsecond) {
  const UnitFit& u = paper_unit();
  const AltitudeErrors e = altitude_errors(u, limit_10(), {6, 20, 26}, 300, 60 * kDeg);
  ASSERT_GT(e.node_subset.size(), 500u);
  double worst = 0, worst_truth = 0;
  for (size_t i = 0; i < e.node_subset.size(); ++i) {
    worst = std::max(worst, std::fabs(e.node_subset[i]));
    worst_truth = std::max(worst_truth, std::fabs(e.node_truth[i]));
  }
  EXPECT_LT(worst, 1 * kArcsec);
  // Without the fine structure of the tables the node is worse than the full calibration, but
  // within docs/interlock.md's margin (45′, less three bins' noise).
  EXPECT_LT(worst_truth, 40 * units::kArcmin);
}

TEST(Conversion, CountsAndNominalGCalibrationsGiveTheSameRecord) {
  const UnitFit& u = paper_unit();
  sensor::Calibration counts = u.cal;
  counts.set_prescale(u.cal.raw_offset() * 256, u.cal.raw_scale() * 256);
  const Eigen::RowVector3d axis = Eigen::RowVector3d(0.6, -0.48, 0.64);
  auto g = make_interlock_config(u.cal, axis, limit_10());
  auto c = make_interlock_config(counts, axis, limit_10());
  ASSERT_TRUE(g.ok()) << g.status().message();
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_EQ(g->counts_per_raw_unit, 256);
  EXPECT_EQ(c->counts_per_raw_unit, 1);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(g->config.offset[k], c->config.offset[k], 1);
  for (int e = 0; e < 9; ++e) EXPECT_NEAR(g->config.matrix[e], c->config.matrix[e], 1);
}

TEST(Conversion, RejectsWhatTheNodeCannotApply) {
  const UnitFit& u = paper_unit();
  const Eigen::RowVector3d axis(1, 0, 0);
  sensor::Calibration raw14 = u.cal;  // fitted in 14-bit counts: not the node's units
  raw14.set_prescale(u.cal.raw_offset() * 4096, u.cal.raw_scale() * 4096);
  auto r = make_interlock_config(raw14, axis, limit_10());
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidInput);
  EXPECT_NE(r.status().message().find("counts"), std::string::npos) << r.status().message();
  InterlockOptions o = limit_10();
  o.limit_rad = 95 * kDeg;
  EXPECT_FALSE(make_interlock_config(u.cal, axis, o).ok());
  o = limit_10();
  o.hysteresis_rad = -1 * kDeg;
  EXPECT_FALSE(make_interlock_config(u.cal, axis, o).ok());
  o = limit_10();
  o.range_code = 3;
  EXPECT_FALSE(make_interlock_config(u.cal, axis, o).ok());
  EXPECT_FALSE(make_interlock_config(u.cal, Eigen::RowVector3d(1, 1, 0), limit_10()).ok());
}

TEST(Conversion, TripsAndClearsWhereTheSubsetSaysTheLimitIs) {
  const UnitFit& u = paper_unit();
  const Eigen::RowVector3d axis = Eigen::RowVector3d(1, 0.02, -0.03).normalized();
  auto c = make_interlock_config(u.cal, axis, limit_10());
  ASSERT_TRUE(c.ok());
  uint8_t rec[firmware::kInterlockRecordSize];
  firmware::interlock_encode(c->config, rec);
  const firmware::InterlockRecord r = {rec, nullptr, 0};
  ASSERT_TRUE(firmware::interlock_record_valid(r));
  const sensor::Calibration subset = affine_subset(u.cal);
  sim::SensorSimulator node(u.unit, 1);
  const Eigen::RowVector3d side = axis.cross(Eigen::RowVector3d(0, 0, 1)).normalized();
  const Eigen::RowVector3d up = side.cross(axis);
  firmware::InterlockState s;
  firmware::interlock_init(&s);
  bool expect_go = false;
  int trips = 0, clears = 0;
  bool prev = false;
  // Down from 20° to 0° and back up, 0.0137° a step, at 15 °C.
  for (int i = 0; i < 2 * 1460; ++i) {
    const double h = (i < 1460 ? 20 - 0.0137 * i : 20 - 0.0137 * (2 * 1460 - i)) * kDeg;
    const Eigen::RowVector3d f = std::sin(h) * axis + std::cos(h) * up;
    const Eigen::RowVector3d raw = node.expected_g(f, 15);
    // The expectation from the subset in double precision (the node's calibration).
    const Eigen::RowVector3d a = subset.apply(raw, 15);
    const double h_sub = std::asin(a.dot(axis) / a.norm());
    expect_go = expect_go ? h_sub > 10 * kDeg : h_sub > 10.5 * kDeg;
    const bool go =
        firmware::interlock_update(&s, r, true, make_bin(raw * 256, 16383, 15, 0), false);
    ASSERT_EQ(go, expect_go) << "step " << i << " h_subset " << h_sub / kDeg << "°";
    trips += prev && !go;
    clears += !prev && go;
    prev = go;
  }
  EXPECT_EQ(trips, 1);  // from 20°: go at once, stop near 10°, go again above 10.5°
  EXPECT_EQ(clears, 2);
}

}  // namespace
}  // namespace plumb::interlock
