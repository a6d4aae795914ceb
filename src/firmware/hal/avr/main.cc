// The node application on the AVR: one global Node, the USART interrupts, the main loop.
#include <avr/interrupt.h>
#include <avr/io.h>

#include "firmware/app/node.h"
#include "firmware/hal/avr/avr_hal.h"
#include "firmware/hal/avr/avr_regs.h"

// The ATmega8535 names the USART vectors differently from the ATmega8 and ATmega328P.
#ifdef USART_RXC_vect
#define PLUMB_USART_RX_VECT USART_RXC_vect
#define PLUMB_USART_TX_VECT USART_TXC_vect
#else
#define PLUMB_USART_RX_VECT USART_RX_vect
#define PLUMB_USART_TX_VECT USART_TX_vect
#endif

namespace {
plumb::firmware::Node g_node;
}

ISR(PLUMB_USART_RX_VECT) {
  // RXB8 must be read before UDR (datasheet); a framing or overrun error leaves a byte that
  // the frame CRC rejects.
  const uint8_t high = (PLUMB_UCSRB & _BV(PLUMB_RXB8)) ? 1 : 0;
  const uint8_t low = PLUMB_UDR;
  plumb::firmware::node_rx_word(&g_node, static_cast<uint16_t>((high << 8) | low));
}

ISR(USART_UDRE_vect) {
  uint16_t word;
  if (plumb::firmware::node_tx_next(&g_node, &word)) {
    PLUMB_UCSRB &= static_cast<uint8_t>(~_BV(PLUMB_TXB8));  // replies never set the 9th bit
    // Clear a stale transmit-complete flag (writing 1), keeping the speed bit.
    PLUMB_UCSRA = _BV(PLUMB_TXC) | PLUMB_UCSRA_INIT;
    PLUMB_UDR = static_cast<uint8_t>(word);
  } else {
    PLUMB_UCSRB = static_cast<uint8_t>((PLUMB_UCSRB & ~_BV(PLUMB_UDRIE)) | _BV(PLUMB_TXCIE));
  }
}

ISR(PLUMB_USART_TX_VECT) { plumb::firmware::avr_hal_tx_done(); }

int main() {
  plumb::firmware::avr_hal_init();
  plumb::firmware::node_init(&g_node, nullptr);
  sei();
  for (;;) plumb::firmware::node_poll(&g_node);
}
