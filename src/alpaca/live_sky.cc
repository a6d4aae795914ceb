#include "alpaca/live_sky.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <utility>

#include "core/units.h"

namespace plumb::alpaca {
namespace {

using units::kDeg;
using units::kHourAngle;

std::string fixed(double v, int digits) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

int alpaca_pier(indi::PierSide side) {
  switch (side) {
    case indi::PierSide::kEast:
      return 0;
    case indi::PierSide::kWest:
      return 1;
    case indi::PierSide::kUnknown:
      break;
  }
  return -1;
}

SiteDeg site_deg(const indi::Site& s) {
  return {s.latitude_rad / kDeg, s.longitude_rad / kDeg, s.height_m};
}

}  // namespace

SkyState sky_state(const std::optional<indi::Snapshot>& snapshot, const indi::DriverConfig& config,
                   double now_unix_s, double stale_s) {
  SkyState st;
  st.utc_unix_s = now_unix_s;
  st.site = site_deg(config.site);
  st.does_refraction = config.atmosphere.pressure_hpa > 0;
  // Sidereal time needs only the clock and the site (the pointing passed is unused for it).
  st.sidereal_hours = indi::to_sky({0, 0}, indi::PierSide::kUnknown, config.site,
                                   now_unix_s + config.clock_offset_s, config.atmosphere)
                          .lst_rad /
                      kHourAngle;
  if (!snapshot) {
    st.error = st.safety = "no position yet: the source has not been read";
    return st;
  }
  const indi::Snapshot& s = *snapshot;
  if (!s.ok) {
    st.error = "no position: " + s.error;
    st.safety = "unsafe: " + st.error;
    return st;
  }
  const double age_s = now_unix_s - s.sample.time_unix_s;
  if (!(age_s <= stale_s)) {
    st.error_number = kStalePosition;
    st.error = "stale: the newest tube bin was read " + fixed(age_s, 1) + " s ago (more than " +
               fixed(stale_s, 1) + " s)";
    st.safety = "unsafe: " + st.error;
    return st;
  }
  const indi::SolutionFlag flag = s.sample.flag;
  const std::string alt = "altitude " + fixed(s.sample.alt_rad / kDeg, 2) + "°, trips below " +
                          fixed(s.horizon_trip_rad / kDeg, 2) + "°";
  if (flag == indi::SolutionFlag::kOk || flag == indi::SolutionFlag::kNearPole) {
    st.safe = s.horizon == indi::HorizonState::kAbove;
    st.safety = std::string(st.safe ? "safe: above the horizon limit, " : "unsafe: ") +
                (s.horizon == indi::HorizonState::kBelow ? "below the horizon limit, " : "") +
                (s.horizon == indi::HorizonState::kUnknown ? "horizon switch not decided, " : "") +
                alt;
  } else {
    st.safety = std::string("unsafe: the solution is flagged ") + indi::solution_flag_name(flag) +
                ", " + alt;
  }
  if (flag != indi::SolutionFlag::kOk) {
    st.error_number = kFlaggedSolution;
    st.error = std::string("the solution is flagged ") + indi::solution_flag_name(flag) +
               ": no position is given (plumb pointing solve and docs/pointing.md explain the "
               "flags)";
    return st;
  }
  st.position_ok = true;
  st.error_number = 0;
  st.error.clear();
  st.ra_hours = s.sky.ra_rad / kHourAngle;
  st.dec_deg = s.sky.dec_rad / kDeg;
  st.alt_deg = s.bin_sky.alt_rad / kDeg;
  st.az_deg = s.bin_sky.az_rad / kDeg;
  st.side_of_pier = alpaca_pier(s.bin_sky.pier);
  return st;
}

LiveSky::LiveSky(std::unique_ptr<indi::PositionSource> source, const indi::DriverConfig& config,
                 LiveSkyOptions options)
    : options_(std::move(options)), core_(std::move(source)), requested_(config) {}

LiveSky::~LiveSky() { stop(); }

double LiveSky::now() const {
  if (options_.clock) return options_.clock();
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

void LiveSky::check_latitude(const indi::DriverConfig& c) {
  const double model_rad = core_.source().setup().model.latitude_rad;
  const double diff_deg = std::abs(c.site.latitude_rad - model_rad) / kDeg;
  if (diff_deg > kLatitudeWarningDeg && options_.log) {
    options_.log("warning: the site latitude " + fixed(c.site.latitude_rad / kDeg, 3) +
                 "° differs from the mount model's fitted latitude " + fixed(model_rad / kDeg, 3) +
                 "° by " + fixed(diff_deg, 2) +
                 "°; RA/Dec use the site's, the solution and the horizon switch the model's");
  }
}

Status LiveSky::configure() {
  std::lock_guard<std::mutex> lock(core_mutex_);
  Status st = core_.set_config(requested_);
  if (!st.ok()) return st;
  check_latitude(requested_);
  std::lock_guard<std::mutex> state_lock(state_mutex_);
  config_ = core_.config();
  return Status::Ok();
}

Status LiveSky::start() {
  Status st = configure();
  if (!st.ok()) return st;
  thread_ = std::thread([this] {
    const auto period = std::chrono::duration<double>(options_.poll_period_s);
    auto next = std::chrono::steady_clock::now();
    std::unique_lock<std::mutex> lock(stop_mutex_);
    while (!stopping_) {
      lock.unlock();
      poll();
      lock.lock();
      next += std::chrono::duration_cast<std::chrono::steady_clock::duration>(period);
      const auto now = std::chrono::steady_clock::now();
      if (next < now) next = now;  // a slow poll (a bridge timing out) does not queue up more
      stop_cv_.wait_until(lock, next, [this] { return stopping_; });
    }
  });
  return Status::Ok();
}

void LiveSky::stop() {
  {
    std::lock_guard<std::mutex> lock(stop_mutex_);
    stopping_ = true;
  }
  stop_cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void LiveSky::poll() {
  indi::Snapshot s;
  indi::DriverConfig config;
  {
    std::lock_guard<std::mutex> lock(core_mutex_);
    s = core_.update(now());
    config = core_.config();
  }
  std::string change;
  {
    std::lock_guard<std::mutex> lock(state_mutex_);
    snapshot_ = std::move(s);
    config_ = config;
    const SkyState st = sky_state(snapshot_, config_, now(), options_.stale_s);
    if (!last_safe_ || *last_safe_ != st.safe) change = st.safety;
    last_safe_ = st.safe;
  }
  if (!change.empty() && options_.log) options_.log(change);
}

SkyState LiveSky::state() {
  std::lock_guard<std::mutex> lock(state_mutex_);
  return sky_state(snapshot_, config_, now(), options_.stale_s);
}

std::optional<indi::Snapshot> LiveSky::snapshot() const {
  std::lock_guard<std::mutex> lock(state_mutex_);
  return snapshot_;
}

Status LiveSky::set_site(const SiteDeg& site) {
  std::lock_guard<std::mutex> lock(core_mutex_);
  indi::DriverConfig c = core_.config();
  c.site = {site.latitude_deg * kDeg, site.longitude_deg * kDeg, site.elevation_m};
  Status st = core_.set_config(c);
  if (!st.ok()) return st;
  check_latitude(c);
  requested_ = c;
  std::lock_guard<std::mutex> state_lock(state_mutex_);
  config_ = c;
  if (options_.log) {
    options_.log("site set by a client: latitude " + fixed(site.latitude_deg, 5) + "°, longitude " +
                 fixed(site.longitude_deg, 5) + "°, elevation " + fixed(site.elevation_m, 1) +
                 " m");
  }
  return Status::Ok();
}

}  // namespace plumb::alpaca
