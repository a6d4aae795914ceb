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
//
// Averaging. With average_window_s > 0 (default 1 s) the published sky position (`sky`, and
// the mount difference) is the solution of the mean of the last average_window_s seconds of
// bins (mount::ReadingAverager, as `plumb daq --average`): the bins of every update() and of
// every sample() in between (a tube bin read twice, same seq, counts once), restarted when the
// mount moves. It is the mount's position at the window's mean time, so it is converted to
// RA/Dec with the sidereal time of that instant (the bins' read times, system clock, plus the
// client's clock offset). The horizon alarm, the altitude, Az/Alt and pier side stay those of
// the poll's own bin (`bin_sky`): averaging never delays the safety path.
#pragma once

#include <cstddef>
#include <memory>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "indi/sky.h"
#include "indi/source.h"
#include "mount/average.h"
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
  // Seconds of bins averaged for the published coordinates, 0 (off: every poll's bin alone)
  // to 10 (the driver's clock: the same seconds its sidereal time runs on).
  double average_window_s = 1.0;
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

// The solution of the mean of the last average_window_s seconds of bins.
struct AveragedPosition {
  LiveSample solution;    // mech, pointing, sigma_rad, residual_g, flag of the mean reading
  size_t bins = 0;        // readings averaged (1 right after the mount moved)
  double utc_unix_s = 0;  // their mean time, UTC: the instant `sky` is for
  SkyPosition sky;        // JNow etc. of the mean at utc_unix_s
  // It is what Snapshot::sky shows: always, unless it is flagged while the poll's bin is not.
  bool used = false;
};

struct Snapshot {
  bool ok = false;
  std::string error;      // why there is no solution (when !ok)
  double utc_unix_s = 0;  // the poll instant (system clock + offset): bin_sky's time
  LiveSample sample;      // what the source said: the poll's bin
  SkyPosition bin_sky;    // the poll's bin alone: JNow RA/Dec, Az/Alt, pier side, LST
  // The published position: average->sky when the average is used, else bin_sky.
  SkyPosition sky;
  std::optional<AveragedPosition> average;  // when averaging is on and the source allows it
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
  // Between updates: reads the source once more and adds its bin to the average only (no
  // horizon, no snapshot), so that the average holds every bin, not only the polls' (the
  // driver calls it every 100 ms). Does nothing while averaging is off, or when the last
  // update or sample failed (a bridge that is down is retried by update() alone).
  void sample(double system_now_unix_s);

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

  // Adds a solved bin to the average unless it is the one added last (same tube seq).
  void add_to_average(const LiveSample& sample);
  void reset_average();

  std::optional<mount::ReadingAverager> averager_;  // when average_window_s > 0
  std::optional<mount::ReadingAverage> mean_;       // after the latest bin added
  int last_tube_seq_ = -1;                          // of the bin added last
  int last_hour_seq_ = -1;                          // its hour-axis bin
  bool sampling_ok_ = false;                        // the last read succeeded
};

}  // namespace plumb::indi
