// The bootloader, in the boot section (2 KiB: at 0x1800 on the ATmega8535 and ATmega8, BOOTSZ
// = 00; at 0x7800 on the ATmega328P, BOOTSZ = 01; fuse BOOTRST programmed so every reset starts
// here).
//
// At reset it starts the application only when (1) no enter-bootloader request is pending in
// EEPROM and (2) the EEPROM boot record is valid and the CRC-16 of the flash it describes
// matches. Otherwise it stays and serves the bus (polled USART, same frame receiver and address
// as the application): identify, boot-write-page, boot-crc, boot-start-app, enter-bootloader.
// The first page write invalidates the boot record, so an upgrade cut off at any point leaves a
// node that boots into the bootloader again; the bootloader never writes its own section.
#include <avr/boot.h>
#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <avr/wdt.h>

#include "firmware/app/build_config.h"
#include "firmware/app/eeprom_layout.h"
#include "firmware/hal/avr/avr_regs.h"
#include "protocol/crc16.h"
#include "protocol/frame.h"
#include "protocol/wire.h"

namespace plumb {
namespace firmware {
namespace {

using namespace protocol;  // NOLINT

constexpr uint8_t kBootMajor = 1;
constexpr uint8_t kBootMinor = 0;

// The identify reply (wire.h IdentifyReply layout) with uid and kCapAppValid filled in at run
// time. Kept as bytes in flash: building the struct and encoding it costs 130 bytes more of a
// section that has 2 KiB.
const uint8_t kIdentify[kIdentifySize] PROGMEM = {kNodeTypeSensor | kNodeTypeBootloader,
                                                  kProtocolVersion,
                                                  kBootMajor,
                                                  kBootMinor,
                                                  0,
                                                  0,
                                                  0,
                                                  0,
                                                  0,  // uid
                                                  kCapBootloader,
                                                  0,  // capabilities
                                                  0,  // queue capacity: no queue here
                                                  kBootMaxPayload,
                                                  kPageSize,
                                                  kBootStart & 0xFF,
                                                  kBootStart >> 8,
                                                  0};

FrameReceiver g_rx;
uint8_t g_buf[kFrameOverhead + kBootMaxPayload];
uint8_t g_reply[kHeaderSize + 1 + kIdentifySize + kCrcSize];
bool g_record_valid;  // the application was valid at reset and no page was written since

uint16_t flash_crc(uint16_t addr, uint16_t len) {
  uint16_t crc = kCrcInit;
  for (uint16_t i = 0; i < len; ++i) {
    // 6 KiB take about 60 ms; keep the watchdog quiet whatever timeout is still armed (after
    // the application's 15 ms reset into the bootloader, for instance).
    wdt_reset();
    crc = crc16_update(crc, pgm_read_byte(static_cast<uint16_t>(addr + i)));
  }
  return crc;
}

bool app_valid() {
  uint8_t r[kEeBootSize + 2];
  if (!ee_read_record(nullptr, kEeBoot, r, kEeBootSize)) return false;
  const uint16_t len = get_u16(r);
  return len > 0 && len <= kBootStart && flash_crc(0, len) == get_u16(r + 2);
}

void send(uint8_t b) {
  while (!(PLUMB_UCSRA & _BV(PLUMB_UDRE))) {
  }
  PLUMB_UCSRB &= static_cast<uint8_t>(~_BV(PLUMB_TXB8));
  PLUMB_UDR = b;
}

void reply(uint8_t status, uint8_t extra) {
  g_reply[0] = g_rx.address();
  g_reply[1] = static_cast<uint8_t>(1 + extra);
  g_reply[2] = static_cast<uint8_t>(g_rx.frame_cmd() | kReplyFlag);
  g_reply[3] = g_rx.frame_seq();
  g_reply[4] = status;
  const uint8_t body = static_cast<uint8_t>(kHeaderSize + 1 + extra);
  put_u16(g_reply + body, crc16(g_reply, body));
  PLUMB_DE_PORTREG |= PLUMB_DE_MASK;
  PLUMB_UCSRA = _BV(PLUMB_TXC) | PLUMB_UCSRA_INIT;
  for (uint8_t i = 0; i < body + kCrcSize; ++i) send(g_reply[i]);
  while (!(PLUMB_UCSRA & _BV(PLUMB_TXC))) {
  }
  PLUMB_DE_PORTREG &= static_cast<uint8_t>(~PLUMB_DE_MASK);
}

[[noreturn]] void start_app() {
  PLUMB_UCSRB = 0;
  TCCR1B = 0;
  wdt_reset();
  reinterpret_cast<void (*)()>(0)();
  __builtin_unreachable();
}

uint8_t write_page(const uint8_t* p, uint8_t len) {
  if (len != kBootMaxPayload) return kStatusBadLength;
  const uint16_t addr = get_u16(p);
  if (addr % kPageSize != 0 || addr >= kBootStart) return kStatusBadAddress;
  if (g_record_valid) {
    // From now on the old application is no longer trusted.
    for (uint8_t i = 0; i < kEeBootSize + 2; ++i) hal_eeprom_write(nullptr, kEeBoot + i, 0xFF);
    g_record_valid = false;
  }
  const uint8_t* data = p + kBootWritePageHeader;
  eeprom_busy_wait();  // SPM must not start while the EEPROM programs
  boot_page_erase(addr);
  boot_spm_busy_wait();
  for (uint8_t i = 0; i < kPageSize; i += 2) {
    boot_page_fill(addr + i, static_cast<uint16_t>(data[i] | (data[i + 1] << 8)));
  }
  boot_page_write(addr);
  boot_spm_busy_wait();
  boot_rww_enable();
  for (uint8_t i = 0; i < kPageSize; ++i) {
    if (pgm_read_byte(static_cast<uint16_t>(addr + i)) != data[i]) return kStatusVerifyFailed;
  }
  return kStatusOk;
}

void handle() {
  if (g_rx.frame_is_multicast()) return;
  const uint8_t len = g_rx.frame_len();
  const uint8_t* p = g_rx.frame_payload();
  switch (g_rx.frame_cmd()) {
    case kCmdIdentify: {
      uint8_t* out = g_reply + kHeaderSize + 1;
      memcpy_P(out, kIdentify, kIdentifySize);
      put_u32(out + kIdentifyUidOffset, ee_load_uid(nullptr));
      // As found at reset (the flash CRC takes 85 ms, longer than identify may); false after
      // the first page write.
      if (g_record_valid) out[kIdentifyCapsOffset] |= kCapAppValid;
      return reply(kStatusOk, kIdentifySize);
    }
    case kCmdEnterBootloader:
      return reply(kStatusOk, 0);
    case kCmdBootWritePage:
      return reply(write_page(p, len), 0);
    case kCmdBootCrc: {
      if (len != kBootCrcRequestSize) return reply(kStatusBadLength, 0);
      const uint16_t addr = get_u16(p), n = get_u16(p + 2);
      if (static_cast<uint32_t>(addr) + n > kFlashBytes) return reply(kStatusBadAddress, 0);
      put_u16(g_reply + kHeaderSize + 1, flash_crc(addr, n));
      return reply(kStatusOk, 2);
    }
    case kCmdBootStartApp: {
      if (len != kBootStartAppRequestSize) return reply(kStatusBadLength, 0);
      const uint16_t n = get_u16(p);
      if (n == 0 || n > kBootStart) return reply(kStatusBadAddress, 0);
      if (flash_crc(0, n) != get_u16(p + 2)) return reply(kStatusVerifyFailed, 0);
      if (!ee_write_record(nullptr, kEeBoot, p, kEeBootSize)) return reply(kStatusEepromError, 0);
      reply(kStatusOk, 0);
      start_app();
    }
    default:
      return reply(kStatusUnknownCommand, 0);
  }
}

}  // namespace
}  // namespace firmware
}  // namespace plumb

