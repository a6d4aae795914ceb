# The node firmware's AVR images, their size and stack checks, and the frame-parser fuzzer.
#   make firmware         build/firmware/{node,boot}-{atmega8535,atmega8,atmega328p,atmega16}.elf
#                         (+ .hex), and node-{atmega8,atmega328p,atmega16}-v2.elf (patch version 1, for
#                         the upgrade tests). atmega16: the ATmega16A, the 8535's pin-compatible
#                         successor, with the horizon interlock (the 8535 has no room for it)
#   make firmware-check   fails when an image exceeds its target's budget: the application
#                         reaches the boot section, the bootloader exceeds it, or static RAM plus
#                         the worst-case stack (static analysis, src/firmware/tools/avr_stack.py)
#                         exceeds 512 B (ATmega8535), 1 KiB (ATmega16A) or 2 KiB (ATmega328P);
#                         run by `make test`
# The ATmega328P image's RS485 direction pin: FW_328P_DE_PORT (a port letter) and FW_328P_DE_BIT,
# default PD2 (Arduino D2), e.g. `make firmware FW_328P_DE_PORT=B FW_328P_DE_BIT=0` for D8; its
# clock FW_328P_F_CPU (default 16 MHz, the Nano and the 5 V Pro Mini); its horizon interlock
# output FW_328P_IL_PORT and FW_328P_IL_BIT, default PD3 (Arduino D3; PD3 on the ATmega16A
# too). The interlock (src/firmware/app/interlock.cc) is built into the ATmega328P and ATmega16A
# images (build_config.h: PLUMB_WITH_INTERLOCK); the 8 KiB images compile the file but link
# none of it.
#   make firmware-8535-interlock   measures what the interlock would need on the ATmega8535: the
#                         8535 application built with -DPLUMB_WITH_INTERLOCK=1 and linked into
#                         a 16 KiB / 4 KiB region so that it links at all; prints its flash,
#                         static RAM and stack against the 8535's budget (docs/interlock.md)
#   make fuzz-frames      libFuzzer on the frame receiver and reply parser (short run); `make test`

# Every rule that runs a tool (avr-g++, avr-objcopy, clang++) has `deps` as an order-only
# prerequisite: under any -j it waits for scripts/install-deps.sh, without remaking the images
# each time (the Makefile's "Ordering" note).
FW_OUT ?= $(BUILD)/firmware
AVR_CXX ?= avr-g++
AVR_CXXFLAGS := -std=gnu++14 -Os -flto -Wall -Wextra -Werror -fno-exceptions -fno-rtti \
  -fno-threadsafe-statics -ffunction-sections -fdata-sections -Isrc
FW_328P_DE_PORT ?= D
FW_328P_DE_BIT ?= 2
FW_328P_F_CPU ?= 16000000UL
FW_328P_IL_PORT ?= D
FW_328P_IL_BIT ?= 3
# Per target: the clock, and where the boot section starts (also kBootStart in build_config.h):
# BOOTSZ = 00 on the 8 KiB parts (1024 words at 0x1800) and the ATmega16A (1024 words at
# 0x3800), BOOTSZ = 01 on the ATmega328P (1024 words at 0x7800). The ATmega16A sits on the
# 8535's board: its clock, pins and bootloader size.
# -mrelax: the linker turns calls and jumps within reach into their 2-byte forms (the parts
# beyond 8 KiB have 4-byte ones).
fw_mcu_flags = $(if $(filter atmega328p,$(1)),-mrelax -DF_CPU=$(FW_328P_F_CPU) \
  -DPLUMB_DE_PORT=$(FW_328P_DE_PORT) -DPLUMB_DE_BIT=$(FW_328P_DE_BIT) \
  -DPLUMB_IL_PORT=$(FW_328P_IL_PORT) -DPLUMB_IL_BIT=$(FW_328P_IL_BIT),$(if $(filter \
  atmega16,$(1)),-mrelax) -DF_CPU=7372800UL)
