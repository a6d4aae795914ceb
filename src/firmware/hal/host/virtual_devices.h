// Register-level models of the node's I2C devices, for the host build and the simavr harness.
//
// Each device is driven the way a TWI master drives the bus: start(read) after the address
// byte (returns the ACK), write() for each byte the master sends, read() for each byte it
// reads, stop() at a STOP (or before a repeated START to another device). This is the shape
// of the simavr harness's TwiDevice (src/fil), so an adapter there is a few lines. Time comes
// in through advance_to() before each transaction: the devices sample their physics at their
// own clock, not the master's.
//
// - VirtualMma845x: the MMA8453Q (WHO_AM_I 0x3A, 10-bit output) or the MMA8451Q (WHO_AM_I
//   0x1A, 14-bit output), whose register maps agree in everything the node uses: CTRL_REG1
//   (DR, LNOISE, ACTIVE), CTRL_REG2 (MODS), XYZ_DATA_CFG (FS, HPF_OUT) and HP_FILTER_CUTOFF
//   writable in standby; STATUS ZYXDR/ZYXOW; left-justified two's-complement output; register
//   auto-increment. While active it takes a sample every 1/ODR s from an AccelSource (counts at
//   the +-2 g scale: 256 per g for the MMA8453Q, 4096 for the MMA8451Q), scaled to the range and
//   clipped to the converter's range. Every sample the master reads (the burst reaches
//   OUT_Z_LSB while ZYXDR is set) is logged, as are activations, so a test can rebuild exactly
//   what went into each bin. The high-pass filter is not modelled: with HPF_OUT set the
//   output would lose its DC part, so the model reads 0 then, which a test of the driver's
//   configuration notices.
// - VirtualTmp117: temperature register (1/128 degC, big-endian, 0x8000 until the first
//   conversion), configuration, DEVICE_ID 0x0117; one conversion per `conversion_s`.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <vector>

namespace plumb::firmware {

class I2cDevice {
 public:
  virtual ~I2cDevice() = default;
  virtual uint8_t address() const = 0;   // 7-bit
  virtual bool start(bool read) = 0;     // true = ACK
  virtual bool write(uint8_t byte) = 0;  // true = ACK
  virtual uint8_t read() = 0;
  virtual void stop() = 0;
  virtual void advance_to(double t_s) = 0;  // simulated seconds, never decreasing
};

// Counts at the +-2 g scale (256 per g for the MMA8453Q, 4096 for the MMA8451Q) for the three
// axes at time t_s; may exceed the range.
using AccelSource = std::function<std::array<int16_t, 3>(double t_s)>;
// Degrees Celsius at time t_s.
using TempSource = std::function<double(double t_s)>;

enum class AccelModel : uint8_t {
  kMma8453q,  // 10-bit, WHO_AM_I 0x3A (the paper's)
  kMma8451q,  // 14-bit, WHO_AM_I 0x1A
};

class VirtualMma845x : public I2cDevice {
 public:
  explicit VirtualMma845x(AccelSource source, uint8_t address = 0x1C,
                          AccelModel model = AccelModel::kMma8453q);

  uint8_t address() const override { return address_; }
  bool start(bool read) override;
  bool write(uint8_t byte) override;
  uint8_t read() override;
  void stop() override;
  void advance_to(double t_s) override;

  AccelModel model() const { return model_; }
  int bits() const { return model_ == AccelModel::kMma8451q ? 14 : 10; }
  bool active() const { return (regs_[0x2A] & 1) != 0; }
  // Configuration registers as the master left them (for tests of the driver).
  uint8_t reg(uint8_t r) const { return r < regs_.size() ? regs_[r] : 0; }
  // Every sample read by the master, in order (counts after range scaling and clipping).
  const std::vector<std::array<int16_t, 3>>& delivered() const { return delivered_; }
  // Indices into delivered() at which the device was (re)activated.
  const std::vector<size_t>& activations() const { return activations_; }
  uint64_t samples_taken() const { return taken_; }
  uint64_t samples_overwritten() const { return overwritten_; }

 private:
  void take_sample();
  double period_s() const;

  AccelSource source_;
  uint8_t address_;
  AccelModel model_;
  std::array<uint8_t, 0x32> regs_{};
  uint8_t pointer_ = 0;
  bool pointer_next_ = false;  // the next written byte sets the register pointer
  double now_s_ = 0;
  double next_sample_s_ = 0;
  std::array<int16_t, 3> current_{};
  std::vector<std::array<int16_t, 3>> delivered_;
  std::vector<size_t> activations_;
  uint64_t taken_ = 0;
  uint64_t overwritten_ = 0;
};

class VirtualTmp117 : public I2cDevice {
 public:
  VirtualTmp117(TempSource source, uint8_t address, double conversion_s = 0.125);

  uint8_t address() const override { return address_; }
  bool start(bool read) override;
  bool write(uint8_t byte) override;
  uint8_t read() override;
  void stop() override {}
  void advance_to(double t_s) override;

  // The register value for a temperature: round(T * 128), clipped to int16.
  static int16_t encode(double temp_c);

 private:
  uint16_t reg(uint8_t r) const;

  TempSource source_;
  uint8_t address_;
  double conversion_s_;
  double next_conversion_s_;
  uint16_t temp_ = 0x8000;
  uint16_t config_ = 0x0220;
  uint8_t pointer_ = 0;
  uint8_t written_ = 0;  // bytes written since START
  uint8_t read_pos_ = 0;
  uint16_t write_value_ = 0;
};

// The TWI bus of one node: devices by address, and whole transactions as the HAL issues them.
class VirtualI2cBus {
 public:
  void attach(I2cDevice* device) { devices_.push_back(device); }
  void advance_to(double t_s);
  bool write(uint8_t addr7, const uint8_t* data, uint8_t n);
  bool read(uint8_t addr7, uint8_t reg, uint8_t* out, uint8_t n);

 private:
  I2cDevice* find(uint8_t addr7);
  std::vector<I2cDevice*> devices_;
};

}  // namespace plumb::firmware
