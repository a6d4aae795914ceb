#include "mount/optical_axis.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/units.h"
#include "mount/rotation.h"
#include "sim/telescope.h"

namespace plumb::mount {
namespace {

using plumb::units::kDeg;
using plumb::units::kPi;

TEST(PointingOf, IdealMountIsTheMechanicalAngles) {
  MountModel ideal;
  ideal.latitude_rad = 0.83;
  for (double tau : {-2.9, -1.0, 0.0, 0.7, 2.2}) {
    for (double delta : {-2.5, -1.2, 0.0, 0.4, 1.4, 2.0}) {
      const HaDec p = pointing_of(ideal, {tau, delta});
      // docs/conventions.md: the flipped side (τ, δ) points as (τ + π, π − δ).
      const bool flipped = std::abs(delta) > kPi / 2;
      const double ha = flipped ? tau + kPi : tau;
      const double dec = flipped ? (delta > 0 ? kPi - delta : -kPi - delta) : delta;
      EXPECT_NEAR(wrap_pi(p.ha_rad - ha) * std::cos(dec), 0, 1e-12);
      EXPECT_NEAR(p.dec_rad, dec, 1e-12);
    }
  }
}

// A second method: the altitude of the pointing by the spherical triangle at the model's
// latitude must be Eq. 50's altitude of the misaligned model.
TEST(PointingOf, AltitudeAgreesWithEquation50OfTheMisalignedModel) {
  const MountModel m = sim::paper_telescope().truth;
  ASSERT_NE(m.terms[kTermA], 0.0);
  const double phi = m.latitude_rad;
  for (double tau = -3.0; tau < 3.1; tau += 0.5) {
    for (double delta = -2.8; delta < 2.9; delta += 0.4) {
      const HaDec p = pointing_of(m, {tau, delta});
      const double alt = std::asin(std::sin(phi) * std::sin(p.dec_rad) +
                                   std::cos(phi) * std::cos(p.dec_rad) * std::cos(p.ha_rad));
      EXPECT_NEAR(alt, altitude(m, tau, delta), 1e-12) << tau << " " << delta;
    }
  }
}

TEST(MechanicalFor, ReachesTheTargetOnBothSidesOfThePier) {
  const MountModel m = sim::paper_telescope().truth;
  for (double ha : {-2.5, -0.6, 0.0, 1.3, 3.0}) {
    for (double dec : {-1.2, -0.3, 0.5, 1.3}) {
      for (bool flip : {false, true}) {
        const Result<MechanicalAngles> r = mechanical_for(m, {ha, dec}, flip);
        ASSERT_TRUE(r.ok()) << r.status().message();
        const HaDec p = pointing_of(m, r.value());
        EXPECT_NEAR(wrap_pi(p.ha_rad - ha) * std::cos(dec), 0, 1e-11);
        EXPECT_NEAR(p.dec_rad, dec, 1e-11);
        EXPECT_EQ(std::abs(r->dec_rad) > kPi / 2, flip);
      }
    }
  }
}

TEST(MechanicalFor, ConvergesCloseToThePoleAndRefusesThePoleItself) {
  const MountModel m = sim::paper_telescope().truth;
  const Result<MechanicalAngles> near = mechanical_for(m, {0.3, 89.5 * kDeg}, false);
  ASSERT_TRUE(near.ok()) << near.status().message();
  EXPECT_NEAR(pointing_of(m, near.value()).dec_rad, 89.5 * kDeg, 1e-11);
  const Result<MechanicalAngles> pole = mechanical_for(m, {0.3, kPi / 2 - 1e-7}, false);
  EXPECT_EQ(pole.status().code(), StatusCode::kNotConverged);
  EXPECT_NE(pole.status().message().find("pole"), std::string::npos);
}

}  // namespace
}  // namespace plumb::mount
