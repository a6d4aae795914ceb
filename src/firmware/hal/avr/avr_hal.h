// AVR-only parts of the HAL that main.cc calls (the rest is firmware/app/hal.h).
#pragma once

namespace plumb {
namespace firmware {

// Clocks, USART (9-bit, 115200), Timer1 ticks, TWI, RS485 direction pin, watchdog.
void avr_hal_init();
// From the transmit-complete interrupt: release the RS485 driver.
void avr_hal_tx_done();

}  // namespace firmware
}  // namespace plumb
