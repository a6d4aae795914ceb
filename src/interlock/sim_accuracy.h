// The node interlock's altitude against the simulator's truth, for this module's test and
// benchmark (which link plumb_sim; the library does not depend on the simulator).
//
//   UnitFit u = fit_sim_unit(sim::Profile::kPaper, 7, {3000, 360, 1000});
//   AltitudeErrors e = altitude_errors(u, opt, {6, 16, 26}, 2000);
//
// The truth: a simulated unit (sim/sensor.h) calibrated with sensor::fit_calibration on
// simulated sphere + circles data at 20 °C plus a sphere at 8 °C (so that the thermal term is
// fitted), as sensor/calibration_bench.cc does. Held-out directions on a fresh Fibonacci
// lattice, noise-free (the unit's exact expectation), at each temperature; the optical axis
// fixed in the true sensor frame and carried into the calibrated frame by the one global
// rotation no calibration sees (Kabsch against the full calibration, as the pointing fit's A
// would absorb it; sensor::heldout_errors does the same).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "core/units.h"
#include "interlock/convert.h"
#include "mount/rotation.h"
#include "protocol/wire.h"
#include "sensor/fit.h"
#include "sensor/sim_readings.h"
#include "sim/rigs.h"
#include "sim/sensor.h"
#include "sim/simulate.h"

