#include "sensor/gravity.h"

#include <cmath>

namespace plumb::sensor {
namespace {
// WGS-84 defining and derived constants (NIMA TR8350.2, 3rd ed., Tables 3.1–3.3).
constexpr double kA = 6378137.0;            // semi-major axis, m
constexpr double kF = 1.0 / 298.257223563;  // flattening
constexpr double kGammaE = 9.7803253359;    // normal gravity at the equator, m/s²
constexpr double kK = 0.00193185265241;     // Somigliana constant (b·γp)/(a·γe) − 1
constexpr double kE2 = 0.00669437999013;    // first eccentricity squared
constexpr double kM = 0.00344978650684;     // ω²a²b/GM
}  // namespace

double normal_gravity_on_ellipsoid(double latitude_rad) {
  double s2 = std::sin(latitude_rad) * std::sin(latitude_rad);
  return kGammaE * (1 + kK * s2) / std::sqrt(1 - kE2 * s2);
}

double normal_gravity(double latitude_rad, double height_m) {
  double s2 = std::sin(latitude_rad) * std::sin(latitude_rad);
  double h = height_m;
  // Eq. 18, Δg/g0 = −2Δh/R, is the first-order term with R ≈ a (the bracket is 1 + O(f)).
  double factor = 1 - 2.0 / kA * (1 + kF + kM - 2 * kF * s2) * h + 3.0 / (kA * kA) * h * h;
  return normal_gravity_on_ellipsoid(latitude_rad) * factor;
}

}  // namespace plumb::sensor
