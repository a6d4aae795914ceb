// indi_plumb: plumb's live pointing as an INDI telescope device.
//
// A position sensor, like INDI's digital-setting-circles driver: it reports where the tube
// points and claims no motion it cannot perform (no goto, sync, park, tracking or abort).
// Everything numerical happens in DriverCore (driver_core.h) and the PositionSource behind
// it; this file only maps their values onto INDI properties. The property layout is in
// docs/indi.md.
#include <libindi/indicom.h>
#include <libindi/indidriver.h>
#include <libindi/inditelescope.h>
#include <libindi/lilxml.h>
#include <libnova/julian_day.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <memory>
#include <numbers>
#include <optional>
#include <string>

#include "indi/bridge_source.h"
#include "indi/driver_core.h"
#include "indi/sim_source.h"
#include "io/csv.h"
#include "mount/model.h"
#include "sensor/calibration.h"

namespace {

using plumb::indi::DriverConfig;
using plumb::indi::DriverCore;
using plumb::indi::HorizonState;
using plumb::indi::PierSide;
using plumb::indi::SensorSample;
using plumb::indi::SimulatedSource;
using plumb::indi::Snapshot;
using plumb::indi::SolutionFlag;

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kHour = std::numbers::pi / 12.0;
constexpr double kUnixEpochJd = 2440587.5;
constexpr double kArcsecPerRad = 206264.80624709636;
// Between polls the averaging reads the source at the nodes' bin rate (0.1 s bins), so that
// the average holds every bin whatever POLLING_PERIOD is.
constexpr int kSamplePeriodMs = 100;

const char* const kPlumbTab = "Plumb";
const char* const kSensorsTab = "Sensors";
const char* const kSimTab = "Simulation";
const char* const kSnoopTab = "Snoop";

double system_now_unix_s() {
  using namespace std::chrono;
  return duration<double>(system_clock::now().time_since_epoch()).count();
}

// Members of a sensor's read-only property, in this order.
const char* const kSensorMembers[][2] = {
    {"NODE", "Node"},
    {"RAW_X", "Raw x (g)"},
    {"RAW_Y", "Raw y (g)"},
    {"RAW_Z", "Raw z (g)"},
    {"CAL_X", "Calibrated x (g)"},
    {"CAL_Y", "Calibrated y (g)"},
    {"CAL_Z", "Calibrated z (g)"},
    {"SPREAD", "Spread (g)"},
    {"TEMP_LO", "Temp. below (°C)"},
    {"TEMP_HI", "Temp. above (°C)"},
    {"NORM_ERR", "|a| − 1 (g)"},
    {"CAL_FIT_RMS", "Calibration fit RMS (g)"},
};
constexpr int kSensorMemberCount = sizeof(kSensorMembers) / sizeof(kSensorMembers[0]);

class PlumbTelescope : public INDI::Telescope {
 public:
  PlumbTelescope() {
    setVersion(0, 1);
    SetTelescopeCapability(TELESCOPE_HAS_TIME | TELESCOPE_HAS_LOCATION | TELESCOPE_HAS_PIER_SIDE,
                           0);
    setTelescopeConnection(CONNECTION_NONE);
  }

  const char* getDefaultName() override { return "Plumb"; }

