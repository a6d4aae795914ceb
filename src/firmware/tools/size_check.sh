#!/usr/bin/env bash
# Flash, RAM and stack budget of the ATmega8535 images (make firmware-check, run by make test).
#   size_check.sh FW_DIR BOOT_START
# Fails when: the application reaches the boot section; the bootloader exceeds the boot
# section; application + bootloader exceed 8 KiB of flash; the bootloader has initialised data
# (it is linked without start-up code); static RAM (.data + .bss) plus the worst-case stack
# (avr_stack.py: static analysis of the call graph, main + deepest interrupt) exceeds 512 B.
set -euo pipefail
dir=$1
boot_start=$(($2))
flash=8192
sram=512
here=$(cd "$(dirname "$0")" && pwd)

section() {  # section ELF NAME -> size in bytes (0 when absent)
  avr-size -A "$1" | awk -v s="$2" '$1 == s { print $2; found = 1 } END { if (!found) print 0 }'
}

fail=0
app=$dir/node-atmega8535.elf
boot=$dir/boot-atmega8535.elf
app_flash=$(($(section "$app" .text) + $(section "$app" .data)))
boot_flash=$(($(section "$boot" .text) + $(section "$boot" .data)))
boot_data=$(section "$boot" .data)
app_ram=$(($(section "$app" .data) + $(section "$app" .bss)))
stack_line=$(python3 "$here/avr_stack.py" "$app")
stack=$(echo "$stack_line" | sed -n 's/^stack_bytes=\([0-9]*\).*/\1/p')
boot_ram=$(($(section "$boot" .data) + $(section "$boot" .bss)))
boot_stack=$(python3 "$here/avr_stack.py" "$boot" --icall-ok start_app | sed -n 's/^stack_bytes=\([0-9]*\).*/\1/p')

echo "ATmega8535 flash: application $app_flash B (limit $boot_start, boot section at $boot_start)," \
  "bootloader $boot_flash B (limit $((flash - boot_start))), total $((app_flash + boot_flash)) of $flash B"
echo "ATmega8535 SRAM: application static $app_ram B + worst-case stack $stack B =" \
  "$((app_ram + stack)) of $sram B; bootloader $boot_ram + $boot_stack B"
echo "  stack analysis: $stack_line" | head -1
if ((app_flash > boot_start)); then echo "FAIL: application overlaps the boot section"; fail=1; fi
if ((boot_flash > flash - boot_start)); then echo "FAIL: bootloader exceeds the boot section"; fail=1; fi
if ((app_flash + boot_flash > flash)); then echo "FAIL: flash exceeds $flash B"; fail=1; fi
if ((boot_data != 0)); then echo "FAIL: bootloader has .data but no start-up code to copy it"; fail=1; fi
if ((app_ram + stack > sram)); then echo "FAIL: application RAM + stack exceeds $sram B"; fail=1; fi
if ((boot_ram + boot_stack > sram)); then echo "FAIL: bootloader RAM + stack exceeds $sram B"; fail=1; fi
for m in atmega8 atmega8-v2; do
  a=$dir/node-$m.elf
  f=$(($(section "$a" .text) + $(section "$a" .data)))
  if ((f > boot_start)); then echo "FAIL: $a overlaps the boot section"; fail=1; fi
done
exit $fail
