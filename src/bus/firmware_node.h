// FirmwareSimNode: a SimNode that runs the node firmware (the host build, firmware::HostNode)
// with a simulated MMA8453Q unit (sim::SensorSimulator) as its accelerometer.
//
// The scene is a node at rest: a fixed attitude drawn from the seed (the specific force in the
// sensor frame is a random unit vector, in g) and a chip temperature that drifts slowly
// (20 °C + 0.5 °C · sin(2π t / 600 s)); the thermometers read it ± half the unit's gradient.
// Every bin the firmware closes is reported with the simulated time it closed, as the ground
// truth against which tests and benchmarks check what reaches storage.
//
//   FirmwareNodeOptions o; o.address = 3; o.seed = 42;
//   o.on_bin = [](uint8_t node, const protocol::Bin& b, double t_s) { ... };
//   auto node = make_firmware_node(o);          // a SimNode for SimBus
#pragma once

#include <cstdint>
#include <functional>
#include <memory>

#include "bus/sim_bus.h"
#include "protocol/wire.h"

namespace plumb::bus {

struct FirmwareNodeOptions {
  uint8_t address = 1;
  uint64_t seed = 1;  // attitude, sensor unit and noise
  int baud = 115200;
  // Samples per bin (ODR 800 Hz): 80 = 10 bins per second, the firmware's default.
  uint16_t bin_samples = 80;
  // Simulated time the node is powered on (it is off the bus before): nodes powered at
  // different times close their bins at different phases, as on a real bus.
  double power_on_s = 0;
  // Called for every bin the firmware closes: node, bin, simulated time it closed (s).
  std::function<void(uint8_t, const protocol::Bin&, double)> on_bin;
};

std::unique_ptr<SimNode> make_firmware_node(const FirmwareNodeOptions& options);

}  // namespace plumb::bus
