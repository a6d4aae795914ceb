// Forwarding header, kept only until the daq tests (src/daq/daq_test_support.h) include
// simnode/sensor_node.h themselves: the simulated sensor nodes moved to src/simnode, so that
// bus depends on neither the firmware nor the simulator. plumb_bus does not link them; a
// program including this header links plumb_simnode. Do not include it in new code.
#pragma once

#include <memory>
#include <utility>

#include "core/status.h"
#include "simnode/sensor_node.h"

namespace plumb::bus {

using FirmwareNodeOptions = simnode::RestingNodeOptions;

inline std::unique_ptr<SimNode> make_firmware_node(const FirmwareNodeOptions& options) {
  Result<std::unique_ptr<SimNode>> node = simnode::make_resting_node(options);
  PLUMB_CHECK(node.ok());  // the host build cannot fail to start
  return std::move(node).value();
}

}  // namespace plumb::bus
