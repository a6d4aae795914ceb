// EEPROM and watchdog parts of the AVR HAL, shared by the application and the bootloader.
#include <avr/eeprom.h>
#include <avr/wdt.h>

#include "firmware/app/hal.h"

namespace plumb {
namespace firmware {

uint8_t hal_eeprom_read(HalContext*, uint16_t addr) {
  return eeprom_read_byte(reinterpret_cast<const uint8_t*>(addr));
}

void hal_eeprom_write(HalContext*, uint16_t addr, uint8_t value) {
  eeprom_write_byte(reinterpret_cast<uint8_t*>(addr), value);
  eeprom_busy_wait();
}

bool hal_eeprom_busy(HalContext*) { return !eeprom_is_ready(); }

void hal_eeprom_write_start(HalContext*, uint16_t addr, uint8_t value) {
  eeprom_write_byte(reinterpret_cast<uint8_t*>(addr), value);  // returns once started
}

void hal_watchdog_kick(HalContext*) { wdt_reset(); }

}  // namespace firmware
}  // namespace plumb