// Linked with -nostartfiles: no vector table (the bootloader runs with interrupts off) and no
// C start-up code. This is the first instruction of the boot section: zero r1 and SREG, set the
// stack pointer, enter main. Nothing needs .data or a zeroed .bss (every global is assigned
// before it is read; the size check confirms .data is empty).
extern "C" __attribute__((naked, used, section(".vectors"))) void boot_entry() {
  asm volatile(
      "clr r1\n"
      "out __SREG__, r1\n"
      "ldi r28, lo8(%0)\n"
      "ldi r29, hi8(%0)\n"
      "out __SP_H__, r29\n"
      "out __SP_L__, r28\n"
      "rjmp main\n" ::"i"(RAMEND));
}

__attribute__((used, externally_visible)) int main() {
  using namespace plumb::firmware;  // NOLINT
  cli();
  wdt_reset();
  wdt_enable(WDTO_2S);
  const bool stay = hal_eeprom_read(nullptr, kEeBootRequest) == kBootRequestStay;
  if (stay) hal_eeprom_write(nullptr, kEeBootRequest, 0xFF);
  g_record_valid = app_valid();
  if (!stay && g_record_valid) start_app();

  NodeSettings s;
  ee_load_settings(nullptr, &s);
  PLUMB_DE_DDRREG |= PLUMB_DE_MASK;
  PLUMB_UBRRH = 0;
  PLUMB_UBRRL = PLUMB_UBRR;
  PLUMB_UCSRA = PLUMB_UCSRA_INIT;
  PLUMB_UCSRC = PLUMB_UCSRC_9BIT;
  PLUMB_UCSRB = _BV(PLUMB_RXEN) | _BV(PLUMB_TXEN) | _BV(PLUMB_UCSZ2);
  TCCR1A = 0;
  TCCR1B = _BV(CS11) | _BV(CS10);
  g_rx.init(g_buf, plumb::firmware::kBootMaxPayload, s.address, kCommitGapTicks,
            kFrameTimeoutTicks);
  for (;;) {
    wdt_reset();
    if (PLUMB_UCSRA & _BV(PLUMB_RXC)) {
      const uint8_t high = (PLUMB_UCSRB & _BV(PLUMB_RXB8)) ? 1 : 0;  // RXB8 before UDR
      const uint8_t low = PLUMB_UDR;
      g_rx.push(static_cast<uint16_t>((high << 8) | low), TCNT1);
    }
    if (g_rx.poll(TCNT1)) {
      handle();
      g_rx.release();
    }
  }
}
