// 9-bit words: what travels on the plumb RS485 bus.
//
// The bus is a master/slave multi-drop UART line. Every character carries 8 data bits plus a
// 9th control bit: 1 marks an address word (the master selecting a node), 0 a data byte. A word
// is held in a uint16_t: bits 0-7 are the byte, bit 8 (kAddressBit) is the 9th bit; the other
// bits are always zero. On the wire a word is 11 bit times: start, 8 data, 9th bit, stop.
#pragma once

#include <cstdint>

namespace plumb::bus {

using Word = uint16_t;

inline constexpr Word kAddressBit = 0x100;
inline constexpr Word kWordMask = 0x1FF;
// Bit times per word on the wire: 1 start + 8 data + 1 ninth (parity position) + 1 stop.
inline constexpr int kBitsPerWord = 11;

constexpr Word address_word(uint8_t node) { return static_cast<Word>(kAddressBit | node); }
constexpr Word data_word(uint8_t byte) { return byte; }
constexpr bool is_address(Word w) { return (w & kAddressBit) != 0; }
constexpr uint8_t word_byte(Word w) { return static_cast<uint8_t>(w & 0xFF); }

// Time one word occupies the wire, seconds, at `baud` bits per second (> 0).
constexpr double word_time_s(int baud) { return static_cast<double>(kBitsPerWord) / baud; }

}  // namespace plumb::bus
