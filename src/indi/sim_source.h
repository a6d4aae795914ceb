// A simulated telescope as a PositionSource, in-process and without a bus: for `indi_plumb` in
// INDI's simulation mode, for demos and for the driver's tests.
//
// The mount stands still unless told to move (it does not track): set_target() starts a
// "slew" in which each mechanical axis turns towards its target at a fixed rate, as a real
// mount's motors would. read() advances the motion to the wall-clock time it is given and
// answers with what the sensors see at the true position.
//
//   SimulatedSource sim(SimulatedSource::Options{});
//   sim.set_target({.ha_rad = 0.5, .dec_rad = 0.3}, /*flipped=*/false, now);
//   ... sim.read(now + 10) ...   // moving, then there
//   sim.truth(now + 10);          // the true mechanical angles, for tests
#pragma once

#include <cstdint>
#include <string>

#include "indi/source.h"

namespace plumb::indi {

class SimulatedSource : public PositionSource {
 public:
  struct Options {
    double latitude_rad = 47.9 * 0.0174532925199432958;  // the mount's (paper: 47.9°)
    double slew_rate_rad_s = 5.0 * 0.0174532925199432958;
    MechanicalAngles start{0.0, 0.0};  // mechanical angles at start
    uint64_t seed = 1;
  };

  explicit SimulatedSource(const Options& options);

  // Starts a move to the sky hour angle / declination (radians, west positive) on the normal
  // side (|δ_mech| ≤ 90°) or on the flipped side of the pier. Returns the mechanical target.
  MechanicalAngles set_target(const HaDec& sky, bool flipped, double now_unix_s);
  // Stops at the current position.
  void stop(double now_unix_s);
  // Degrees per second of each axis; must be > 0.
  void set_slew_rate(double rate_rad_s);

  // True mechanical position at `now_unix_s` (advances the motion).
  MechanicalAngles truth(double now_unix_s);
  bool moving(double now_unix_s);

  Result<LiveSample> read(double now_unix_s) override;
  std::string describe() const override;

 private:
  void advance(double now_unix_s);

  Options options_;
  MechanicalAngles position_;
  MechanicalAngles target_;
  double last_time_s_ = -1;  // no time seen yet
};

}  // namespace plumb::indi