  bool initProperties() override {
    INDI::Telescope::initProperties();
    // A position sensor: clients read the coordinates, they cannot command a move.
    EqNP.p = IP_RO;

    HorizontalNP[0].fill("AZ", "Az (dd:mm:ss)", "%010.6m", 0, 360, 0, 0);
    HorizontalNP[1].fill("ALT", "Alt (dd:mm:ss)", "%010.6m", -90, 90, 0, 0);
    HorizontalNP.fill(getDeviceName(), "HORIZONTAL_COORD", "Horizontal Coord", MAIN_CONTROL_TAB,
                      IP_RO, 60, IPS_IDLE);

    HorizonNP[0].fill("ALT", "Sensor altitude (°)", "%.4f", -90, 90, 0, 0);
    HorizonNP[1].fill("LIMIT", "Trip altitude (°): limit + slew margin + 3σ", "%.4f", -90, 90, 0,
                      0);
    HorizonNP[2].fill("MARGIN", "Altitude above the trip (°)", "%.4f", -180, 180, 0, 0);
    HorizonNP.fill(getDeviceName(), "PLUMB_HORIZON", "Horizon limit", MAIN_CONTROL_TAB, IP_RO, 60,
                   IPS_IDLE);

    SolutionNP[0].fill("HA", "Hour angle (hh:mm:ss)", "%010.6m", -12, 12, 0, 0);
    SolutionNP[1].fill("LST", "Local sidereal time (hh:mm:ss)", "%010.6m", 0, 24, 0, 0);
    SolutionNP[2].fill("MECH_HA", "Mechanical hour angle (°)", "%.5f", -180, 180, 0, 0);
    SolutionNP[3].fill("MECH_DEC", "Mechanical declination (°)", "%.5f", -180, 180, 0, 0);
    SolutionNP[4].fill("SIGMA_ARCSEC", "1σ pointing (″)", "%.1f", 0, 1e7, 0, 0);
    SolutionNP[5].fill("RESIDUAL_G", "Solve residual (g)", "%.6f", 0, 10, 0, 0);
    SolutionNP[6].fill("MODEL_FIT_RMS_G", "Pointing fit RMS (g)", "%.6f", 0, 10, 0, 0);
    SolutionNP.fill(getDeviceName(), "PLUMB_SOLUTION", "Sensor solution", MAIN_CONTROL_TAB, IP_RO,
                    60, IPS_IDLE);

    AverageNP[0].fill("BINS", "Bins averaged", "%.0f", 0, 1e6, 0, 0);
    AverageNP[1].fill("SIGMA_ARCSEC", "1σ of the average (″)", "%.1f", 0, 1e7, 0, 0);
    AverageNP[2].fill("AGE_S", "Poll − mean time of the bins (s)", "%.2f", -1e6, 1e6, 0, 0);
    AverageNP.fill(getDeviceName(), "PLUMB_AVERAGE", "Averaged solution", MAIN_CONTROL_TAB, IP_RO,
                   60, IPS_IDLE);

    FlagTP[0].fill("FLAG", "Flag", "no-data");
    FlagTP[1].fill("SOURCE", "Source", "");
    FlagTP.fill(getDeviceName(), "PLUMB_STATUS", "Status", MAIN_CONTROL_TAB, IP_RO, 60, IPS_IDLE);

    for (int k = 0; k < 2; ++k) {
      INDI::PropertyNumber& p = k == 0 ? TubeSensorNP : HourSensorNP;
      for (int i = 0; i < kSensorMemberCount; ++i)
        p[i].fill(kSensorMembers[i][0], kSensorMembers[i][1], "%.6f", -1e6, 1e6, 0, 0);
      p.fill(getDeviceName(), k == 0 ? "PLUMB_SENSOR_TUBE" : "PLUMB_SENSOR_HOUR",
             k == 0 ? "Tube sensor" : "Hour-axis sensor", kSensorsTab, IP_RO, 60, IPS_IDLE);
    }

    // Configuration, kept with INDI's config mechanism (Options → Save).
    BridgeTP[0].fill("ADDRESS", "Bridge host:port", "127.0.0.1:7430");
    BridgeTP[1].fill("TOKEN", "Token (non-loopback)", "");
    BridgeTP.fill(getDeviceName(), "PLUMB_BRIDGE", "Bridge", kPlumbTab, IP_RW, 60, IPS_IDLE);

    NodesNP[0].fill("TUBE_NODE", "Tube sensor node", "%.0f", 1, 247, 1, 1);
    NodesNP[1].fill("HOUR_NODE", "Hour-axis sensor node (0: none)", "%.0f", 0, 247, 1, 2);
    NodesNP.fill(getDeviceName(), "PLUMB_NODES", "Nodes", kPlumbTab, IP_RW, 60, IPS_IDLE);

    FilesTP[0].fill("MODEL", "Mount model (model.json)", "");
    FilesTP[1].fill("TUBE_CAL", "Tube calibration (cal.json)", "");
    FilesTP[2].fill("HOUR_CAL", "Hour-axis calibration (cal.json)", "");
    FilesTP.fill(getDeviceName(), "PLUMB_FILES", "Files", kPlumbTab, IP_RW, 60, IPS_IDLE);

    LimitNP[0].fill("LIMIT", "Horizon limit (°)", "%.3f", -90, 90, 0.5, 10);
    LimitNP[1].fill("HYSTERESIS", "Hysteresis (°)", "%.3f", 0, 30, 0.1, 0.5);
    LimitNP[2].fill("SLEW_RATE", "Fastest slew (°/s)", "%.2f", 0, 90, 0.5, 0);
    LimitNP[3].fill("SLEW_ACCEL", "Slew acceleration (°/s²)", "%.2f", 0, 360, 0.5, 0);
    LimitNP[4].fill("LEVER_ARM", "Sensor to axis (m)", "%.2f", 0, 20, 0.1, 0);
    LimitNP.fill(getDeviceName(), "PLUMB_HORIZON_LIMIT", "Horizon limit", kPlumbTab, IP_RW, 60,
                 IPS_IDLE);

    AtmosphereNP[0].fill("PRESSURE", "Pressure (hPa, 0: no refraction)", "%.1f", 0, 1200, 1, 0);
    AtmosphereNP[1].fill("TEMPERATURE", "Temperature (°C)", "%.1f", -60, 60, 1, 10);
    AtmosphereNP.fill(getDeviceName(), "PLUMB_ATMOSPHERE", "Refraction", kPlumbTab, IP_RW, 60,
                      IPS_IDLE);

    AveragingNP[0].fill("WINDOW", "Average the last (s, 0: off)", "%.2f", 0, 10, 0.5, 1.0);
    AveragingNP.fill(getDeviceName(), "PLUMB_AVERAGING", "Coordinates averaging", kPlumbTab, IP_RW,
                     60, IPS_IDLE);

    SnoopTP[0].fill("MOUNT_DEVICE", "Mount driver to compare", "");
    SnoopTP.fill(getDeviceName(), "PLUMB_SNOOP", "Compare with", kSnoopTab, IP_RW, 60, IPS_IDLE);

    MountDiffNP[0].fill("MOUNT_RA", "Mount RA (hh:mm:ss)", "%010.6m", 0, 24, 0, 0);
    MountDiffNP[1].fill("MOUNT_DEC", "Mount Dec (dd:mm:ss)", "%010.6m", -90, 90, 0, 0);
    MountDiffNP[2].fill("DRA_ARCSEC", "Sensors − mount, RA·cos δ (″)", "%.1f", -1e7, 1e7, 0, 0);
    MountDiffNP[3].fill("DDEC_ARCSEC", "Sensors − mount, Dec (″)", "%.1f", -1e7, 1e7, 0, 0);
    MountDiffNP[4].fill("SEPARATION_ARCSEC", "Separation (″)", "%.1f", 0, 1e7, 0, 0);
    MountDiffNP.fill(getDeviceName(), "PLUMB_MOUNT_DIFF", "Mount vs sensors", kSnoopTab, IP_RO, 60,
                     IPS_IDLE);

    SimTargetNP[0].fill("HA", "Point at hour angle (h)", "%010.6m", -12, 12, 0, 0);
    SimTargetNP[1].fill("DEC", "Point at declination (°)", "%010.6m", -90, 90, 0, 0);
    SimTargetNP[2].fill("FLIP", "Flipped side (0/1)", "%.0f", 0, 1, 1, 0);
    SimTargetNP[3].fill("RATE", "Slew rate (°/s)", "%.2f", 0.01, 90, 1, 5);
    SimTargetNP.fill(getDeviceName(), "PLUMB_SIM_TARGET", "Move simulated mount", kSimTab, IP_RW,
                     60, IPS_IDLE);

    SimTruthNP[0].fill("MECH_HA", "True mechanical HA (°)", "%.5f", -180, 180, 0, 0);
    SimTruthNP[1].fill("MECH_DEC", "True mechanical Dec (°)", "%.5f", -180, 180, 0, 0);
    SimTruthNP[2].fill("HA", "True pointing HA (hh:mm:ss)", "%010.6m", -12, 12, 0, 0);
    SimTruthNP[3].fill("DEC", "True pointing Dec (dd:mm:ss)", "%010.6m", -90, 90, 0, 0);
    SimTruthNP.fill(getDeviceName(), "PLUMB_SIM_TRUTH", "Simulator truth", kSimTab, IP_RO, 60,
                    IPS_IDLE);

    addAuxControls();
    setDefaultPollingPeriod(500);

    // The saved configuration is read here, before any client sees a definition, so that the
    // first values a client receives are the saved ones.
    load_saved(BridgeTP);
    load_saved(NodesNP);
    load_saved(FilesTP);
    load_saved(LimitNP);
    load_saved(AtmosphereNP);
    load_saved(AveragingNP);
    load_saved(SnoopTP);
    start_snoop();
    return true;
  }

