#include "astro/geodetic.h"

#include <erfa.h>

#include <cmath>

namespace plumb::astro {

Result<Site> site_from_geocentric(double x_m, double y_m, double z_m) {
  const double r = std::sqrt(x_m * x_m + y_m * y_m + z_m * z_m);
  if (!std::isfinite(r) || r < 6.0e6 || r > 6.5e6)
    return Status(StatusCode::kInvalidInput,
                  "geocentric position (" + std::to_string(x_m) + ", " + std::to_string(y_m) +
                      ", " + std::to_string(z_m) +
                      ") m is not on the Earth's surface (|r| must be 6000..6500 km)");
  double xyz[3] = {x_m, y_m, z_m};
  Site s;
  if (eraGc2gd(1 /* WGS-84 */, xyz, &s.longitude_rad, &s.latitude_rad, &s.height_m) != 0)
    return Status(StatusCode::kInvalidInput, "eraGc2gd rejected the geocentric position");
  return s;
}

}  // namespace plumb::astro
