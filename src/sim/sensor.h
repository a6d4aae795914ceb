// The physics of one simulated accelerometer unit: an MMA8453Q with two thermometers.
//
// True specific force in, what the node reports out. The model, applied per raw sample, is
//
//   w      = f · Rmis · (I + S(T)) + o(T)            linear part, row vectors (conventions.md)
//   v_i    = w_i + N_i(w_i)                            per-channel converter non-linearity
//   c_i    = clamp(round(256 · v_i + σ_i · n), −512, 511)   10-bit ±2 g counts, n ~ N(0, 1)
//
// with f the true specific force in the sensor frame in units of standard gravity (at rest,
// f = −g, |f| = local gravity / standard gravity), Rmis a small misalignment rotation, S(T) a
// symmetric scale/cross-talk matrix, o(T) the offsets, both linear in the chip temperature T:
// S(T) = S + (T − T_ref)·dS, o(T) = o + (T − T_ref)·do. N_i is a smooth polynomial plus a sum
// of sinusoids (wavelengths 0.06–0.8 g: the "fine structure" that made the paper use 200
// table intervals, Sec. 3.1.2). Noise is added after the non-linearity (readout noise), so the
// noise-free mean of a bin is exactly v (expected_g()); the quantiser dithered by ≈1 LSB of
// noise adds no measurable bias.
//
// The two thermometers sit below and above the chip (Sec. 2.1, 3.3.1): they read T ± half the
// gradient, plus their own noise, rounded to their resolution.
//
// Usage:
//   sim::SensorParams unit = sim::paper_profile(seed);         // a random paper-like unit
//   sim::SensorSimulator node(unit, noise_seed);
//   sim::RawSample s = node.sample(f_sensor_g, 22.0);          // one 800 Hz sample
//   sim::Bin b = node.bin(f_sensor_g, 22.0, 400);              // what the firmware reports
//
// Deterministic: the same parameters and noise seed give the same samples, bit for bit.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <functional>
#include <vector>

#include "sim/random.h"

namespace plumb::sim {

// One channel's converter non-linearity N(w), w in g (nominal scale), result in g:
//   N(w) = quadratic·w² + cubic·w³ + Σ_k amplitude_k · sin(2π·w / wavelength_k + phase_k).
struct Nonlinearity {
  double quadratic = 0.0;  // g⁻¹
  double cubic = 0.0;      // g⁻²
  struct Wave {
    double amplitude_g;
    double wavelength_g;
    double phase_rad;
  };
  std::vector<Wave> waves;

  double operator()(double w_g) const;
};

// Every physical parameter of one unit. Units are in the names or the comments.
struct SensorParams {
  // Linear part at the reference temperature (Eq. 3 is the paper's fitted inverse of this).
  Eigen::RowVector3d offset_g = Eigen::RowVector3d::Zero();    // o, g
  Eigen::Matrix3d scale = Eigen::Matrix3d::Zero();             // S, symmetric, dimensionless
  Eigen::Matrix3d misalignment = Eigen::Matrix3d::Identity();  // Rmis, a rotation
  double reference_temp_c = 20.0;                              // T_ref, °C

  // Linear thermal drift (Sec. 3.3.1, ≈13e-5 /K in |r| for the paper's unit).
  Eigen::RowVector3d offset_drift_g_per_k = Eigen::RowVector3d::Zero();  // do, g/K
  Eigen::Matrix3d scale_drift_per_k = Eigen::Matrix3d::Zero();           // dS, symmetric, 1/K

  std::array<Nonlinearity, 3> nonlinearity;  // N_x, N_y, N_z

  // Readout: 10-bit signed counts at ±2 g (MMA8453Q, 2 g mode).
  Eigen::RowVector3d noise_lsb = Eigen::RowVector3d::Constant(0.98);  // σ per raw sample, LSB
  double counts_per_g = 256.0;                                        // 1 LSB = 3.90625 mg
  int count_min = -512;
  int count_max = 511;
  double sample_rate_hz = 800.0;  // raw output data rate