  void ISGetProperties(const char* dev) override {
    INDI::Telescope::ISGetProperties(dev);
    defineProperty(&BridgeTP);
    defineProperty(&NodesNP);
    defineProperty(&FilesTP);
    defineProperty(&LimitNP);
    defineProperty(&AtmosphereNP);
    defineProperty(&AveragingNP);
    defineProperty(&SnoopTP);
  }

  bool updateProperties() override {
    INDI::Telescope::updateProperties();
    if (isConnected()) {
      defineProperty(&HorizontalNP);
      defineProperty(&HorizonNP);
      defineProperty(&SolutionNP);
      defineProperty(&AverageNP);
      defineProperty(&FlagTP);
      defineProperty(&TubeSensorNP);
      defineProperty(&HourSensorNP);
      defineProperty(&MountDiffNP);
      if (isSimulation()) {
        defineProperty(&SimTargetNP);
        defineProperty(&SimTruthNP);
      }
    } else {
      for (INDI::Property p :
           {INDI::Property(HorizontalNP), INDI::Property(HorizonNP), INDI::Property(SolutionNP),
            INDI::Property(AverageNP), INDI::Property(FlagTP), INDI::Property(TubeSensorNP),
            INDI::Property(HourSensorNP), INDI::Property(MountDiffNP), INDI::Property(SimTargetNP),
            INDI::Property(SimTruthNP)})
        deleteProperty(p.getName());
    }
    return true;
  }

