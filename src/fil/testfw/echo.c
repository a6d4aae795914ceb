/* A small ATmega8 program that proves the firmware-in-the-loop harness on its own, before and
 * independently of the node firmware. Polled 9-bit USART at 115200 Bd from 7.3728 MHz, polled
 * TWI master. It answers only after its address word (9th bit set, 0x105):
 *   address 0x105       -> 0x100 | IMAGE_ID    (reply with the 9th bit set)
 *   'E' x               -> x + 1
 *   'R' dev reg n       -> n bytes read from I2C device dev (7-bit) starting at register reg,
 *                          or 'N' if the device does not acknowledge
 *   'W' dev reg v       -> 'K' after writing v to register reg of dev, or 'N'
 *   'P' n               -> 'P' after pushing n bytes on the stack and popping them
 *   'S' n               -> 'S' after n * 1024 cycles without reading the USART
 *   'U' w               -> the low byte of w, read the wrong way: UDR before UCSRB
 *   'T'                 -> 'x', then 'T' if the transmit-complete interrupt fired when TXCIE
 *                          was set after TXC had risen (as on the part), 'F' if it did not
 *   'X'                 -> no reply: the watchdog (running at 2 s since start-up, kicked while
 *                          waiting for a word) is set to 15 ms and not kicked: a reset follows
 * Any other address word deselects it. IMAGE_ID is set by the build ('A' application image,
 * 'B' the same program linked into the boot section). */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>
#include <stdint.h>

#ifndef IMAGE_ID
#define IMAGE_ID 'A'
#endif

static volatile uint8_t g_txc_seen;

ISR(USART_TXC_vect) {
  g_txc_seen = 1;
  UCSRB &= ~(1 << TXCIE);
}

static uint16_t get_word(void) {
  while (!(UCSRA & (1 << RXC))) {
    wdt_reset();
  }
  uint8_t high = UCSRB & (1 << RXB8); /* RXB8 before UDR, as the datasheet requires */
  uint8_t low = UDR;
  return (high ? 0x100 : 0) | low;
}

static void put_word(uint16_t w) {
  while (!(UCSRA & (1 << UDRE))) {
  }
  if (w & 0x100) {
    UCSRB |= (1 << TXB8);
  } else {
    UCSRB &= ~(1 << TXB8);
  }
  UDR = (uint8_t)w;
}

static uint8_t twi_wait(void) {
  while (!(TWCR & (1 << TWINT))) {
  }
  return TWSR & 0xF8;
}

static uint8_t twi_start(uint8_t sla) {
  TWCR = (1 << TWINT) | (1 << TWSTA) | (1 << TWEN);
  uint8_t s = twi_wait();
  if (s != 0x08 && s != 0x10) return 0;
  TWDR = sla;
  TWCR = (1 << TWINT) | (1 << TWEN);
  s = twi_wait();
  return s == 0x18 || s == 0x40;
}

static void twi_stop(void) { TWCR = (1 << TWINT) | (1 << TWSTO) | (1 << TWEN); }

static uint8_t twi_write(uint8_t b) {
  TWDR = b;
  TWCR = (1 << TWINT) | (1 << TWEN);
  return twi_wait() == 0x28;
}

static uint8_t twi_read(uint8_t ack) {
  TWCR = (1 << TWINT) | (1 << TWEN) | (ack ? (1 << TWEA) : 0);
  twi_wait();
  return TWDR;
}

static void push_pop(uint8_t n) {
  uint8_t i = n;
  while (i--) __asm__ volatile("push r1");
  i = n;
  while (i--) __asm__ volatile("pop r0" ::: "r0");
}

static void stall(uint8_t n) {
  while (n--) {
    for (uint16_t i = 0; i < 256; ++i) __asm__ volatile("nop");
  }
}

int main(void) {
  UBRRH = 0;
  UBRRL = 3; /* 115200 Bd at 7.3728 MHz */
  UCSRC = (1 << URSEL) | (1 << UCSZ1) | (1 << UCSZ0);
  UCSRB = (1 << RXEN) | (1 << TXEN) | (1 << UCSZ2);
  TWBR = 1;
  wdt_enable(WDTO_2S);
  sei();
  uint8_t selected = 0;
  for (;;) {
    uint16_t w = get_word();
    if (w & 0x100) {
      selected = (w & 0xFF) == 0x05;
      if (selected) put_word(0x100 | IMAGE_ID);
      continue;
    }
    if (!selected) continue;
    uint8_t cmd = (uint8_t)w;
    if (cmd == 'E') {
      put_word((uint8_t)(get_word() + 1));
    } else if (cmd == 'R') {
      uint8_t dev = (uint8_t)get_word();
      uint8_t reg = (uint8_t)get_word();
      uint8_t n = (uint8_t)get_word();
      if (!twi_start(dev << 1) || !twi_write(reg) || !twi_start((dev << 1) | 1)) {
        twi_stop();
        put_word('N');
        continue;
      }
      for (uint8_t i = 0; i < n; ++i) put_word(twi_read(i + 1 < n));
      twi_stop();
    } else if (cmd == 'W') {
      uint8_t dev = (uint8_t)get_word();
      uint8_t reg = (uint8_t)get_word();
      uint8_t v = (uint8_t)get_word();
      uint8_t ok = twi_start(dev << 1) && twi_write(reg) && twi_write(v);
      twi_stop();
      put_word(ok ? 'K' : 'N');
    } else if (cmd == 'P') {
      push_pop((uint8_t)get_word());
      put_word('P');
    } else if (cmd == 'U') {
      while (!(UCSRA & (1 << RXC))) {
      }
      uint8_t low = UDR;
      put_word(low);
    } else if (cmd == 'T') {
      g_txc_seen = 0;
      UCSRA = (1 << TXC); /* clear a stale flag */
      put_word('x');
      while (!(UCSRA & (1 << TXC))) {
      }
      UCSRB |= (1 << TXCIE); /* flag already set: the interrupt must fire now */
      stall(1);
      put_word(g_txc_seen ? 'T' : 'F');
    } else if (cmd == 'X') {
      wdt_enable(WDTO_15MS);
      for (;;) {
      }
    } else if (cmd == 'S') {
      stall((uint8_t)get_word());
      put_word('S');
    }
  }
}
