// A complete sensor node in the loop: the real application and bootloader images (the atmega8
// builds, proxy of the paper's ATmega8535, or the atmega328p builds) under simavr, with the
// firmware module's virtual MMA8453Q and two TMP117s on the TWI bus, and the EEPROM programmed as
// at manufacture.
//
// Tests, benchmarks and the bus simulator (`plumb sim`, as an alternative to HostNode) use it:
//
//   Result<FirmwareImages> images = find_firmware_images({build_dir + "/firmware"});
//   SimavrSensorNodeOptions o;
//   o.images = images.value();
//   o.address = 3;
//   o.accel = [&](double t_s) { return physics.sample(f, 20.0).counts; };  // ±2 g counts
//   auto node = SimavrSensorNode::create(o);     // powered on at t = 0
//   node.value()->advance_to(0.05);              // run the firmware for 50 ms
//
// The HostNode-shaped calls (advance_to, receive, take_output) let a bus simulator host it the
// same way as the host build: receive() puts a word on the node's receive line at the wire
// pace of the baud rate the firmware programmed (a word that arrives while the line is still
// busy follows the previous one), and output words carry the time their stop bit ends. Unlike
// HostNode, the node's timing is the real image's, cycle by cycle, at about 1.3x real time on
// one core (fil_bench): a few simavr nodes fit a real-time bus simulation, not dozens.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "core/status.h"
#include "fil/firmware_devices.h"
#include "fil/simavr_node.h"
#include "firmware/app/build_config.h"
#include "firmware/hal/host/virtual_devices.h"
#include "protocol/wire.h"

namespace plumb::fil {

// A target as simavr runs it: its core, the crystal the images are built for, and the
// firmware's facts about it (boot section, page size, queue, SRAM budget).
struct FilTarget {
  const char* mcu;
  uint32_t frequency_hz;
  firmware::Target target;
};
// The paper's ATmega8535, run on simavr's atmega8 core (same USART, TWI and vectors).
constexpr FilTarget kFilAtmega8 = {"atmega8", 7372800, firmware::kAtmega8535};
// The ATmega328P (Arduino Nano, Pro Mini) at 16 MHz, on simavr's native core.
constexpr FilTarget kFilAtmega328p = {"atmega328p", 16000000, firmware::kAtmega328p};
// The ATmega16A (the 8535's pin-compatible successor, with the interlock) on simavr's atmega16
// core, at the 8535 board's 7.3728 MHz.
constexpr FilTarget kFilAtmega16 = {"atmega16", 7372800, firmware::kAtmega16};

// The images `make firmware` writes for one target.
struct FirmwareImages {
  std::string app;         // node-<mcu>.elf
  std::string boot;        // boot-<mcu>.elf
  std::string app_second;  // a second application image (another patch number), if built
  FilTarget target = kFilAtmega8;
};

// Looks in $PLUMB_FIRMWARE_DIR first, then in each of `dirs`, for the images of `target`.
// kUnavailable, naming every place looked in and saying to run `make firmware`, when no
// directory holds both images.
Result<FirmwareImages> find_firmware_images(const std::vector<std::string>& dirs,
                                            const FilTarget& target = kFilAtmega8);

struct SimavrSensorNodeOptions {
  FirmwareImages images;
  // The core and crystal are the images' target's (create() sets simavr.mcu and frequency_hz).
  SimavrNodeOptions simavr;
  bool boot_reset = true;  // BOOTRST programmed: reset enters the bootloader, which starts the app
  uint8_t address = 1;     // programmed into EEPROM with `config` unless blank_eeprom
  uint32_t uid = 0x504C0001;
  protocol::Config config = firmware::kDefaultConfig;
  bool blank_eeprom = false;
  // Also write the EEPROM boot record (length and CRC of the application image) that marks
  // the application valid; without it the bootloader stays in control.
  bool app_record = true;
  firmware::AccelSource accel;  // required: counts at the ±2 g scale for time t (s)
  // The accelerometer: MMA8453Q (10-bit counts from `accel`) or MMA8451Q (14-bit counts;
  // the atmega328p images only, the 8 KiB ones have no room for its driver).
  firmware::AccelModel accel_model = firmware::AccelModel::kMma8453q;
  firmware::TempSource temp_lo;  // default: 20 °C
  firmware::TempSource temp_hi;  // default: 20 °C
  // Device clock / CPU clock: above 1 the sensors run faster than real time (rate tests).
  double device_time_scale = 1.0;
};

class SimavrSensorNode {
 public:
  static Result<std::unique_ptr<SimavrSensorNode>> create(SimavrSensorNodeOptions options);

  SimavrNode& mcu() { return *mcu_; }
  firmware::VirtualMma845x& accel() { return *accel_; }
  firmware::VirtualTmp117& temp_lo() { return *temp_lo_; }
  firmware::VirtualTmp117& temp_hi() { return *temp_hi_; }
  // The accelerometer as the firmware's TWI master sees it: set_fault() injects a NAK, a wrong
  // WHO_AM_I or stuck data (firmware_devices.h).
  FaultyTwiDevice& accel_bus() { return *accel_faults_; }

  double now() const;  // simulated seconds since creation
  void advance_to(double t_s);
  // A 9-bit word whose stop bit ends at t_s on the wire (HostNode's convention). The node is
  // first run up to the word's start bit if that lies ahead; a word whose start has already
  // passed goes on the wire now (at most one word time late).
  void receive(uint16_t word, double t_s);
  void receive(uint16_t word);
  struct TxWord {
    double t_s;  // end of the stop bit
    uint16_t word;
  };
  std::vector<TxWord> take_output();

 private:
  SimavrSensorNode() = default;

  SimavrSensorNodeOptions options_;
  std::unique_ptr<SimavrNode> mcu_;
  std::unique_ptr<firmware::VirtualMma845x> accel_;
  std::unique_ptr<firmware::VirtualTmp117> temp_lo_, temp_hi_;
  std::vector<std::unique_ptr<FirmwareDevice>> on_bus_;
  std::unique_ptr<FaultyTwiDevice> accel_faults_;
};

}  // namespace plumb::fil