  bool saveConfigItems(FILE* fp) override {
    INDI::Telescope::saveConfigItems(fp);
    for (INDI::Property p :
         {INDI::Property(BridgeTP), INDI::Property(NodesNP), INDI::Property(FilesTP),
          INDI::Property(LimitNP), INDI::Property(AtmosphereNP), INDI::Property(AveragingNP),
          INDI::Property(SnoopTP)})
      p.save(fp);
    return true;
  }

  bool ISNewNumber(const char* dev, const char* name, double values[], char* names[],
                   int n) override {
    if (dev != nullptr && std::strcmp(dev, getDeviceName()) == 0) {
      for (INDI::PropertyNumber* p : {std::addressof(NodesNP), std::addressof(LimitNP),
                                      std::addressof(AtmosphereNP), std::addressof(AveragingNP)}) {
        if (!p->isNameMatch(name)) continue;
        p->update(values, names, n);
        p->setState(IPS_OK);
        p->apply();
        apply_config();
        return true;
      }
      if (SimTargetNP.isNameMatch(name)) {
        SimTargetNP.update(values, names, n);
        return start_sim_move();
      }
    }
    return INDI::Telescope::ISNewNumber(dev, name, values, names, n);
  }

  bool ISNewText(const char* dev, const char* name, char* texts[], char* names[], int n) override {
    if (dev != nullptr && std::strcmp(dev, getDeviceName()) == 0) {
      for (INDI::PropertyText* p : {std::addressof(BridgeTP), std::addressof(FilesTP)}) {
        if (!p->isNameMatch(name)) continue;
        p->update(texts, names, n);
        p->setState(IPS_OK);
        p->apply();
        if (isConnected()) LOG_INFO("Reconnect for the new setting to take effect.");
        return true;
      }
      if (SnoopTP.isNameMatch(name)) {
        SnoopTP.update(texts, names, n);
        SnoopTP.setState(IPS_OK);
        SnoopTP.apply();
        start_snoop();
        return true;
      }
    }
    return INDI::Telescope::ISNewText(dev, name, texts, names, n);
  }

  bool ISSnoopDevice(XMLEle* root) override {
    const char* device = findXMLAttValu(root, "device");
    const char* property = findXMLAttValu(root, "name");
    const char* mount = SnoopTP[0].getText();
    if (mount != nullptr && mount[0] != '\0' && std::strcmp(device, mount) == 0 &&
        std::strcmp(property, "EQUATORIAL_EOD_COORD") == 0) {
      snooped_mount(root);
      return true;
    }
    return INDI::Telescope::ISSnoopDevice(root);
  }

 protected:
  bool Connect() override {
    const int tube_node = int(NodesNP[0].getValue()), hour_node = int(NodesNP[1].getValue());
    if (tube_node < 1 || hour_node < 0 || hour_node == tube_node) {
      LOGF_ERROR(
          "Not connected: the tube node (%d) must be a node address and the hour-axis "
          "node (%d) another one, or 0 for none (Plumb → Nodes).",
          tube_node, hour_node);
      return false;
    }
    plumb::Result<std::unique_ptr<plumb::indi::PositionSource>> source =
        isSimulation() ? make_simulated_source() : make_bridge_source();
    if (!source.ok()) {
      LOGF_ERROR("Not connected: %s", source.status().message().c_str());
      return false;
    }
    LOGF_INFO("Source: %s", source.value()->describe().c_str());
    core_ = std::make_unique<DriverCore>(std::move(source).value());
    apply_config();
    SetTimer(getCurrentPollingPeriod());
    sample_timer_ = IEAddPeriodicTimer(kSamplePeriodMs, &PlumbTelescope::sample_tick, this);
    return true;
  }

