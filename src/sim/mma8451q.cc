#include "sim/mma8451q.h"

#include <cmath>
#include <numbers>

#include "core/rotation.h"
#include "sim/random.h"

namespace plumb::sim {

double mma8451q_sample_noise_g(double odr_hz) {
  return kMma8451qNoiseDensityGPerRootHz * std::sqrt(kMma8451qBandwidthPerOdr * odr_hz);
}

SensorParams mma8451q_profile(uint64_t seed) {
  Rng rng(mix_seed(seed, 0x38343531 /* "8451" */));
  SensorParams p;
  p.counts_per_g = 4096.0;
  p.count_min = -8192;
  p.count_max = 8191;
  const double noise_lsb = mma8451q_sample_noise_g(p.sample_rate_hz) * p.counts_per_g;
  for (int i = 0; i < 3; ++i) {
    p.offset_g[i] = 17e-3 * rng.normal();
    p.offset_drift_g_per_k[i] = 0.15e-3 * rng.normal();
    p.scale(i, i) = 0.0264 * rng.normal();
    p.scale_drift_per_k(i, i) = 8e-5 * rng.normal();
    p.noise_lsb[i] = noise_lsb;
  }
  for (int i = 0; i < 3; ++i) {
    for (int j = i + 1; j < 3; ++j) p.scale(i, j) = p.scale(j, i) = 1e-3 * rng.normal();
  }
  p.misalignment = exp_so3(1e-3 * Eigen::Vector3d(rng.normal(), rng.normal(), rng.normal()));
  // The paper's non-linearity shape for its MMA8453Q at about its size: a quadratic and a cubic
  // with ~1e-3 g at 1 g, and three waves of 0.06-0.8 g wavelength with 3e-4 g amplitude.
  for (Nonlinearity& nl : p.nonlinearity) {
    nl.quadratic = 1e-3 * rng.normal();
    nl.cubic = 1e-3 * rng.normal();
    for (int k = 0; k < 3; ++k) {
      const double wavelength = 0.06 * std::pow(0.8 / 0.06, rng.uniform());
      nl.waves.push_back(
          {3e-4 * rng.uniform(0.5, 1.5), wavelength, 2 * std::numbers::pi * rng.uniform()});
    }
  }
  p.thermo_gradient_c = -0.11 + 0.01 * rng.normal();
  return p;
}

}  // namespace plumb::sim