namespace plumb::interlock {

struct SimFitSize {
  int sphere = 3000;  // points at 20 °C
  int circle = 360;   // points per circle (4 circles) at 20 °C
  int cold = 1000;    // sphere points at 8 °C (0: no thermal term)
};

struct UnitFit {
  sim::SensorParams unit;
  sensor::Calibration cal;
};

inline Result<UnitFit> fit_sim_unit(sim::Profile profile, uint64_t seed, const SimFitSize& size) {
  const sim::Simulation sphere =
      sensor::simulate_or_die(sim::RigKind::kSphere, profile, size.sphere, 20, seed);
  const sim::Simulation circles =
      sensor::simulate_or_die(sim::RigKind::kCircles, profile, size.circle, 20, seed);
  sensor::FitInput in;
  in.sphere = sensor::sim_readings(sphere.data, false);
  in.circles = sensor::sim_readings(circles.data, true);
  if (size.cold > 0) {
    const sim::Simulation cold =
        sensor::simulate_or_die(sim::RigKind::kSphere, profile, size.cold, 8, seed);
    const auto extra = sensor::sim_readings(cold.data, false);
    in.sphere.insert(in.sphere.end(), extra.begin(), extra.end());
  }
  auto r = sensor::fit_calibration(in, sensor::FitOptions{});
  if (!r.ok()) return r.status();
  return UnitFit{sphere.unit, r->calibration};
}

// Altitude errors, radians, one entry per (held-out point, optical axis) with |h_true| below
// max_alt_rad.
struct AltitudeErrors {
  std::vector<double> h_true;
  std::vector<double> node_truth;   // node − truth
  std::vector<double> full_truth;   // full calibration − truth
  std::vector<double> node_full;    // node − full calibration
  std::vector<double> node_subset;  // node − the same subset in double (the rounding)
};

// Three optical axes in the true sensor frame: roughly along x, tilted, and along y.
inline std::vector<Eigen::RowVector3d> test_axes() {
  return {Eigen::RowVector3d(1, 0.02, -0.03).normalized(),
          Eigen::RowVector3d(0.6, -0.48, 0.64).normalized(),
          Eigen::RowVector3d(0.01, 1, 0.05).normalized()};
}

// The node's reading of a static bin of n samples with the exact expectation `raw_g` (g at the
// nominal scale) at temp_c.
inline firmware::InterlockReading node_reading(const uint8_t* record,
                                               const Eigen::RowVector3d& raw_g, double temp_c,
                                               uint8_t range_code, int n = 16383) {
  const firmware::InterlockRecord r = {record, nullptr, 0};
  firmware::InterlockReading m;
  firmware::interlock_measure(
      r, make_bin(raw_g * protocol::counts_per_g(range_code), n, temp_c, range_code), false, &m);
  return m;
}

inline AltitudeErrors altitude_errors(const UnitFit& u, const InterlockOptions& opt,
                                      const std::vector<double>& temps_c, int n_dirs,
                                      double max_alt_rad) {
  sim::SensorSimulator node(u.unit, 1);
  const Eigen::Matrix3d twist = sim::rotation(Eigen::Vector3d(1, 2, 3).normalized(), 0.37);
  struct Point {
    Eigen::RowVector3d truth, raw, got;
    double temp;
  };
  std::vector<Point> pts;
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  for (double temp : temps_c)
    for (const auto& d : sim::fibonacci_sphere(n_dirs)) {
      Point p;
      p.truth = d * twist.transpose();
      p.raw = node.expected_g(p.truth, temp);
      p.temp = temp;
      p.got = u.cal.apply(p.raw, temp).normalized();
      h += p.got.transpose() * p.truth;
      pts.push_back(p);
    }
  const Eigen::Matrix3d rot = mount::nearest_rotation(h);  // got·rot ≈ truth
  const sensor::Calibration subset = affine_subset(u.cal);
  AltitudeErrors e;
  for (const Eigen::RowVector3d& axis_true : test_axes()) {
    const Eigen::RowVector3d axis_cal = axis_true * rot.transpose();
    auto conv = make_interlock_config(u.cal, axis_cal, opt);
    if (!conv.ok()) {
      std::fprintf(stderr, "make_interlock_config: %s\n", conv.status().message().c_str());
      std::abort();
    }
    uint8_t rec[firmware::kInterlockRecordSize];
    firmware::interlock_encode(conv->config, rec);
    for (const Point& p : pts) {
      const double ht = std::asin(p.truth.dot(axis_true));
      if (std::fabs(ht) > max_alt_rad) continue;
      const double hf = std::asin(p.got.dot(axis_cal));
      const Eigen::RowVector3d s = subset.apply(p.raw, p.temp);
      const double hs = std::asin(s.dot(axis_cal) / s.norm());
      const firmware::InterlockReading m = node_reading(rec, p.raw, p.temp, opt.range_code);
      if (m.reason != firmware::kIlBelow) {
        std::fprintf(stderr, "node reading invalid (reason %d)\n", m.reason);
        std::abort();
      }
      const double hn = reading_altitude_rad(m);
      e.h_true.push_back(ht);
      e.node_truth.push_back(hn - ht);
      e.full_truth.push_back(hf - ht);
      e.node_full.push_back(hn - hf);
      e.node_subset.push_back(hn - hs);
    }
  }
  return e;
}

// One bin's noise in the node's altitude, radians RMS: `count` attitudes whose true altitude
// lies in [limit − 5°, limit + 5°] about the first test axis, each one bin of n samples from
// the simulator (white noise, quantisation, thermometers) against the noise-free reading.
inline double bin_noise_rad(const UnitFit& u, const InterlockOptions& opt, int n, double temp_c,
                            int count) {
  const Eigen::RowVector3d axis = test_axes()[0];
  auto conv = make_interlock_config(u.cal, axis, opt);  // the frame's twist does not matter here
  if (!conv.ok()) std::abort();
  uint8_t rec[firmware::kInterlockRecordSize];
  firmware::interlock_encode(conv->config, rec);
  sim::SensorSimulator node(u.unit, 99);
  const Eigen::RowVector3d side = axis.cross(Eigen::RowVector3d(0, 0, 1)).normalized();
  const Eigen::RowVector3d up = side.cross(axis).normalized();
  const double cpg = protocol::counts_per_g(opt.range_code);
  double s2 = 0;
  int used = 0;
  for (int i = 0; i < count; ++i) {
    const double h = opt.limit_rad + (-5 + 10.0 * i / count) * units::kDeg;
    const double az = 0.7 * i;
    const Eigen::RowVector3d perp = std::cos(az) * up + std::sin(az) * side;
    const Eigen::RowVector3d f = std::sin(h) * axis + std::cos(h) * perp;
    const sim::Bin b = node.bin(f, temp_c, n);
    firmware::InterlockBin bin{};
    bin.n = static_cast<uint16_t>(n);
    for (int k = 0; k < 3; ++k)
      bin.sum[k] = static_cast<int32_t>(std::llround(b.mean_g(k) * cpg * n));
    bin.temp_lo = static_cast<int16_t>(std::lround(b.temp_lo_c * 128));
    bin.temp_hi = static_cast<int16_t>(std::lround(b.temp_hi_c * 128));
    bin.status = protocol::bin_status_with_config(0, opt.range_code, 0);
    const firmware::InterlockRecord r = {rec, nullptr, 0};
    firmware::InterlockReading noisy;
    firmware::interlock_measure(r, bin, false, &noisy);
    const firmware::InterlockReading clean =
        node_reading(rec, node.expected_g(f, temp_c), temp_c, opt.range_code);
    if (noisy.reason != firmware::kIlBelow || clean.reason != firmware::kIlBelow) continue;
    const double d = reading_altitude_rad(noisy) - reading_altitude_rad(clean);
    s2 += d * d;
    ++used;
  }
  return used ? std::sqrt(s2 / used) : NAN;
}

}  // namespace plumb::interlock
