// The sensor-node application: sampling the MMA8453Q at its full rate, binning, the queue,
// the thermometers, and the protocol commands (docs/protocol.md). All of its state is one
// Node struct, so the host can run many nodes in one process; the AVR build has one global.
//
//   Node node;
//   node_init(&node, hal);                 // reads EEPROM, probes and starts the sensors
//   for (;;) node_poll(&node);             // sample, close bins, answer frames
//   // receive interrupt:   node_rx_word(&node, word);          (bit 8 = address flag)
//   // transmit interrupt:  if (!node_tx_next(&node, &word)) stop transmitting;
//
// Reply timing: node_poll() checks the receiver before, between and after its I2C transactions
// (one accelerometer read, then at most one bin close with two thermometer reads), and holds an
// I2C step when a frame for the node will be ready before the step would end, so a frame is
// usually acted on right after the receiver's commit gap, and the transmit interrupt starts the
// reply at once; this keeps the reply delay well under protocol::kMaxReplyDelayUs
// (docs/firmware.md gives the measured figures).
#pragma once

#include <stdint.h>

#include "firmware/app/bin_queue.h"
#include "firmware/app/binning.h"
#include "firmware/app/build_config.h"
#include "firmware/app/eeprom_layout.h"
#include "firmware/app/hal.h"
#include "protocol/frame.h"
#include "protocol/wire.h"

namespace plumb {
namespace firmware {

// MMA8453Q registers and bits used by the driver.
constexpr uint8_t kMmaStatus = 0x00;      // ZYXOW bit 7, ZYXDR bit 3; OUT_X_MSB follows
constexpr uint8_t kMmaWhoAmI = 0x0D;      // reads 0x3A
constexpr uint8_t kMmaXyzDataCfg = 0x0E;  // FS bits 1:0
constexpr uint8_t kMmaCtrlReg1 = 0x2A;    // DR bits 5:3, ACTIVE bit 0
constexpr uint8_t kMmaWhoAmIValue = 0x3A;
constexpr uint8_t kMmaZyxdr = 0x08;
constexpr uint8_t kMmaZyxow = 0x80;
constexpr uint8_t kMmaActive = 0x01;
// TMP117 registers.
constexpr uint8_t kTmpTemp = 0x00;      // 1/128 degC, big-endian
constexpr uint8_t kTmpDeviceId = 0x0F;  // 0x0117 in bits 11:0

struct TxState {
  // Header, status and the payload of small replies (a read-latest bin is copied here, so the
  // node may close the next bin while this one is on the wire).
  uint8_t head[protocol::kHeaderSize + 1 + protocol::kBinSize];
  uint8_t head_len;
  uint8_t bins;  // queued bins streamed after head (download), oldest first
  uint16_t crc;  // of the bytes sent so far
  uint8_t part;  // 0 head, 1 bins, 2 crc
  uint8_t pos;
  uint8_t bin;
  volatile bool active;
};

enum Pending : uint8_t { kPendingNone = 0, kPendingBootloader = 1 };

struct Node {
  HalContext* hal;
  uint32_t uid;
  NodeSettings settings;
  uint16_t capabilities;  // protocol::Capability
  BinAccumulator acc;
  uint16_t next_seq;
  BinQueue queue;
  uint8_t latest[protocol::kBinSize];
  bool have_latest;
  protocol::FrameReceiver rx;
  uint8_t rx_buf[protocol::kFrameOverhead + kAppMaxPayload];
  TxState tx;
  EeWriter ee;  // settings being stored in the background
  uint16_t i2c_errors;
  uint16_t sample_overruns;
  uint16_t resets;
  uint8_t pending;
};

void node_init(Node* n, HalContext* h);
void node_poll(Node* n);
void node_rx_word(Node* n, uint16_t word);
bool node_tx_next(Node* n, uint16_t* word);

// (Re)starts the accelerometer with the node's configuration: standby, range, rate, active.
// False when it does not answer.
bool node_start_accel(Node* n);

}  // namespace firmware
}  // namespace plumb
