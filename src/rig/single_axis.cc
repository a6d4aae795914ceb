#include "rig/single_axis.h"

#include <cmath>

namespace plumb::rig {

// The four holder attitudes, each shaft normal with |n_x|, |n_y|, |n_z| ≈ 1/√3 (Eq. 15).
std::array<Eigen::RowVector3d, 4> holder_normals() {
  const double s = 1.0 / std::sqrt(3.0);
  return {Eigen::RowVector3d(s, s, s), Eigen::RowVector3d(s, -s, -s), Eigen::RowVector3d(-s, s, -s),
          Eigen::RowVector3d(-s, -s, s)};
}

}  // namespace plumb::rig
