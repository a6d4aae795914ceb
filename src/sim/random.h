// A small, portable, deterministic random number generator for the simulator.
//
// std::normal_distribution is implementation-defined, so the same seed could give different
// data with another standard library. plumb's simulations must be reproducible from a seed
// (bit for bit within one build), so the simulator uses its own generator: xoshiro256**
// seeded through splitmix64, and Gaussian deviates by the Marsaglia polar method.
//
//   sim::Rng rng(sim::mix_seed(seed, 42));
//   double u = rng.uniform();     // [0, 1)
//   double n = rng.normal();      // mean 0, standard deviation 1
#pragma once

#include <cstdint>

namespace plumb::sim {

// Combines a seed with a stream label into a new, well-mixed seed (splitmix64 finaliser).
// Used to derive independent streams (unit parameters, rig imperfections, noise) from one
// user seed.
uint64_t mix_seed(uint64_t seed, uint64_t label);

class Rng {
 public:
  explicit Rng(uint64_t seed);

  uint64_t next_u64();
  // Uniform on [0, 1), 53 random bits.
  double uniform();
  // Uniform on [lo, hi).
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  // Standard normal deviate.
  double normal();
  // Uniform integer in [0, n), n > 0.
  uint64_t below(uint64_t n);

 private:
  uint64_t s_[4];
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace plumb::sim
