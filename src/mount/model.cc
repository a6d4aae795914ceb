#include "mount/model.h"

#include <Eigen/Geometry>
#include <cmath>

#include "core/status.h"
#include "mount/rotation.h"

namespace plumb::mount {
namespace {

const TermInfo kTerms[kTermCount] = {
    {"a", "MA/IH", "polar axis tilted east-west (MA itself is invisible to accelerometers)", false},
    {"b", "ME", "polar axis elevation error", false},
    {"c", "", "rotation of the mount about its polar axis", false},
    {"d", "NP", "declination axis not perpendicular to the polar axis", false},
    {"e", "ID", "declination index error (before the declination axis)", false},
    {"f", "IH", "hour-angle index error", false},
    {"g", "", "roll of the tube about the optical axis", false},
    {"h", "ID", "declination index error (tube side)", false},
    {"i", "CH", "collimation error: optical axis not perpendicular to the declination axis", false},
    {"tf", "TF", "tube flexure, sag proportional to sin(zenith distance)", true},
};

}  // namespace

const TermInfo& term_info(int term) {
  PLUMB_CHECK(term >= 0 && term < kTermCount);
  return kTerms[term];
}

int term_from_letter(std::string_view letter) {
  for (int k = 0; k < kTermCount; ++k)
    if (letter == kTerms[k].letter) return k;
  return -1;
}

// H of Eq. 29, X of Eq. 30 and T of Eq. 31, as exact rotations (not their first-order forms),
// so that the model needs no small-angle bound such as Eq. 32.
Eigen::Matrix3d MountModel::H() const {
  return exp_so3(Eigen::Vector3d(terms[kTermA], terms[kTermB], terms[kTermC]));
}
Eigen::Matrix3d MountModel::X() const {
  return exp_so3(Eigen::Vector3d(terms[kTermD], terms[kTermE], terms[kTermF]));
}
Eigen::Matrix3d MountModel::T() const {
  return exp_so3(Eigen::Vector3d(terms[kTermG], terms[kTermH], terms[kTermI]));
}

// Eq. 37 (−g·G) followed by H.
Eigen::RowVector3d vertical_in_mount(const MountModel& m) {
  return kUp * latitude_matrix(m.latitude_rad) * m.H();
}

// −g·G·P with P = H·Pt·X·Pd·T of Eq. 28, exact (Eq. 33, its first-order expansion, is not used).
Eigen::RowVector3d vertical_in_optical_frame(const MountModel& m, double tau_rad,
                                             double delta_rad) {
  return vertical_in_mount(m) * hour_matrix(tau_rad) * m.X() * dec_matrix(delta_rad) * m.T();
}

Eigen::Matrix3d flexure_rotation(double tf_rad, const Eigen::RowVector3d& u) {
  if (tf_rad == 0) return Eigen::Matrix3d::Identity();
  const Eigen::Vector3d ex = Eigen::Vector3d::UnitX();
  return exp_so3(tf_rad * ex.cross(u.transpose()));
}

// Eq. 19, a = −g·R, with R = G·(Pt·Pd)·A of Eq. 24 generalised by Eq. 28 (and F). Eq. 23 is
// the same product in column form, a = Rᵀ·(−g).
Eigen::RowVector3d tube_reading(const MountModel& m, double tau_rad, double delta_rad) {
  const Eigen::RowVector3d u = vertical_in_optical_frame(m, tau_rad, delta_rad);
  return u * flexure_rotation(m.terms[kTermTF], u) * m.tube_attitude;
}

Eigen::RowVector3d hour_reading(const MountModel& m, double tau_rad) {
  PLUMB_CHECK(m.has_hour_sensor);
  return vertical_in_mount(m) * hour_matrix(tau_rad) * m.hour_attitude;
}

// Eq. 50 generalised: sin h = x component of the vertical in the optical frame.
double altitude(const MountModel& m, double tau_rad, double delta_rad) {
  const double s = vertical_in_optical_frame(m, tau_rad, delta_rad)(0);
  return std::asin(std::clamp(s, -1.0, 1.0));
}

}  // namespace plumb::mount
