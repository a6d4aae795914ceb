// The horizon interlock in the real images under simavr (docs/interlock.md,
// docs/firmware-in-the-loop.md), each test on the ATmega328P and on the ATmega16A (the 8535's
// pin-compatible successor; the 8535 itself has no room for the interlock and simavr no core
// for it): the output pin (PD3) read from the simulated port, the
// virtual MMA8453Q driven by the sensor physics simulator (ideal unit, noise on) through
// altitudes set by each test, faults injected between the firmware and the accelerometer.
//   - the pin trips within one bin of the true altitude crossing limit + margin (a descent);
//   - it reads stop at power-up, on a NAK, stuck data, a wrong WHO_AM_I, without a record,
//     with a corrupted one, and in the bootloader after the watchdog reset into it;
//   - it holds its state through a silent bus and through corrupted frames;
//   - the record is loaded, read back and verified over the bus; the ATmega8 image (the
//     simavr proxy of the paper's ATmega8535, no room for the interlock) answers with "unknown
//     command", which the host names.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "core/units.h"
#include "fil/bus_master.h"
#include "fil/sensor_node.h"
#include "firmware/app/eeprom_layout.h"
#include "firmware/app/interlock.h"
#include "protocol/interlock_link.h"
#include "protocol/master.h"
#include "sim/sensor.h"

namespace plumb::fil {
namespace {

namespace pr = plumb::protocol;
namespace fw = plumb::firmware;

constexpr uint8_t kNode = 7;
constexpr double kBinS = 0.1;        // 80 samples at 800 Hz
constexpr double kLimitDeg = 10.0;   // the user's limit
constexpr double kMarginDeg = 0.75;  // docs/interlock.md's margin for the paper's unit
constexpr double kHysteresisDeg = 2.0;
constexpr double kTripDeg = kLimitDeg + kMarginDeg;
constexpr double kClearDeg = kTripDeg + kHysteresisDeg;
constexpr double kBootUs = 150000;

// The ideal ±2 g unit's record (1 count = 1/256 g, optical axis x): trip at limit + margin,
// clear at trip + hysteresis, |a| within 0.9–1.1 g.
std::vector<uint8_t> ideal_record() {
  fw::InterlockConfig c{};
  c.range_code = pr::kRange2g;
  for (int e = 0; e < 9; ++e) c.matrix[e] = (e % 4 == 0) ? (1 << 28) : 0;
  c.t0 = 20 * 128;
  c.axis[0] = 1 << 30;
  c.sin_trip = static_cast<int32_t>(std::lround(std::sin(kTripDeg * units::kDeg) * 1073741824.0));
  c.sin_clear = static_cast<int32_t>(std::lround(std::sin(kClearDeg * units::kDeg) * 1073741824.0));
  c.norm_lo = static_cast<uint32_t>(0.81 * 268435456.0);
  c.norm_hi = static_cast<uint32_t>(1.21 * 268435456.0);
  std::vector<uint8_t> rec(fw::kInterlockRecordSize);
  fw::interlock_encode(c, rec.data());
  return rec;
}

class InterlockFirmwareRun : public ::testing::Test {
 protected:
  // Starts the node (with the record in EEPROM unless `record` is empty) and waits for boot.
  void start(const std::vector<uint8_t>& record, const FilTarget& target) {
    Result<FirmwareImages> images =
        find_firmware_images({std::string(PLUMB_BINARY_DIR) + "/firmware",
                              std::string(PLUMB_SOURCE_DIR) + "/build/firmware"},
                             target);
    ASSERT_TRUE(images.ok()) << images.status().message();
    SimavrSensorNodeOptions o;
    o.images = images.value();
    o.address = kNode;
    o.accel = [this](double t) {
      const double h = altitude_deg(t) * units::kDeg;
      return physics_.sample(Eigen::RowVector3d(std::sin(h), 0, std::cos(h)), 21.0).counts;
    };
    auto created = SimavrSensorNode::create(o);
    ASSERT_TRUE(created.ok()) << created.status().message();
    sensor_ = std::move(created).value();
    master_ = std::make_unique<SimavrMaster>(sensor_->mcu());
    if (!record.empty()) {
      sensor_->mcu().write_eeprom(fw::kEeInterlock, record);
      sensor_->mcu().power_on();
    }
    EXPECT_FALSE(pin()) << "stop from the first instruction (the pin is an input at reset)";
    // Through the bootloader and the application's start, until a first bin (100 ms of
    // samples) can have closed: stop, whatever the altitude.
    EXPECT_TRUE(holds(false, 0.09)) << "go before any bin";
    master_->wait_us(kBootUs - 90000);
    ASSERT_FALSE(sensor_->mcu().crashed());
  }
  bool pin() { return sensor_->mcu().output_pin_high('D', 3); }
  double now() const { return sensor_->now(); }
  void wait_s(double s) { master_->wait_us(s * 1e6); }
  // Runs for `s` seconds in 1 ms steps; the time of the pin's first change, or -1.
  double run_until_pin_changes(double s) {
    const bool was = pin();
    const double end = now() + s;
    while (now() < end) {
      master_->wait_us(1000);
      if (pin() != was) return now();
    }
    return -1;
  }
  // True when the pin kept `level` for `s` seconds (checked every ms).
  bool holds(bool level, double s) {
    const double end = now() + s;
    while (now() < end) {
      master_->wait_us(1000);
      if (pin() != level) return false;
    }
    return true;
  }
  pr::InterlockLink link() {
    return pr::InterlockLink(kNode, [this](const pr::Request& r) { return master_->transact(r); });
  }