  bool Disconnect() override {
    if (sample_timer_ >= 0) IERmTimer(sample_timer_);
    sample_timer_ = -1;
    core_.reset();
    sim_ = nullptr;
    return true;
  }

  bool Handshake() override { return true; }

  bool updateLocation(double latitude, double longitude, double elevation) override {
    if (std::abs(latitude) > 90) return false;
    m_Location.latitude = latitude;
    m_Location.longitude = longitude;
    m_Location.elevation = elevation;
    apply_config();
    return true;
  }

  bool updateTime(ln_date* utc, double utc_offset) override {
    INDI_UNUSED(utc_offset);  // the offset is for display; the instant is UTC
    const double client_unix_s = (ln_get_julian_day(utc) - kUnixEpochJd) * 86400.0;
    clock_offset_s_ = client_unix_s - system_now_unix_s();
    LOGF_INFO("Clock set by the client: offset from the system clock %.1f s.", clock_offset_s_);
    apply_config();
    return true;
  }

  bool ReadScopeStatus() override {
    if (!core_) return false;
    const double now = system_now_unix_s();
    const Snapshot s = core_->update(now);
    publish_sim(now);
    if (!s.ok) {
      if (s.error != last_error_) LOGF_ERROR("No solution: %s", s.error.c_str());
      last_error_ = s.error;
      FlagTP[0].setText(plumb::indi::solution_flag_name(s.sample.flag));
      FlagTP.setState(IPS_ALERT);
      FlagTP.apply();
      HorizonNP.setState(IPS_IDLE);
      HorizonNP.apply();
      return false;
    }
    last_error_.clear();

    // Motion, Az/Alt and pier side follow every bin; RA/Dec is the averaged position.
    update_motion_state(s);
    NewRaDec(s.sky.ra_rad / kHour, s.sky.dec_rad / kDeg);

    HorizontalNP[0].setValue(s.bin_sky.az_rad / kDeg);
    HorizontalNP[1].setValue(s.bin_sky.alt_rad / kDeg);
    HorizontalNP.setState(IPS_OK);
    HorizontalNP.apply();

    setPierSide(s.bin_sky.pier == PierSide::kEast   ? PIER_EAST
                : s.bin_sky.pier == PierSide::kWest ? PIER_WEST
                                                    : PIER_UNKNOWN);

    publish_horizon(s);
    publish_solution(s);
    publish_average(s);
    for (const SensorSample& sensor : s.sample.sensors)
      publish_sensor(sensor.role == "hour" ? HourSensorNP : TubeSensorNP, sensor);
    publish_mount_difference(s);
    return true;
  }

 private:
  void load_saved(INDI::PropertyText& p) {
    char text[1024] = {0};  // paths and addresses
    for (size_t i = 0; i < p.size(); ++i)
      if (IUGetConfigText(getDeviceName(), p.getName(), p[i].getName(), text, sizeof text) == 0)
        p[i].setText(text);
  }

  void load_saved(INDI::PropertyNumber& p) {
    for (size_t i = 0; i < p.size(); ++i) {
      double v = 0;
      if (IUGetConfigNumber(getDeviceName(), p.getName(), p[i].getName(), &v) == 0)
        p[i].setValue(v);
    }
  }

  // The text of a file named in PLUMB_FILES, or a Status naming the file and what is wrong.
  static plumb::Result<std::string> read_file(const char* what, const char* path) {
    try {
      return plumb::io::read_text_file(path);
    } catch (const plumb::io::InputError& e) {
      return plumb::Status(plumb::StatusCode::kInvalidInput,
                           std::string(what) + ": " + e.what() + " (set it in Plumb → Files)");
    }
  }

  plumb::Result<plumb::mount::MountModel> load_model() {
    const char* path = FilesTP[0].getText();
    plumb::Result<std::string> text = read_file("mount model", path);
    if (!text.ok()) return text.status();
    plumb::Result<plumb::mount::MountModel> m = plumb::mount::parse_model_json(text.value());
    if (!m.ok())
      return plumb::Status(m.status().code(), std::string(path) + ": " + m.status().message());
    return m;
  }

