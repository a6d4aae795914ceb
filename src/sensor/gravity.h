// Normal gravity: how local gravity changes with latitude and height (Mészáros 2014,
// Sec. 3.3.3, Eq. 18).
//
// A calibration makes readings unit vectors in units of the local gravity where it was made.
// Applying it elsewhere rescales by the ratio of normal gravity at the two sites
// (Calibration::relocated). The values here are the WGS-84 ellipsoid's normal gravity
// (Somigliana's closed formula) with the second-order free-air correction; they ignore local
// anomalies, which are ~2e-5 relative (Sec. 3.3.3).
#pragma once

namespace plumb::sensor {

// WGS-84 normal gravity on the ellipsoid (Somigliana), m/s².
// latitude_rad: geodetic latitude, radians, north positive, [-π/2, π/2].
double normal_gravity_on_ellipsoid(double latitude_rad);

// Normal gravity at height_m metres above the ellipsoid (free-air correction to second order in
// h/a, NIMA TR8350.2 formula (4-3)). Valid for |h| ≲ 20 km; error < 1e-6 relative there.
// To first order this is Eq. 18, Δg/g = −2Δh/R.
double normal_gravity(double latitude_rad, double height_m);

}  // namespace plumb::sensor
