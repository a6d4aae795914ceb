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
// The source's bins go through the live pipeline (src/live, live/pipeline.h), as those of
// `plumb daq --model`: calibration, pairing of the tube and hour bins by bin time, the noise of
// the reading, the solution, the horizon switch and the average all happen there. DriverCore
// turns its output into what INDI shows: the sky position (JNow RA/Dec, Az/Alt, pier side),
// the horizon state, the mount difference.
//
// The horizon limit is mount::HorizonLimit (Sec. 4.4) in the pipeline: the alarm is raised when
// the altitude drops below the trip altitude (limit + slew margin + 3σ) and cleared only when it
// is back above trip + hysteresis, so noise near the limit does not make the alarm flicker. It
// takes every tube bin the driver reads once, those of update() and of sample(). Altitude is
// the sensors' own (Eq. 50), never derived from a clock or a site that might be wrong.
//
// Averaging. With average_window_s > 0 (default 1 s) the published sky position (`sky`, and
// the mount difference) is the solution of the mean of the last average_window_s seconds of
// bins (the pipeline's average, as `plumb daq --average`): the bins of every update() and of
// every sample() in between (a bin read twice, same seq, counts once), restarted when the
// mount moves. It is the mount's position at the window's mean time, so it is converted to
// RA/Dec with the sidereal time of that instant (the bins' read times, system clock, plus the
// client's clock offset). The horizon alarm, the altitude, Az/Alt and pier side stay those of
// the newest bin (`bin_sky`): averaging never delays the safety path.
#pragma once

#include <cstddef>
#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/units.h"
#include "indi/sky.h"
#include "indi/source.h"
#include "live/pipeline.h"
#include "mount/solve.h"

namespace plumb::indi {

// One sensor's bin as the driver shows it.
struct SensorSample {
  std::string role;                    // "tube" or "hour"
  int node = 0;                        // bus address of the node
  double raw_g[3] = {0, 0, 0};         // bin mean at the node's nominal scale, g (uncalibrated)
  double calibrated_g[3] = {0, 0, 0};  // after the calibration, units of local gravity
  double spread_g = 0;                 // RMS of the per-axis spreads of the raw samples, g
  int samples = 0;                     // samples in the bin (0: unknown)
  double temp_lo_c = 0;                // thermometer below the chip, °C
  double temp_hi_c = 0;                // thermometer above the chip, °C
  double norm_error = 0;               // |calibrated| − 1: a calibration health figure
  double cal_fit_rms_g = 0;  // the calibration's own fit residual (its file's stats; 0: unknown)
  double time_unix_s = 0;    // the bin's time (first read), system clock, s since the Unix epoch
  int seq = -1;              // the node's bin sequence number; -1: unknown
};

// The solver's verdict on a reading (mirrors the `flag` column of `plumb pointing solve`).
enum class SolutionFlag { kOk, kAmbiguous, kOffStripe, kInconsistent, kNearPole, kNoData };

const char* solution_flag_name(SolutionFlag flag);
SolutionFlag to_solution_flag(mount::Flag flag);

// A solution as the driver shows it.
struct LiveSample {
  MechanicalAngles mech;       // from the solver
  HaDec pointing;              // observed hour angle and declination of the optical axis
  double alt_rad = 0;          // altitude of the optical axis from the sensors (Eq. 50)
  double sigma_rad = 0;        // 1σ pointing uncertainty of this solution, radians
  double residual_g = 0;       // RMS residual of the solve over the channels used, g
  double model_fit_rms_g = 0;  // the mount model's fit residual (its file's; 0: unknown)
  SolutionFlag flag = SolutionFlag::kNoData;
  std::vector<SensorSample> sensors;  // the tube's, and the hour-axis bin paired with it
  // The tube bin's time: the system clock (the driver's `now`, without the client's clock
  // offset), seconds since the Unix epoch.
  double time_unix_s = 0;
};

struct DriverConfig {
  Site site;
  Atmosphere atmosphere;
  double horizon_limit_rad = 0;                       // altitude below which the alarm is raised
  double horizon_hysteresis_rad = 0.5 * units::kDeg;  // must be ≥ 0
  // The slew the margin is made for (mount::slew_error_rad): fastest axis rate, rad/s; its
  // acceleration, rad/s²; the sensor's distance from that axis, m. Zero: no margin.
  double slew_rate_rad_s = 0;
  double slew_accel_rad_s2 = 0;
  double lever_arm_m = 0;
  double clock_offset_s = 0;  // UTC set by the client minus the system clock, seconds
  double pier_unknown_band_rad = units::kDeg;  // see to_sky_axes
  // Seconds of bins averaged for the published coordinates, 0 (off: every poll's bin alone)
  // to 10 (the driver's clock: the same seconds its sidereal time runs on).
  double average_window_s = 1.0;
};

// kUnknown (no reading, or one the solver calls inconsistent: the altitude cannot be trusted)
// is to be treated as kBelow by anything that acts on the limit.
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
                          // (no sensors, no altitude: those stay per bin)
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
  LiveSample sample;      // the newest tube bin's solution (this poll's, or the one before it
                          // while the node has not closed the next bin)
  SkyPosition bin_sky;    // that bin alone: JNow RA/Dec, Az/Alt, pier side, LST
  // The published position: average->sky when the average is used, else bin_sky.
  SkyPosition sky;
  std::optional<AveragedPosition> average;  // when averaging is on and the source allows it
  HorizonState horizon = HorizonState::kUnknown;
  bool horizon_changed = false;   // the state differs from the previous update's
  double horizon_margin_rad = 0;  // sensor altitude − trip altitude (negative: tripped)
  double horizon_trip_rad = 0;    // the altitude below which the alarm is raised
  std::optional<MountDifference> mount;
  // The sensors see the tube turn: the newest bin's pointing differs from a reference bin by
  // more than kMotionSigmas × sqrt(σ_ref² + σ_new²) (each bin's own sigma_rad). The reference
  // is the newest polled bin at least kMotionBaselineS older (the oldest one at first), so the
  // rate that reads as motion does not depend on the polling period: with 50″ bins, about
  // 0.1°/s; a stop reads as such within kMotionBaselineS plus a poll.
  bool moving = false;
  // Why the published coordinates may not be trusted (empty: they may). `sky_alert` is about
  // `sky` (EQUATORIAL_EOD_COORD), `bin_alert` about `bin_sky` (HORIZONTAL_COORD): no solution,
  // a solution that is not ok (its flag), or a site that disagrees with the mount model.
  std::string sky_alert;
  std::string bin_alert;
};

