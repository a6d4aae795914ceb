// The firmware module's register-level I²C models (firmware/hal/host/virtual_devices.h) on a
// SimavrNode's TWI bus, so the real image talks to the same devices as the host build.
//
// The models keep their own clock and sample their physics when advanced; the adapter
// advances them to the node's simulated time (cycles / clock) at every START. `time_scale`
// runs the device clock faster than the CPU's: with 2.0 an 800 Hz accelerometer delivers
// 1600 samples per CPU second, which is how the maximum sustained sample rate is measured.
//
//   firmware::VirtualMma845x accel(source);
//   FirmwareDevice accel_on_bus(*node, accel);
//   node->attach(&accel_on_bus);
//
// Header-only: linking needs the firmware library (for the models) only where they are used.
#pragma once

#include "fil/simavr_node.h"
#include "firmware/hal/host/virtual_devices.h"

namespace plumb::fil {

class FirmwareDevice : public TwiDevice {
 public:
  // Neither is owned; both must outlive the adapter.
  FirmwareDevice(const SimavrNode& node, firmware::I2cDevice& device, double time_scale = 1.0)
      : node_(node), device_(device), time_scale_(time_scale) {}

  uint8_t address() const override { return device_.address(); }
  bool start(bool read) override {
    device_.advance_to(time_scale_ * static_cast<double>(node_.cycle()) / node_.frequency_hz());
    return device_.start(read);
  }
  bool write(uint8_t byte) override { return device_.write(byte); }
  uint8_t read() override { return device_.read(); }
  void stop() override { device_.stop(); }

  void set_time_scale(double time_scale) { time_scale_ = time_scale; }

 private:
  const SimavrNode& node_;
  firmware::I2cDevice& device_;
  double time_scale_;
};

}  // namespace plumb::fil
