// The equatorial mount model of Mészáros et al. 2014, Sec. 4.2, with exact small rotations.
//
// A MountModel says what two calibrated accelerometers read when the mount stands at hour angle
// τ and declination δ: the tube sensor (#2) and, optionally, the hour-axis sensor (#1).
//
//   tube:  a  = v·G(φ)·H·Pt(τ)·X·Pd(δ)·T·F·A    (Eqs. 19, 24, 28; F = tube flexure, optional)
//   hour:  a1 = v·G(φ)·H·Pt(τ)·A1
//
// with v = (0, 0, 1), H = exp(a, b, c), X = exp(d, e, f), T = exp(g, h, i) the exact rotations
// of Eqs. 29-31, A and A1 the sensors' attitudes, and F = exp(tf · (ex × u)) a rotation about
// the horizontal axis normal to the optical axis (ex in the tube frame) by tf·cos h, with u the
// vertical in the tube frame: the tube sags under gravity by an angle proportional to the sine
// of the zenith distance (TPOINT's TF). All angles in radians; τ west positive, δ north
// positive, both over (−π, π] so that the two sides of the pier, (τ, δ) and (τ + π, π − δ),
// are distinct mechanical states that point the tube the same way.
// In the paper's terms: a = −g·R (Eq. 19) with R = G·P·A (Eq. 24) and P = H·Pt·X·Pd·T
// (Eq. 28); G, Pt, Pd are Eq. 25, Eq. 26, Eq. 27 (mount/rotation.h); H, X, T are Eq. 29,
// Eq. 30, Eq. 31.
//
//   MountModel m;  m.latitude_rad = 0.836;  m.terms[kTermB] = 2e-4;  m.tube_attitude = A;
//   Eigen::RowVector3d a = tube_reading(m, tau, delta);
//
// The model is produced by fit_pointing (mount/fit.h) and stored as versioned JSON
// (docs/formats.md, "Mount model file"); docs/pointing.md has the mathematics.
#pragma once

#include <Eigen/Core>
#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"

namespace plumb::mount {

// The misalignment terms, in the paper's letters (Eqs. 29-31) plus optional extras.
enum Term : int {
  kTermA,   // H: rotation about the mount's x axis (polar axis tilted east-west)
  kTermB,   // H: rotation about y (polar axis elevation error)
  kTermC,   // H: rotation about the polar axis
  kTermD,   // X: rotation about x after Pt (declination axis not perpendicular to the polar axis)
  kTermE,   // X: rotation about the declination axis (declination index)
  kTermF,   // X: rotation about the polar axis after Pt (hour-angle index)
  kTermG,   // T: roll of the tube about the optical axis
  kTermH,   // T: rotation about the declination axis (declination index, like e)
  kTermI,   // T: rotation about the tube's z axis (collimation)
  kTermTF,  // optional: tube flexure, sag angle tf·sin(zenith distance)
  kTermCount
};

struct TermInfo {
  const char* letter;   // the paper's letter, or the extra's short name
  const char* tpoint;   // the TPOINT term it corresponds to ("" where none)
  const char* meaning;  // one line for reports
  bool extra;           // not in the paper's model: selected explicitly
};
const TermInfo& term_info(int term);
// The term whose letter is `letter` ("a".."i", "tf"), or -1.
int term_from_letter(std::string_view letter);

// What the fit said about the model (informational: solve() needs none of it except noise_g).
struct ModelFitSummary {
  int observations = 0;
  int parameters = 0;
  double rms_g = 0;                // RMS residual per channel over all channels used, g
  double noise_g = 0;              // estimated per-channel noise, sqrt(RSS / (n − p)), g
  double bic = 0;                  // Bayesian information criterion of the fit
  std::vector<std::string> gauge;  // the unobservable combinations and how they were fixed
};

struct MountModel {
  static constexpr int kFormatVersion = 1;

  double latitude_rad = 0;                 // φ, geodetic latitude, north positive
  std::array<double, kTermCount> terms{};  // radians
  std::array<double, kTermCount> sigma{};  // 1σ of the terms, radians (0: fixed/unknown)
  std::array<bool, kTermCount> fitted{};   // whether the fit estimated the term
  // A of Eq. 24 (the paper's tube sensor: Eq. 34, orthonormalised).
  Eigen::Matrix3d tube_attitude = Eigen::Matrix3d::Identity();  // A, a rotation
  bool has_hour_sensor = false;
  Eigen::Matrix3d hour_attitude = Eigen::Matrix3d::Identity();  // A1, a rotation
  // Per-axis 1σ noise of one calibrated reading, g: what solve() weighs and tests against.
  double noise_g = 2.5e-4;
  ModelFitSummary fit;

  Eigen::Matrix3d H() const;  // exp(a, b, c), Eq. 29
  Eigen::Matrix3d X() const;  // exp(d, e, f), Eq. 30
  Eigen::Matrix3d T() const;  // exp(g, h, i), Eq. 31
};

// u' = v·G·H: the local vertical in the frame of the (misaligned) polar axis; for H = I it is
// Eq. 37, −g·G = (cos φ, 0, sin φ).
Eigen::RowVector3d vertical_in_mount(const MountModel& m);
// v·G·H·Pt(τ)·X·Pd(δ)·T = −g·G·P (P of Eq. 28): the vertical in the optical frame, whose x axis
// is the optical axis.
Eigen::RowVector3d vertical_in_optical_frame(const MountModel& m, double tau_rad, double delta_rad);
// F of the tube flexure term for the vertical u in the optical frame (identity when tf = 0).
Eigen::Matrix3d flexure_rotation(double tf_rad, const Eigen::RowVector3d& u);
// The tube sensor's ideal calibrated reading, g (unit vector): Eq. 19 with R of Eq. 24 (and
// the flexure F); for the ideal mount with A = I it is Eq. 45.
Eigen::RowVector3d tube_reading(const MountModel& m, double tau_rad, double delta_rad);
// The hour-axis sensor's ideal calibrated reading, g (unit vector). Needs has_hour_sensor.
Eigen::RowVector3d hour_reading(const MountModel& m, double tau_rad);
// Altitude of the optical axis, radians: Eq. 50 generalised, sin h = (v·G·H·Pt·X·Pd·T)_x.
double altitude(const MountModel& m, double tau_rad, double delta_rad);

// The model file (docs/formats.md, "Mount model file"): versioned JSON.
std::string model_to_json(const MountModel& m);
// kInvalidInput naming the key (or "byte N" for malformed JSON) and what to do.
Result<MountModel> parse_model_json(std::string_view text);

}  // namespace plumb::mount
