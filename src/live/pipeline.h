// The live pipeline: from the bins of the tube and hour-axis sensor nodes to a pointing
// solution per tube bin, with the horizon switch and the moving average. The one place where
// live readings are calibrated, paired, weighed, solved and averaged; `plumb daq --model` and
// indi_plumb only feed it bins and show what comes out.
//
//   live::Pipeline p({.model = model, .tube_node = 11, .hour_node = 12,
//                     .tube_cal = cal11, .hour_cal = cal12},
//                    {.average_window_s = 1, .horizon = {.limit_rad = 0.17}});
//   for each bin of node 11 or 12, in each node's order:
//     for (const live::Output& o : p.add(bin)) show(o);   // tube bins, oldest first
//   at the end: for (const live::Output& o : p.flush()) show(o);
//
// Steps, for each tube bin:
//  1. Calibration (live/reading.h): sensor::Calibration::apply at the chip temperature.
//  2. Pairing by bin time. The tube bin is solved with the hour-axis bin nearest to it in time,
//     if that one is within the pairing tolerance
//         |t_tube − t_hour| ≤ P_tube / 2 + t_err_tube + t_err_hour
//     (P: the tube's bin period; t_err: how well each bin's end time is known). Half a period
//     is the farthest the nearest bin of a node with the same period can be when it delivers
//     every bin; a farther one is from another time (a lost bin, a node that stopped), and the
//     tube bin is then solved alone: with the tube alone the solver says "ambiguous" unless the
//     two branches of Eq. 46 merge, but never mixes two positions of a moving mount. Hour bins
//     arrive in order, so the pairing is decided once an hour bin at or after t_tube − P_hour/2
//     has come (no nearer one can follow); until then the tube bin waits, at most
//     `hour_wait_periods` tube periods of arrival time (received_s), then it is solved with
//     what is there. flush() decides every waiting tube bin at once (indi_plumb reads both
//     nodes at each poll and flushes; `plumb daq` at its end).
//  3. De-duplication. A bin whose seq was seen already (ReadLatest answers with the same bin
//     until the node closes the next; a download repeated after a lost reply) is taken once:
//     a tube bin is solved once, an hour bin is averaged once even when several tube bins pair
//     with it.
//  4. The noise of the reading (mount::reading_noise_g): the bins' own white noise (spread/√n)
//     and the model's residual noise_g in quadrature; the model's alone when a bin's sample
//     count is unknown.
//  5. Solution (mount::Solver, Sec. 4.4): the tube and, when the model has one, the hour-axis
//     reading; its flag (mount::Flag) says whether it may be used.
//  6. Horizon switch (mount::HorizonLimit, Sec. 4.4, Eq. 50): the tube's altitude alone against
//     the limit with hysteresis and the slew margin, 3σ of this bin; every tube bin goes
//     through it as it comes, never through the average.
//  7. Average (mount::ReadingAverager): the mean of the last average_window_s of readings,
//     restarted when the mount moves, solved with the noise of the mean.
//
// Not thread-safe; cheap to copy.
#pragma once

#include <cstdint>
#include <deque>
#include <numbers>
#include <optional>
#include <vector>

#include "live/reading.h"
#include "mount/average.h"
#include "mount/horizon.h"
#include "mount/model.h"
#include "mount/solve.h"
#include "sensor/calibration.h"

namespace plumb::live {

// The longest averaging window, s. Longer windows mistake tracking for motion: the window's
// mean lags the newest reading by half the window at 15"/s, and beyond ~20 s (computed, for
// 4.5e-4 g bins) that lag passes the motion test's noise (mount/average.h).
inline constexpr double kMaxAverageWindowS = 10;

// What the readings are solved with.
struct Setup {
  mount::MountModel model = {};
  int tube_node = 0;
  int hour_node = 0;  // 0: none. Its bins are paired and reported even when the model has no
                      // hour-axis sensor, but solved with only when it has.
  sensor::Calibration tube_cal = {};
  std::optional<sensor::Calibration> hour_cal = {};  // nullopt: identity (readings in g)
};

struct HorizonOptions {
  double limit_rad = 0;                                  // lowest allowed altitude, radians
  double hysteresis_rad = 0.5 * std::numbers::pi / 180;  // ≥ 0
  double margin_rad = 0;  // ≥ 0, added to the limit (mount::slew_error_rad)
};

struct Options {
  double average_window_s = 1.0;  // 0 (off) .. kMaxAverageWindowS, on the bins' clock
  HorizonOptions horizon = {};
  // How long a tube bin waits for its hour bin, in tube bin periods of arrival time.
  double hour_wait_periods = 2;
};

struct Average {
  mount::ReadingAverage mean;  // of the window ending with this bin (count, t_mid_s, ...)
  mount::Solution solution;    // of the mean reading, with sqrt(mean.white_g² + noise_g²)
};

struct Output {
  Reading tube;
  std::optional<Reading> hour;  // the hour-axis bin paired with it by time, if any
  bool hour_used = false;       // solved with it (the model has an hour-axis sensor)
  double noise_g = 0;  // per-axis 1σ the solution was weighed with (0: the model's noise_g)
  mount::Solution solution;
  double alt_rad = 0;              // the tube's altitude, mount::Solver::altitude_from_tube
  bool below = false;              // the horizon switch after this bin: the limit is violated
  double trip_alt_rad = 0;         // the altitude below which it trips, with 3σ of this bin
  std::optional<Average> average;  // when averaging is on
};

class Pipeline {
 public:
  // The model's noise_g must be > 0 (mount::Solver); options within their ranges.
  Pipeline(Setup setup, const Options& options);

  // Whether add() would use this bin: a bin of the tube or hour node with a finite, non-zero
  // mean that is not a repeat of one taken already.
  bool takes(const Bin& bin) const;
  // Takes one bin (others are ignored) and returns the tube bins whose pairing is now decided,
  // solved, oldest first.
  std::vector<Output> add(const Bin& bin);
  // Decides every tube bin still waiting for an hour bin.
  std::vector<Output> flush();
  // The newest output, if any since the last reset().
  const std::optional<Output>& latest() const { return latest_; }

  // A new switch (not tripped) with these options.
  void set_horizon(const HorizonOptions& horizon);
  // A new, empty average with this window (0: off).
  void set_average_window(double window_s);
  // Forgets every bin (waiting, paired, seen, averaged) and the latest output; the horizon
  // switch keeps its state. For a front end whose source was down: what follows starts afresh.
  void reset();

  const Setup& setup() const { return setup_; }
  const mount::MountModel& model() const { return solver_.model(); }

 private:
  Output solve(const Reading& tube);
  const Reading* partner(const Reading& tube) const;
  std::vector<Output> decide(double now_s, bool all);

  Setup setup_;
  Options options_;
  mount::Solver solver_;
  mount::HorizonLimit horizon_;
  std::optional<mount::ReadingAverager> averager_;
  std::deque<Reading> waiting_;  // tube bins whose hour bin may still come, oldest first
  std::deque<Reading> hours_;    // the newest hour bins, oldest first
  std::optional<int64_t> last_tube_seq_;
  std::optional<int64_t> averaged_hour_seq_;  // the hour bin in the newest averaged reading
  std::optional<Output> latest_;
};

}  // namespace plumb::live
