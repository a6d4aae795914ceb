# The node firmware's AVR images, their size and stack checks, and the frame-parser fuzzer.
#   make firmware         build/firmware/{node,boot}-{atmega8535,atmega8}.elf (+ .hex), and
#                         node-atmega8-v2.elf (patch version 1, for the upgrade tests)
#   make firmware-check   fails when flash (application + bootloader) exceeds 8 KiB, the
#                         application reaches the boot section, or static RAM plus the
#                         worst-case stack (static analysis, src/firmware/tools/avr_stack.py)
#                         exceeds 512 bytes; run by `make test`
#   make fuzz-frames      libFuzzer on the frame receiver and reply parser (short run); `make test`

# Every rule that runs a tool (avr-g++, avr-objcopy, clang++) has `deps` as an order-only
# prerequisite: under any -j it waits for scripts/install-deps.sh, without remaking the images
# each time (the Makefile's "Ordering" note).
FW_OUT ?= $(BUILD)/firmware
AVR_CXX ?= avr-g++
AVR_CXXFLAGS := -std=gnu++14 -Os -flto -Wall -Wextra -Werror -fno-exceptions -fno-rtti \
  -fno-threadsafe-statics -ffunction-sections -fdata-sections -DF_CPU=7372800UL -Isrc
FW_PROTOCOL_SRC := src/protocol/crc16.cc src/protocol/wire.cc src/protocol/frame.cc
FW_APP_SRC := $(FW_PROTOCOL_SRC) src/firmware/app/binning.cc src/firmware/app/bin_queue.cc \
  src/firmware/app/eeprom_layout.cc src/firmware/app/node.cc src/firmware/hal/avr/avr_eeprom.cc \
  src/firmware/hal/avr/avr_hal.cc src/firmware/hal/avr/main.cc
FW_BOOT_SRC := $(FW_PROTOCOL_SRC) src/firmware/app/eeprom_layout.cc \
  src/firmware/hal/avr/avr_eeprom.cc src/firmware/boot/boot.cc
FW_HEADERS := $(wildcard src/protocol/*.h src/firmware/app/*.h src/firmware/hal/avr/*.h)
# The boot section: BOOTSZ = 00, 1024 words at byte 0x1800 (also kBootStart in build_config.h).
FW_BOOT_START := 0x1800
FW_MCUS := atmega8535 atmega8
FW_IMAGES := $(foreach m,$(FW_MCUS),$(FW_OUT)/node-$(m).elf $(FW_OUT)/boot-$(m).elf) \
  $(FW_OUT)/node-atmega8-v2.elf

.PHONY: firmware firmware-check fuzz-frames

firmware: $(FW_IMAGES) $(FW_IMAGES:.elf=.hex)

$(FW_OUT)/node-%.elf: $(FW_APP_SRC) $(FW_HEADERS) mk/firmware.mk | deps
	@mkdir -p $(FW_OUT)
	@echo "avr-g++ $@"
	@$(AVR_CXX) -mmcu=$* $(AVR_CXXFLAGS) $(FW_APP_SRC) -Wl,--gc-sections -o $@

$(FW_OUT)/node-atmega8-v2.elf: $(FW_APP_SRC) $(FW_HEADERS) mk/firmware.mk | deps
	@mkdir -p $(FW_OUT)
	@echo "avr-g++ $@"
	@$(AVR_CXX) -mmcu=atmega8 $(AVR_CXXFLAGS) -DPLUMB_FW_PATCH=1 $(FW_APP_SRC) -Wl,--gc-sections -o $@

$(FW_OUT)/boot-%.elf: $(FW_BOOT_SRC) $(FW_HEADERS) mk/firmware.mk | deps
	@mkdir -p $(FW_OUT)
	@echo "avr-g++ $@"
	@$(AVR_CXX) -mmcu=$* $(AVR_CXXFLAGS) $(FW_BOOT_SRC) -nostartfiles -Wl,--gc-sections \
	  -Wl,--section-start=.text=$(FW_BOOT_START) -o $@

$(FW_OUT)/%.hex: $(FW_OUT)/%.elf | deps
	@avr-objcopy -O ihex -R .eeprom $< $@

firmware-check: firmware
	@bash src/firmware/tools/size_check.sh $(FW_OUT) $(FW_BOOT_START)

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