  // Thermometers (below = "lo", above = "hi" the chip).
  double thermo_gradient_c = -0.11;     // T_hi − T_lo, °C (paper: −0.11 ± 0.02)
  double thermo_noise_c = 0.01;         // per reading, °C
  double thermo_resolution_c = 0.0625;  // reading step, °C (12-bit digital thermometer)
  double thermo_rate_hz = 8.0;          // conversions per second
};

// A unit with the statistics of the paper's (Sec. 3.1.2, 3.3.1), drawn from `seed`:
// - symmetric matrix with the paper's magnitudes (diagonal ≈ 0.0065/0.0038/0.0068,
//   off-diagonal ≈ 0.0015/0.0006/0.00025) in a random arrangement of axes and signs;
// - non-linearity scaled so that the noise-free affine-fit residual on a uniform sphere is
//   ≈ 0.0021 (measured in sensor_test.cc);
// - offsets in a random direction with the magnitude that makes the raw RMS of |r| − 1 on a
//   uniform sphere ≈ 0.021 (the paper's own fitted terms alone would give ≈ 0.0165; the paper
//   states 0.021, and the profile follows the stated figure);
// - thermal drift with an RMS effect on |r| of 13e-5 per kelvin, half in offsets, half in gains;
// - misalignment a random rotation of ≈ 1e-3 rad per axis;
// - noise 0.98 LSB ± 3 % per channel: with quantisation a raw spread of ≈ 1.02 LSB, i.e.
//   2.0e-4 g for a bin of 400 samples (0.5 s at 800 Hz).
// Different seeds give different units with the same statistics.
SensorParams paper_profile(uint64_t seed);

// A perfect unit: no offsets, scale, misalignment, drift or non-linearity; the noise,
// quantisation and thermometers of the paper profile. For tests and as a reference.
SensorParams ideal_profile();

// One raw sample: the MMA8453Q output registers (10-bit, two's complement, saturating) and
// one reading of each thermometer.
struct RawSample {
  std::array<int16_t, 3> counts;  // [-512, 511]
  double temp_lo_c;
  double temp_hi_c;
};

// What the firmware reports for a bin of n raw samples: the mean and spread in g at the
// nominal scale (counts / counts_per_g), computed from integer sums as the firmware does.
struct Bin {
  Eigen::RowVector3d mean_g;    // bin mean per axis, g (uncalibrated, nominal scale)
  Eigen::RowVector3d spread_g;  // standard deviation of the raw samples (n − 1), g
  int n = 0;                    // raw samples in the bin
  double temp_lo_c = 0.0;       // mean of the lower thermometer's readings in the bin
  double temp_hi_c = 0.0;       // mean of the upper thermometer's readings in the bin
  double temp_c() const { return 0.5 * (temp_lo_c + temp_hi_c); }
};

// Integer accumulation as on the node (8-bit AVR): per axis, the sum of counts (int32) and the
// sum of squared counts (uint32; n ≤ 16383 keeps it exact at full scale), plus the
// thermometer readings. finish() turns it into a Bin.
class BinAccumulator {
 public:
  explicit BinAccumulator(double counts_per_g = 256.0) : counts_per_g_(counts_per_g) {}
  void add_counts(const std::array<int16_t, 3>& counts);
  void add_temps(double temp_lo_c, double temp_hi_c);
  int n() const { return n_; }
  const std::array<int32_t, 3>& sums() const { return sum_; }
  const std::array<uint32_t, 3>& sums_of_squares() const { return sumsq_; }
  // Requires n ≥ 1 (spread is 0 for n = 1) and at least one pair of temperatures.
  Bin finish() const;

 private:
  double counts_per_g_;
  int n_ = 0;
  std::array<int32_t, 3> sum_{0, 0, 0};
  std::array<uint32_t, 3> sumsq_{0, 0, 0};
  int n_temps_ = 0;
  double temp_lo_sum_ = 0.0;
  double temp_hi_sum_ = 0.0;
};

class SensorSimulator {
 public:
  SensorSimulator(SensorParams params, uint64_t noise_seed);

  const SensorParams& params() const { return params_; }

  // The noise-free analog output v in g at the nominal scale, before quantisation and
  // saturation: the exact expectation of a bin mean away from saturation.
  // f_sensor_g: true specific force in the sensor frame, units of standard gravity.
  // temp_c: the chip's true temperature, °C.
  Eigen::RowVector3d expected_g(const Eigen::RowVector3d& f_sensor_g, double temp_c) const;

  // One raw sample at chip temperature temp_c (°C): counts and a fresh reading of each
  // thermometer.
  RawSample sample(const Eigen::RowVector3d& f_sensor_g, double temp_c);

  // A static bin of n raw samples (1 ≤ n ≤ 16383) at a constant force and temperature; the
  // thermometers are read at thermo_rate_hz (at least once per bin).
  Bin bin(const Eigen::RowVector3d& f_sensor_g, double temp_c, int n);

  // A bin during which the force changes (a rig still swinging, a knock): sample k of n sees
  // f_at_sample(k). Draws the same noise as bin() does for a constant force.
  Bin bin_varying(const std::function<Eigen::RowVector3d(int)>& f_at_sample, double temp_c, int n);

  // One thermometer pair reading at chip temperature temp_c.
  std::pair<double, double> read_thermometers(double temp_c);

 private:
  std::array<int16_t, 3> quantise(const Eigen::RowVector3d& v_g);
  Bin binned(int n, double temp_c, const std::function<Eigen::RowVector3d(int)>& v_at_sample);

  SensorParams params_;
  Rng rng_;
};

}  // namespace plumb::sim
