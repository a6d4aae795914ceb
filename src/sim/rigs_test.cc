#include "sim/rigs.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <numbers>

#include "rig/mesh.h"
#include "rig/single_axis.h"

namespace plumb::sim {
namespace {

// Total-least-squares plane n·p = C with |n| = 1 (Eqs. 13–14): the normal is the direction of
// least variance about the centroid.
struct Plane {
  Eigen::RowVector3d n;
  double c;
  double rms;
};

Plane fit_plane(const std::vector<Eigen::RowVector3d>& p) {
  Eigen::RowVector3d centroid = Eigen::RowVector3d::Zero();
  for (const auto& x : p) centroid += x;
  centroid /= p.size();
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& x : p) cov += (x - centroid).transpose() * (x - centroid);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  Plane plane;
  plane.n = es.eigenvectors().col(0).transpose();
  plane.c = plane.n.dot(centroid);
  if (plane.c < 0) {
    plane.n = -plane.n;
    plane.c = -plane.c;
  }
  plane.rms = std::sqrt(std::max(0.0, es.eigenvalues()[0]) / p.size());
  return plane;
}

TEST(TwoAxisRig, PerfectRigReachesTheMeshAndImperfectOneIsSlightlyOff) {
  TwoAxisRigParams perfect{0.0, 0.0, 0.0, 0.0};
  TwoAxisRig ideal(perfect, 1);
  const auto mesh = rig::fibonacci_sphere(300);
  for (const auto& p : ideal.scan(mesh, 1.0002)) {
    EXPECT_LT((p.f_sensor_g - 1.0002 * p.commanded).norm(), 1e-12);
  }
  TwoAxisRig rig({}, 1);
  double max_angle = 0.0, sum = 0.0;
  for (const auto& p : rig.scan(mesh, 1.0)) {
    EXPECT_NEAR(p.f_sensor_g.norm(), 1.0, 1e-12);
    // Rigid motion: the truth is a fixed rotation (the mount) of the reached direction.
    const double angle = std::acos(std::clamp(p.f_sensor_g.dot(p.commanded), -1.0, 1.0));
    max_angle = std::max(max_angle, angle);
    sum += angle;
  }
  // Mounting 1e-2 rad per axis dominates: off by ~0.01–0.05 rad, never exactly on the mesh.
  EXPECT_GT(sum / mesh.size(), 1e-3);
  EXPECT_LT(max_angle, 0.08);
}

TEST(TwoAxisRig, DeterministicForASeed) {
  TwoAxisRig a({}, 9), b({}, 9), c({}, 10);
  const auto mesh = rig::fibonacci_sphere(20);
  const auto pa = a.scan(mesh, 1.0), pb = b.scan(mesh, 1.0), pc = c.scan(mesh, 1.0);
  for (size_t k = 0; k < mesh.size(); ++k) {
    EXPECT_EQ(pa[k].f_sensor_g, pb[k].f_sensor_g);
    EXPECT_NE(pa[k].f_sensor_g, pc[k].f_sensor_g);
  }
}

TEST(SingleAxisRig, FourNormalsNearTheCubeDiagonalsAndPlanarCircles) {
  SingleAxisRig rig({}, 4);
  const auto nominal = rig::holder_normals();
  const double gamma = 0.9999;
  for (int run = 1; run <= 4; ++run) {
    const Eigen::RowVector3d n = rig.normal(run);
    EXPECT_NEAR(n.norm(), 1.0, 1e-12);
    // Within a few mounting errors of (±1, ±1, ±1)/√3.
    EXPECT_GT(std::abs(n.dot(nominal[run - 1])), std::cos(0.1));
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(std::abs(n[i]), 1 / std::sqrt(3.0), 0.1);

    std::vector<Eigen::RowVector3d> points;
    for (const auto& p : rig.run(run, 360, gamma)) {
      EXPECT_NEAR(p.f_sensor_g.norm(), gamma, 1e-12);
      points.push_back(p.f_sensor_g);
    }
    const Plane plane = fit_plane(points);
    // Planar to the wobble (2e-5 rad): far below the binned noise of 2e-4.
    EXPECT_LT(plane.rms, 3e-5) << "run " << run;
    EXPECT_GT(std::abs(plane.n.dot(n)), 1.0 - 1e-8);
    // C = γ·sin ε: the cosine of the angle between the shaft and the vertical (Eq. 13–14).
    EXPECT_NEAR(plane.c, gamma * std::abs(std::sin(rig.tilt_rad(run))), 3e-5);
    EXPECT_GE(std::abs(rig.tilt_rad(run)), 0.009);
    EXPECT_LE(std::abs(rig.tilt_rad(run)), 0.035);
    // Near a great circle: where one channel crosses zero the other two are ≈ ±1/√2.
  }
  // Each attitude has its own tilt.
  EXPECT_NE(rig.tilt_rad(1), rig.tilt_rad(2));
}

TEST(SingleAxisRig, CirclesCoverTheNearZeroBandsOfEveryChannel) {
  SingleAxisRig rig({}, 5);
  int hits[3] = {0, 0, 0};
  for (int run = 1; run <= 4; ++run) {
    for (const auto& p : rig.run(run, 720, 1.0)) {
      for (int i = 0; i < 3; ++i) {
        if (std::abs(p.f_sensor_g[i]) >= 0.05) continue;
        ++hits[i];
        // The other two components are near ±1/√2.
        for (int j = 0; j < 3; ++j) {
          if (j == i) continue;
          EXPECT_NEAR(std::abs(p.f_sensor_g[j]), 1 / std::sqrt(2.0), 0.12);
        }
      }
    }
  }
  // Each circle crosses each coordinate plane twice: 8 crossings per channel.
  for (int i = 0; i < 3; ++i) EXPECT_GT(hits[i], 8 * 10);
}

TEST(SingleAxisRig, ShaftShiftFaultBreaksThePlane) {
  SingleAxisRigParams params;
  params.shift_run = 2;
  params.shift_rad = 0.005;
  SingleAxisRig rig(params, 4);
  for (int run = 1; run <= 4; ++run) {
    std::vector<Eigen::RowVector3d> points;
    int shifted = 0;
    for (const auto& p : rig.run(run, 400, 1.0)) {
      points.push_back(p.f_sensor_g);
      shifted += p.shifted;
    }
    const Plane plane = fit_plane(points);
    if (run == 2) {
      EXPECT_EQ(shifted, 200);
      // Two half circles 0.005 apart in C: RMS ≈ 0.0025 ≫ the 2e-4 noise.
      EXPECT_GT(plane.rms, 1e-3);
    } else {
      EXPECT_EQ(shifted, 0);
      EXPECT_LT(plane.rms, 3e-5);
    }
  }
}

TEST(HandheldStream, StaticPosesAreStillAndMovesAreNot) {
  const double gamma = 1.0001;
  HandheldStream hand({}, 12, gamma, 3);
  EXPECT_GT(hand.duration_s(), 12 * 2.5 + 11 * 0.8);
  EXPECT_LT(hand.duration_s(), 12 * 5.0 + 11 * 1.6);
  int static_runs = 0;
  bool was_static = false;
  Eigen::RowVector3d pose_f = Eigen::RowVector3d::Zero();
  double max_dev_moving = 0.0;
  for (double t = 0.0; t <= hand.duration_s(); t += 1.0 / 800) {
    const StreamState s = hand.at(t);
    if (s.is_static) {
      EXPECT_NEAR(s.f_sensor_g.norm(), gamma, 1e-12);
      if (!was_static) {
        ++static_runs;
        pose_f = s.f_sensor_g;
      }
      EXPECT_EQ(s.f_sensor_g, pose_f);
    } else {
      max_dev_moving = std::max(max_dev_moving, std::abs(s.f_sensor_g.norm() - gamma));
    }
    was_static = s.is_static;
  }
  EXPECT_EQ(static_runs, 12);
  EXPECT_GT(max_dev_moving, 0.02);
}

}  // namespace
}  // namespace plumb::sim
