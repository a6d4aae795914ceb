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

// A channel non-linearity whose first-order, affine-detrended contribution to the variance of
// |r| − 1 is `target_variance`.
Nonlinearity random_nonlinearity(Rng& rng, double target_variance) {
  Nonlinearity smooth;
  smooth.quadratic = rng.normal();
  smooth.cubic = rng.normal();
  smooth = scaled(smooth, std::sqrt(kSmoothFraction * target_variance /
                                    radial_variance(smooth, /*detrend=*/true)));

  Nonlinearity fine;
  constexpr int kWaves = 10;
  constexpr double kShortest = 0.06, kLongest = 0.8;  // g
  for (int k = 0; k < kWaves; ++k) {
    const double wavelength = kShortest * std::pow(kLongest / kShortest, k / (kWaves - 1.0));
    fine.waves.push_back({std::sqrt(wavelength) * rng.uniform(0.5, 1.5), wavelength,
                          rng.uniform(0.0, 2.0 * std::numbers::pi)});
  }
  fine = scaled(fine, std::sqrt((1.0 - kSmoothFraction) * target_variance /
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
    nl = random_nonlinearity(rng, nl_target);
    nl_raw_variance += radial_variance(nl, /*detrend=*/false);
  }

  // Offsets take up the rest of the raw variance of |r| − 1: to first order
  // E[(u·o)²] = |o|²/3. Cross terms with the non-linearity and second-order terms move the
  // result by up to ±15 %, so the magnitude is then solved for on a measured sphere.
  const double rest = kRawRms * kRawRms - quadratic_form_variance(p.scale) - nl_raw_variance;
  PLUMB_CHECK(rest > 0);
  const Eigen::RowVector3d direction = random_direction(rng);
  p.offset_g = raw_rms_offset(p, direction, std::sqrt(3.0 * rest)) * direction;

  // Thermal drift: half of (13e-5 /K)² in offsets, half in gains.
  const double half_thermal = 0.5 * kThermalPerK * kThermalPerK;
  p.offset_drift_g_per_k = std::sqrt(3.0 * half_thermal) * random_direction(rng);
  const Eigen::Matrix3d ds = random_symmetric(rng, 0.5);
  p.scale_drift_per_k = ds * std::sqrt(half_thermal / quadratic_form_variance(ds));

  for (int i = 0; i < 3; ++i) p.noise_lsb[i] = 0.98 * (1.0 + 0.03 * rng.uniform(-1.0, 1.0));
  p.thermo_gradient_c = -0.11 + 0.01 * rng.normal();
  return p;
}

void BinAccumulator::add_counts(const std::array<int16_t, 3>& counts) {
  PLUMB_CHECK(n_ < 16383);
  for (int i = 0; i < 3; ++i) {
    sum_[i] += counts[i];
    sumsq_[i] += static_cast<uint32_t>(counts[i] * counts[i]);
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
    : params_(std::move(params)), rng_(noise_seed) {}

Eigen::RowVector3d SensorSimulator::expected_g(const Eigen::RowVector3d& f_sensor_g,
                                               double temp_c) const {
  const double dt = temp_c - params_.reference_temp_c;
  const Eigen::Matrix3d gain =
      Eigen::Matrix3d::Identity() + params_.scale + dt * params_.scale_drift_per_k;
  const Eigen::RowVector3d w = f_sensor_g * params_.misalignment * gain + params_.offset_g +
                               dt * params_.offset_drift_g_per_k;
  Eigen::RowVector3d v;
  for (int i = 0; i < 3; ++i) v[i] = w[i] + params_.nonlinearity[i](w[i]);
  return v;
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
  s.counts = quantise(expected_g(f_sensor_g, temp_c));
  std::tie(s.temp_lo_c, s.temp_hi_c) = read_thermometers(temp_c);
  return s;
}

Bin SensorSimulator::bin(const Eigen::RowVector3d& f_sensor_g, double temp_c, int n) {
  const Eigen::RowVector3d v = expected_g(f_sensor_g, temp_c);
  return binned(n, temp_c, [&](int) { return v; });
}

Bin SensorSimulator::bin_varying(const std::function<Eigen::RowVector3d(int)>& f_at_sample,
                                 double temp_c, int n) {
  return binned(n, temp_c, [&](int k) { return expected_g(f_at_sample(k), temp_c); });
}

Bin SensorSimulator::binned(int n, double temp_c,
                            const std::function<Eigen::RowVector3d(int)>& v_at_sample) {
  PLUMB_CHECK(n >= 1 && n <= 16383);
  BinAccumulator acc(params_.counts_per_g);
  for (int k = 0; k < n; ++k) acc.add_counts(quantise(v_at_sample(k)));
  const int n_temps = std::max(
      1, static_cast<int>(std::lround(n * params_.thermo_rate_hz / params_.sample_rate_hz)));
  for (int k = 0; k < n_temps; ++k) {
    const auto [lo, hi] = read_thermometers(temp_c);
    acc.add_temps(lo, hi);
  }
  return acc.finish();
}

}  // namespace plumb::sim
