// Where the INDI driver gets plumb's live solution from, behind one small interface.
//
// A PositionSource yields, when asked, the latest pointing solution of the mount: the
// mechanical hour angle and declination from the sensors, the altitude, the solver's
// uncertainty and flag, and each sensor's raw and calibrated reading with its temperatures.
// Two sources exist:
//   - SimulatedSource (sim_source.h): the simulated telescope and the mount solver in-process,
//     no bus; its true position can be moved (a "slew"), for demos and tests;
//   - a bridge source, reading sensor nodes through `plumb bridge` (when src/daq provides the
//     client).
// The driver (indi_plumb) and its testable core (driver_core.h) depend only on this interface,
// so everything above it is tested with a scripted fake.
#pragma once

#include <string>
#include <vector>

#include "core/status.h"
#include "indi/sky.h"

namespace plumb::indi {

class LiveSolver;

// One sensor node's latest bin.
struct SensorSample {
  std::string role;                    // "tube" or "hour"
  int node = 0;                        // bus address of the node
  double raw_g[3] = {0, 0, 0};         // bin mean at the node's nominal scale, g (uncalibrated)
  double calibrated_g[3] = {0, 0, 0};  // after the calibration, units of local gravity
  double spread_g = 0;                 // RMS of the per-axis spreads of the raw samples, g
  int samples = 0;                     // samples in the bin (0: unknown; the solver then
                                       // takes the model's noise alone)
  double temp_lo_c = 0;                // thermometer below the chip, °C
  double temp_hi_c = 0;                // thermometer above the chip, °C
  double norm_error = 0;               // |calibrated| − 1: a calibration health figure
  double cal_fit_rms_g = 0;  // the calibration's own fit residual (its file's stats; 0: unknown)
  double time_unix_s = 0;    // when the bin was read, system clock, s since the Unix epoch
  int seq = -1;              // the node's bin sequence number (0..65535); -1: every read is
                             // a new bin (the in-process simulator)
};

// The solver's verdict on a reading (mirrors the `flag` column of `plumb pointing solve`).
enum class SolutionFlag { kOk, kAmbiguous, kOffStripe, kInconsistent, kNearPole, kNoData };

const char* solution_flag_name(SolutionFlag flag);

struct LiveSample {
  MechanicalAngles mech;       // from the solver
  HaDec pointing;              // observed hour angle and declination of the optical axis
  double alt_rad = 0;          // altitude of the optical axis from the sensors (Eq. 50)
  double sigma_rad = 0;        // 1σ pointing uncertainty of this solution, radians
  double residual_g = 0;       // RMS residual of the solve over the channels used, g
  double model_fit_rms_g = 0;  // the mount model's fit residual (its file's; 0: unknown)
  SolutionFlag flag = SolutionFlag::kNoData;
  std::vector<SensorSample> sensors;
  // When the tube bin was read: the system clock (the driver's `now`, without the client's
  // clock offset), seconds since the Unix epoch.
  double time_unix_s = 0;
};

class PositionSource {
 public:
  virtual ~PositionSource() = default;
  // The latest solution at wall-clock time `now_unix_s`, or why there is none (a node that
  // does not answer, a bridge that is down): the status message is shown to the INDI user.
  virtual Result<LiveSample> read(double now_unix_s) = 0;
  // One line for the log: what this source is ("simulator, seed 7", "bridge 127.0.0.1:7420").
  virtual std::string describe() const = 0;
  // The solver behind read(), for solving the mean of several bins (DriverCore's averaged
  // position); nullptr: this source's bins are not averaged.
  virtual const LiveSolver* live_solver() const { return nullptr; }
};

}  // namespace plumb::indi
