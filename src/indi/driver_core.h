// The INDI driver's logic without INDI: one poll of plumb's live solution turned into the
// values of every property the driver shows.
//
// indi_plumb (indi_plumb_main.cc) owns one DriverCore. On each timer tick it calls update()
// with the system clock and copies the Snapshot into INDI properties; everything that can be
// wrong with a number happens here, where tests reach it with a scripted PositionSource:
//
//   DriverCore core(std::make_unique<SimulatedSource>(...));
//   core.set_config(config);                   // site, atmosphere, horizon limit, clock offset
//   Snapshot s = core.update(now_unix_s);
//   if (s.ok) publish(s.sky.ra_rad, ...); else show(s.error);
//   if (s.horizon == HorizonState::kBelow) alert();
//
// The horizon limit is mount::HorizonLimit (Sec. 4.4): the alarm is raised when the altitude
// drops below the trip altitude (limit + slew margin + 3σ) and cleared only when it is back
// above trip + hysteresis, so noise near the limit does not make the alarm flicker. Altitude is
// the sensors' own (Eq. 50), never derived from a clock or a site that might be wrong.
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "indi/sky.h"
#include "indi/source.h"
#include "mount/horizon.h"

namespace plumb::indi {

struct DriverConfig {
  Site site;
  Atmosphere atmosphere;
  double horizon_limit_rad = 0;  // altitude below which the alarm is raised
  double horizon_hysteresis_rad = 0.5 * 0.0174532925199432958;  // must be ≥ 0
  // The slew the margin is made for (mount::slew_error_rad): fastest axis rate, rad/s; its
  // acceleration, rad/s²; the sensor's distance from that axis, m. Zero: no margin.
  double slew_rate_rad_s = 0;
  double slew_accel_rad_s2 = 0;
  double lever_arm_m = 0;
  double clock_offset_s = 0;  // UTC set by the client minus the system clock, seconds
  double pier_unknown_band_rad = 0.0174532925199432958;  // see to_sky_axes
};

enum class HorizonState { kUnknown, kAbove, kBelow };
const char* horizon_state_name(HorizonState state);

// The difference between what a snooped mount driver believes and what the sensors see.
struct MountDifference {
  double mount_ra_rad = 0;  // JNow, as the mount driver reports it
  double mount_dec_rad = 0;
  double dra_arcsec = 0;   // (sensors − mount) in RA × cos δ, arcseconds
  double ddec_arcsec = 0;  // (sensors − mount) in declination, arcseconds
  double separation_arcsec = 0;
};

struct Snapshot {
  bool ok = false;
  std::string error;      // why there is no solution (when !ok)
  double utc_unix_s = 0;  // the instant the sky position is for (system clock + offset)
  LiveSample sample;      // what the source said
  SkyPosition sky;        // JNow RA/Dec, Az/Alt, pier side, LST
  HorizonState horizon = HorizonState::kUnknown;
  bool horizon_changed = false;   // the state differs from the previous update's
  double horizon_margin_rad = 0;  // sensor altitude − trip altitude (negative: tripped)
  double horizon_trip_rad = 0;    // the altitude below which the alarm is raised
  std::optional<MountDifference> mount;
};

class DriverCore {
 public:
  explicit DriverCore(std::unique_ptr<PositionSource> source);

  // Checks the values (latitude within ±90°, hysteresis ≥ 0, finite numbers); an invalid
  // config leaves the previous one in force.
  Status set_config(const DriverConfig& config);
  const DriverConfig& config() const { return config_; }

  // Polls the source once. `system_now_unix_s` is the system clock; the snapshot's time adds
  // the client's clock offset.
  Snapshot update(double system_now_unix_s);

  // The snooped mount driver's JNow position, radians; cleared when the mount is disconnected.
  void set_mount_position(double ra_rad, double dec_rad);
  void clear_mount_position();

  PositionSource& source() { return *source_; }

 private:
  std::unique_ptr<PositionSource> source_;
  DriverConfig config_;
  mount::HorizonLimit horizon_limit_;
  HorizonState horizon_ = HorizonState::kUnknown;
  std::optional<HaDec> mount_radec_;  // ra in ha_rad, dec in dec_rad
};

}  // namespace plumb::indi
