// The physics of one simulated accelerometer unit: an MMA8453Q with two thermometers (the
// paper's unit), or one of four other designs with different error families.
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
// The other designs (docs/simulator.md, "Other sensor designs") extend the chain; each
// extension is off (zero or empty) by default, and then the unit behaves exactly as above:
//
//   w      += Σ_k m_k(t)                                offset wander, Gauss–Markov processes
//   u_i    = w_i · (1 + s_i⁺) if w_i ≥ 0, else w_i · (1 + s_i⁻)     sign-dependent scale
//   v_i    = u_i + N_i(u_i) + Σ_{j≠i} (κ_ij · u_i · u_j + κ'_ij · u_j²)   channel mixing
//   c_i    = clamp(round(counts_per_g · v_i + σ_i · n), count_min, count_max)
//
// The wander m_k(t) follows the simulator's clock (sample durations plus advance()); it is
// constant over a bin and absent from expected_g(), which stays the noise-free truth.
//
// Usage:
//   sim::SensorParams unit = sim::paper_profile(seed);         // a random paper-like unit
//   sim::SensorSimulator node(unit, noise_seed);
//   sim::RawSample s = node.sample(f_sensor_g, 22.0);          // one 800 Hz sample
//   sim::Bin b = node.bin(f_sensor_g, 22.0, 400);              // what the firmware reports
//   node.advance(1.5);                                         // the rig moves for 1.5 s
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

  // Sign-dependent scale (the sign-scale design): channel i's gain is 1 + s_i⁺ for w_i ≥ 0
  // and 1 + s_i⁻ for w_i < 0, applied before N_i. Zero: none.
  Eigen::RowVector3d sign_scale_pos = Eigen::RowVector3d::Zero();  // s⁺, dimensionless
  Eigen::RowVector3d sign_scale_neg = Eigen::RowVector3d::Zero();  // s⁻, dimensionless

  // Channel mixing (the cross-axis design), added after N_i: channel i gains
  // Σ_{j≠i} product(i, j)·u_i·u_j + square(i, j)·u_j². The diagonals are not used (a channel's
  // own square is part of N_i). Zero: none.
  Eigen::Matrix3d cross_product_per_g = Eigen::Matrix3d::Zero();  // κ, 1/g
  Eigen::Matrix3d cross_square_per_g = Eigen::Matrix3d::Zero();   // κ', 1/g

  // Offset wander (the colored design): each component is a first-order Gauss–Markov
  // process per axis, dm = −m/τ·dt + σ·√(2/τ)·dW, stationary from the start; the components
  // add to the offsets. Empty: none.
  struct OffsetWander {
    double time_constant_s;      // τ, s
    Eigen::RowVector3d sigma_g;  // stationary standard deviation per axis, g
  };
  std::vector<OffsetWander> offset_wander;

  // Readout: 10-bit signed counts at ±2 g (MMA8453Q, 2 g mode). The other designs have
  // 12-, 14- and 16-bit converters; counts must fit int16.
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

// Four designs whose errors differ in kind from the paper profile's, to test a calibration
// beyond the paper's assumptions (docs/simulator.md, "Other sensor designs", has the
// magnitudes and what each one stresses). Each is a random unit drawn from `seed`; all have
// the paper's thermal drift (13e-5 /K RMS in |r|) and thermometers, and their own offsets,
// scales, misalignment, noise and converter.
//
// 12-bit ±2 g converter (1024 counts/g); the non-linearity's fine structure has wavelengths
// 0.008–0.04 g, about the 0.01 g node spacing of the paper's 200-interval table, and leaves
// ≈ 1e-3 after an affine fit.
SensorParams fine_ripple_profile(uint64_t seed);
// 16-bit ±2 g converter (16384 counts/g); channel-mixing second-order terms κ, κ' of
// 2e-4–5e-4 per g that no per-axis table can represent, plus a per-axis part of the paper's
// shape at a quarter of its size (affine residual 5e-4).
SensorParams cross_axis_profile(uint64_t seed);
// 14-bit ±4 g converter (2048 counts/g); the gain of each channel differs by 1e-3–3e-3
// between positive and negative readings (a kink at zero), plus a small smooth part.
SensorParams sign_scale_profile(uint64_t seed);
// 14-bit ±2 g converter (4096 counts/g) with low white noise (2.4e-5 g per 400-sample bin
// mean) and an offset that wanders: Gauss–Markov, τ = 30–120 s, σ ≈ 1e-4 g per axis, plus
// two slower components (10 τ, 100 τ; 5e-5 g each).
SensorParams colored_profile(uint64_t seed);

