// Build-time constants of the node firmware, shared by the application, the bootloader and
// the host build.
#pragma once

#include <stdint.h>

#include "firmware/app/hal.h"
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

// The targets. The application and the bootloader are built for one of them (the AVR images,
// by -mmcu); the host build models the paper's node unless told otherwise (HostNodeOptions).
//   ATmega8535 (the paper's node) and ATmega8 (its simavr proxy): 8 KiB flash, 512 B SRAM
//     budget, 64-byte SPM pages, BOOTSZ = 00: a 1024-word boot section at 0x1800, 7.3728 MHz.
//   ATmega328P (Arduino Nano, Pro Mini): 32 KiB flash, 2 KiB SRAM, 128-byte SPM pages,
//     BOOTSZ = 01: a 1024-word boot section at 0x7800, 16 MHz.
//   ATmega16A (pin-compatible with the ATmega8535: the paper's board with the interlock):
//     16 KiB flash, 1 KiB SRAM, 128-byte SPM pages, BOOTSZ = 00: a 1024-word boot section at
//     0x3800, 7.3728 MHz.
// The queue takes what SRAM leaves beside the rest of the static state and the stack bound
// (docs/firmware.md, "Memory"): 8 bins of 31 B in 512 B (184 + 75 B besides, 5 B free), 48 in
// 2 KiB (362 + 145 B besides with the interlock, 53 B free), 16 in 1 KiB (349 + 95 B besides,
// 84 B free).
struct Target {
  uint16_t sram_bytes;  // the budget the size check enforces
  uint8_t page_size;    // SPM page, bytes
  uint16_t boot_start;  // byte address of the boot section; the application gets what is below
  uint8_t queue_bins;   // bins the queue holds
  uint32_t flash_bytes;
};
constexpr Target kAtmega8535 = {512, 64, 0x1800, 8, 8192};
constexpr Target kAtmega328p = {2048, 128, 0x7800, 48, 32768};
constexpr Target kAtmega16 = {1024, 128, 0x3800, 16, 16384};
#if defined(__AVR_ATmega328P__)
constexpr Target kTarget = kAtmega328p;
#elif defined(__AVR_ATmega16__) || defined(__AVR_ATmega16A__)
constexpr Target kTarget = kAtmega16;
#else
constexpr Target kTarget = kAtmega8535;  // also the ATmega8 proxy and the host build's default
#endif

// The MMA8451Q driver (14-bit samples, 64-bit sums of squares, the conversion at a bin's close)
// is built into the ATmega328P image and the host build; the 8 KiB images have no room for it
// and drive the MMA8453Q only.
#if defined(__AVR_ATmega328P__) || !defined(__AVR__)
#define PLUMB_WITH_MMA8451Q 1
#else
#define PLUMB_WITH_MMA8451Q 0
#endif

// The horizon interlock (interlock.h; docs/interlock.md): built into the ATmega328P and
// ATmega16A images and the host build. The 8 KiB images (ATmega8535, ATmega8) have 874 B of
// flash below their bootloader and 5 B of RAM free; the interlock takes about 3.5 KB and
// 185 B there (docs/interlock.md, "What it costs on the node"), so they answer the interlock
// commands "unknown command" and have no interlock pin.
// -DPLUMB_WITH_INTERLOCK=1 forces it into an 8 KiB image, to measure what it would need there.
#ifndef PLUMB_WITH_INTERLOCK
#if defined(__AVR_ATmega328P__) || defined(__AVR_ATmega16__) || defined(__AVR_ATmega16A__) || \
    !defined(__AVR__)
#define PLUMB_WITH_INTERLOCK 1
#else
#define PLUMB_WITH_INTERLOCK 0
#endif
#endif

// Queue capacity of this build. The host build keeps room for the deepest target's queue and
// takes the capacity of the node it models at run time (hal_queue_bins).
constexpr uint8_t kQueueBins = kTarget.queue_bins;
#ifdef __AVR__
constexpr uint8_t kQueueBinsMax = kQueueBins;
#else
constexpr uint8_t kQueueBinsMax = kAtmega328p.queue_bins;
#endif
// Longest request payload the application accepts (configure: 5, set-address: 5; with the
// interlock, interlock-write: offset + a 26-byte chunk).
#if PLUMB_WITH_INTERLOCK
constexpr uint8_t kAppMaxPayload = protocol::kInterlockWriteHeader + protocol::kInterlockChunkMax;
#else
constexpr uint8_t kAppMaxPayload = 8;
#endif
// Longest request payload the bootloader accepts: page address + one page.
constexpr uint8_t kPageSize = kTarget.page_size;
constexpr uint8_t kBootMaxPayload = protocol::kBootWritePageHeader + kPageSize;
constexpr uint16_t kBootStart = kTarget.boot_start;
constexpr uint32_t kFlashBytes = kTarget.flash_bytes;

// Receiver timing in ticks of the free-running counter (hal.h: kTicksPerSecond, 115200 at
// 7.3728 MHz and on the host, 250000 at 16 MHz): the quiet gap after a frame before it is acted
// on (2 characters of 11 bits at 115200 baud), the silence that cuts off a frame (20 ms).
// Rounded up, so a gap is never shorter than it should be.
constexpr uint16_t ticks_from_us(uint32_t us) {
  return static_cast<uint16_t>((us * (kTicksPerSecond / 100) + 9999) / 10000);
}
// One character, 11 bits at 115200 baud: 11 ticks at 115200/s, 24 at 250000/s.
constexpr uint16_t kCharTicks = static_cast<uint16_t>((11 * kTicksPerSecond + 115199) / 115200);
constexpr uint16_t kCommitGapTicks = 2 * kCharTicks;
// The longest I2C step of the main loop: the two thermometer reads of a bin close,
// 2 x (2 + 9 x 5) bits at 204.8 kHz = 0.459 ms (the sample read, 2 + 9 x 10 bits, is 0.449 ms).
// A frame that will be ready sooner than that is waited for instead (node_poll).
constexpr uint16_t kI2cStepTicks = ticks_from_us(459);
constexpr uint16_t kFrameTimeoutTicks = ticks_from_us(20000);

// Defaults when the EEPROM holds no valid configuration: 800 Hz, +-2 g, 80 samples per bin
// (10 bins per second).
constexpr protocol::Config kDefaultConfig = {protocol::kOdr800Hz, protocol::kRange2g, 80};

}  // namespace firmware
}  // namespace plumb
