// The geometry of the single-axis rig (paper Sec. 3.2.1): the four attitudes of the holder.
//
// The unit sits on a polyhedral holder in one of four attitudes; in attitude k the shaft's
// direction in the sensor frame (the normal of the circle the readings draw, Eq. 13) is near
//   (1, 1, 1)/√3, (1, −1, −1)/√3, (−1, 1, −1)/√3, (−1, −1, 1)/√3   (k = 1..4),
// so that every circle crosses every coordinate plane twice. The campaign asks the operator
// for attitude k (campaign/plans.h, circles_plan); the simulated rig (sim::SingleAxisRig)
// mounts the unit near these normals.
#pragma once

#include <Eigen/Core>
#include <array>

namespace plumb::rig {

// The ideal circle normals of the four attitudes, run 1..4 → index 0..3 (unit row vectors).
std::array<Eigen::RowVector3d, 4> holder_normals();

}  // namespace plumb::rig