// One raw sample: the converter's output registers (two's complement, saturating; 10-bit for
// the MMA8453Q) and one reading of each thermometer.
struct RawSample {
  std::array<int16_t, 3> counts;  // [count_min, count_max], [-512, 511] for the MMA8453Q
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
// sum of squared counts, plus the thermometer readings. finish() turns it into a Bin. The
// node keeps the squares in a uint32, exact at full scale for 10-bit counts and n ≤ 16383;
// here they are a uint64, the same numbers for 10-bit counts and exact for 16-bit ones too.
class BinAccumulator {
 public:
  explicit BinAccumulator(double counts_per_g = 256.0) : counts_per_g_(counts_per_g) {}
  void add_counts(const std::array<int16_t, 3>& counts);
  void add_temps(double temp_lo_c, double temp_hi_c);
  int n() const { return n_; }
  const std::array<int32_t, 3>& sums() const { return sum_; }
  const std::array<uint64_t, 3>& sums_of_squares() const { return sumsq_; }
  // Requires n ≥ 1 (spread is 0 for n = 1) and at least one pair of temperatures.
  Bin finish() const;

 private:
  double counts_per_g_;
  int n_ = 0;
  std::array<int32_t, 3> sum_{0, 0, 0};
  std::array<uint64_t, 3> sumsq_{0, 0, 0};
  int n_temps_ = 0;
  double temp_lo_sum_ = 0.0;
  double temp_hi_sum_ = 0.0;
};

class SensorSimulator {
 public:
  SensorSimulator(SensorParams params, uint64_t noise_seed);

  const SensorParams& params() const { return params_; }

  // The noise-free analog output v in g at the nominal scale, before quantisation and
  // saturation: the exact expectation of a bin mean away from saturation (without the offset
  // wander, which is a random process: the truth a calibration is scored against).
  // f_sensor_g: true specific force in the sensor frame, units of standard gravity.
  // temp_c: the chip's true temperature, °C.
  Eigen::RowVector3d expected_g(const Eigen::RowVector3d& f_sensor_g, double temp_c) const;

  // One raw sample at chip temperature temp_c (°C): counts and a fresh reading of each
  // thermometer. Advances the clock by 1 / sample_rate_hz.
  RawSample sample(const Eigen::RowVector3d& f_sensor_g, double temp_c);

  // A static bin of n raw samples (1 ≤ n ≤ 16383) at a constant force and temperature; the
  // thermometers are read at thermo_rate_hz (at least once per bin). Advances the clock by
  // n / sample_rate_hz; the offset wander is taken at the middle of the bin.
  Bin bin(const Eigen::RowVector3d& f_sensor_g, double temp_c, int n);

  // A bin during which the force changes (a rig still swinging, a knock): sample k of n sees
  // f_at_sample(k). Draws the same noise as bin() does for a constant force, and advances the
  // clock as bin() does.
  Bin bin_varying(const std::function<Eigen::RowVector3d(int)>& f_at_sample, double temp_c, int n);

  // Idle time between bins (a rig moving), seconds ≥ 0: only the offset wander sees it.
  void advance(double seconds);
  // The clock: the duration of all samples so far plus the idle time, s (0 at construction).
  double time_s() const;

  // One thermometer pair reading at chip temperature temp_c.
  std::pair<double, double> read_thermometers(double temp_c);

 private:
  // v for a force, with `extra_offset_g` added to the offsets when the unit has a wander.
  Eigen::RowVector3d output_g(const Eigen::RowVector3d& f_sensor_g, double temp_c,
                              const Eigen::RowVector3d& extra_offset_g) const;
  // The sum of the wander components at time t_s (≥ every earlier request), advancing them.
  Eigen::RowVector3d wander_g(double t_s);
  std::array<int16_t, 3> quantise(const Eigen::RowVector3d& v_g);
  Bin binned(int n, double temp_c, const std::function<Eigen::RowVector3d(int)>& v_at_sample);

  SensorParams params_;
  Rng rng_;
  // The clock, kept as a sample count plus idle seconds so that it does not drift.
  int64_t samples_ = 0;
  double idle_s_ = 0.0;
  // The wander's own stream (the white noise stays that of rng_), state and its time.
  Rng wander_rng_;
  std::vector<Eigen::RowVector3d> wander_state_g_;
  double wander_time_s_ = 0.0;
};

}  // namespace plumb::sim
