// The physics of an MMA8451Q unit (NXP's 14-bit sibling of the paper's MMA8453Q) for
// sim::SensorSimulator, with its datasheet's figures (MMA8451Q data sheet, Rev. 10.3, 02/2017;
// docs/simulator.md, "The MMA8451Q"):
//
//   converter      14-bit two's complement, ±2 g: 4096 counts per g, [-8192, 8191]
//   white noise    99 µg/√Hz (low-noise mode, the driver's setting at ±2 g and ±4 g) over the
//                  output's bandwidth of ODR/2: 1.98 mg per 800 Hz sample, 8.1 LSB
//   offset         zero-g level ±17 mg (typical), drawn per axis with σ = 17 mg
//   offset drift   zero-g level change ±0.15 mg/°C (typical), per axis with σ = 0.15 mg/K
//   sensitivity    accuracy ±2.64 %, σ = 2.64 % on the diagonal; change ±0.008 %/°C,
//                  σ = 8e-5 /K; cross terms and misalignment of 1e-3
//   non-linearity  the datasheet gives none; the paper's measured shape for the MMA8453Q
//                  (the same family of transducer; Sec. 3.1.2): an affine-fit residual of
//                  ≈ 2e-3 g, from a quadratic, a cubic and three waves of 0.06–0.8 g
//
//   sim::SensorSimulator unit(sim::mma8451q_profile(seed), noise_seed);
//   sim::RawSample s = unit.sample(f_g, 21.0);   // 14-bit counts, as the virtual device takes
//
// Deterministic in `seed`; the thermometers are the paper profile's (two TMP117s).
#pragma once

#include <cstdint>

#include "sim/sensor.h"

namespace plumb::sim {

// The datasheet's white-noise density, g/√Hz, and the output bandwidth as a fraction of the
// output data rate.
constexpr double kMma8451qNoiseDensityGPerRootHz = 99e-6;
constexpr double kMma8451qBandwidthPerOdr = 0.5;

// The white noise of one sample at `odr_hz`, g (1.98e-3 at 800 Hz).
double mma8451q_sample_noise_g(double odr_hz);

SensorParams mma8451q_profile(uint64_t seed);

}  // namespace plumb::sim