  // An empty path is the identity calibration (readings already calibrated, in g).
  plumb::Result<plumb::sensor::Calibration> load_calibration(const char* what, const char* path) {
    if (path == nullptr || path[0] == '\0') {
      LOGF_WARN("No %s file: its readings are used as if calibrated.", what);
      return plumb::sensor::Calibration();
    }
    plumb::Result<std::string> text = read_file(what, path);
    if (!text.ok()) return text.status();
    plumb::Result<plumb::sensor::Calibration> cal =
        plumb::sensor::parse_calibration_json(text.value());
    if (!cal.ok())
      return plumb::Status(cal.status().code(), std::string(path) + ": " + cal.status().message());
    // Eq. 18: a calibration made elsewhere reads in units of gravity here once relocated.
    if (cal->calibration_site() && m_Location.latitude != 0) {
      plumb::Result<plumb::sensor::Calibration> here =
          cal->relocated({m_Location.latitude * kDeg, m_Location.elevation});
      if (here.ok()) return here;
    }
    return cal;
  }

  plumb::Result<std::unique_ptr<plumb::indi::PositionSource>> make_simulated_source() {
    SimulatedSource::Options options;
    options.bin_period_s = 0.1;  // a node's bins: the driver reads each once or more
    if (m_Location.latitude != 0) options.latitude_rad = m_Location.latitude * kDeg;
    options.tube_node = int(NodesNP[0].getValue());
    options.hour_node = int(NodesNP[1].getValue());
    if (FilesTP[0].getText() != nullptr && FilesTP[0].getText()[0] != '\0') {
      plumb::Result<plumb::mount::MountModel> model = load_model();
      if (!model.ok()) return model.status();
      options.model = model.value();
    }
    auto sim = std::make_unique<SimulatedSource>(options);
    sim_ = sim.get();
    return std::unique_ptr<plumb::indi::PositionSource>(std::move(sim));
  }

  plumb::Result<std::unique_ptr<plumb::indi::PositionSource>> make_bridge_source() {
    plumb::Result<plumb::mount::MountModel> model = load_model();
    if (!model.ok()) return model.status();
    plumb::Result<plumb::sensor::Calibration> tube_cal =
        load_calibration("tube calibration", FilesTP[1].getText());
    if (!tube_cal.ok()) return tube_cal.status();
    const int tube_node = int(NodesNP[0].getValue());
    int hour_node = int(NodesNP[1].getValue());
    std::optional<plumb::sensor::Calibration> hour_cal;
    if (hour_node > 0) {
      plumb::Result<plumb::sensor::Calibration> c =
          load_calibration("hour-axis calibration", FilesTP[2].getText());
      if (!c.ok()) return c.status();
      hour_cal = c.value();
    }
    if (hour_node > 0 && !model->has_hour_sensor) {
      LOGF_WARN("The model has no hour-axis sensor: node %d is shown but not solved with.",
                hour_node);
    }
    auto reader =
        plumb::indi::BridgeNodeReader::connect(BridgeTP[0].getText(), BridgeTP[1].getText());
    if (!reader.ok()) return reader.status();
    sim_ = nullptr;
    return std::unique_ptr<plumb::indi::PositionSource>(std::make_unique<plumb::indi::BridgeSource>(
        std::move(reader).value(), plumb::live::Setup{.model = std::move(model).value(),
                                                      .tube_node = tube_node,
                                                      .hour_node = hour_node,
                                                      .tube_cal = std::move(tube_cal).value(),
                                                      .hour_cal = std::move(hour_cal)}));
  }

  void apply_config() {
    if (!core_) return;
    DriverConfig c = core_->config();
    c.site.latitude_rad = m_Location.latitude * kDeg;
    c.site.longitude_rad = m_Location.longitude * kDeg;
    c.site.height_m = m_Location.elevation;
    c.horizon_limit_rad = LimitNP[0].getValue() * kDeg;
    c.horizon_hysteresis_rad = LimitNP[1].getValue() * kDeg;
    c.slew_rate_rad_s = LimitNP[2].getValue() * kDeg;
    c.slew_accel_rad_s2 = LimitNP[3].getValue() * kDeg;
    c.lever_arm_m = LimitNP[4].getValue();
    c.atmosphere.pressure_hpa = AtmosphereNP[0].getValue();
    c.atmosphere.temperature_c = AtmosphereNP[1].getValue();
    c.clock_offset_s = clock_offset_s_;
    c.average_window_s = AveragingNP[0].getValue();
    if (plumb::Status st = core_->set_config(c); !st.ok())
      LOGF_ERROR("Configuration not applied: %s", st.message().c_str());
  }

  void start_snoop() {
    if (core_) core_->clear_mount_position();
    MountDiffNP.setState(IPS_IDLE);
    const char* mount = SnoopTP[0].getText();
    if (mount != nullptr && mount[0] != '\0') {
      IDSnoopDevice(mount, "EQUATORIAL_EOD_COORD");
      LOGF_INFO("Comparing with mount driver '%s'.", mount);
    }
  }

