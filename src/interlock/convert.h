// The host side of the node's horizon interlock: a calibration and a limit in, the node's
// configuration record out (docs/interlock.md).
//
// The tube node decides above/below from its own bins with the integer arithmetic of
// firmware/app/interlock.h. This module builds the InterlockConfig it applies: the affine
// part of a sensor::Calibration (pre-scaling, Eq. 3's A and d) and its linear thermal term
// (Eq. 17) folded into count offsets o, a matrix M and their temperature slopes ȯ, Ṁ, with
// the per-axis tables of Eqs. 8–12 reduced to their straight-line part (table_line; the node
// has neither the flash nor the RAM for the tables: their cost is measured by interlock_bench),
// plus the optical axis in the sensor frame and the limit with hysteresis.
//
//   Result<sensor::Calibration> cal = sensor::parse_calibration_json(text);
//   InterlockOptions opt;  opt.limit_rad = 10 * units::kDeg;  opt.hysteresis_rad = ...;
//   Result<Conversion> c = make_interlock_config(*cal, optical_axis_in_sensor(model), opt);
//   firmware::interlock_encode(c->config, record);   // 130 bytes for EEPROM
//
// Units: the node sees 10-bit counts on the wire scale (protocol::counts_per_g: 256 per g on
// ±2 g). A calibration fitted in g at the node's nominal scale (what the DAQ feeds it: counts /
// counts_per_g) or in those counts converts; one fitted in any other units does not.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "core/status.h"
#include "firmware/app/interlock.h"
#include "mount/model.h"
#include "sensor/calibration.h"

namespace plumb::interlock {

// The optical axis in the tube sensor's frame (row vector, unit): the first row of the tube
// attitude A of Eq. 24, so that for a calibrated reading a = u·A (u the vertical in the optical
// frame, Eq. 19, 24, 28) a·ô = u_x = sin h (Eq. 50). The tube flexure term (TF) is neglected:
// it turns the sensor by tf·cos h about a horizontal axis, i.e. shifts the altitude by up to
// |tf| (add it to the margin).
Eigen::RowVector3d optical_axis_in_sensor(const mount::MountModel& model);

struct InterlockOptions {
  double limit_rad = 0;       // lowest allowed altitude of the optical axis, radians
  double margin_rad = 0;      // added to the limit: the node trips below limit + margin
  double hysteresis_rad = 0;  // ≥ 0: after a trip, "go" again only above limit + margin + this
  // |a| must lie within 1 ± norm_tolerance g, else "stop" (moving or broken); in (0, 0.5].
  double norm_tolerance = 0.1;
  uint8_t range_code = 0;  // protocol::RangeCode of the node's samples (kRange2g)
  // Counts per unit of the calibration's raw readings; 0: infer from its pre-scaling
  // (≈ 1: g at the nominal scale → counts_per_g; ≈ counts_per_g: wire counts → 1).
  double counts_per_raw_unit = 0;
  // Keep only the diagonal of the thermal matrix (a thermal gain per axis).
  bool per_axis_thermal = false;
};

struct Conversion {
  firmware::InterlockConfig config;
  double counts_per_raw_unit = 0;  // as used
  std::vector<std::string> notes;  // what was dropped (tables, the thermal cross terms)
};

// kInvalidInput, naming the option or the calibration field, when: the limit or hysteresis is
// out of range; the optical axis is not a unit vector; the calibration's raw units are not
// the node's (pre-scaling neither ≈ 1 nor ≈ counts_per_g); or a coefficient would not fit its
// integer field over the full ±range and −40…125 °C (offsets beyond 1024 counts, a matrix
// beyond 4 in units of 1/counts_per_g).
Result<Conversion> make_interlock_config(const sensor::Calibration& cal,
                                         const Eigen::RowVector3d& optical_axis_sensor,
                                         const InterlockOptions& options);

// The straight line c0 + c1·t nearest (least squares, t uniform in [−1, 1]) to the per-axis
// table of `axis` (Eqs. 8–12); zero without tables. The node keeps this part of the tables: it
// folds into its matrix and offsets (the rest, the fine structure, is what it loses).
struct TableLine {
  double offset = 0;  // c0, in the table's output units (≈ g)
  double slope = 0;   // c1, per unit of t
};
TableLine table_line(const sensor::Calibration& cal, int axis);

// The calibration the node applies, in floating point: `cal` with each table replaced by its
// straight-line part (the same pre-scaling, affine step, thermal term and gravity scale; no
// uncertainties). What the node's integer arithmetic must reproduce to well under 1″.
sensor::Calibration affine_subset(const sensor::Calibration& cal);

// The bin the node would close for a static reading: n samples whose mean is `counts` (wire
// counts, rounded to integer sums) and both thermometers at temp_c.
firmware::InterlockBin make_bin(const Eigen::RowVector3d& counts, int n, double temp_c,
                                uint8_t range_code);

// The altitude the node's arithmetic implies, radians: asin(p / |a|) from its reading.
double reading_altitude_rad(const firmware::InterlockReading& r);
// The specific force the node computed, g.
Eigen::RowVector3d reading_force_g(const firmware::InterlockReading& r);

}  // namespace plumb::interlock
