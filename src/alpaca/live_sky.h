// The Alpaca devices' values from the live pipeline: a Sky (alpaca/api.h) over
// indi::DriverCore, the front-end-neutral core that indi_plumb also runs. DriverCore hands the
// source's bins to the live pipeline (src/live: calibration, pairing, noise, solution, horizon
// switch, average) and turns its output into the sky (JNow RA/Dec, Az/Alt, pier side, sidereal
// time; indi/sky.h). Nothing here computes a position; this file only decides what a client may
// be told, and when a value is too old to tell.
//
//   LiveSky sky(std::move(source), config, {.poll_period_s = 0.1, .stale_s = 2});
//   sky.start();                    // polls the source on its own thread
//   SkyState s = sky.state();        // any thread
//
// The rules (sky_state() below, tested without a source):
//   - a position may be shown (RightAscension, Declination, Altitude, Azimuth, SideOfPier) when
//     the newest poll succeeded, its tube bin's solution is flagged ok, and that bin was first
//     read at most stale_s ago (a node that stops closing bins, a poll thread that stops, is
//     stale); RA/Dec is the average's when DriverCore uses it, Az/Alt and the pier side the
//     newest bin's, as in indi_plumb;
//   - IsSafe is true only when the horizon switch is above the limit for a fresh solution that
//     is ok or near-pole (at the pole the hour angle has no meaning, but the altitude the switch
//     tests is as good as anywhere: a mount parked at the pole is not unsafe); anything else,
//     no solution, a flagged one, a stale one, is unsafe.
#pragma once

#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "alpaca/api.h"
#include "indi/driver_core.h"
#include "indi/source.h"

namespace plumb::alpaca {

// A site latitude this far from the mount model's fitted one is logged (degrees): a wrong
// site moves RA/Dec, and a model fitted elsewhere does not fit this site.
inline constexpr double kLatitudeWarningDeg = 0.1;

struct LiveSkyOptions {
  double poll_period_s = 0.1;  // how often the source is read (DriverCore::update)
  double stale_s = 2.0;        // a tube bin older than this is not shown and is unsafe
  // The system clock, s since the Unix epoch (replaceable in tests).
  std::function<double()> clock;
  // One line when the safety state changes (safe, unsafe and why).
  std::function<void(const std::string&)> log;
};

// What the devices show, from DriverCore's newest snapshot (nullopt: none yet) at `now_unix_s`
// with the config it was made with.
SkyState sky_state(const std::optional<indi::Snapshot>& snapshot, const indi::DriverConfig& config,
                   double now_unix_s, double stale_s);

class LiveSky : public Sky {
 public:
  // `config` is checked by start() (DriverCore::set_config).
  LiveSky(std::unique_ptr<indi::PositionSource> source, const indi::DriverConfig& config,
          LiveSkyOptions options);
  ~LiveSky() override;
  LiveSky(const LiveSky&) = delete;
  LiveSky& operator=(const LiveSky&) = delete;

  // Applies the config and starts polling; kInvalidInput for a config DriverCore refuses.
  Status start();
  // Applies the config without a thread: for tests that call poll() themselves.
  Status configure();
  void stop();
  // One poll of the source (what the thread does every poll_period_s).
  void poll();

  SkyState state() override;
  Status set_site(const SiteDeg& site) override;
  // The newest DriverCore snapshot (its σ, flag, horizon margin), for logs and tests.
  std::optional<indi::Snapshot> snapshot() const;

 private:
  double now() const;
  // Logs a site latitude that disagrees with the model's (core_mutex_ held).
  void check_latitude(const indi::DriverConfig& config);

  LiveSkyOptions options_;
  std::mutex core_mutex_;  // DriverCore: the poll thread and set_site
  indi::DriverCore core_;
  indi::DriverConfig requested_;
  mutable std::mutex state_mutex_;  // the newest snapshot and the config it was made with
  std::optional<indi::Snapshot> snapshot_;
  indi::DriverConfig config_;
  std::optional<bool> last_safe_;
  std::string last_safety_;
  std::mutex stop_mutex_;
  std::condition_variable stop_cv_;
  bool stopping_ = false;
  std::thread thread_;
};

}  // namespace plumb::alpaca