  void snooped_mount(XMLEle* root) {
    double ra_h = NAN, dec_deg = NAN;
    for (XMLEle* ep = nextXMLEle(root, 1); ep != nullptr; ep = nextXMLEle(root, 0)) {
      const char* member = findXMLAttValu(ep, "name");
      double v = 0;
      if (f_scansexa(pcdataXMLEle(ep), &v) != 0) continue;
      if (std::strcmp(member, "RA") == 0) ra_h = v;
      if (std::strcmp(member, "DEC") == 0) dec_deg = v;
    }
    if (!core_ || std::isnan(ra_h) || std::isnan(dec_deg)) return;
    core_->set_mount_position(ra_h * kHour, dec_deg * kDeg);
  }

  bool start_sim_move() {
    if (sim_ == nullptr) {
      SimTargetNP.setState(IPS_ALERT);
      SimTargetNP.apply("The simulated mount exists only in simulation mode, when connected.");
      return false;
    }
    const double now = system_now_unix_s();
    sim_->set_slew_rate(SimTargetNP[3].getValue() * kDeg);
    const plumb::Result<plumb::indi::MechanicalAngles> target =
        sim_->set_target({SimTargetNP[0].getValue() * kHour, SimTargetNP[1].getValue() * kDeg},
                         SimTargetNP[2].getValue() >= 0.5, now);
    if (!target.ok()) {
      SimTargetNP.setState(IPS_ALERT);
      SimTargetNP.apply("%s", target.status().message().c_str());
      return false;
    }
    SimTargetNP.setState(IPS_BUSY);
    SimTargetNP.apply();
    return true;
  }

  void publish_sim(double now) {
    if (sim_ == nullptr) return;
    const plumb::indi::MechanicalAngles truth = sim_->truth(now);
    SimTruthNP[0].setValue(truth.ha_rad / kDeg);
    SimTruthNP[1].setValue(truth.dec_rad / kDeg);
    const plumb::indi::HaDec pointing = sim_->true_pointing(now);
    SimTruthNP[2].setValue(pointing.ha_rad / kHour);
    SimTruthNP[3].setValue(pointing.dec_rad / kDeg);
    SimTruthNP.setState(IPS_OK);
    SimTruthNP.apply();
    if (SimTargetNP.getState() == IPS_BUSY && !sim_->moving(now)) {
      SimTargetNP.setState(IPS_OK);
      SimTargetNP.apply();
    }
  }

  // The sensors see motion: Busy while the tube turns faster than a slew threshold.
  void update_motion_state(const Snapshot& s) {
    constexpr double kSlewingRadPerS = 0.05 * kDeg;
    if (have_last_ && s.utc_unix_s > last_time_s_) {
      const double sep = plumb::indi::separation_rad(last_ha_rad_, last_dec_rad_, s.bin_sky.ha_rad,
                                                     s.bin_sky.dec_rad);
      TrackState =
          sep / (s.utc_unix_s - last_time_s_) > kSlewingRadPerS ? SCOPE_SLEWING : SCOPE_IDLE;
    }
    have_last_ = true;
    last_time_s_ = s.utc_unix_s;
    last_ha_rad_ = s.bin_sky.ha_rad;
    last_dec_rad_ = s.bin_sky.dec_rad;
  }

  void publish_horizon(const Snapshot& s) {
    HorizonNP[0].setValue(s.sample.alt_rad / kDeg);
    HorizonNP[1].setValue(s.horizon_trip_rad / kDeg);
    HorizonNP[2].setValue(s.horizon_margin_rad / kDeg);
    HorizonNP.setState(s.horizon == HorizonState::kBelow   ? IPS_ALERT
                       : s.horizon == HorizonState::kAbove ? IPS_OK
                                                           : IPS_IDLE);
    if (s.horizon_changed && s.horizon == HorizonState::kBelow)
      LOGF_WARN("Horizon limit crossed: the tube is at %.2f° altitude, the limit is %.2f°.",
                s.sample.alt_rad / kDeg, core_->config().horizon_limit_rad / kDeg);
    else if (s.horizon_changed && s.horizon == HorizonState::kAbove)
      LOGF_INFO("Tube above the horizon limit (%.2f° altitude).", s.sample.alt_rad / kDeg);
    HorizonNP.apply();
  }

