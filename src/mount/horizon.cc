#include "mount/horizon.h"

#include <cmath>

#include "core/status.h"

namespace plumb::mount {

double slew_error_rad(const SlewMotion& m, double g0) {
  PLUMB_CHECK(g0 > 0 && m.lever_arm_m >= 0);
  return (m.rate_rad_s * m.rate_rad_s + std::abs(m.accel_rad_s2)) * m.lever_arm_m / g0;
}

HorizonLimit::HorizonLimit(double limit_rad, double hysteresis_rad, double margin_rad)
    : limit_rad_(limit_rad), hysteresis_rad_(hysteresis_rad), margin_rad_(margin_rad) {
  PLUMB_CHECK(hysteresis_rad >= 0 && margin_rad >= 0);
}

double HorizonLimit::trip_altitude_rad(double sigma_rad) const {
  return limit_rad_ + margin_rad_ + 3.0 * sigma_rad;
}

// alt_rad is Eq. 50's altitude (sin h = a_x, generalised: Solver::altitude_from_tube).
bool HorizonLimit::update(double alt_rad, double sigma_rad) {
  const double trip = trip_altitude_rad(sigma_rad);
  if (violated_) {
    if (alt_rad > trip + hysteresis_rad_) violated_ = false;
  } else if (alt_rad < trip) {
    violated_ = true;
  }
  return violated_;
}

}  // namespace plumb::mount
