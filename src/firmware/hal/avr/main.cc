// The node application on the AVR: one global Node, the USART interrupts, the main loop.
#include <avr/interrupt.h>
#include <avr/io.h>

#include "firmware/app/node.h"
#include "firmware/hal/avr/avr_hal.h"

// The ATmega8535 and the ATmega8 name the same USART vectors differently.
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
  const uint8_t high = (UCSRB & _BV(RXB8)) ? 1 : 0;
  const uint8_t low = UDR;
  plumb::firmware::node_rx_word(&g_node, static_cast<uint16_t>((high << 8) | low));
}

ISR(USART_UDRE_vect) {
  uint16_t word;
  if (plumb::firmware::node_tx_next(&g_node, &word)) {
    UCSRB &= static_cast<uint8_t>(~_BV(TXB8));  // replies never set the 9th bit
    UCSRA = _BV(TXC);                           // clear a stale transmit-complete flag
    UDR = static_cast<uint8_t>(word);
  } else {
    UCSRB = static_cast<uint8_t>((UCSRB & ~_BV(UDRIE)) | _BV(TXCIE));
  }
}

ISR(PLUMB_USART_TX_VECT) { plumb::firmware::avr_hal_tx_done(); }

int main() {
  plumb::firmware::avr_hal_init();
  plumb::firmware::node_init(&g_node, nullptr);
  sei();
  for (;;) plumb::firmware::node_poll(&g_node);
}