  void publish_solution(const Snapshot& s) {
    SolutionNP[0].setValue(s.bin_sky.ha_rad / kHour);
    SolutionNP[1].setValue(s.bin_sky.lst_rad / kHour);
    SolutionNP[2].setValue(s.sample.mech.ha_rad / kDeg);
    SolutionNP[3].setValue(s.sample.mech.dec_rad / kDeg);
    SolutionNP[4].setValue(s.sample.sigma_rad * kArcsecPerRad);
    SolutionNP[5].setValue(s.sample.residual_g);
    SolutionNP[6].setValue(s.sample.model_fit_rms_g);
    const bool good = s.sample.flag == SolutionFlag::kOk;
    SolutionNP.setState(good ? IPS_OK : IPS_ALERT);
    SolutionNP.apply();
    FlagTP[0].setText(plumb::indi::solution_flag_name(s.sample.flag));
    FlagTP[1].setText(core_->source().describe());
    FlagTP.setState(good ? IPS_OK : IPS_ALERT);
    FlagTP.apply();
  }

  // Idle while averaging is off; Alert when the average is flagged (the coordinates then show
  // the poll's bin, if that is not flagged).
  void publish_average(const Snapshot& s) {
    if (!s.average) {
      AverageNP[0].setValue(0);
      AverageNP[1].setValue(0);
      AverageNP[2].setValue(0);
      AverageNP.setState(IPS_IDLE);
    } else {
      AverageNP[0].setValue(double(s.average->bins));
      AverageNP[1].setValue(s.average->solution.sigma_rad * kArcsecPerRad);
      AverageNP[2].setValue(s.utc_unix_s - s.average->utc_unix_s);
      AverageNP.setState(s.average->solution.flag == SolutionFlag::kOk ? IPS_OK : IPS_ALERT);
    }
    AverageNP.apply();
  }

  static void sample_tick(void* self) {
    auto* t = static_cast<PlumbTelescope*>(self);
    if (t->core_) t->core_->sample(system_now_unix_s());
  }

  void publish_sensor(INDI::PropertyNumber& p, const SensorSample& sensor) {
    const double values[kSensorMemberCount] = {
        double(sensor.node),    sensor.raw_g[0],        sensor.raw_g[1],
        sensor.raw_g[2],        sensor.calibrated_g[0], sensor.calibrated_g[1],
        sensor.calibrated_g[2], sensor.spread_g,        sensor.temp_lo_c,
        sensor.temp_hi_c,       sensor.norm_error,      sensor.cal_fit_rms_g};
    for (int i = 0; i < kSensorMemberCount; ++i) p[i].setValue(values[i]);
    p.setState(IPS_OK);
    p.apply();
  }

  void publish_mount_difference(const Snapshot& s) {
    if (!s.mount) return;
    MountDiffNP[0].setValue(s.mount->mount_ra_rad / kHour);
    MountDiffNP[1].setValue(s.mount->mount_dec_rad / kDeg);
    MountDiffNP[2].setValue(s.mount->dra_arcsec);
    MountDiffNP[3].setValue(s.mount->ddec_arcsec);
    MountDiffNP[4].setValue(s.mount->separation_arcsec);
    MountDiffNP.setState(IPS_OK);
    MountDiffNP.apply();
  }

  std::unique_ptr<DriverCore> core_;
  SimulatedSource* sim_ = nullptr;  // owned by core_, when in simulation mode
  double clock_offset_s_ = 0;
  std::string last_error_;
  bool have_last_ = false;
  double last_time_s_ = 0, last_ha_rad_ = 0, last_dec_rad_ = 0;
  int sample_timer_ = -1;

  INDI::PropertyNumber HorizontalNP{2};
  INDI::PropertyNumber HorizonNP{3};
  INDI::PropertyNumber SolutionNP{7};
  INDI::PropertyNumber AverageNP{3};
  INDI::PropertyText FlagTP{2};
  INDI::PropertyNumber TubeSensorNP{kSensorMemberCount};
  INDI::PropertyNumber HourSensorNP{kSensorMemberCount};
  INDI::PropertyText BridgeTP{2};
  INDI::PropertyNumber NodesNP{2};
  INDI::PropertyText FilesTP{3};
  INDI::PropertyNumber LimitNP{5};
  INDI::PropertyNumber AtmosphereNP{2};
  INDI::PropertyNumber AveragingNP{1};
  INDI::PropertyText SnoopTP{1};
  INDI::PropertyNumber MountDiffNP{5};
  INDI::PropertyNumber SimTargetNP{4};
  INDI::PropertyNumber SimTruthNP{4};
};

// libindidriver's main() dispatches to every INDI::DefaultDevice that exists.
const std::unique_ptr<PlumbTelescope> telescope = std::make_unique<PlumbTelescope>();

}  // namespace
