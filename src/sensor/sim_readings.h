// Simulated rig tables (sim::simulate) as calibration readings, for the tests and benchmarks of
// this module, which link plumb_sim; the library itself does not depend on the simulator.
//
//   std::vector<Reading> sphere = sim_readings(simulation.data, false);
//   std::vector<Reading> circles = sim_readings(circle_simulation.data, true);  // with run ids
#pragma once

#include <vector>

#include "sensor/fit.h"
#include "sim/simulate.h"

namespace plumb::sensor {

// One Reading per row of a sphere or circles table (columns x,y,z, sx,sy,sz, n, temp, and run
// for circles; docs/formats.md), through bin_reading.
inline std::vector<Reading> sim_readings(const sim::Table& t, bool circles) {
  std::vector<Reading> out;
  for (size_t r = 0; r < t.rows.size(); ++r) {
    Reading g = bin_reading({t.at(r, "x"), t.at(r, "y"), t.at(r, "z")},
                            {t.at(r, "sx"), t.at(r, "sy"), t.at(r, "sz")},
                            static_cast<int>(t.at(r, "n")), t.at(r, "temp"));
    if (circles) g.run = static_cast<int>(t.at(r, "run"));
    out.push_back(g);
  }
  return out;
}

}  // namespace plumb::sensor
