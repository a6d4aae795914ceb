// indi_plumb under a real indiserver, read and driven with indi_getprop / indi_setprop as any
// INDI client would. Each test runs its own server on a free loopback port with a private
// HOME and INDICONFIG, bounded in time, and kills the process group it started.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "core/units.h"
#include "indi/indi_server_support.h"
#include "io/csv.h"
#include "mount/model.h"
#include "sim/telescope.h"

namespace {

using namespace plumb::indi::test;
using plumb::units::kDeg;

struct Pointing {
  double ha_h, dec_deg;
  bool flip;
};

TEST(IndiServer, RaDecAltFollowTheSimulatedTelescope) {
  TestHome home("follow");
  IndiServer server(home);
  connect_simulated(server);

  // One binned reading has 1σ ≈ 40–60″ per axis (2e-4 g; docs/indi.md, indi_bench). The test
  // averages the errors of 4 successive polls (σ ≈ 30″) and allows 165″, plus 15″ in RA for
  // the 1 s resolution of INDI's timestamps.
  const double tol_arcsec = 165;
  const int polls = 4;
  for (const Pointing& p : {Pointing{2.0, 30.0, false}, Pointing{-3.0, -10.0, false},
                            Pointing{0.5, 60.0, true}, Pointing{-1.0, 20.0, true}}) {
    SCOPED_TRACE("ha " + std::to_string(p.ha_h) + " h, dec " + std::to_string(p.dec_deg));
    move_to(server, p.ha_h, p.dec_deg, p.flip);
    const double phi = kLatitudeDeg * kDeg, h = p.ha_h * 15 * kDeg, d = p.dec_deg * kDeg;
    // Altitude and azimuth from the spherical triangle, azimuth from north through east.
    const double alt =
        std::asin(std::sin(phi) * std::sin(d) + std::cos(phi) * std::cos(d) * std::cos(h));
    const double az =
        std::atan2(-std::cos(d) * std::sin(h),
                   std::sin(d) * std::cos(phi) - std::cos(d) * std::cos(h) * std::sin(phi));
    double sum_dra = 0, sum_ddec = 0, sum_dalt = 0, sum_daz = 0;
    std::string last_ts;
    for (int k = 0; k < polls; ++k) {
      if (k > 0) std::this_thread::sleep_for(std::chrono::milliseconds(300));  // a new poll
      auto v = server.get({"Plumb.EQUATORIAL_EOD_COORD.RA", "Plumb.EQUATORIAL_EOD_COORD.DEC",
                           "Plumb.EQUATORIAL_EOD_COORD._TS", "Plumb.HORIZONTAL_COORD.ALT",
                           "Plumb.HORIZONTAL_COORD.AZ", "Plumb.TELESCOPE_PIER_SIDE.PIER_EAST",
                           "Plumb.TELESCOPE_PIER_SIDE.PIER_WEST"});
      ASSERT_EQ(v.size(), 7u) << server.log();
      const double t = unix_from_indi_timestamp(v["Plumb.EQUATORIAL_EOD_COORD._TS"]);
      ASSERT_TRUE(std::isfinite(t));
      // RA = LST − HA, with the LST from libnova at the property's timestamp (+0.5 s, the
      // middle of the second it names).
      const double expected_ra_h = lst_hours_libnova(t + 0.5) - p.ha_h;
      sum_dra +=
          std::remainder(std::stod(v["Plumb.EQUATORIAL_EOD_COORD.RA"]) - expected_ra_h, 24.0) * 15 *
          3600 * std::cos(d);
      sum_ddec += (std::stod(v["Plumb.EQUATORIAL_EOD_COORD.DEC"]) - p.dec_deg) * 3600;
      sum_dalt += (std::stod(v["Plumb.HORIZONTAL_COORD.ALT"]) - alt / kDeg) * 3600;
      sum_daz += std::remainder(std::stod(v["Plumb.HORIZONTAL_COORD.AZ"]) - az / kDeg, 360.0) *
                 3600 * std::cos(alt);

      // Pier side: east of the pier (pointing west) when the mechanical hour angle is positive.
      const double mech_ha = p.flip ? p.ha_h + 12 : p.ha_h;
      const bool east = std::sin(mech_ha * 15 * kDeg) > 0;
      EXPECT_EQ(v["Plumb.TELESCOPE_PIER_SIDE.PIER_EAST"], east ? "On" : "Off");
      EXPECT_EQ(v["Plumb.TELESCOPE_PIER_SIDE.PIER_WEST"], east ? "Off" : "On");
    }
    EXPECT_LT(std::abs(sum_dra / polls), tol_arcsec + 15);
    EXPECT_LT(std::abs(sum_ddec / polls), tol_arcsec);
    EXPECT_LT(std::abs(sum_dalt / polls), tol_arcsec);
    EXPECT_LT(std::abs(sum_daz / polls), tol_arcsec);
  }
}

TEST(IndiServer, HorizonAlertFiresBelowTheLimitAndClearsAboveIt) {
  TestHome home("horizon");
  IndiServer server(home);
  connect_simulated(server);
  ASSERT_TRUE(server.set("Plumb.PLUMB_HORIZON_LIMIT.LIMIT;HYSTERESIS=10;1"));

  // On the meridian, altitude = 90° − (φ − δ).
  auto dec_for_alt = [](double alt_deg) { return alt_deg - 90 + kLatitudeDeg; };
  move_to(server, 0.0, dec_for_alt(30));
  EXPECT_EQ(server.get1("Plumb.PLUMB_HORIZON._STATE"), "Ok");
  // The weather interface carries the same state, for the Ekos Observatory module.
  EXPECT_EQ(server.get1("Plumb.WEATHER_STATUS._STATE"), "Ok");
  EXPECT_EQ(server.number("Plumb.WEATHER_PARAMETERS.WEATHER_PLUMB_ABOVE_LIMIT"), 1);
  EXPECT_NEAR(server.number("Plumb.PLUMB_HORIZON.ALT"), 30, 0.05);

  move_to(server, 0.0, dec_for_alt(5));
  EXPECT_EQ(server.get1("Plumb.PLUMB_HORIZON._STATE"), "Alert");
  EXPECT_EQ(server.get1("Plumb.WEATHER_STATUS._STATE"), "Alert");
  EXPECT_EQ(server.number("Plumb.WEATHER_PARAMETERS.WEATHER_PLUMB_ABOVE_LIMIT"), 0);
  // The trip altitude is the limit plus 3σ of the reading (tens of arcseconds).
  auto v = server.get(
      {"Plumb.PLUMB_HORIZON.ALT", "Plumb.PLUMB_HORIZON.LIMIT", "Plumb.PLUMB_HORIZON.MARGIN"});
  ASSERT_EQ(v.size(), 3u);
  EXPECT_NEAR(std::stod(v["Plumb.PLUMB_HORIZON.ALT"]), 5, 0.05);
  EXPECT_GT(std::stod(v["Plumb.PLUMB_HORIZON.LIMIT"]), 10);
  EXPECT_LT(std::stod(v["Plumb.PLUMB_HORIZON.LIMIT"]), 10.2);
  EXPECT_NEAR(std::stod(v["Plumb.PLUMB_HORIZON.MARGIN"]),
              std::stod(v["Plumb.PLUMB_HORIZON.ALT"]) - std::stod(v["Plumb.PLUMB_HORIZON.LIMIT"]),
              1e-6);

  // Inside the hysteresis band the alert holds; above it, it clears.
  move_to(server, 0.0, dec_for_alt(10.5));
  EXPECT_EQ(server.get1("Plumb.PLUMB_HORIZON._STATE"), "Alert");
  move_to(server, 0.0, dec_for_alt(12));
  EXPECT_EQ(server.get1("Plumb.PLUMB_HORIZON._STATE"), "Ok");
  EXPECT_EQ(server.get1("Plumb.WEATHER_STATUS._STATE"), "Ok");
  // A weather device as well as a telescope: INDI's driver interface bits 1 and 128.
  EXPECT_EQ(server.number("Plumb.DRIVER_INFO.DRIVER_INTERFACE"), 1 + 128);
}

TEST(IndiServer, ConfigurationIsSavedAndLoadedWithIndisConfigMechanism) {
  const TestHome home("config");
  {
    IndiServer server(home);
    ASSERT_TRUE(server.up());
    ASSERT_TRUE(server.set("Plumb.PLUMB_BRIDGE.ADDRESS=127.0.0.1:9123"));
    ASSERT_TRUE(server.set("Plumb.PLUMB_NODES.TUBE_NODE;HOUR_NODE=5;6"));
    ASSERT_TRUE(
        server.set("Plumb.PLUMB_FILES.MODEL;TUBE_CAL;HOUR_CAL=/obs/model.json;/obs/"
                   "tube.json;/obs/hour.json"));
    ASSERT_TRUE(server.set("Plumb.PLUMB_HORIZON_LIMIT.LIMIT=12.5"));
    ASSERT_TRUE(server.set("Plumb.PLUMB_AVERAGING.WINDOW=2.5"));
    ASSERT_TRUE(server.set("Plumb.PLUMB_LIMIT_ACTION.REPORT=On"));
    ASSERT_TRUE(server.set("Plumb.PLUMB_INDI_SERVER.HOST;PORT=obs.local;7625"));
    ASSERT_TRUE(server.set("Plumb.PLUMB_SNOOP.MOUNT_DEVICE=EQMod Mount"));
    // indi_setprop does not wait for the driver: save again until the file holds the last
    // setting made (a save may have overtaken it).
    ASSERT_TRUE(IndiServer::wait_for(
        [&] {
          if (!server.set("Plumb.CONFIG_PROCESS.CONFIG_SAVE=On")) return false;
          std::ifstream saved(home / "Plumb_config.xml");
          std::stringstream text;
          text << saved.rdbuf();
          return text.str().find("EQMod Mount") != std::string::npos;
        },
        10));
  }
  std::ifstream f(home / "Plumb_config.xml");
  std::stringstream xml;
  xml << f.rdbuf();
  EXPECT_NE(xml.str().find("PLUMB_BRIDGE"), std::string::npos) << xml.str();
  EXPECT_NE(xml.str().find("127.0.0.1:9123"), std::string::npos);

  IndiServer again(home);
  ASSERT_TRUE(again.up());
  auto v = again.get({"Plumb.PLUMB_BRIDGE.ADDRESS", "Plumb.PLUMB_NODES.TUBE_NODE",
                      "Plumb.PLUMB_NODES.HOUR_NODE", "Plumb.PLUMB_FILES.TUBE_CAL",
                      "Plumb.PLUMB_HORIZON_LIMIT.LIMIT", "Plumb.PLUMB_SNOOP.MOUNT_DEVICE",
                      "Plumb.PLUMB_AVERAGING.WINDOW", "Plumb.PLUMB_LIMIT_ACTION.REPORT",
                      "Plumb.PLUMB_LIMIT_ACTION.ABORT", "Plumb.PLUMB_INDI_SERVER.PORT"});
  EXPECT_EQ(v["Plumb.PLUMB_BRIDGE.ADDRESS"], "127.0.0.1:9123");
  EXPECT_EQ(std::stod(v["Plumb.PLUMB_NODES.TUBE_NODE"]), 5);
  EXPECT_EQ(std::stod(v["Plumb.PLUMB_NODES.HOUR_NODE"]), 6);
  EXPECT_EQ(v["Plumb.PLUMB_FILES.TUBE_CAL"], "/obs/tube.json");
  EXPECT_EQ(std::stod(v["Plumb.PLUMB_HORIZON_LIMIT.LIMIT"]), 12.5);
  EXPECT_EQ(v["Plumb.PLUMB_SNOOP.MOUNT_DEVICE"], "EQMod Mount");
  EXPECT_EQ(std::stod(v["Plumb.PLUMB_AVERAGING.WINDOW"]), 2.5);
  EXPECT_EQ(v["Plumb.PLUMB_LIMIT_ACTION.REPORT"], "On");
  EXPECT_EQ(v["Plumb.PLUMB_LIMIT_ACTION.ABORT"], "Off");
  EXPECT_EQ(v["Plumb.PLUMB_INDI_SERVER.PORT"], "7625");
}

// The coordinates are the mean of the last second of 0.1 s bins by default: the driver reads
// the (simulated) nodes every 100 ms between its 200 ms polls, so about 10 bins are averaged
// and their σ is about a third of one bin's; window 0 turns it off.
TEST(IndiServer, CoordinatesAreAveragedOverTheWindow) {
  TestHome home("average");
  IndiServer server(home);
  connect_simulated(server);
  EXPECT_EQ(server.number("Plumb.PLUMB_AVERAGING.WINDOW"), 1.0);
  move_to(server, 1.0, 20.0);
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));  // a full window at rest
  auto v = server.get({"Plumb.PLUMB_AVERAGE.BINS", "Plumb.PLUMB_AVERAGE.SIGMA_ARCSEC",
                       "Plumb.PLUMB_AVERAGE.AGE_S", "Plumb.PLUMB_AVERAGE._STATE",
                       "Plumb.PLUMB_SOLUTION.SIGMA_ARCSEC"});
  ASSERT_EQ(v.size(), 5u) << server.log();
  EXPECT_EQ(v["Plumb.PLUMB_AVERAGE._STATE"], "Ok");
  // 10 bins a second; the sampling timer may miss one or see one more at the window's edge.
  EXPECT_GE(std::stod(v["Plumb.PLUMB_AVERAGE.BINS"]), 7);
  EXPECT_LE(std::stod(v["Plumb.PLUMB_AVERAGE.BINS"]), 11);
  EXPECT_LT(std::stod(v["Plumb.PLUMB_AVERAGE.SIGMA_ARCSEC"]),
            std::stod(v["Plumb.PLUMB_SOLUTION.SIGMA_ARCSEC"]) / 2.4);
  EXPECT_GT(std::stod(v["Plumb.PLUMB_AVERAGE.AGE_S"]), 0.3);  // half a window, and more
  EXPECT_LT(std::stod(v["Plumb.PLUMB_AVERAGE.AGE_S"]), 0.8);

  ASSERT_TRUE(server.set("Plumb.PLUMB_AVERAGING.WINDOW=0"));
  ASSERT_TRUE(
      IndiServer::wait_for([&] { return server.get1("Plumb.PLUMB_AVERAGE._STATE") == "Idle"; }, 5));
  EXPECT_EQ(server.number("Plumb.PLUMB_AVERAGE.BINS"), 0);
}

