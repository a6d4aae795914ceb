// Where the INDI driver gets the sensors' bins from, behind one small interface.
//
// A PositionSource yields, when asked, the latest bin of the tube sensor node and of the
// hour-axis node (live::Bin: raw mean, spread, thermometers, seq and bin time), and says what
// they are solved with (live::Setup: the mount model and the calibrations). Everything after
// that (calibration, pairing, solution, horizon switch, average) is the live pipeline's
// (src/live), which DriverCore runs. Two sources exist:
//   - SimulatedSource (sim_source.h): the simulated telescope in-process, no bus; its true
//     position can be moved (a "slew"), for demos and tests;
//   - BridgeSource (bridge_source.h): sensor nodes read through `plumb bridge`.
// The driver (indi_plumb) and its testable core (driver_core.h) depend only on this interface,
// so everything above it is tested with a scripted fake.
#pragma once

#include <optional>
#include <string>

#include "core/status.h"
#include "live/pipeline.h"

namespace plumb::indi {

// The two nodes' latest bins, on the source's clock (the driver's system clock, s since the
// Unix epoch). The hour-axis bin is absent without a sensor or when its node did not answer.
struct SourceBins {
  live::Bin tube;
  std::optional<live::Bin> hour;
};

class PositionSource {
 public:
  virtual ~PositionSource() = default;
  // The latest bins at wall-clock time `now_unix_s`, or why there are none (a tube node that
  // does not answer, a bridge that is down): the status message is shown to the INDI user.
  virtual Result<SourceBins> read(double now_unix_s) = 0;
  // One line for the log: what this source is ("simulator, seed 7", "bridge 127.0.0.1:7420").
  virtual std::string describe() const = 0;
  // What its bins are solved with; the node numbers are those of its bins.
  virtual const live::Setup& setup() const = 0;
};

}  // namespace plumb::indi
