// Meshes of directions on the unit sphere: the points a sphere campaign visits (Sec. 3.1.1).
//
// The campaign planner turns them into gear angles of the two-axis rig (rig/two_axis.h); the
// simulated rig (sim/rigs.h) scans the same meshes.
//
//   for (const Eigen::RowVector3d& dir : rig::fibonacci_sphere(2000)) ...   // unit vectors
//
// Row vectors (docs/conventions.md), in whatever frame the caller gives them a meaning: for
// the two-axis rig the platform frame.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace plumb::rig {

// n near-uniform unit vectors (Fibonacci / golden-angle lattice), ordered from z = −1 to
// z = +1 along a spiral. Its Delaunay triangulation is a near-homogeneous triangle mesh: the
// nearest-neighbour distance is ≈ 0.89·√(8π / (√3·n)) (0.89 of an ideal hexagonal packing)
// with a spread of ~1.3 % RMS (measured for n = 2000 in mesh_test.cc). n ≥ 1.
std::vector<Eigen::RowVector3d> fibonacci_sphere(int n);

// The class-I geodesic (icosahedral) mesh of the given frequency ν ≥ 1: 10ν² + 2 unit
// vertices (ν = 32 gives 10242), each icosahedron face cut into ν² triangles and projected
// onto the sphere.
std::vector<Eigen::RowVector3d> geodesic_mesh(int frequency);

}  // namespace plumb::rig
