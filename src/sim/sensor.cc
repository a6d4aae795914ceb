#include "sim/sensor.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/status.h"
#include "sim/rigs.h"

namespace plumb::sim {
namespace {

// Paper Sec. 3.1.2: the affine-fit residual of the paper's unit, and the raw RMS of |r| − 1.
constexpr double kAffineResidual = 0.0021;
constexpr double kRawRms = 0.021;
// Sec. 3.3.1: RMS change of |r| per kelvin.
constexpr double kThermalPerK = 13e-5;
// The fraction of the non-linearity's (non-affine) variance in the smooth polynomial part;
// the rest is fine structure.
constexpr double kSmoothFraction = 0.3;
// The first-order estimate below (sum of per-channel contributions) overestimates the
// residual left after a full 9-parameter affine fit, which also absorbs part of the
// cross-channel structure; this factor was measured with sensor_test.cc's affine fit.
constexpr double kNonlinearityTuning = 1.03;
// The offset wander's noise stream, derived from the noise seed.
constexpr uint64_t kWanderLabel = 0x77616e64;  // "wand"

// For x uniform on [−1, 1] (the distribution of one component of a uniform point on the
// sphere): E[x²·(N(x) − a − b·x)²] minimised over a, b when `detrend`, else E[x²·N(x)²].
// This is the contribution of channel non-linearity N to the variance of |r| − 1, to first
// order, after (or before) an affine fit can absorb the part of N linear in x.
double radial_variance(const Nonlinearity& nl, bool detrend) {
  constexpr int kGrid = 4001;
  // Weighted least squares of N on {1, x} with weight x².
  double s00 = 0, s01 = 0, s11 = 0, t0 = 0, t1 = 0;
  std::vector<double> xs(kGrid), ns(kGrid);
  for (int k = 0; k < kGrid; ++k) {
    const double x = -1.0 + 2.0 * k / (kGrid - 1);
    const double w = x * x;
    xs[k] = x;
    ns[k] = nl(x);
    s00 += w;
    s01 += w * x;
    s11 += w * x * x;
    t0 += w * ns[k];
    t1 += w * x * ns[k];
  }
  double a = 0, b = 0;
  if (detrend) {
    const double det = s00 * s11 - s01 * s01;
    a = (t0 * s11 - t1 * s01) / det;
    b = (s00 * t1 - s01 * t0) / det;
  }
  double sum = 0;
  for (int k = 0; k < kGrid; ++k) {
    const double e = ns[k] - a - b * xs[k];
    sum += xs[k] * xs[k] * e * e;
  }
  return sum / kGrid;
}

// For u uniform on the unit sphere: E[(u·A·uᵀ)²] = (tr(A)² + 2·tr(A²)) / 15, A symmetric.
double quadratic_form_variance(const Eigen::Matrix3d& a) {
  const double tr = a.trace();
  return (tr * tr + 2.0 * (a * a).trace()) / 15.0;
}

Eigen::Matrix3d random_symmetric(Rng& rng, double offdiag_sigma) {
  Eigen::Matrix3d m;
  for (int i = 0; i < 3; ++i) m(i, i) = rng.normal();
  for (int i = 0; i < 3; ++i)
    for (int j = i + 1; j < 3; ++j) m(i, j) = m(j, i) = offdiag_sigma * rng.normal();
  return m;
}

Eigen::RowVector3d random_direction(Rng& rng) {
  Eigen::RowVector3d v;
  do {
    v << rng.normal(), rng.normal(), rng.normal();
  } while (v.norm() < 1e-6);
  return v.normalized();
}

template <size_t N>
std::array<double, N> shuffled(std::array<double, N> values, Rng& rng) {
  for (size_t i = N - 1; i > 0; --i) std::swap(values[i], values[rng.below(i + 1)]);
  return values;
}

double random_sign(Rng& rng) { return rng.uniform() < 0.5 ? -1.0 : 1.0; }

Nonlinearity scaled(Nonlinearity nl, double factor) {
  nl.quadratic *= factor;
  nl.cubic *= factor;
  for (auto& w : nl.waves) w.amplitude_g *= factor;
  return nl;
}

// The make-up of a channel non-linearity: a cubic polynomial carrying `smooth_fraction` of its
// (affine-detrended) variance, and `waves` sinusoids (0, or at least 2) with wavelengths
// spaced geometrically from shortest_g to longest_g carrying the rest, their amplitudes
// ∝ √wavelength, or ∝ wavelength when `equal_slopes` (each wave as steep as the others, so
// that short waves do not dominate the slope), times a random factor in 0.5–1.5.
struct NonlinearityShape {
  int waves;
  double shortest_g;
  double longest_g;
  double smooth_fraction;
  bool equal_slopes;
};

// The paper's: fine structure over 0.06–0.8 g that needs 200 table intervals (Sec. 3.1.2).
constexpr NonlinearityShape kPaperShape{10, 0.06, 0.8, kSmoothFraction, false};

// A channel non-linearity whose first-order, affine-detrended contribution to the variance of
// |r| − 1 is `target_variance`.
Nonlinearity random_nonlinearity(Rng& rng, double target_variance, const NonlinearityShape& shape) {
  PLUMB_CHECK(shape.waves == 0 || shape.waves >= 2);
  Nonlinearity smooth;
  smooth.quadratic = rng.normal();
  smooth.cubic = rng.normal();
  smooth = scaled(smooth, std::sqrt(shape.smooth_fraction * target_variance /
                                    radial_variance(smooth, /*detrend=*/true)));
  if (shape.waves == 0) return smooth;

  Nonlinearity fine;
  for (int k = 0; k < shape.waves; ++k) {
    const double wavelength =
        shape.shortest_g * std::pow(shape.longest_g / shape.shortest_g, k / (shape.waves - 1.0));
    const double weight = shape.equal_slopes ? wavelength : std::sqrt(wavelength);
    fine.waves.push_back(
        {weight * rng.uniform(0.5, 1.5), wavelength, rng.uniform(0.0, 2.0 * std::numbers::pi)});
  }
  fine = scaled(fine, std::sqrt((1.0 - shape.smooth_fraction) * target_variance /
                                radial_variance(fine, /*detrend=*/true)));

  Nonlinearity nl = fine;
  nl.quadratic = smooth.quadratic;
  nl.cubic = smooth.cubic;
  return scaled(nl, std::sqrt(target_variance / radial_variance(nl, /*detrend=*/true)));
}

Eigen::Matrix3d small_rotation(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (angle == 0.0) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

// Mean of (|v| − 1)² over a uniform sphere for noise-free readings of `unit`.
double raw_variance(const SensorParams& unit, const std::vector<Eigen::RowVector3d>& dirs) {
  const SensorSimulator node(unit, 0);
  double sum = 0.0;
  for (const auto& d : dirs) {
    const double e = node.expected_g(d, unit.reference_temp_c).norm() - 1.0;
    sum += e * e;
  }
  return sum / dirs.size();
}

// The offset magnitude m along `direction` at which the raw RMS of |r| − 1 is kRawRms.
// The variance is quadratic in m to a very good approximation: fit it through m = 0, m0, 2·m0
// and solve (falls back to m0 if the quadratic has no positive root).
double raw_rms_offset(SensorParams unit, const Eigen::RowVector3d& direction, double m0) {
  const auto dirs = fibonacci_sphere(2000);
  double v[3];
  for (int k = 0; k < 3; ++k) {
    unit.offset_g = (k * m0) * direction;
    v[k] = raw_variance(unit, dirs);
  }
  // v(m) = a + b·m + c·m² through the three samples.
  const double a = v[0];
  const double c = (v[2] - 2.0 * v[1] + v[0]) / (2.0 * m0 * m0);
  const double b = (v[1] - v[0]) / m0 - c * m0;
  const double target = kRawRms * kRawRms;
  const double disc = b * b - 4.0 * c * (a - target);
  if (c <= 0.0 || disc < 0.0) return m0;
  const double m = (-b + std::sqrt(disc)) / (2.0 * c);
  return m > 0.0 ? m : m0;
}

// Thermal drift with an RMS effect on |r| of kThermalPerK, half in offsets, half in gains.
void draw_thermal_drift(Rng& rng, SensorParams& p) {
  const double half_thermal = 0.5 * kThermalPerK * kThermalPerK;
  p.offset_drift_g_per_k = std::sqrt(3.0 * half_thermal) * random_direction(rng);
  const Eigen::Matrix3d ds = random_symmetric(rng, 0.5);
  p.scale_drift_per_k = ds * std::sqrt(half_thermal / quadratic_form_variance(ds));
}

// What the other designs draw alike: the linear part, the noise, the converter, the thermal
// drift and the thermometers. Magnitudes are design choices (docs/simulator.md, "Other
// sensor designs"), not datasheet figures.
struct Design {
  double offset_sigma_g;          // per axis, normal
  double scale_diag_sigma;        // diagonal of S, normal
  double scale_offdiag_sigma;     // off-diagonal of S, normal
  double misalignment_sigma_rad;  // rotation vector of Rmis, per axis
  double noise_lsb;               // σ per raw sample, LSB; each channel within ±10 %
  double counts_per_g;
  int count_min;
  int count_max;
};

SensorParams draw_design(Rng& rng, const Design& d) {
  SensorParams p;
  for (int i = 0; i < 3; ++i) p.offset_g[i] = d.offset_sigma_g * rng.normal();
  for (int i = 0; i < 3; ++i) p.scale(i, i) = d.scale_diag_sigma * rng.normal();
  for (int i = 0; i < 3; ++i)
    for (int j = i + 1; j < 3; ++j)
      p.scale(i, j) = p.scale(j, i) = d.scale_offdiag_sigma * rng.normal();
  p.misalignment = small_rotation(d.misalignment_sigma_rad *
                                  Eigen::Vector3d(rng.normal(), rng.normal(), rng.normal()));
  for (int i = 0; i < 3; ++i) p.noise_lsb[i] = d.noise_lsb * (1.0 + 0.1 * rng.uniform(-1.0, 1.0));
  p.counts_per_g = d.counts_per_g;
  p.count_min = d.count_min;
  p.count_max = d.count_max;
  draw_thermal_drift(rng, p);
  p.thermo_gradient_c = -0.11 + 0.01 * rng.normal();
  return p;
}

// Per-axis non-linearities whose affine-fit residual on a uniform sphere is about
// `affine_residual` (three channels; `tuning` as kNonlinearityTuning, measured per shape).
void draw_nonlinearity(Rng& rng, SensorParams& p, double affine_residual, double tuning,
                       const NonlinearityShape& shape) {
  const double target = tuning * affine_residual * affine_residual / 3.0;
  for (auto& nl : p.nonlinearity) nl = random_nonlinearity(rng, target, shape);
}

double magnitude_between(Rng& rng, double lo, double hi) {
  return random_sign(rng) * rng.uniform(lo, hi);
}

double quantise_temp(double t, double resolution) {
  if (resolution <= 0) return t;
  return std::round(t / resolution) * resolution;
}

}  // namespace

double Nonlinearity::operator()(double w) const {
  double n = (quadratic + cubic * w) * w * w;
  for (const Wave& wave : waves)
    n += wave.amplitude_g *
         std::sin(2.0 * std::numbers::pi * w / wave.wavelength_g + wave.phase_rad);
  return n;
}

SensorParams ideal_profile() { return SensorParams{}; }

SensorParams paper_profile(uint64_t seed) {
  Rng rng(mix_seed(seed, 0x756e6974 /* "unit" */));
  SensorParams p;

  // Symmetric matrix: the paper's magnitudes (Sec. 3.1.2), random axes and signs.
  const auto diag = shuffled(std::array<double, 3>{0.006452, 0.003808, 0.006783}, rng);
  const auto off = shuffled(std::array<double, 3>{0.001530, 0.000603, 0.000247}, rng);
  for (int i = 0; i < 3; ++i) p.scale(i, i) = random_sign(rng) * diag[i];
  p.scale(1, 2) = p.scale(2, 1) = random_sign(rng) * off[0];
  p.scale(0, 1) = p.scale(1, 0) = random_sign(rng) * off[1];
  p.scale(0, 2) = p.scale(2, 0) = random_sign(rng) * off[2];

  p.misalignment = small_rotation(1e-3 * Eigen::Vector3d(rng.normal(), rng.normal(), rng.normal()));

  const double nl_target = kNonlinearityTuning * kAffineResidual * kAffineResidual / 3.0;
  double nl_raw_variance = 0.0;
  for (auto& nl : p.nonlinearity) {
    nl = random_nonlinearity(rng, nl_target, kPaperShape);
    nl_raw_variance += radial_variance(nl, /*detrend=*/false);
  }

  // Offsets take up the rest of the raw variance of |r| − 1: to first order
  // E[(u·o)²] = |o|²/3. Cross terms with the non-linearity and second-order terms move the
  // result by up to ±15 %, so the magnitude is then solved for on a measured sphere.
  const double rest = kRawRms * kRawRms - quadratic_form_variance(p.scale) - nl_raw_variance;
  PLUMB_CHECK(rest > 0);
  const Eigen::RowVector3d direction = random_direction(rng);
  p.offset_g = raw_rms_offset(p, direction, std::sqrt(3.0 * rest)) * direction;

  draw_thermal_drift(rng, p);

  for (int i = 0; i < 3; ++i) p.noise_lsb[i] = 0.98 * (1.0 + 0.03 * rng.uniform(-1.0, 1.0));
  p.thermo_gradient_c = -0.11 + 0.01 * rng.normal();
  return p;
}

SensorParams fine_ripple_profile(uint64_t seed) {
  Rng rng(mix_seed(seed, 0x7269706c /* "ripl" */));
  // 12-bit ±2 g.
  SensorParams p = draw_design(rng, {.offset_sigma_g = 0.025,
                                     .scale_diag_sigma = 0.005,
                                     .scale_offdiag_sigma = 0.001,
                                     .misalignment_sigma_rad = 2e-3,
                                     .noise_lsb = 1.6,
                                     .counts_per_g = 1024.0,
                                     .count_min = -2048,
                                     .count_max = 2047});
  // Five equally steep waves of 0.008–0.04 g carry 70 % of the non-linearity, a cubic the
  // rest. A residual of 1e-3 from waves this short is steep: the slope N' reaches ±0.9 where
  // the waves fall in phase. Five equally steep ones keep the response monotonic
  // (designs_test.cc); more waves of the same total, or the paper's amplitudes ∝ √λ, would
  // not. Waves this short hardly couple to the affine terms: the first-order target needs no
  // tuning (the residual is 0.94–1.02e-3).
  draw_nonlinearity(rng, p, 1e-3, 1.0, {5, 0.008, 0.04, 0.3, true});
  return p;
}

SensorParams cross_axis_profile(uint64_t seed) {
  Rng rng(mix_seed(seed, 0x78617873 /* "xaxs" */));
  // 16-bit ±2 g; one channel (the chip's out-of-plane one, say) 1.5× noisier.
  SensorParams p = draw_design(rng, {.offset_sigma_g = 0.04,
                                     .scale_diag_sigma = 0.008,
                                     .scale_offdiag_sigma = 0.002,
                                     .misalignment_sigma_rad = 3e-3,
                                     .noise_lsb = 24.0,
                                     .counts_per_g = 16384.0,
                                     .count_min = -32768,
                                     .count_max = 32767});
  p.noise_lsb[static_cast<int>(rng.below(3))] *= 1.5;
  // A per-axis part of the paper's shape at a quarter of its size, so that the mixing (which
  // leaves ≈ 1.5e-4 after an affine fit) is what remains after a per-axis table.
  draw_nonlinearity(rng, p, 5e-4, kNonlinearityTuning, kPaperShape);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      if (i == j) continue;
      p.cross_product_per_g(i, j) = magnitude_between(rng, 2e-4, 5e-4);
      p.cross_square_per_g(i, j) = magnitude_between(rng, 2e-4, 5e-4);
    }
  return p;
}

SensorParams sign_scale_profile(uint64_t seed) {
  Rng rng(mix_seed(seed, 0x7369676e /* "sign" */));
  // 14-bit ±4 g.
  SensorParams p = draw_design(rng, {.offset_sigma_g = 0.03,
                                     .scale_diag_sigma = 0.006,
                                     .scale_offdiag_sigma = 0.0015,
                                     .misalignment_sigma_rad = 1.5e-3,
                                     .noise_lsb = 1.5,
                                     .counts_per_g = 2048.0,
                                     .count_min = -8192,
                                     .count_max = 8191});
  // s⁺ − s⁻ of 1e-3–3e-3 either way, around a common gain already in S.
  for (int i = 0; i < 3; ++i) {
    const double d = magnitude_between(rng, 1e-3, 3e-3);
    p.sign_scale_pos[i] = 0.5 * d;
    p.sign_scale_neg[i] = -0.5 * d;
  }
  draw_nonlinearity(rng, p, 3e-4, 1.0, {0, 0.0, 0.0, 1.0, false});
  return p;
}

SensorParams colored_profile(uint64_t seed) {
  Rng rng(mix_seed(seed, 0x636f6c72 /* "colr" */));
  // 14-bit ±2 g; 2 LSB = 4.9e-4 g per raw sample, 2.4e-5 g per 400-sample bin mean.
  SensorParams p = draw_design(rng, {.offset_sigma_g = 0.02,
                                     .scale_diag_sigma = 0.004,
                                     .scale_offdiag_sigma = 0.001,
                                     .misalignment_sigma_rad = 1e-3,
                                     .noise_lsb = 2.0,
                                     .counts_per_g = 4096.0,
                                     .count_min = -8192,
                                     .count_max = 8191});
  draw_nonlinearity(rng, p, 1e-3, kNonlinearityTuning, kPaperShape);
  // τ of 30–120 s with ≈ 4× the bin mean's white noise, and two slower components a decade
  // and two decades longer, which keep some wander at periods of minutes to hours.
  struct Component {
    double tau_factor;
    double sigma_g;
  };
  const double tau_s = rng.uniform(30.0, 120.0);
  for (const Component& k : {Component{1.0, 1e-4}, Component{10.0, 5e-5}, Component{100.0, 5e-5}}) {
    SensorParams::OffsetWander c{k.tau_factor * tau_s, Eigen::RowVector3d::Zero()};
    for (int i = 0; i < 3; ++i) c.sigma_g[i] = k.sigma_g * rng.uniform(0.9, 1.1);
    p.offset_wander.push_back(c);
  }
  return p;
}

void BinAccumulator::add_counts(const std::array<int16_t, 3>& counts) {
  PLUMB_CHECK(n_ < 16383);
  for (int i = 0; i < 3; ++i) {
    sum_[i] += counts[i];
    sumsq_[i] += static_cast<uint64_t>(counts[i] * counts[i]);
  }
  ++n_;
}

void BinAccumulator::add_temps(double temp_lo_c, double temp_hi_c) {
  temp_lo_sum_ += temp_lo_c;
  temp_hi_sum_ += temp_hi_c;
  ++n_temps_;
}

Bin BinAccumulator::finish() const {
  PLUMB_CHECK(n_ >= 1 && n_temps_ >= 1);
  Bin b;
  b.n = n_;
  for (int i = 0; i < 3; ++i) {
    b.mean_g[i] = static_cast<double>(sum_[i]) / n_ / counts_per_g_;
    // n·Σc² − (Σc)² is exact in 64-bit integers; the variance uses n − 1.
    const int64_t num =
        static_cast<int64_t>(n_) * sumsq_[i] - static_cast<int64_t>(sum_[i]) * sum_[i];
    const double var =
        n_ > 1 ? static_cast<double>(num) / (static_cast<double>(n_) * (n_ - 1)) : 0.0;
    b.spread_g[i] = std::sqrt(std::max(var, 0.0)) / counts_per_g_;
  }
  b.temp_lo_c = temp_lo_sum_ / n_temps_;
  b.temp_hi_c = temp_hi_sum_ / n_temps_;
  return b;
}

SensorSimulator::SensorSimulator(SensorParams params, uint64_t noise_seed)
    : params_(std::move(params)),
      rng_(noise_seed),
      wander_rng_(mix_seed(noise_seed, kWanderLabel)) {
  PLUMB_CHECK(params_.count_min >= INT16_MIN && params_.count_max <= INT16_MAX);
  // Stationary from the start: each component's state drawn from N(0, σ²).
  for (const auto& c : params_.offset_wander) {
    PLUMB_CHECK(c.time_constant_s > 0.0);
    Eigen::RowVector3d m;
    for (int i = 0; i < 3; ++i) m[i] = c.sigma_g[i] * wander_rng_.normal();
    wander_state_g_.push_back(m);
  }
}

Eigen::RowVector3d SensorSimulator::expected_g(const Eigen::RowVector3d& f_sensor_g,
                                               double temp_c) const {
  return output_g(f_sensor_g, temp_c, Eigen::RowVector3d::Zero());
}

Eigen::RowVector3d SensorSimulator::output_g(const Eigen::RowVector3d& f_sensor_g, double temp_c,
                                             const Eigen::RowVector3d& extra_offset_g) const {
  const double dt = temp_c - params_.reference_temp_c;
  const Eigen::Matrix3d gain =
      Eigen::Matrix3d::Identity() + params_.scale + dt * params_.scale_drift_per_k;
  Eigen::RowVector3d w = f_sensor_g * params_.misalignment * gain + params_.offset_g +
                         dt * params_.offset_drift_g_per_k;
  // The extensions are skipped when off, so that the paper's units give the same bits.
  if (!params_.offset_wander.empty()) w += extra_offset_g;
  if (!params_.sign_scale_pos.isZero(0.0) || !params_.sign_scale_neg.isZero(0.0))
    for (int i = 0; i < 3; ++i)
      w[i] *= 1.0 + (w[i] >= 0.0 ? params_.sign_scale_pos[i] : params_.sign_scale_neg[i]);
  Eigen::RowVector3d v;
  for (int i = 0; i < 3; ++i) v[i] = w[i] + params_.nonlinearity[i](w[i]);
  if (!params_.cross_product_per_g.isZero(0.0) || !params_.cross_square_per_g.isZero(0.0))
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        if (j != i)
          v[i] +=
              (params_.cross_product_per_g(i, j) * w[i] + params_.cross_square_per_g(i, j) * w[j]) *
              w[j];
  return v;
}

Eigen::RowVector3d SensorSimulator::wander_g(double t_s) {
  Eigen::RowVector3d sum = Eigen::RowVector3d::Zero();
  if (wander_state_g_.empty()) return sum;
  const double step_s = t_s - wander_time_s_;
  PLUMB_CHECK(step_s >= 0.0);
  for (size_t k = 0; k < wander_state_g_.size(); ++k) {
    const SensorParams::OffsetWander& c = params_.offset_wander[k];
    Eigen::RowVector3d& m = wander_state_g_[k];
    if (step_s > 0.0) {
      // The exact discrete step of the Gauss–Markov process over step_s.
      const double decay = std::exp(-step_s / c.time_constant_s);
      const double innovation = std::sqrt(1.0 - decay * decay);
      for (int i = 0; i < 3; ++i)
        m[i] = decay * m[i] + innovation * c.sigma_g[i] * wander_rng_.normal();
    }
    sum += m;
  }
  wander_time_s_ = t_s;
  return sum;
}

void SensorSimulator::advance(double seconds) {
  PLUMB_CHECK(std::isfinite(seconds) && seconds >= 0.0);
  idle_s_ += seconds;
}

double SensorSimulator::time_s() const {
  return static_cast<double>(samples_) / params_.sample_rate_hz + idle_s_;
}

std::array<int16_t, 3> SensorSimulator::quantise(const Eigen::RowVector3d& v_g) {
  std::array<int16_t, 3> c;
  for (int i = 0; i < 3; ++i) {
    const double x = params_.counts_per_g * v_g[i] + params_.noise_lsb[i] * rng_.normal();
    const double r = std::floor(x + 0.5);
    c[i] = static_cast<int16_t>(std::clamp(r, static_cast<double>(params_.count_min),
                                           static_cast<double>(params_.count_max)));
  }
  return c;
}

std::pair<double, double> SensorSimulator::read_thermometers(double temp_c) {
  const double half = 0.5 * params_.thermo_gradient_c;
  const double lo = temp_c - half + params_.thermo_noise_c * rng_.normal();
  const double hi = temp_c + half + params_.thermo_noise_c * rng_.normal();
  return {quantise_temp(lo, params_.thermo_resolution_c),
          quantise_temp(hi, params_.thermo_resolution_c)};
}

RawSample SensorSimulator::sample(const Eigen::RowVector3d& f_sensor_g, double temp_c) {
  RawSample s;
  s.counts = quantise(output_g(f_sensor_g, temp_c, wander_g(time_s())));
  ++samples_;
  std::tie(s.temp_lo_c, s.temp_hi_c) = read_thermometers(temp_c);
  return s;
}

Bin SensorSimulator::bin(const Eigen::RowVector3d& f_sensor_g, double temp_c, int n) {
  const Eigen::RowVector3d wander = wander_g(time_s() + 0.5 * n / params_.sample_rate_hz);
  const Eigen::RowVector3d v = output_g(f_sensor_g, temp_c, wander);
  return binned(n, temp_c, [&](int) { return v; });
}

Bin SensorSimulator::bin_varying(const std::function<Eigen::RowVector3d(int)>& f_at_sample,
                                 double temp_c, int n) {
  const Eigen::RowVector3d wander = wander_g(time_s() + 0.5 * n / params_.sample_rate_hz);
  return binned(n, temp_c, [&](int k) { return output_g(f_at_sample(k), temp_c, wander); });
}

Bin SensorSimulator::binned(int n, double temp_c,
                            const std::function<Eigen::RowVector3d(int)>& v_at_sample) {
  PLUMB_CHECK(n >= 1 && n <= 16383);
  BinAccumulator acc(params_.counts_per_g);
  for (int k = 0; k < n; ++k) acc.add_counts(quantise(v_at_sample(k)));
  samples_ += n;
  const int n_temps = std::max(
      1, static_cast<int>(std::lround(n * params_.thermo_rate_hz / params_.sample_rate_hz)));
  for (int k = 0; k < n_temps; ++k) {
    const auto [lo, hi] = read_thermometers(temp_c);
    acc.add_temps(lo, hi);
  }
  return acc.finish();
}

}  // namespace plumb::sim
