#include "protocol/crc16.h"

#ifdef __AVR__
#include <avr/pgmspace.h>
#define PLUMB_CRC_TABLE_ATTR PROGMEM
#define PLUMB_CRC_TABLE_READ(i) pgm_read_word(&kNibble[i])
#else
#define PLUMB_CRC_TABLE_ATTR
#define PLUMB_CRC_TABLE_READ(i) kNibble[i]
#endif

namespace plumb {
namespace protocol {
namespace {

// kNibble[n] = CRC contribution of the 4-bit value n shifted through the polynomial 0x1021.
// On the AVR it lives in flash, not in the 512 bytes of SRAM.
const uint16_t kNibble[16] PLUMB_CRC_TABLE_ATTR = {0x0000, 0x1021, 0x2042, 0x3063, 0x4084, 0x50A5,
                                                   0x60C6, 0x70E7, 0x8108, 0x9129, 0xA14A, 0xB16B,
                                                   0xC18C, 0xD1AD, 0xE1CE, 0xF1EF};

}  // namespace

uint16_t crc16_update(uint16_t crc, uint8_t byte) {
  crc =
      static_cast<uint16_t>((crc << 4) ^ PLUMB_CRC_TABLE_READ(((crc >> 12) ^ (byte >> 4)) & 0x0F));
  crc = static_cast<uint16_t>((crc << 4) ^ PLUMB_CRC_TABLE_READ(((crc >> 12) ^ byte) & 0x0F));
  return crc;
}

uint16_t crc16(const uint8_t* data, size_t len, uint16_t crc) {
  for (size_t i = 0; i < len; ++i) crc = crc16_update(crc, data[i]);
  return crc;
}

}  // namespace protocol
}  // namespace plumb
