// CRC-16 of the plumb wire protocol: CRC-16/CCITT-FALSE.
//
// Polynomial 0x1021 (x^16 + x^12 + x^5 + 1), initial value 0xFFFF, bits not reflected, no final
// XOR. The standard check value is crc16("123456789") = 0x29B1. A frame's CRC covers every byte
// of the frame before it, starting with the address byte, and is sent low byte first.
//
// Freestanding: compiled by avr-g++ 5.4 (-std=gnu++14) into the firmware and by the host
// compiler. Table-free byte-wise implementation (crc16.cc).
#pragma once

#include <stddef.h>
#include <stdint.h>

namespace plumb {
namespace protocol {

constexpr uint16_t kCrcInit = 0xFFFF;

// One byte into a running CRC: crc = crc16_update(crc, b) for each byte, starting at kCrcInit.
uint16_t crc16_update(uint16_t crc, uint8_t byte);

// CRC of `len` bytes starting from `crc` (kCrcInit for a fresh CRC).
uint16_t crc16(const uint8_t* data, size_t len, uint16_t crc = kCrcInit);

}  // namespace protocol
}  // namespace plumb