TEST(IndiServer, ClaimsNoMotionItCannotPerform) {
  TestHome home("nomotion");
  IndiServer server(home);
  connect_simulated(server);
  EXPECT_EQ(server.get1("Plumb.EQUATORIAL_EOD_COORD._PERM"), "ro");
  EXPECT_EQ(server.get1("Plumb.HORIZONTAL_COORD._PERM"), "ro");
  // None of the motion properties a goto mount defines.
  auto v = server.get({"Plumb.TELESCOPE_ABORT_MOTION.ABORT", "Plumb.ON_COORD_SET.SLEW",
                       "Plumb.TELESCOPE_PARK.PARK", "Plumb.TELESCOPE_MOTION_NS.MOTION_NORTH"},
                      1);
  EXPECT_TRUE(v.empty());
}

// A mount driver to snoop: the simulated telescope then follows it (PLUMB_SIM_TARGET is
// refused), so the sensors see the position the mount reports, and the difference shown is
// the sensors' noise alone.
TEST(IndiServer, TheSimulatedTelescopeFollowsASnoopedMount) {
  TestHome home("snoop");
  IndiServer server(home, {"indi_simulator_telescope"});
  connect_simulated(server);
  ASSERT_TRUE(server.set("Telescope Simulator.CONNECTION.CONNECT=On"));
  ASSERT_TRUE(server.set(
      "Telescope Simulator.GEOGRAPHIC_COORD.LAT;LONG;ELEV=" + std::to_string(kLatitudeDeg) + ";" +
      std::to_string(kLongitudeDeg) + ";300"));
  ASSERT_TRUE(server.set("Plumb.PLUMB_LIMIT_ACTION.REPORT=On"));
  ASSERT_TRUE(server.set("Plumb.PLUMB_SNOOP.MOUNT_DEVICE=Telescope Simulator"));
  // Put the mount at HA 1 h, Dec 40° at once (a sync).
  const double ra_h = std::fmod(lst_hours_libnova(double(std::time(nullptr))) - 1.0 + 24, 24);
  ASSERT_TRUE(server.set("Telescope Simulator.ON_COORD_SET.SYNC=On"));
  char spec[160];
  std::snprintf(spec, sizeof spec, "Telescope Simulator.EQUATORIAL_EOD_COORD.RA;DEC=%.6f;40", ra_h);
  ASSERT_TRUE(server.set(spec));
  ASSERT_TRUE(IndiServer::wait_for(
      [&] {
        return std::abs(server.number("Plumb.PLUMB_MOUNT_DIFF.MOUNT_DEC") - 40) < 1e-3 &&
               std::abs(server.number("Plumb.EQUATORIAL_EOD_COORD.DEC") - 40) < 0.1;
      },
      10))
      << server.log();
  std::this_thread::sleep_for(std::chrono::milliseconds(1200));  // a full average at rest
  auto v =
      server.get({"Telescope Simulator.EQUATORIAL_EOD_COORD.RA",
                  "Telescope Simulator.EQUATORIAL_EOD_COORD.DEC", "Plumb.EQUATORIAL_EOD_COORD.RA",
                  "Plumb.EQUATORIAL_EOD_COORD.DEC", "Plumb.PLUMB_MOUNT_DIFF.MOUNT_RA",
                  "Plumb.PLUMB_MOUNT_DIFF.MOUNT_DEC", "Plumb.PLUMB_MOUNT_DIFF.SEPARATION_ARCSEC",
                  "Plumb.PLUMB_AVERAGE.SIGMA_ARCSEC"});
  ASSERT_EQ(v.size(), 8u);
  const double mra = std::stod(v["Telescope Simulator.EQUATORIAL_EOD_COORD.RA"]);
  const double mdec = std::stod(v["Telescope Simulator.EQUATORIAL_EOD_COORD.DEC"]);
  EXPECT_NEAR(std::stod(v["Plumb.PLUMB_MOUNT_DIFF.MOUNT_DEC"]), mdec, 1.0 / 3600);
  EXPECT_NEAR(std::remainder(std::stod(v["Plumb.PLUMB_MOUNT_DIFF.MOUNT_RA"]) - mra, 24.0) * 15 *
                  std::cos(mdec * kDeg),
              0, 1.0 / 3600 * 60);  // the simulator may have moved a little between reads
  // Separation recomputed here from the two devices' own coordinates (spherical cosines).
  const double r1 = std::stod(v["Plumb.EQUATORIAL_EOD_COORD.RA"]) * 15 * kDeg;
  const double d1 = std::stod(v["Plumb.EQUATORIAL_EOD_COORD.DEC"]) * kDeg;
  const double sep =
      std::acos(std::sin(d1) * std::sin(mdec * kDeg) +
                std::cos(d1) * std::cos(mdec * kDeg) * std::cos(r1 - mra * 15 * kDeg)) /
      kDeg * 3600;
  // The mount does not track after a sync, so its RA moves 15″/s: allow two polls of drift.
  EXPECT_NEAR(std::stod(v["Plumb.PLUMB_MOUNT_DIFF.SEPARATION_ARCSEC"]), sep, 30);
  // The sensors see where the mount says it is: the averaged σ is ≈ 20″; 4σ of it, the
  // RA drift between the mount's reports (0.25 s at 15″/s) and the 1 s timestamp resolution.
  EXPECT_LT(sep, 4 * std::stod(v["Plumb.PLUMB_AVERAGE.SIGMA_ARCSEC"]) + 4 + 15) << server.log();

  // The simulated mount follows the snooped one: it cannot be sent elsewhere.
  ASSERT_TRUE(server.set("Plumb.PLUMB_SIM_TARGET.HA;DEC;FLIP;RATE=0;10;0;60"));
  EXPECT_TRUE(IndiServer::wait_for(
      [&] { return server.get1("Plumb.PLUMB_SIM_TARGET._STATE") == "Alert"; }, 5));
}

}  // namespace

