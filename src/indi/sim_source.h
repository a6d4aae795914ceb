// A simulated telescope as a PositionSource, in-process and without a bus: for `indi_plumb` in
// INDI's simulation mode, for demos and for the driver's tests.
//
// The truth is sim::Telescope (src/sim/telescope.h): the paper's mount (Sec. 4.3) or a given
// model, two sensors with white noise on their calibrated readings. Its setup() is the true
// model (a perfectly fitted one) with identity calibrations, so what the live pipeline makes of
// the bins differs from the truth by the sensor noise only. The thermometers read a set
// ambient temperature. Every read() is a new, independent reading (a new bin, seq −1; or one per
// Options::bin_period_s, as indi_plumb's simulation mode has it), stamped with the time it was
// made, whose white noise is reported as one sample of spread noise_g: the setup's model has a
// noise_g of next to nothing, so that σ is the reading's own and a mean of n readings has σ/√n.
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
#include <optional>
#include <string>

#include "core/units.h"
#include "indi/sky.h"
#include "indi/source.h"
#include "mount/model.h"
#include "sim/telescope.h"

namespace plumb::indi {

class SimulatedSource : public PositionSource {
 public:
  struct Options {
    // The true mount; nullopt takes sim::paper_telescope() at `latitude_rad`.
    std::optional<mount::MountModel> model;
    double latitude_rad = 47.9 * units::kDeg;
    double noise_g = 2e-4;  // per-axis 1σ of one binned calibrated reading, g
    double ambient_c = 10;  // what both thermometers of both sensors read, °C
    double slew_rate_rad_s = 5.0 * units::kDeg;
    MechanicalAngles start{0.0, 0.0};  // mechanical angles at start
    uint64_t seed = 1;
    int tube_node = 1;  // node ids shown with the readings
    int hour_node = 2;
    // 0: every read() is a new reading. > 0: one reading per bin of this length (s of the
    // clock read() is given), as a node's ReadLatest answers: reads within one bin return
    // that bin again, with seq = the bin's number (floor(now / bin_period_s)) mod 65536.
    double bin_period_s = 0;
  };

  explicit SimulatedSource(const Options& options);

  // Starts a move that points the optical axis of the true (misaligned) mount at the observed
  // hour angle / declination `sky` (radians, west positive), on the normal side of the pier or
  // the flipped one. Returns the mechanical target, or kNotConverged next to the pole (then
  // nothing moves).
  Result<MechanicalAngles> set_target(const HaDec& sky, bool flipped, double now_unix_s);
  // Puts the mount where the optical axis points at `sky` at once (no slew): how the simulated
  // telescope follows another mount driver's reported position (docs/indi.md, "Simulation
  // mode"). Returns the mechanical angles, or kNotConverged next to the pole (nothing moves).
  Result<MechanicalAngles> place(const HaDec& sky, bool flipped, double now_unix_s);
  // Stops at the current position.
  void stop(double now_unix_s);
  // Degrees per second of each axis; must be > 0.
  void set_slew_rate(double rate_rad_s);

  // True mechanical position at `now_unix_s` (advances the motion).
  MechanicalAngles truth(double now_unix_s);
  // Where the true mount points then: observed hour angle and declination of the optical axis.
  HaDec true_pointing(double now_unix_s);
  const mount::MountModel& true_model() const { return telescope_.config().truth; }
  bool moving(double now_unix_s);

  Result<SourceBins> read(double now_unix_s) override;
  std::string describe() const override;
  const live::Setup& setup() const override { return setup_; }

 private:
  void advance(double now_unix_s);

  Options options_;
  sim::Telescope telescope_;
  live::Setup setup_;
  MechanicalAngles position_;
  MechanicalAngles target_;
  double last_time_s_ = -1;  // no time seen yet
  // With bin_period_s > 0: the bin read last and its number.
  std::optional<SourceBins> bin_;
  int64_t bin_number_ = 0;
};

}  // namespace plumb::indi
