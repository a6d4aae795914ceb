// One mount campaign as the self-calibration fit reads it: the two sensor files of `plumb
// campaign mount` (docs/formats.md, "Mount campaign") joined row by row.
//
//   Result<NodeFile> tube = parse_node_file(text_of_tube_file, "m-node11.csv");
//   Result<NodeFile> hour = parse_node_file(text_of_hour_file, "m-node12.csv");
//   Result<MountCampaign> c = join_campaign(tube.value(), hour.value());
//
// Pure functions of the files' text (the programs read the files): a malformed file is refused
// with the file and line (a missing column, a number that is not finite, a row of another kind),
// and two files of different campaigns (their '# plan:' lines differ) are refused naming both.
#pragma once

#include <Eigen/Core>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"
#include "sensor/calibration.h"
#include "sensor/fit.h"

namespace plumb::selfcal {

enum class PoseKind { kDwell, kTauSweep, kDecSweep, kTransit };
// "dwell", "tau_sweep", "dec_sweep", "transit": the campaign file's `kind` column.
const char* pose_kind_name(PoseKind kind);

// One row of one sensor's file: one static bin at one plan step.
struct NodeRow {
  int point = 0;  // the plan step
  PoseKind kind = PoseKind::kDwell;
  int group = 0, index = 0, side = 0;
  double cmd_tau_rad = 0, cmd_delta_rad = 0;        // commanded mechanical angles, radians
  bool solve = false;                               // the tour asked for a plate solve here
  bool has_solved = false;                          // and ha_deg, dec_deg hold one
  double solved_tau_rad = 0, solved_delta_rad = 0;  // mechanical, radians
  sensor::Reading reading;                          // the bin (raw units, its sem, temperature)
  // Simulation only (the gx..gz and true_*_deg columns): the true specific force in the
  // sensor's frame (g) and the true mechanical angles.
  bool has_truth = false;
  Eigen::RowVector3d truth_g = Eigen::RowVector3d::Zero();
  double true_tau_rad = std::numeric_limits<double>::quiet_NaN();
  double true_delta_rad = std::numeric_limits<double>::quiet_NaN();
  int line = 0;  // of the file, for messages
};

struct NodeFile {
  std::string path;
  std::string plan;                                          // the '# plan:' line's signature
  double latitude_rad = 0;                                   // its lat= field
  sensor::SensorType sensor = sensor::SensorType::kUnknown;  // its '# sensor:' line
  std::vector<NodeRow> rows;
};

// kInvalidInput "PATH:LINE: ..." (or "PATH: ...") when the text is not a mount campaign file:
// no '# plan: mount ...' line (another campaign's file), a missing column, an empty or
// non-finite number, an unknown kind.
Result<NodeFile> parse_node_file(std::string_view text, const std::string& path);

// A static pose of the campaign with both sensors' bins.
struct PoseRow {
  NodeRow tube;  // its plan fields (point, kind, ...) are the pose's
  sensor::Reading hour;
  bool hour_has_truth = false;
  Eigen::RowVector3d hour_truth_g = Eigen::RowVector3d::Zero();
};

struct MountCampaign {
  std::string plan;
  double latitude_rad = 0;
  sensor::SensorType tube_sensor = sensor::SensorType::kUnknown;
  sensor::SensorType hour_sensor = sensor::SensorType::kUnknown;
  std::vector<PoseRow> rows;         // in plan order, points measured by both sensors
  int tube_only = 0, hour_only = 0;  // points one file has and the other lacks (a run cut short)
};

// The two files of one campaign: refused (naming both files) when their plans differ or a
// point's plan fields disagree; points that only one file has are counted, not used.
Result<MountCampaign> join_campaign(const NodeFile& tube, const NodeFile& hour);

}  // namespace plumb::selfcal
