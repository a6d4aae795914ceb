// Angles and the units plumb speaks: the one place they are defined.
//
// Inside the code every angle is in radians (docs/conventions.md); degrees, arcminutes and
// arcseconds appear only at the user interface and in reports. Each constant below is *one
// unit expressed in radians*, so a value in that unit is multiplied by it on the way in and
// divided by it on the way out:
//
//   const double dec_rad = dec_deg * units::kDeg;          // degrees in
//   std::printf("%.1f\"", err_rad / units::kArcsec);       // arcseconds out
//
// An acceleration in g is dimensionless here (|a| = 1 at the reference gravity), so a small
// angle in radians and an error in g per channel of a unit vector have the same numbers:
// err_g / kArcsec is that error in arcseconds.
#pragma once

#include <numbers>

namespace plumb::units {

inline constexpr double kPi = std::numbers::pi;
inline constexpr double kDeg = kPi / 180;       // one degree, in radians
inline constexpr double kArcmin = kDeg / 60;    // one arcminute, in radians
inline constexpr double kArcsec = kDeg / 3600;  // one arcsecond, in radians
inline constexpr double kHourAngle = kPi / 12;  // one hour of right ascension, in radians

// Conversions, for where a function call reads better than a product.
constexpr double deg_to_rad(double deg) { return deg * kDeg; }
constexpr double rad_to_deg(double rad) { return rad / kDeg; }
constexpr double rad_to_arcsec(double rad) { return rad / kArcsec; }
constexpr double arcsec_to_rad(double arcsec) { return arcsec * kArcsec; }

}  // namespace plumb::units
