// What an INDI client sees, and what the horizon limit does to a mount: indi_plumb under a real
// indiserver, with indi_simulator_telescope as the mount, read with indi_getprop and a raw XML
// listener (indi_server_support.h), driven with indi_setprop, as a new user would (issue 15).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <map>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "core/units.h"
#include "indi/indi_server_support.h"

namespace {

using namespace plumb::indi::test;
using plumb::units::kDeg;

// Altitude (°) of an hour angle (h) and declination (°) at the test site.
double altitude_deg(double ha_h, double dec_deg) {
  const double phi = kLatitudeDeg * kDeg, h = ha_h * 15 * kDeg, d = dec_deg * kDeg;
  return std::asin(std::sin(phi) * std::sin(d) + std::cos(phi) * std::cos(d) * std::cos(h)) / kDeg;
}

bool has_message(const std::vector<XmlEvent>& events, const std::string& device,
                 const std::string& text, double after_s = -1) {
  for (const XmlEvent& e : events)
    if (e.t_s > after_s && e.device == device && e.message.find(text) != std::string::npos)
      return true;
  return false;
}

// Every property is defined once per getProperties, connected or not (the PLUMB_* settings,
// TELESCOPE_INFO and SCOPE_CONFIG_NAME came twice).
TEST(IndiClientView, EveryPropertyIsDefinedOncePerGetProperties) {
  TestHome home("defs");
  IndiServer server(home);
  ASSERT_TRUE(server.up());
  for (bool connected : {false, true}) {
    SCOPED_TRACE(connected ? "connected" : "not connected");
    if (connected) connect_simulated(server);
    // No other client may ask meanwhile: each getProperties makes the driver define all again.
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    std::map<std::string, int> defined;
    {
      XmlListener listener(server.port());
      ASSERT_TRUE(listener.ok());
      std::this_thread::sleep_for(std::chrono::milliseconds(1500));
      for (const XmlEvent& e : listener.events())
        if (e.device == "Plumb" && e.tag.rfind("def", 0) == 0) ++defined[e.name];
    }
    EXPECT_EQ(defined.count("PLUMB_LIMIT_ACTION"), 1u);
    EXPECT_EQ(defined.count("TELESCOPE_INFO"), 1u);
    EXPECT_EQ(defined.count("PLUMB_HORIZON"), connected ? 1u : 0u);
    for (const auto& [name, times] : defined) EXPECT_EQ(times, 1) << name;
  }
}

// A saved configuration holds TELESCOPE_INFO as 0 (not given): reading it back is no Alert
// ("Invalid range for Aperture").
TEST(IndiClientView, TelescopeInfoIsNoAlertOnAFreshConfig) {
  TestHome home("info");
  {
    IndiServer server(home);
    ASSERT_TRUE(server.up());
    ASSERT_TRUE(IndiServer::wait_for(
        [&] {
          return server.set("Plumb.CONFIG_PROCESS.CONFIG_SAVE=On") &&
                 fs::exists(home / "Plumb_config.xml");
        },
        10));
  }
  IndiServer again(home);
  ASSERT_TRUE(again.up());
  XmlListener listener(again.port());
  ASSERT_TRUE(listener.ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  int seen = 0;
  for (const XmlEvent& e : listener.events()) {
    if (!e.is("Plumb", "TELESCOPE_INFO")) continue;
    ++seen;
    EXPECT_NE(e.state, "Alert") << e.tag << ": " << e.message;
  }
  EXPECT_GE(seen, 1);
  for (const std::string& m : listener.messages("Plumb"))
    EXPECT_EQ(m.find("Invalid range"), std::string::npos) << m;
}

// Bridge mode without a model file: the message says what to set.
TEST(IndiClientView, WithoutAModelTheMessageSaysWhatToSet) {
  TestHome home("nomodel");
  IndiServer server(home);
  ASSERT_TRUE(server.up());
  XmlListener listener(server.port());
  ASSERT_TRUE(listener.ok());
  ASSERT_TRUE(server.set("Plumb.CONNECTION.CONNECT=On"));
  EXPECT_TRUE(listener.wait_for(
      [](const std::vector<XmlEvent>& ev) { return has_message(ev, "Plumb", "PLUMB_FILES.MODEL"); },
      5));
  for (const std::string& m : listener.messages("Plumb"))
    EXPECT_EQ(m.find(": : cannot open"), std::string::npos) << m;
  EXPECT_EQ(server.get1("Plumb.CONNECTION.CONNECT"), "Off");
}

// A tube sensor alone fits two positions: the coordinates a standard client reads are Alert,
// with the reason as the message, never a quiet position 157° off.
TEST(IndiClientView, AnAmbiguousSolutionTurnsTheCoordinatesAlert) {
  TestHome home("ambiguous");
  IndiServer server(home);
  ASSERT_TRUE(server.up());
  XmlListener listener(server.port());
  ASSERT_TRUE(listener.ok());
  ASSERT_TRUE(server.set("Plumb.PLUMB_NODES.TUBE_NODE;HOUR_NODE=1;0"));
  connect_simulated(server);
  move_to(server, 2.0, 40.0);
  auto v = server.get({"Plumb.PLUMB_STATUS.FLAG", "Plumb.EQUATORIAL_EOD_COORD._STATE",
                       "Plumb.HORIZONTAL_COORD._STATE", "Plumb.PLUMB_HORIZON._STATE"});
  EXPECT_EQ(v["Plumb.PLUMB_STATUS.FLAG"], "ambiguous");
  EXPECT_EQ(v["Plumb.EQUATORIAL_EOD_COORD._STATE"], "Alert");
  EXPECT_EQ(v["Plumb.HORIZONTAL_COORD._STATE"], "Alert");
  // The altitude needs the tube alone: the horizon switch still knows it is above.
  EXPECT_EQ(v["Plumb.PLUMB_HORIZON._STATE"], "Ok");
  EXPECT_TRUE(listener.wait_for(
      [](const std::vector<XmlEvent>& ev) {
        for (const XmlEvent& e : ev)
          if (e.is("Plumb", "EQUATORIAL_EOD_COORD") && e.state == "Alert" &&
              e.message.find("ambiguous") != std::string::npos &&
              e.message.find("HOUR_NODE") != std::string::npos)
            return true;
        return false;
      },
      3));
}

// Ekos sets the site after connecting: the simulated mount stands at the site whenever it is
// set, and the sensors' altitude agrees with the truth's at that site.
TEST(IndiClientView, TheSimulatedMountFollowsASiteSetAfterConnecting) {
  TestHome home("site");
  IndiServer server(home);
  ASSERT_TRUE(server.up());
  ASSERT_TRUE(server.set("Plumb.SIMULATION.ENABLE=On"));
  ASSERT_TRUE(server.set("Plumb.POLLING_PERIOD.PERIOD_MS=200"));
  ASSERT_TRUE(server.set("Plumb.CONNECTION.CONNECT=On"));
  ASSERT_TRUE(
      IndiServer::wait_for([&] { return server.get1("Plumb.CONNECTION.CONNECT") == "On"; }, 5));
  for (double lat : {30.0, -20.0}) {
    SCOPED_TRACE("latitude " + std::to_string(lat));
    ASSERT_TRUE(
        server.set("Plumb.GEOGRAPHIC_COORD.LAT;LONG;ELEV=" + std::to_string(lat) + ";19;300"));
    move_to(server, 0.0, 30.0);
    // The truth's altitude at this site, from its own HA/Dec (spherical triangle).
    auto v = server.get({"Plumb.PLUMB_SIM_TRUTH.HA", "Plumb.PLUMB_SIM_TRUTH.DEC",
                         "Plumb.PLUMB_HORIZON.ALT", "Plumb.HORIZONTAL_COORD.ALT"});
    ASSERT_EQ(v.size(), 4u);
    const double phi = lat * kDeg, h = std::stod(v["Plumb.PLUMB_SIM_TRUTH.HA"]) * 15 * kDeg,
                 d = std::stod(v["Plumb.PLUMB_SIM_TRUTH.DEC"]) * kDeg;
    const double alt =
        std::asin(std::sin(phi) * std::sin(d) + std::cos(phi) * std::cos(d) * std::cos(h)) / kDeg;
    EXPECT_NEAR(std::stod(v["Plumb.PLUMB_HORIZON.ALT"]), alt, 0.05);  // 3σ of a bin is ≈ 0.04°
    EXPECT_NEAR(std::stod(v["Plumb.HORIZONTAL_COORD.ALT"]), alt, 0.05);
  }
}

// At rest the coordinates read Idle at every poll; a slew reads Busy.
TEST(IndiClientView, AtRestTheCoordinatesAreIdleAndASlewIsBusy) {
  TestHome home("rest");
  IndiServer server(home);
  connect_simulated(server);
  move_to(server, 1.0, 20.0);
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));  // the motion baseline (1 s)
  std::map<std::string, int> states;
  for (int i = 0; i < 20; ++i) {
    ++states[server.get1("Plumb.EQUATORIAL_EOD_COORD._STATE")];
    std::this_thread::sleep_for(std::chrono::milliseconds(150));  // a new poll each time
  }
  EXPECT_EQ(states["Idle"], 20) << "Busy " << states["Busy"] << ", Alert " << states["Alert"];
  ASSERT_TRUE(server.set("Plumb.PLUMB_SIM_TARGET.HA;DEC;FLIP;RATE=1;-20;0;2"));
  EXPECT_TRUE(IndiServer::wait_for(
      [&] { return server.get1("Plumb.EQUATORIAL_EOD_COORD._STATE") == "Busy"; }, 5));
}