  std::function<double(double)> altitude_deg = [](double) { return 20.0; };
  sim::SensorSimulator physics_{sim::ideal_profile(), 11};
  std::unique_ptr<SimavrSensorNode> sensor_;
  std::unique_ptr<SimavrMaster> master_;
};

// The tests of issue 15 §1, on each image that has the interlock.
class InterlockFirmware : public InterlockFirmwareRun,
                          public ::testing::WithParamInterface<FilTarget> {
 protected:
  void start(const std::vector<uint8_t>& record) {
    InterlockFirmwareRun::start(record, GetParam());
  }
};

TEST_P(InterlockFirmware, TripsWithinOneBinOfTheTrueCrossing) {
  // Level above the clearing altitude, then down through limit + margin at 2°/s (0.2° a bin,
  // eight times one bin's altitude noise).
  constexpr double kRateDegS = 2.0, kStartDeg = 13.0, kHoldS = 0.1;
  double descent_start = 1e9;
  altitude_deg = [&](double t) {
    return t < descent_start ? kStartDeg : kStartDeg - kRateDegS * (t - descent_start);
  };
  start(ideal_record());
  const double go_at = run_until_pin_changes(3 * kBinS);
  ASSERT_GT(go_at, 0) << "no go within 3 bins at " << kStartDeg << "° (clear " << kClearDeg << "°)";
  wait_s(kHoldS);
  ASSERT_TRUE(pin());
  descent_start = now();
  const double crossing = descent_start + (kStartDeg - kTripDeg) / kRateDegS;
  const double tripped = run_until_pin_changes(2.0);
  ASSERT_GT(tripped, 0) << "no trip in the descent";
  const double latency_s = tripped - crossing;
  // A bin's mean is the altitude at its middle, half a bin before its end: the first bin whose
  // mean is below the trip ends 0.5–1.5 bins after the crossing; with the bin's noise and the
  // 1 ms polling, within (0.4, 1.6) bins. Never before the crossing.
  std::printf(
      "%s interlock trip: %.1f ms after the true crossing of %.2f deg (%.2f bins, %.3f deg "
      "at %.1f deg/s)\n",
      GetParam().mcu, 1e3 * latency_s, kTripDeg, latency_s / kBinS, latency_s * kRateDegS,
      kRateDegS);
  EXPECT_GT(latency_s, 0.4 * kBinS);
  EXPECT_LT(latency_s, 1.6 * kBinS) << "more than one bin after the bin of the crossing";
  // Back up at 4°/s: stop until above the clearing altitude.
  constexpr double kUpDegS = 4.0;
  const double up_start = now();
  altitude_deg = [&](double t) { return kTripDeg - 0.3 + kUpDegS * (t - up_start); };
  const double cleared = run_until_pin_changes(2.0);
  ASSERT_GT(cleared, 0);
  const double clear_crossing = up_start + (kClearDeg - (kTripDeg - 0.3)) / kUpDegS;
  std::printf("%s interlock clear: %.1f ms after the true crossing of %.2f deg\n", GetParam().mcu,
              1e3 * (cleared - clear_crossing), kClearDeg);
  EXPECT_GT(cleared - clear_crossing, 0.4 * kBinS);
  EXPECT_LT(cleared - clear_crossing, 1.6 * kBinS);
}

TEST_P(InterlockFirmware, StopsOnEverySensorFault) {
  start(ideal_record());
  ASSERT_GT(run_until_pin_changes(3 * kBinS), 0) << "go at 20°";
  FaultyTwiDevice& bus = sensor_->accel_bus();
  struct Case {
    TwiFault fault;
    const char* what;
  };
  for (const Case& c :
       {Case{TwiFault::kNak, "I2C NAK"}, Case{TwiFault::kStuckData, "data stuck"}}) {
    ASSERT_TRUE(pin());
    const double t0 = now();
    bus.set_fault(c.fault);
    const double stopped = run_until_pin_changes(1.0);
    ASSERT_GT(stopped, 0) << c.what << ": no stop";
    std::printf("%s interlock stop on %s: %.1f ms after the fault\n", GetParam().mcu, c.what,
                1e3 * (stopped - t0));
    // Stuck: the first bin wholly stuck; NAK: no bin for twice the bin time.
    EXPECT_LT(stopped - t0, 3 * kBinS + 0.01) << c.what;
    Result<pr::InterlockStatus> st = link().state();
    ASSERT_TRUE(st.ok()) << st.status().message();
    EXPECT_EQ(st->reason, pr::kIlReasonSensorFault) << c.what;
    EXPECT_TRUE(holds(false, 3 * kBinS)) << c.what;
    bus.set_fault(TwiFault::kNone);
    // After a NAK the accelerometer still runs; the next complete bins clear the fault.
    EXPECT_GT(run_until_pin_changes(4 * kBinS), 0) << c.what << ": no recovery";
  }
  // A part that fails WHO_AM_I at start-up (here after a power cycle) never lets it go.
  bus.set_fault(TwiFault::kWrongWhoAmI);
  sensor_->mcu().power_on();
  EXPECT_TRUE(holds(false, kBootUs * 1e-6 + 5 * kBinS));
  Result<pr::InterlockStatus> st = link().state();
  ASSERT_TRUE(st.ok()) << st.status().message();
  EXPECT_EQ(st->reason, pr::kIlReasonSensorFault);
}

TEST_P(InterlockFirmware, StopsWithoutAValidRecordAndAfterAWatchdogReset) {
  start({});  // erased EEPROM at the record
  EXPECT_TRUE(holds(false, 4 * kBinS)) << "erased record";
  std::vector<uint8_t> rec = ideal_record();
  rec[40] ^= 0x01;  // one bit of the matrix: the CRC fails
  sensor_->mcu().write_eeprom(fw::kEeInterlock, rec);
  sensor_->mcu().power_on();
  master_->wait_us(kBootUs);
  EXPECT_TRUE(holds(false, 4 * kBinS)) << "corrupted record";
  Result<pr::InterlockStatus> v = link().verify();
  ASSERT_TRUE(v.ok()) << v.status().message();
  EXPECT_EQ(v->reason, pr::kIlReasonNoConfig);
  EXPECT_EQ(v->flags & pr::kIlStatusRecordOk, 0);
  // The intact record: go; then enter-bootloader, the watchdog reset into the bootloader.
  sensor_->mcu().write_eeprom(fw::kEeInterlock, ideal_record());
  sensor_->mcu().power_on();
  master_->wait_us(kBootUs);
  ASSERT_GT(run_until_pin_changes(3 * kBinS), 0);
  Result<pr::ReplyFrame> r = master_->transact(pr::make_enter_bootloader(kNode, 40));
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_GT(run_until_pin_changes(0.1), 0) << "the reset releases the pin: stop";
  EXPECT_TRUE(holds(false, 5 * kBinS)) << "stop while the bootloader runs";
}

TEST_P(InterlockFirmware, HoldsThroughASilentAndACorruptedBus) {
  start(ideal_record());
  ASSERT_GT(run_until_pin_changes(3 * kBinS), 0);
  EXPECT_TRUE(holds(true, 0.6)) << "silent bus";
  // The arithmetic runs a step per main-loop pass: the node keeps up with 800 Hz.
  Result<pr::ReplyFrame> c = master_->transact(pr::make_get_counters(kNode, 60));
  ASSERT_TRUE(c.ok()) << c.status().message();
  Result<pr::Counters> counters = pr::parse_counters(c.value());
  ASSERT_TRUE(counters.ok());
  EXPECT_EQ(counters->sample_overruns, 0);
  EXPECT_EQ(counters->i2c_errors, 0);
  // Corrupted frames to this node and noise words, for half a second: the pin does not move.
  std::mt19937 rng(5);
  std::vector<uint16_t> junk;
  for (int f = 0; f < 40; ++f) {
    std::vector<uint16_t> w =
        pr::make_interlock_write(kNode, static_cast<uint8_t>(f), 0, std::vector<uint8_t>(26, 0x00))
            .words();
    w[5 + f % 20] ^= 0x10;  // a bad CRC: an erased-looking record must never land
    junk.insert(junk.end(), w.begin(), w.end());
    for (int k = 0; k < 12; ++k) junk.push_back(static_cast<uint16_t>(rng() & 0xFF));
  }
  sensor_->mcu().send(junk);
  EXPECT_TRUE(holds(true, 0.5)) << "corrupted bus";
  // The receive interrupts of all that traffic and the stepped arithmetic still leave every
  // sample read in time (on the 7.37 MHz ATmega16A, coarser steps did not).
  c = master_->transact(pr::make_get_counters(kNode, 61));
  ASSERT_TRUE(c.ok()) << c.status().message();
  counters = pr::parse_counters(c.value());
  ASSERT_TRUE(counters.ok());
  EXPECT_EQ(counters->sample_overruns, 0) << "corrupted bus";
  Result<pr::InterlockStatus> st = link().verify();
  ASSERT_TRUE(st.ok()) << st.status().message();
  EXPECT_EQ(st->flags, pr::kIlStatusRecordOk) << "no corrupted frame wrote the record";
  // And at stop it stays stop.
  altitude_deg = [](double) { return 5.0; };
  ASSERT_GT(run_until_pin_changes(3 * kBinS), 0);
  sensor_->mcu().send(junk);
  EXPECT_TRUE(holds(false, 0.4));
}

TEST_P(InterlockFirmware, RecordLoadedReadBackAndVerifiedOverTheBus) {
  start({});
  const std::vector<uint8_t> rec = ideal_record();
  pr::InterlockLink l = link();
  Status s = l.load(rec);
  ASSERT_TRUE(s.ok()) << s.message();
  Result<std::vector<uint8_t>> back = l.read_record();
  ASSERT_TRUE(back.ok()) << back.status().message();
  EXPECT_EQ(back.value(), rec);
  std::vector<uint8_t> ee = sensor_->mcu().read_eeprom();
  EXPECT_TRUE(std::equal(rec.begin(), rec.end(), ee.begin() + fw::kEeInterlock));
  EXPECT_GT(run_until_pin_changes(3 * kBinS), 0) << "go at 20° once the record is in";
}

INSTANTIATE_TEST_SUITE_P(Images, InterlockFirmware, ::testing::Values(kFilAtmega328p, kFilAtmega16),
                         [](const ::testing::TestParamInfo<FilTarget>& info) {
                           return std::string(info.param.mcu);
                         });

TEST_F(InterlockFirmwareRun, TheAtmega8ImageSaysItHasNoInterlock) {
  start({}, kFilAtmega8);
  Result<pr::InterlockStatus> st = link().state();
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.status().message().find("node 7 firmware has no interlock"), std::string::npos)
      << st.status().message();
  Result<pr::ReplyFrame> id = master_->transact(pr::make_identify(kNode, 50));
  ASSERT_TRUE(id.ok());
  Result<pr::IdentifyReply> parsed = pr::parse_identify(id.value());
  ASSERT_TRUE(parsed.ok());
  EXPECT_EQ(parsed->capabilities & pr::kCapInterlock, 0);
}

}  // namespace
}  // namespace plumb::fil
