// Where a FITS header puts the site in geocentric coordinates (OBSGEO-X/Y/Z, FITS WCS Paper
// VII): the geodetic site that astro::observed_place takes.
#pragma once

#include "astro/observed.h"
#include "core/status.h"

namespace plumb::astro {

// ITRS geocentric Cartesian position, metres, to WGS-84 geodetic longitude (east positive),
// latitude and height above the ellipsoid, by eraGc2gd. Exact to well below a millimetre.
// kInvalidInput for a point near the centre of the Earth (|r| < 6000 km: not a site on its
// surface) or a non-finite input.
Result<Site> site_from_geocentric(double x_m, double y_m, double z_m);

}  // namespace plumb::astro