namespace {

// The real chain: `plumb sim` (firmware nodes on the sensor physics) → `plumb bridge` → the
// driver in bridge mode. The nodes sit at random attitudes, not on a telescope, so this checks
// the path, not the pointing: the tube sensor's raw reading the driver shows must be exactly
// one of the bins the simulated node closed (from `plumb sim --truth`).
TEST(IndiServer, BridgeModeShowsTheNodesLatestBins) {
  const fs::path plumb_exe = fs::path(PLUMB_BINARY_DIR) / "plumb";
  if (!fs::exists(plumb_exe)) GTEST_SKIP() << "needs " << plumb_exe << " (make builds it)";
  TestHome home("bridge");
  fs::create_directories(home);
  const fs::path sock = home / "bus.sock", port_file = home / "bridge.port";
  const fs::path truth = home / "truth.csv", model = home / "model.json";
  std::ofstream(model) << plumb::mount::model_to_json(plumb::sim::paper_telescope().truth);

  Child sim({plumb_exe.string(), "sim", "--socket", sock.string(), "--nodes", "1,2", "--truth",
             truth.string()},
            home / "sim.log");
  ASSERT_TRUE(IndiServer::wait_for([&] { return fs::exists(sock); }, 10))
      << read_all(home / "sim.log");
  const int bridge_port = free_port();
  const std::vector<std::string> bridge_args = {
      plumb_exe.string(),     "bridge",          "--bus",
      "sim:" + sock.string(), "--listen",        "127.0.0.1:" + std::to_string(bridge_port),
      "--port-file",          port_file.string()};
  auto bridge = std::make_unique<Child>(bridge_args, home / "bridge.log");
  ASSERT_TRUE(IndiServer::wait_for([&] { return fs::exists(port_file); }, 10))
      << read_all(home / "bridge.log");

  std::map<std::string, std::string> v;
  {
    IndiServer server(home);
    ASSERT_TRUE(server.up());
    ASSERT_TRUE(server.set("Plumb.PLUMB_BRIDGE.ADDRESS=127.0.0.1:" + std::to_string(bridge_port)));
    XmlListener listener(server.port());  // from before the connection: every message
    ASSERT_TRUE(listener.ok());
    ASSERT_TRUE(server.set("Plumb.PLUMB_NODES.TUBE_NODE;HOUR_NODE=1;2"));
    ASSERT_TRUE(server.set("Plumb.PLUMB_FILES.MODEL=" + model.string()));
    ASSERT_TRUE(server.set("Plumb.CONNECTION.CONNECT=On"));
    ASSERT_TRUE(IndiServer::wait_for(
        [&] { return server.get1("Plumb.PLUMB_SENSOR_TUBE._STATE") == "Ok"; }, 10))
        << server.log() << read_all(home / "bridge.log");

    // The coordinates are Alert with the reasons: these nodes are not on a telescope (the
    // solution is not ok), and INDI's default site (0°) is not the model's (47.9°).
    EXPECT_TRUE(listener.wait_for(
        [](const std::vector<XmlEvent>& events) {
          for (const XmlEvent& e : events)
            if (e.is("Plumb", "EQUATORIAL_EOD_COORD") && e.state == "Alert" &&
                e.message.find("site latitude") != std::string::npos)
              return true;
          return false;
        },
        5))
        << "no Alert naming the site latitude";
    // The bridge goes away: no data. It comes back on the same address: the driver
    // reconnects by itself and the readings flow again.
    ASSERT_TRUE(bridge->stop());
    EXPECT_TRUE(IndiServer::wait_for(
        [&] { return server.get1("Plumb.PLUMB_STATUS.FLAG") == "no-data"; }, 10));
    EXPECT_EQ(server.get1("Plumb.EQUATORIAL_EOD_COORD._STATE"), "Alert");
    EXPECT_EQ(server.get1("Plumb.PLUMB_HORIZON._STATE"), "Alert");  // unknown is stop
    fs::remove(port_file);
    bridge = std::make_unique<Child>(bridge_args, home / "bridge.log");
    ASSERT_TRUE(IndiServer::wait_for([&] { return fs::exists(port_file); }, 10));
    EXPECT_TRUE(IndiServer::wait_for(
        [&] { return server.get1("Plumb.PLUMB_STATUS.FLAG") != "no-data"; }, 10))
        << server.log();

    v = server.get({"Plumb.PLUMB_SENSOR_TUBE.NODE", "Plumb.PLUMB_SENSOR_TUBE.RAW_X",
                    "Plumb.PLUMB_SENSOR_TUBE.RAW_Y", "Plumb.PLUMB_SENSOR_TUBE.RAW_Z",
                    "Plumb.PLUMB_SENSOR_TUBE.TEMP_LO", "Plumb.PLUMB_SENSOR_HOUR.NODE",
                    "Plumb.PLUMB_STATUS.FLAG", "Plumb.EQUATORIAL_EOD_COORD.DEC"});
    ASSERT_EQ(v.size(), 8u);
  }
  ASSERT_TRUE(bridge->stop());
  ASSERT_TRUE(sim.stop()) << read_all(home / "sim.log");  // every truth row is then on disk

  EXPECT_EQ(std::stod(v["Plumb.PLUMB_SENSOR_TUBE.NODE"]), 1);
  EXPECT_EQ(std::stod(v["Plumb.PLUMB_SENSOR_HOUR.NODE"]), 2);
  const double raw[3] = {std::stod(v["Plumb.PLUMB_SENSOR_TUBE.RAW_X"]),
                         std::stod(v["Plumb.PLUMB_SENSOR_TUBE.RAW_Y"]),
                         std::stod(v["Plumb.PLUMB_SENSOR_TUBE.RAW_Z"])};
  EXPECT_NEAR(std::hypot(raw[0], raw[1], raw[2]), 1, 0.1);  // at rest, uncalibrated
  const double temp = std::stod(v["Plumb.PLUMB_SENSOR_TUBE.TEMP_LO"]);
  EXPECT_GT(temp, -40);
  EXPECT_LT(temp, 85);

  const plumb::io::CsvTable t = plumb::io::read_csv(truth.string());
  const size_t node = t.require("node"), n = t.require("n");
  const size_t sums[3] = {t.require("sum_x"), t.require("sum_y"), t.require("sum_z")};
  int matches = 0;
  for (size_t r = 0; r < t.rows(); ++r) {
    if (t.number(r, node) != 1) continue;
    bool same = true;
    for (int k = 0; k < 3; ++k)
      same = same && std::abs(t.number(r, sums[k]) / t.number(r, n) / 256.0 - raw[k]) < 1e-9;
    matches += same;
  }
  EXPECT_GE(matches, 1) << "the driver's raw reading is not a bin node 1 closed";
}

}  // namespace