// The motion test: a false alarm of 6e-5 per update at rest when the separation is all along one
// axis (χ² with 1 degree of freedom above 16), less when it is spread over both.
inline constexpr double kMotionSigmas = 4;
inline constexpr double kMotionBaselineS = 1.0;
// How far the site's latitude may be from the mount model's before the coordinates turn Alert:
// 0.1° is 7σ of one bin's altitude (≈ 50″) and above the rounding of a site typed to 0.1°.
inline constexpr double kSiteLatitudeToleranceRad = 0.1 * units::kDeg;

// What a flag means for the user, and what to do about it ("" for ok).
const char* solution_flag_advice(SolutionFlag flag);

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
  // Between updates: reads the source once more and gives its bins to the pipeline (the
  // average and the horizon switch), so that the average and the switch see every bin, not
  // only the polls' (the driver calls it every 100 ms, a node's bin). Does nothing when the
  // last update or sample failed (a bridge that is down is retried by update() alone). Returns
  // the horizon state after it (kUnknown when this read failed) with the newest bin's altitude
  // and trip altitude: what the driver's limit action acts on at once.
  struct HorizonReading {
    bool read = false;  // the source was read (false: nothing to act on)
    HorizonState state = HorizonState::kUnknown;
    double alt_rad = 0;
    double trip_alt_rad = 0;
  };
  HorizonReading sample(double system_now_unix_s);

  // The snooped mount driver's JNow position, radians; cleared when the mount is disconnected.
  void set_mount_position(double ra_rad, double dec_rad);
  void clear_mount_position();

  PositionSource& source() { return *source_; }

 private:
  // Reads the source into the pipeline; false (with the reason) when it failed.
  bool read(double system_now_unix_s, std::string* error);
  LiveSample to_sample(const live::Output& out) const;

  std::unique_ptr<PositionSource> source_;
  DriverConfig config_;
  live::Pipeline pipeline_;
  HorizonState horizon_state(const live::Output& out) const;

  HorizonState horizon_ = HorizonState::kUnknown;           // after the last read
  HorizonState reported_horizon_ = HorizonState::kUnknown;  // in the last Snapshot
  std::string site_alert() const;

  std::optional<HaDec> mount_radec_;  // ra in ha_rad, dec in dec_rad
  bool sampling_ok_ = false;          // the last read succeeded
  // The polled bins of the last kMotionBaselineS and the one before, for the motion test.
  struct MotionRef {
    double t_s;
    HaDec pointing;
    double sigma_rad;
  };
  std::deque<MotionRef> motion_refs_;
  bool moving_ = false;
};

}  // namespace plumb::indi
