#!/usr/bin/env bash
# Flash, RAM and stack budgets of the node images (make firmware-check, run by make test).
#   size_check.sh FW_DIR
# For each target (ATmega8535: 8 KiB flash, 512 B SRAM, boot section at 0x1800; ATmega328P:
# 32 KiB, 2 KiB, boot section at 0x7800; ATmega16A: 16 KiB, 1 KiB, boot section at 0x3800) it
# fails when: the application reaches the boot
# section; the bootloader exceeds the boot section; the bootloader has initialised data (it is
# linked without start-up code); static RAM (.data + .bss) plus the worst-case stack
# (avr_stack.py: static analysis of the call graph, main + deepest interrupt) exceeds the SRAM.
# The ATmega8 images (the simavr proxy) and the v2 upgrade images (ATmega8, ATmega328P,
# ATmega16A) must stay below their boot sections too.
set -euo pipefail
dir=$1
here=$(cd "$(dirname "$0")" && pwd)

section() {  # section ELF NAME -> size in bytes (0 when absent)
  avr-size -A "$1" | awk -v s="$2" '$1 == s { print $2; found = 1 } END { if (!found) print 0 }'
}
stack() {  # stack ELF FLASH [--icall-ok NAME] -> worst-case stack bytes
  python3 "$here/avr_stack.py" "$1" --flash "$2" "${@:3}" | sed -n 's/^stack_bytes=\([0-9]*\).*/\1/p'
}

fail=0
check_target() {  # check_target MCU NAME FLASH SRAM BOOT_START
  local mcu=$1 name=$2 flash=$3 sram=$4 boot_start=$(($5))
  local app=$dir/node-$mcu.elf boot=$dir/boot-$mcu.elf
  local app_flash=$(($(section "$app" .text) + $(section "$app" .data)))
  local boot_flash=$(($(section "$boot" .text) + $(section "$boot" .data)))
  local boot_data
  boot_data=$(section "$boot" .data)
  local app_ram=$(($(section "$app" .data) + $(section "$app" .bss)))
  local stack_line
  stack_line=$(python3 "$here/avr_stack.py" "$app" --flash "$flash")
  local app_stack
  app_stack=$(echo "$stack_line" | sed -n 's/^stack_bytes=\([0-9]*\).*/\1/p')
  local boot_ram=$(($(section "$boot" .data) + $(section "$boot" .bss)))
  local boot_stack
  boot_stack=$(stack "$boot" "$flash" --icall-ok start_app)
  echo "$name flash: application $app_flash B (limit $boot_start, boot section at $boot_start)," \
    "bootloader $boot_flash B (limit $((flash - boot_start))), total $((app_flash + boot_flash)) of $flash B"
  echo "$name SRAM: application static $app_ram B + worst-case stack $app_stack B =" \
    "$((app_ram + app_stack)) of $sram B; bootloader $boot_ram + $boot_stack B"
  echo "  stack analysis: $stack_line" | head -1
  if ((app_flash > boot_start)); then echo "FAIL: $name application overlaps the boot section"; fail=1; fi
  if ((boot_flash > flash - boot_start)); then echo "FAIL: $name bootloader exceeds the boot section"; fail=1; fi
  if ((boot_data != 0)); then echo "FAIL: $name bootloader has .data but no start-up code to copy it"; fail=1; fi
  if ((app_ram + app_stack > sram)); then echo "FAIL: $name application RAM + stack exceeds $sram B"; fail=1; fi
  if ((boot_ram + boot_stack > sram)); then echo "FAIL: $name bootloader RAM + stack exceeds $sram B"; fail=1; fi
}

check_below_boot() {  # check_below_boot IMAGE BOOT_START
  local f=$(($(section "$1" .text) + $(section "$1" .data)))
  if ((f > $2)); then echo "FAIL: $1 overlaps the boot section"; fail=1; fi
}

check_target atmega8535 ATmega8535 8192 512 0x1800
check_target atmega328p ATmega328P 32768 2048 0x7800
check_target atmega16 ATmega16A 16384 1024 0x3800
for m in atmega8 atmega8-v2; do check_below_boot "$dir/node-$m.elf" $((0x1800)); done
check_below_boot "$dir/node-atmega328p-v2.elf" $((0x7800))
check_below_boot "$dir/node-atmega16-v2.elf" $((0x3800))
exit $fail