fw_boot_start = $(if $(filter atmega328p,$(1)),0x7800,$(if $(filter atmega16,$(1)),0x3800,0x1800))
FW_PROTOCOL_SRC := src/protocol/crc16.cc src/protocol/wire.cc src/protocol/frame.cc
# Every source in app/ and hal/avr/ goes into the node image (a new file there needs no edit here).
FW_APP_SRC := $(FW_PROTOCOL_SRC) $(sort $(wildcard src/firmware/app/*.cc)) \
  $(sort $(wildcard src/firmware/hal/avr/*.cc))
FW_BOOT_SRC := $(FW_PROTOCOL_SRC) src/firmware/app/eeprom_layout.cc \
  src/firmware/hal/avr/avr_eeprom.cc src/firmware/boot/boot.cc
FW_HEADERS := $(wildcard src/protocol/*.h src/firmware/app/*.h src/firmware/hal/avr/*.h)
FW_MCUS := atmega8535 atmega8 atmega328p atmega16
FW_IMAGES := $(foreach m,$(FW_MCUS),$(FW_OUT)/node-$(m).elf $(FW_OUT)/boot-$(m).elf) \
  $(FW_OUT)/node-atmega8-v2.elf $(FW_OUT)/node-atmega328p-v2.elf $(FW_OUT)/node-atmega16-v2.elf

.PHONY: firmware firmware-check firmware-8535-interlock fuzz-frames

firmware: $(FW_IMAGES) $(FW_IMAGES:.elf=.hex)

$(FW_OUT)/node-%-v2.elf: $(FW_APP_SRC) $(FW_HEADERS) mk/firmware.mk | deps
	@mkdir -p $(FW_OUT)
	@echo "avr-g++ $@"
	@$(AVR_CXX) -mmcu=$* $(AVR_CXXFLAGS) $(call fw_mcu_flags,$*) -DPLUMB_FW_PATCH=1 $(FW_APP_SRC) \
	  -Wl,--gc-sections -o $@

$(FW_OUT)/node-%.elf: $(FW_APP_SRC) $(FW_HEADERS) mk/firmware.mk | deps
	@mkdir -p $(FW_OUT)
	@echo "avr-g++ $@"
	@$(AVR_CXX) -mmcu=$* $(AVR_CXXFLAGS) $(call fw_mcu_flags,$*) $(FW_APP_SRC) -Wl,--gc-sections -o $@

$(FW_OUT)/boot-%.elf: $(FW_BOOT_SRC) $(FW_HEADERS) mk/firmware.mk | deps
	@mkdir -p $(FW_OUT)
	@echo "avr-g++ $@"
	@$(AVR_CXX) -mmcu=$* $(AVR_CXXFLAGS) $(call fw_mcu_flags,$*) $(FW_BOOT_SRC) -nostartfiles \
	  -Wl,--gc-sections -Wl,--section-start=.text=$(call fw_boot_start,$*) -o $@

$(FW_OUT)/%.hex: $(FW_OUT)/%.elf | deps
	@avr-objcopy -O ihex -R .eeprom $< $@

firmware-check: firmware
	@bash src/firmware/tools/size_check.sh $(FW_OUT)

$(FW_OUT)/measure/node-atmega8535-interlock.elf: $(FW_APP_SRC) $(FW_HEADERS) mk/firmware.mk | deps
	@mkdir -p $(FW_OUT)/measure
	@echo "avr-g++ $@"
	@$(AVR_CXX) -mmcu=atmega8535 $(AVR_CXXFLAGS) $(call fw_mcu_flags,atmega8535) \
	  -DPLUMB_WITH_INTERLOCK=1 $(FW_APP_SRC) -Wl,--gc-sections \
	  -Wl,--defsym=__TEXT_REGION_LENGTH__=16K -Wl,--defsym=__DATA_REGION_LENGTH__=0x1000 -o $@

# An image that overflows its part has calls the stack analysis cannot follow: the stack is the
# ATmega16A image's, the same code (return addresses are 2 bytes on both).
firmware-8535-interlock: $(FW_OUT)/measure/node-atmega8535-interlock.elf $(FW_OUT)/node-atmega16.elf
	@f=$<; t=$$(avr-size -A $$f | awk '$$1==".text"{print $$2}'); \
	  d=$$(avr-size -A $$f | awk '$$1==".data"{print $$2}'); \
	  b=$$(avr-size -A $$f | awk '$$1==".bss"{print $$2}'); \
	  s=$$(python3 src/firmware/tools/avr_stack.py $(FW_OUT)/node-atmega16.elf --flash 16384 | \
	    sed -n 's/^stack_bytes=\([0-9]*\).*/\1/p'); \
	  echo "ATmega8535 with the interlock: application $$((t + d)) of 6144 B below the bootloader;" \
	    "static RAM $$((d + b)) B + worst-case stack $$s B (the ATmega16A image's) = $$((d + b + s)) of 512 B"

FUZZ_OUT := $(BUILD)/fuzz
$(FUZZ_OUT)/frame_fuzz: src/protocol/frame_fuzz_main.cc src/protocol/frame.cc src/protocol/crc16.cc \
    src/protocol/wire.cc src/protocol/master.cc src/protocol/reply_check.cc src/core/status.cc \
    $(wildcard src/protocol/*.h) | deps
	@mkdir -p $(FUZZ_OUT)
	@echo "clang++ (libFuzzer) $@"
	@clang++ -std=c++20 -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
	  -Isrc $(filter %.cc,$^) -o $@

fuzz-frames: $(FUZZ_OUT)/frame_fuzz
	@mkdir -p $(FUZZ_OUT)/corpus
	@$(FUZZ_OUT)/frame_fuzz -runs=200000 -max_len=600 -seed=1 $(FUZZ_OUT)/corpus \
	  > $(FUZZ_OUT)/frame_fuzz.log 2>&1 || { tail -40 $(FUZZ_OUT)/frame_fuzz.log; exit 1; }
	@echo "fuzz-frames: $$(grep '^Done' $(FUZZ_OUT)/frame_fuzz.log) (log: $(FUZZ_OUT)/frame_fuzz.log)"

BUILD_STEPS += firmware
TEST_STEPS += firmware-check fuzz-frames
