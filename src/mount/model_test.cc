#include "mount/model.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/units.h"
#include "mount/rotation.h"

namespace plumb::mount {
namespace {

using plumb::units::kPi;

// Finite difference of v·G·H·Pt·X·Pd·T with respect to one term, at zero.
Eigen::RowVector3d numeric_vector(double phi, double tau, double delta, int term) {
  MountModel plus, minus;
  plus.latitude_rad = minus.latitude_rad = phi;
  const double h = 1e-6;
  plus.terms[term] = h;
  minus.terms[term] = -h;
  return (vertical_in_optical_frame(plus, tau, delta) -
          vertical_in_optical_frame(minus, tau, delta)) /
         (2 * h);
}

// The first-order vectors derived by the product rule: inserting the generator skew(e_k) at
// the factor's place in v·G·Pt·Pd (Eq. 28 with H = X = T = I), e.g. d/da = v·G·skew(ex)·Pt·Pd.
Eigen::RowVector3d derived_vector(double phi, double tau, double delta, int term) {
  const Eigen::Matrix3d G = latitude_matrix(phi), Pt = hour_matrix(tau), Pd = dec_matrix(delta);
  const Eigen::Matrix3d k = skew(Eigen::Vector3d::Unit(term % 3));
  const Eigen::RowVector3d vg = kUp * G;
  if (term < 3) return vg * k * Pt * Pd;
  if (term < 6) return vg * Pt * k * Pd;
  return vg * Pt * Pd * k;
}

// Eq. 38 as printed (erratum 4: good test vectors, agreeing with the exact model to 1e-5).
Eigen::RowVector3d paper_eq38(double phi, double tau, double delta, const char* which) {
  const double cp = std::cos(phi), sp = std::sin(phi), ct = std::cos(tau), st = std::sin(tau),
               cd = std::cos(delta), sd = std::sin(delta);
  const std::string w = which;
  if (w == "0") return {cp * ct * cd + sp * sd, cp * st, -cp * ct * sd + sp * cd};
  if (w == "a") return {-sp * st * cd, sp * ct, sp * st * sd};
  if (w == "b") return {cp * sd - sp * ct * cd, -sp * st, cp * cd + sp * ct * sd};
  if (w == "c'") return {cp * st * cd, -cp * ct, -cp * st * sd};
  if (w == "d") return {-cp * st * sd, sp, -cp * st * cd};
  if (w == "e'") return {cp * ct * sd - sp * cd, 0, cp * ct * cd + sp * sd};
  if (w == "g") return {0, -cp * ct * sd + sp * cd, -cp * st};
  return {cp * st, -cp * ct * cd - sp * sd, 0};  // "i"
}

TEST(Model, IdealTubeReadingIsEq45) {
  MountModel m;
  m.latitude_rad = 0.83;
  for (double tau : {-2.5, -0.7, 0.0, 0.7, 2.0})
    for (double delta : {-1.2, 0.0, 0.4, 1.5, 2.4})
      EXPECT_LT((tube_reading(m, tau, delta) - paper_eq38(0.83, tau, delta, "0")).norm(), 1e-15);
}

TEST(Model, AltitudeIsSphericalTrigonometry) {
  // Independent check of the frames: sin h = sin φ sin δ + cos φ cos δ cos τ.
  MountModel m;
  m.latitude_rad = 0.836;
  for (double tau : {-3.0, -1.0, 0.0, 0.5, 2.2})
    for (double delta : {-1.0, 0.0, 0.9, 1.4}) {
      const double expected = std::asin(std::sin(0.836) * std::sin(delta) +
                                        std::cos(0.836) * std::cos(delta) * std::cos(tau));
      EXPECT_NEAR(altitude(m, tau, delta), expected, 1e-14);
    }
}

TEST(Model, BothSidesOfThePierPointTheSameWay) {
  MountModel m;
  m.latitude_rad = 0.836;
  m.terms = {3e-4, -2e-4, 0, 1e-4, 5e-4, 0, 0, 0, 2e-4, 0};
  for (double tau : {-2.0, 0.3, 1.0})
    for (double delta : {-0.5, 0.2, 1.3}) {
      // The optical axis in the local frame is the first column of G·H·Pt·X·Pd·T.
      auto axis = [&](double t, double d) {
        return Eigen::Vector3d((latitude_matrix(m.latitude_rad) * m.H() * hour_matrix(t) * m.X() *
                                dec_matrix(d) * m.T())
                                   .col(0));
      };
      const Eigen::Vector3d a1 = axis(tau, delta), a2 = axis(tau + kPi, kPi - delta);
      // Exactly the same for the ideal mount; misalignment makes the two differ by O(terms).
      EXPECT_LT((a1 - a2).norm(), 3e-3);
      // The tube is turned over: the readings of the two states differ.
      EXPECT_GT((tube_reading(m, tau, delta) - tube_reading(m, tau + kPi, kPi - delta)).norm(),
                0.1);
    }
  MountModel ideal;
  ideal.latitude_rad = 0.836;
  EXPECT_NEAR(altitude(ideal, 0.4, 0.3), altitude(ideal, 0.4 + kPi, kPi - 0.3), 1e-15);
}

TEST(Model, FirstOrderVectorsAgreeWithTheExactModelAndEq38) {
  // Erratum 4: at φ = 0.83, τ = 0.7, δ = 0.4 rad.
  const double phi = 0.83, tau = 0.7, delta = 0.4;
  const struct {
    int term;
    const char* paper;
  } cases[] = {{kTermA, "a"},  {kTermB, "b"},  {kTermC, "c'"}, {kTermF, "c'"}, {kTermD, "d"},
               {kTermE, "e'"}, {kTermH, "e'"}, {kTermG, "g"},  {kTermI, "i"}};
  for (const auto& c : cases) {
    const Eigen::RowVector3d fd = numeric_vector(phi, tau, delta, c.term);
    const Eigen::RowVector3d derived = derived_vector(phi, tau, delta, c.term);
    EXPECT_LT((fd - derived).norm(), 1e-9) << term_info(c.term).letter;
    EXPECT_LT((fd - paper_eq38(phi, tau, delta, c.paper)).norm(), 1e-5) << term_info(c.term).letter;
  }
}

TEST(Model, FirstOrderExpansionMatchesExactProductToSecondOrder) {
  const double phi = 0.83, tau = 0.7, delta = 0.4;
  MountModel m;
  m.latitude_rad = phi;
  m.terms = {-0.00091, 0.00019, 0.0003, -0.00011, 0.005, 0.0002, 0.00082, 0.00475, -0.0007, 0};
  MountModel ideal;
  ideal.latitude_rad = phi;
  Eigen::RowVector3d linear = vertical_in_optical_frame(ideal, tau, delta);
  for (int k = 0; k < 9; ++k) linear += m.terms[k] * derived_vector(phi, tau, delta, k);
  const double second_order = 1e-4;  // (sum of |terms|)² ≈ 1.2e-4
  EXPECT_LT((vertical_in_optical_frame(m, tau, delta) - linear).norm(), second_order);
  EXPECT_GT((vertical_in_optical_frame(m, tau, delta) - linear).norm(), 1e-7);
}

TEST(Model, VerticalRotationIsInvisible) {
  // Erratum 6: (a, b, c) ∝ (cos φ, 0, sin φ) changes no reading of either sensor.
  MountModel m, turned;
  m.latitude_rad = turned.latitude_rad = 0.836;
  m.has_hour_sensor = turned.has_hour_sensor = true;
  m.tube_attitude = turned.tube_attitude = exp_so3(Eigen::Vector3d(0.3, -1.0, 2.0));
  m.hour_attitude = turned.hour_attitude = exp_so3(Eigen::Vector3d(-0.2, 0.1, 0.4));
  const double eps = 0.01;
  turned.terms[kTermA] = eps * std::cos(0.836);
  turned.terms[kTermC] = eps * std::sin(0.836);
  for (double tau : {-2.0, 0.5, 1.7})
    for (double delta : {-0.3, 0.8}) {
      EXPECT_LT((tube_reading(m, tau, delta) - tube_reading(turned, tau, delta)).norm(), 1e-15);
      EXPECT_LT((hour_reading(m, tau) - hour_reading(turned, tau)).norm(), 1e-15);
    }
}

TEST(Model, FlexureTiltsTheReadingTowardTheOpticalAxisByTfCosH) {
  MountModel m;
  m.latitude_rad = 0.836;
  m.terms[kTermTF] = 1e-3;
  for (double tau : {-1.0, 0.2})
    for (double delta : {0.1, 0.9}) {
      const Eigen::RowVector3d u = vertical_in_optical_frame(m, tau, delta);
      const Eigen::RowVector3d change = tube_reading(m, tau, delta) - u;
      // a = u·F with F a rotation about ex × u by tf·cos h: change ≈ tf (ex − u sin h).
      const Eigen::RowVector3d expected = 1e-3 * (Eigen::RowVector3d::UnitX() - u * u(0));
      EXPECT_LT((change - expected).norm(), 1e-6);
    }
}

TEST(Model, HourSensorSeesOnlyTheHourAxis) {
  MountModel m;
  m.latitude_rad = 0.836;
  m.has_hour_sensor = true;
  // Ideal, A1 = I: a1 = (cos φ cos τ, cos φ sin τ, sin φ).
  const Eigen::RowVector3d a1 = hour_reading(m, 0.6);
  EXPECT_NEAR(a1(0), std::cos(0.836) * std::cos(0.6), 1e-15);
  EXPECT_NEAR(a1(1), std::cos(0.836) * std::sin(0.6), 1e-15);
  EXPECT_NEAR(a1(2), std::sin(0.836), 1e-15);
}

}  // namespace
}  // namespace plumb::mount
