// HostNode: one sensor node (the same application code as the AVR image) running on the host
// in simulated time, with a virtual MMA8453Q (or MMA8451Q) and two virtual TMP117 thermometers
// on its I2C bus; its queue as deep as the modelled target's (HostNodeOptions::queue_bins). The bus
// simulator of `plumb sim` creates any number of them; tests drive one directly.
//
//   HostNodeOptions o;
//   o.address = 3;
//   o.accel = [&](double t) { return std::array<int16_t, 3>{0, 0, 256}; };  // counts, +-2 g
//   HostNode node(o);                          // EEPROM programmed, firmware booted at t = 0
//   node.advance_to(0.5);                      // run the firmware for half a second
//   for (uint16_t w : request.words()) {       // words arrive one character apart
//     t += node.char_time_s(); node.receive(w, t);   // ahead of the node's clock is fine
//   }
//   node.advance_to(t + 0.01);
//   for (const HostNode::TxWord& w : node.take_output()) ...   // the reply, time-stamped
//
// Time only moves forward, through advance_to(). Between two calls the firmware runs main-
// loop passes whose duration is modelled (I2C bus time at 204.8 kHz, EEPROM writes, a fixed
// CPU overhead per pass; see host_hal.h). A reply starts at the instant the application starts
// the transmitter (mid-pass, as the AVR's interrupt-driven UART does); its words leave back to
// back, one character (11 bits at `baud`) each; a word's time stamp is the end of its stop bit.
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <vector>

#include "firmware/app/node.h"
#include "firmware/hal/host/host_hal.h"
#include "firmware/hal/host/virtual_devices.h"
#include "protocol/wire.h"

namespace plumb::firmware {

struct HostNodeOptions {
  uint8_t address = 1;  // programmed into EEPROM (with `config`) unless blank_eeprom
  uint32_t uid = 0x504C0001;
  protocol::Config config = kDefaultConfig;
  bool blank_eeprom = false;  // start from erased EEPROM (defaults, address 0xF0)
  double baud = 115200;
  AccelSource accel;  // required unless !with_accel; counts at the +-2 g scale
  // The accelerometer on the node's I2C bus: the paper's MMA8453Q (AccelSource in 10-bit
  // counts, 256 per g) or the MMA8451Q (14-bit counts, 4096 per g).
  AccelModel accel_model = AccelModel::kMma8453q;
  TempSource temp_lo;      // defaults to a constant 20 degC
  TempSource temp_hi;      // defaults to a constant 20 degC
  bool with_accel = true;  // false: no device answers at the accelerometer's address
  bool with_temp_lo = true;
  bool with_temp_hi = true;
  // Bins the node's queue holds: kQueueBins models the paper's node (ATmega8535);
  // kAtmega328p.queue_bins the ATmega328P node. 1..kQueueBinsMax.
  uint8_t queue_bins = kQueueBins;
  // Called after each main-loop pass that closed a bin (a pass closes at most one), with the
  // bin as the firmware encoded it and the node's clock: every bin, queued or dropped.
  std::function<void(const uint8_t* encoded_bin, double t_s)> on_bin_closed;
};

class HostNode {
 public:
  explicit HostNode(HostNodeOptions options);
  HostNode(const HostNode&) = delete;
  HostNode& operator=(const HostNode&) = delete;

  double now() const { return hal_.now_s; }
  double char_time_s() const { return 11.0 / options_.baud; }
  // Runs the firmware until its clock reaches t_s.
  void advance_to(double t_s);
  // A 9-bit word (bit 8 = address flag) whose stop bit ended at t_s. t_s <= now() is fine (the
  // receive interrupt stamps it with t_s); a later t_s first advances the node to it.
  void receive(uint16_t word, double t_s);
  void receive(uint16_t word) { receive(word, now()); }

  struct TxWord {
    double t_s;  // end of the stop bit
    uint16_t word;
  };
  // Words transmitted up to now() since the last call.
  std::vector<TxWord> take_output();
  // True while the node drives the bus.
  bool transmitting() const { return !hal_.tx_idle; }

  // Power cycle: the firmware starts again from its EEPROM, as after a reset.
  void reset();

  const Node& node() const { return *node_; }
  HostHal& hal() { return hal_; }
  VirtualMma845x* accel() { return accel_.get(); }
  uint64_t loop_passes() const { return passes_; }

 private:
  void pump_tx();
  void deliver_due();  // runs the receive interrupt for the words that have arrived by now()

  HostNodeOptions options_;
  HostHal hal_;
  std::unique_ptr<Node> node_;
  std::unique_ptr<VirtualMma845x> accel_;
  std::unique_ptr<VirtualTmp117> temp_lo_, temp_hi_;
  std::vector<TxWord> out_;
  std::deque<TxWord> rx_pending_;  // words from the future, in time order
  double tx_free_s_ = 0;           // when the transmitter can start the next word
  uint64_t passes_ = 0;
};

}  // namespace plumb::firmware