// For a failure message: the messages and the mount's coordinate updates, with their times.
std::string transcript(const std::vector<XmlEvent>& events, const std::string& mount) {
  std::string out;
  char line[400];
  for (const XmlEvent& e : events) {
    if (!e.message.empty())
      std::snprintf(line, sizeof line, "%8.3f %s: %s\n", e.t_s, e.device.c_str(),
                    e.message.c_str());
    else if (e.is(mount, "EQUATORIAL_EOD_COORD") || e.is(mount, "TELESCOPE_ABORT_MOTION"))
      std::snprintf(line, sizeof line, "%8.3f %s %s %s RA %.5f DEC %.4f\n", e.t_s, e.tag.c_str(),
                    e.name.c_str(), e.state.c_str(), e.number("RA"), e.number("DEC"));
    else
      continue;
    out += line;
  }
  return out;
}

// One report of the mount's coordinates.
struct MountReport {
  double t_s, unix_s, ra_h, dec_deg, alt_deg;
  bool busy;
};

std::vector<MountReport> mount_reports(const std::vector<XmlEvent>& events, double after_s) {
  std::vector<MountReport> out;
  for (const XmlEvent& e : events) {
    if (e.t_s <= after_s || !e.is("Telescope Simulator", "EQUATORIAL_EOD_COORD") ||
        e.tag.rfind("set", 0) != 0)
      continue;
    const double ra = e.number("RA"), dec = e.number("DEC");
    if (!std::isfinite(ra) || !std::isfinite(dec)) continue;
    const double ha = std::remainder(lst_hours_libnova(e.unix_s) - ra, 24.0);
    out.push_back({e.t_s, e.unix_s, ra, dec, altitude_deg(ha, dec), e.state == "Busy"});
  }
  return out;
}

