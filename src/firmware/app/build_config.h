// Build-time constants of the node firmware, shared by the application, the bootloader and
// the host build.
#pragma once

#include <stdint.h>

#include "protocol/wire.h"

namespace plumb {
namespace firmware {

constexpr uint8_t kFwMajor = 1;
constexpr uint8_t kFwMinor = 0;
#ifndef PLUMB_FW_PATCH
#define PLUMB_FW_PATCH 0
#endif
constexpr uint8_t kFwPatch = PLUMB_FW_PATCH;  // a second test image is built with another patch

// I2C addresses (7-bit): MMA8453Q with SA0 low; TMP117 with ADD0 to GND (below the chip) and
// to V+ (above it).
constexpr uint8_t kAccelAddress = 0x1C;
constexpr uint8_t kTempLoAddress = 0x48;
constexpr uint8_t kTempHiAddress = 0x49;

// Queue capacity: as many bins as the 512 bytes of SRAM allow next to the static state and the
// measured stack (docs/firmware.md). The host build uses the same number.
constexpr uint8_t kQueueBins = 8;
// Longest request payload the application accepts (configure: 5, set-address: 5).
constexpr uint8_t kAppMaxPayload = 8;
// Longest request payload the bootloader accepts: page address + one page.
constexpr uint8_t kPageSize = 64;
constexpr uint8_t kBootMaxPayload = protocol::kBootWritePageHeader + kPageSize;
// The boot section (BOOTSZ = 00: 1024 words) starts here; the application gets what is below.
constexpr uint16_t kBootStart = 0x1800;

// Receiver timing in ticks (115200 per second): the quiet gap after a frame before it is acted
// on (2 characters of 11 bits) and the silence that cuts off a frame (20 ms).
constexpr uint16_t kCharTicks = 11;
constexpr uint16_t kCommitGapTicks = 22;
// The longest I2C step of the main loop in ticks: the two thermometer reads of a bin close,
// 2 x (2 + 9 x 5) bits at 204.8 kHz = 0.459 ms (the sample read, 2 + 9 x 10 bits, is 0.449 ms).
// A frame that will be ready sooner than that is waited for instead (node_poll).
constexpr uint16_t kI2cStepTicks = 53;
constexpr uint16_t kFrameTimeoutTicks = 2304;

// Defaults when the EEPROM holds no valid configuration: 800 Hz, +-2 g, 80 samples per bin
// (10 bins per second).
constexpr protocol::Config kDefaultConfig = {protocol::kOdr800Hz, protocol::kRange2g, 80};

}  // namespace firmware
}  // namespace plumb
