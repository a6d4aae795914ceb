// From where the tube points to what an INDI client expects: JNow RA/Dec, Az/Alt, pier side.
//
// The pointing solver (src/mount) answers in the mount's own angles: the mechanical hour angle
// τ and declination δ of a German equatorial mount, δ over (−π, π] so that both sides of the
// pier are distinct; mount/optical_axis.h turns them into the observed hour angle and
// declination of the optical axis. This file turns that direction, at one instant, into the sky:
//
//   SkyPosition p = to_sky(pointing, pier_side(mech), site, time, atmosphere);
//   // p.ra_rad, p.dec_rad: apparent place, true equator and equinox of date ("JNow", what
//   //                      INDI's EQUATORIAL_EOD_COORD carries)
//   // p.az_rad, p.alt_rad: observed place of the tube's axis (the sensors' own frame)
//
// The conversion is ERFA's: observed (hour angle, declination) → CIRS (eraAtoi13, which
// removes refraction when a pressure is given and diurnal aberration), then CIRS RA → RA from
// the equinox by the equation of the origins (eraEo06a). ΔUT1 and polar motion are taken as
// zero: that is an error of at most 0.9 s of time (13.5″ × cos δ) in RA, documented in
// docs/indi.md.
#pragma once

#include <cstdint>

#include "mount/optical_axis.h"
#include "mount/rotation.h"

namespace plumb::indi {

// The physical side of the pier the tube is on (INDI's TELESCOPE_PIER_SIDE). kEast is INDI's
// PIER_EAST, "East (pointing west)": the usual state when looking at the western sky with the
// counterweight down.
enum class PierSide { kUnknown, kEast, kWest };

const char* pier_side_name(PierSide side);

// The mount's mechanical angles as the solver reports them (mount/optical_axis.h).
using mount::MechanicalAngles;

// The same pointing direction as an ordinary (sky) hour angle and declination, with the side
// of the pier. For |δ| ≤ π/2 the sky angles are the mechanical ones; otherwise the pair
// (τ + π, π − δ) of docs/conventions.md, wrapped to τ in (−π, π] and δ in [−π/2, π/2].
struct SkyAxes {
  double ha_rad = 0;   // radians, west positive, (−π, π]
  double dec_rad = 0;  // radians, [−π/2, π/2]
  PierSide pier = PierSide::kUnknown;
};

// The pier side follows the declination axis, which only the hour axis turns: the tube is east
// of the pier (pointing west) when sin τ_mech > 0, west of it when sin τ_mech < 0, and the side
// is unknown within `unknown_band_rad` of τ_mech = 0 or π, where the counterweight is level and
// the mount may be on either side. This assumes the mount model's mechanical zero puts the tube
// at the east end of the declination axis at τ = 0 (see docs/indi.md).
PierSide pier_side(const MechanicalAngles& mech, double unknown_band_rad = 0);

// The ideal mount's (no misalignment) sky angles and pier side.
SkyAxes to_sky_axes(const MechanicalAngles& mech, double unknown_band_rad = 0);

// The observing site (INDI's GEOGRAPHIC_COORD, in radians here).
struct Site {
  double latitude_rad = 0;   // geodetic latitude, north positive
  double longitude_rad = 0;  // east positive
  double height_m = 0;       // above the ellipsoid
};

// For refraction: pressure 0 disables it (references from encoders, or a fit made without it).
struct Atmosphere {
  double pressure_hpa = 0;
  double temperature_c = 10;
  double relative_humidity = 0.5;  // 0..1
  double wavelength_um = 0.55;
};

struct SkyPosition {
  double ra_rad = 0;   // apparent RA of date (JNow), radians, [0, 2π)
  double dec_rad = 0;  // apparent declination of date, radians
  double az_rad = 0;   // observed azimuth, radians, from north through east, [0, 2π)
  double alt_rad = 0;  // observed altitude, radians
  double ha_rad = 0;   // sky hour angle, radians, west positive (−π, π]
  double lst_rad = 0;  // local apparent sidereal time, radians, [0, 2π) (ΔUT1 = 0)
  PierSide pier = PierSide::kUnknown;
};

// The observed (topocentric, refracted) hour angle and declination of a direction. Radians.
using mount::HaDec;

// `pointing`: observed hour angle and declination of the optical axis. UTC as seconds since the
// Unix epoch (leap seconds as ERFA handles them).
SkyPosition to_sky(const HaDec& pointing, PierSide pier, const Site& site, double utc_unix_s,
                   const Atmosphere& atmosphere);

// The observed hour angle and declination of a JNow place: the inverse of to_sky. Radians.
HaDec jnow_to_observed(double ra_rad, double dec_rad, const Site& site, double utc_unix_s,
                       const Atmosphere& atmosphere);

// Angular separation of two places on the sphere, radians (Vincenty's formula, exact at 0 and π).
double separation_rad(double lon1_rad, double lat1_rad, double lon2_rad, double lat2_rad);

// Wraps an angle to (−π, π] (mount/rotation.h).
using mount::wrap_pi;

}  // namespace plumb::indi