// The limit stops the mount: the simulated telescope follows indi_simulator_telescope (its
// coordinates), which is slewed below the 10° limit. The trip aborts it; a new slew below the
// limit is aborted as it starts; a slew back above it is let through. The deadline is measured
// in the mount's own terms: it must stop within one bin (0.1 s) plus its reaction time (one of
// its polling periods, measured from its reports) of slewing at its measured rate past the
// trip, however loaded the machine is.
TEST(IndiLimit, ATripAbortsTheSnoopedMountAndSlewsBelowTheLimit) {
  TestHome home("abort");
  IndiServer server(home, {"indi_simulator_telescope"});
  ASSERT_TRUE(server.up());
  XmlListener listener(server.port());
  ASSERT_TRUE(listener.ok());
  const std::string mount = "Telescope Simulator";
  ASSERT_TRUE(server.set(mount + ".CONNECTION.CONNECT=On"));
  ASSERT_TRUE(server.set(mount + ".GEOGRAPHIC_COORD.LAT;LONG;ELEV=" + std::to_string(kLatitudeDeg) +
                         ";" + std::to_string(kLongitudeDeg) + ";300"));
  connect_simulated(server);
  ASSERT_TRUE(server.set("Plumb.PLUMB_HORIZON_LIMIT.LIMIT;HYSTERESIS=10;1"));
  ASSERT_TRUE(
      server.set("Plumb.PLUMB_INDI_SERVER.HOST;PORT=127.0.0.1;" + std::to_string(server.port())));
  ASSERT_TRUE(server.set("Plumb.PLUMB_SNOOP.MOUNT_DEVICE=" + mount));
  ASSERT_TRUE(listener.wait_for(
      [&](const std::vector<XmlEvent>& ev) { return has_message(ev, "Plumb", "a trip aborts"); },
      5))
      << server.log();

  // Start at HA 2 h, Dec +10° (altitude 44.5°), put there at once (a sync).
  const double ra0 = std::fmod(lst_hours_libnova(double(std::time(nullptr))) - 2.0 + 24, 24);
  char coords[120];
  auto goto_dec = [&](const char* how, double dec) {
    std::snprintf(coords, sizeof coords, ".EQUATORIAL_EOD_COORD.RA;DEC=%.6f;%.4f", ra0, dec);
    return server.set(mount + ".ON_COORD_SET." + how + "=On") && server.set(mount + coords);
  };
  ASSERT_TRUE(goto_dec("SYNC", 10));
  ASSERT_TRUE(IndiServer::wait_for(
      [&] {
        return server.get1("Plumb.PLUMB_HORIZON._STATE") == "Ok" &&
               std::abs(server.number("Plumb.PLUMB_HORIZON.ALT") - altitude_deg(2, 10)) < 1;
      },
      10))
      << server.log();

  // Slew to Dec −40° (altitude −2°), through the limit.
  const double t_slew = listener.now();
  ASSERT_TRUE(goto_dec("SLEW", -40));
  const std::string sent = "TELESCOPE_ABORT_MOTION sent to '" + mount + "'";
  double t_abort = -1;
  ASSERT_TRUE(listener.wait_for(
      [&](const std::vector<XmlEvent>& ev) {
        for (const XmlEvent& e : ev)
          if (e.t_s > t_slew && e.device == "Plumb" && e.message.find(sent) != std::string::npos) {
            t_abort = e.t_s;
            for (const XmlEvent& m : ev)
              if (m.t_s > t_abort && m.is(mount, "EQUATORIAL_EOD_COORD") && m.state != "Busy")
                return true;
          }
        return false;
      },
      30))
      << transcript(listener.events(), mount);
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));  // the mount's next reports
  std::vector<XmlEvent> events = listener.events();
  const std::vector<MountReport> r = mount_reports(events, t_slew);
  double trip_deg = NAN;  // the trip altitude Plumb showed before the abort
  for (const XmlEvent& e : events)
    if (e.t_s < t_abort && e.is("Plumb", "PLUMB_HORIZON") && std::isfinite(e.number("LIMIT")))
      trip_deg = e.number("LIMIT");
  ASSERT_TRUE(std::isfinite(trip_deg));
  EXPECT_TRUE(has_message(events, "Plumb", "the horizon switch tripped", t_slew));

  // The mount's rate and reaction time, from its own reports while it slewed.
  size_t below = 0;  // the first report below the trip altitude
  while (below < r.size() && r[below].alt_deg >= trip_deg) ++below;
  ASSERT_GT(below, 2u);
  ASSERT_LT(below, r.size());
  std::vector<double> intervals;
  for (size_t i = 1; i <= below; ++i) intervals.push_back(r[i].t_s - r[i - 1].t_s);
  std::sort(intervals.begin(), intervals.end());
  const double reaction_s = intervals[intervals.size() / 2];
  const double rate_deg_s =
      (r[below - 1].alt_deg - r[below].alt_deg) / (r[below].t_s - r[below - 1].t_s);
  ASSERT_GT(rate_deg_s, 0);
  // Where it stopped: its last report, and it stays there (not Busy, no motion).
  const MountReport& last = r.back();
  EXPECT_FALSE(last.busy);
  size_t stop = r.size() - 1;
  while (stop > 0 && std::abs(r[stop - 1].dec_deg - last.dec_deg) < 1e-6) --stop;
  EXPECT_GE(r.size() - stop, 3u) << "not seen at rest";
  const double bin_s = 0.1;
  EXPECT_GE(last.alt_deg, trip_deg - rate_deg_s * (bin_s + reaction_s))
      << "stopped at " << last.alt_deg << "°, trip " << trip_deg << "°";
  // The true crossing, between the last report above the trip and the first below it.
  const double t_cross = r[below - 1].t_s + (r[below - 1].alt_deg - trip_deg) / rate_deg_s;
  double t_idle = -1;
  for (const XmlEvent& e : events)
    if (t_idle < 0 && e.t_s > t_abort && e.is(mount, "EQUATORIAL_EOD_COORD") && e.state != "Busy")
      t_idle = e.t_s;
  std::printf(
      "[ measured ] mount %.2f deg/s in altitude, reports every %.0f ms; trip altitude %.3f deg; "
      "crossing -> abort sent %.0f ms (the mount's first report below -> abort sent %.0f ms); "
      "abort sent -> mount stopped (Idle) %.0f ms; stopped at %.3f deg: %.3f deg past the trip "
      "altitude (%.0f ms at the slew rate)\n",
      rate_deg_s, reaction_s * 1e3, trip_deg, (t_abort - t_cross) * 1e3,
      (t_abort - r[below].t_s) * 1e3, (t_idle - t_abort) * 1e3, last.alt_deg,
      trip_deg - last.alt_deg, (trip_deg - last.alt_deg) / rate_deg_s * 1e3);

  // Below the limit, a new slew further down is aborted as it starts.
  const double t_again = listener.now();
  ASSERT_TRUE(goto_dec("SLEW", -60));
  EXPECT_TRUE(listener.wait_for(
      [&](const std::vector<XmlEvent>& ev) {
        return has_message(ev, "Plumb", "a slew started below the limit", t_again);
      },
      10))
      << server.log();
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  const std::vector<MountReport> r2 = mount_reports(listener.events(), t_again);
  ASSERT_FALSE(r2.empty());
  EXPECT_FALSE(r2.back().busy);
  EXPECT_GE(r2.back().alt_deg, last.alt_deg - rate_deg_s * (bin_s + reaction_s));

  // A slew back above the limit (Dec −10°, altitude 26°) is let through, and the switch clears.
  const double t_up = listener.now();
  ASSERT_TRUE(goto_dec("SLEW", -10));
  EXPECT_TRUE(listener.wait_for(
      [&](const std::vector<XmlEvent>& ev) {
        return has_message(ev, "Plumb", "let through", t_up);
      },
      10));
  EXPECT_TRUE(IndiServer::wait_for(
      [&] {
        return std::abs(server.number(mount + ".EQUATORIAL_EOD_COORD.DEC") + 10) < 0.01 &&
               server.get1("Plumb.PLUMB_HORIZON._STATE") == "Ok";
      },
      20))
      << server.log();
  EXPECT_FALSE(has_message(listener.events(), "Plumb", sent, t_up));
}

}  // namespace
