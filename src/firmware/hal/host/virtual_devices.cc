#include "firmware/hal/host/virtual_devices.h"

#include <algorithm>
#include <cmath>

namespace plumb::firmware {
namespace {

constexpr uint8_t kStatus = 0x00;
constexpr uint8_t kOutZLsb = 0x06;
constexpr uint8_t kWhoAmI = 0x0D;
constexpr uint8_t kXyzDataCfg = 0x0E;
constexpr uint8_t kHpfOut = 0x10;
constexpr uint8_t kCtrlReg1 = 0x2A;
constexpr uint8_t kZyxdr = 0x08;
constexpr uint8_t kZyxow = 0x80;

// The TMP117's first conversion after power-up ends after one 15.5 ms conversion time.
constexpr double kFirstConversionS = 15.5e-3;

constexpr double kOdrHz[8] = {800, 400, 200, 100, 50, 12.5, 6.25, 1.5625};

}  // namespace

VirtualMma845x::VirtualMma845x(AccelSource source, uint8_t address, AccelModel model)
    : source_(std::move(source)), address_(address), model_(model) {
  regs_[kWhoAmI] = model == AccelModel::kMma8451q ? 0x1A : 0x3A;
}

double VirtualMma845x::period_s() const { return 1.0 / kOdrHz[(regs_[kCtrlReg1] >> 3) & 7]; }

bool VirtualMma845x::start(bool read) {
  pointer_next_ = !read;
  return true;
}

bool VirtualMma845x::write(uint8_t byte) {
  if (pointer_next_) {
    pointer_ = byte;
    pointer_next_ = false;
    return pointer_ < regs_.size();
  }
  if (pointer_ >= regs_.size()) return false;
  const bool was_active = active();
  if (pointer_ == kCtrlReg1) {
    // DR changes only in standby; ACTIVE always.
    regs_[kCtrlReg1] =
        was_active ? static_cast<uint8_t>((regs_[kCtrlReg1] & ~1) | (byte & 1)) : byte;
    if (!was_active && active()) {
      next_sample_s_ = now_s_ + period_s();
      activations_.push_back(delivered_.size());
      regs_[kStatus] = 0;
    }
  } else if (pointer_ == kXyzDataCfg) {
    if (!was_active) regs_[kXyzDataCfg] = byte & 0x13;
  } else if (pointer_ > kWhoAmI) {
    if (!was_active) regs_[pointer_] = byte;
  }
  ++pointer_;
  return true;
}

uint8_t VirtualMma845x::read() {
  if (pointer_ >= regs_.size()) return 0;
  const uint8_t r = pointer_;
  const uint8_t v = regs_[r];
  if (r == kOutZLsb && (regs_[kStatus] & kZyxdr)) {
    delivered_.push_back(current_);
    regs_[kStatus] = 0;
  }
  // Auto-increment over the output block wraps from OUT_Z_LSB back to STATUS.
  pointer_ = r == kOutZLsb ? kStatus : static_cast<uint8_t>(r + 1);
  return v;
}

void VirtualMma845x::stop() { pointer_next_ = false; }

void VirtualMma845x::take_sample() {
  std::array<int16_t, 3> c2 = source_(next_sample_s_);
  const int shift = regs_[kXyzDataCfg] & 3;
  const int half = 1 << (bits() - 1);
  for (int a = 0; a < 3; ++a) {
    int v = c2[a] >> shift;  // floor division by 2^shift, as a coarser converter rounds down
    v = std::clamp(v, -half, half - 1);
    if (regs_[kXyzDataCfg] & kHpfOut) v = 0;  // no DC through the high-pass filter
    current_[a] = static_cast<int16_t>(v);
    const uint16_t left = static_cast<uint16_t>(static_cast<uint16_t>(v) << (16 - bits()));
    regs_[1 + 2 * a] = static_cast<uint8_t>(left >> 8);
    regs_[2 + 2 * a] = static_cast<uint8_t>(left);
  }
  if (regs_[kStatus] & kZyxdr) {
    regs_[kStatus] |= kZyxow;
    ++overwritten_;
  }
  regs_[kStatus] |= kZyxdr | 0x07;
  ++taken_;
}

void VirtualMma845x::advance_to(double t_s) {
  now_s_ = std::max(now_s_, t_s);
  if (!active()) return;
  while (next_sample_s_ <= now_s_) {
    take_sample();
    next_sample_s_ += period_s();
  }
}

VirtualTmp117::VirtualTmp117(TempSource source, uint8_t address, double conversion_s)
    : source_(std::move(source)),
      address_(address),
      conversion_s_(conversion_s),
      next_conversion_s_(kFirstConversionS) {}

int16_t VirtualTmp117::encode(double temp_c) {
  const double v = std::nearbyint(temp_c * 128.0);
  return static_cast<int16_t>(std::clamp(v, -32767.0, 32767.0));
}

void VirtualTmp117::advance_to(double t_s) {
  while (next_conversion_s_ <= t_s) {
    temp_ = static_cast<uint16_t>(encode(source_(next_conversion_s_)));
    next_conversion_s_ += conversion_s_;
  }
}

bool VirtualTmp117::start(bool read) {
  written_ = 0;
  read_pos_ = 0;
  (void)read;
  return true;
}

bool VirtualTmp117::write(uint8_t byte) {
  if (written_ == 0) {
    pointer_ = byte;
  } else if (written_ == 1) {
    write_value_ = static_cast<uint16_t>(byte << 8);
  } else if (written_ == 2) {
    write_value_ |= byte;
    if (pointer_ == 0x01) config_ = write_value_;
  }
  ++written_;
  return true;
}

uint16_t VirtualTmp117::reg(uint8_t r) const {
  switch (r) {
    case 0x00:
      return temp_;
    case 0x01:
      return config_;
    case 0x0F:
      return 0x0117;
    default:
      return 0;
  }
}

uint8_t VirtualTmp117::read() {
  const uint16_t v = reg(pointer_);
  const uint8_t b = (read_pos_++ & 1) ? static_cast<uint8_t>(v) : static_cast<uint8_t>(v >> 8);
  return b;
}

void VirtualI2cBus::advance_to(double t_s) {
  for (I2cDevice* d : devices_) d->advance_to(t_s);
}

I2cDevice* VirtualI2cBus::find(uint8_t addr7) {
  for (I2cDevice* d : devices_) {
    if (d->address() == addr7) return d;
  }
  return nullptr;
}

bool VirtualI2cBus::write(uint8_t addr7, const uint8_t* data, uint8_t n) {
  I2cDevice* d = find(addr7);
  if (!d || !d->start(false)) return false;
  bool ok = true;
  for (uint8_t i = 0; i < n && ok; ++i) ok = d->write(data[i]);
  d->stop();
  return ok;
}

bool VirtualI2cBus::read(uint8_t addr7, uint8_t reg, uint8_t* out, uint8_t n) {
  I2cDevice* d = find(addr7);
  if (!d || !d->start(false)) return false;
  if (!d->write(reg)) {
    d->stop();
    return false;
  }
  if (!d->start(true)) {
    d->stop();
    return false;
  }
  for (uint8_t i = 0; i < n; ++i) out[i] = d->read();
  d->stop();
  return true;
}

}  // namespace plumb::firmware
