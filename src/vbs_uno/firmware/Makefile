# Build the VBS Uno firmware with avr-gcc and the Arduino AVR core from Debian's
# arduino-core-avr (no IDE). Outputs build/vbs_firmware.{elf,hex}. `make flash PORT=...`
# uploads with avrdude (see README.md). Toolchain: scripts/setup_avr.sh.
ARDUINO_DIR ?= /usr/share/arduino/hardware/arduino/avr
CORE_DIR := $(ARDUINO_DIR)/cores/arduino
VARIANT_DIR := $(ARDUINO_DIR)/variants/standard
MCU := atmega328p
F_CPU := 16000000L
BUILD := build
PORT ?= /dev/ttyACM0
# the generator and the two modules whose constants it writes (standard library only)
GENERATOR_PY := ../vbs_uno/c_header.py
GENERATOR_INPUTS := $(GENERATOR_PY) ../vbs_uno/board.py ../vbs_uno/protocol.py
# The vehicle's depth guard (guard_gen.h) comes from its profile through vbs_sim (numpy,
# yaml: the venv's python): `make GUARD_PROFILE=auv_3m`. Without that python the committed
# header (the default profile's) is used.
GUARD_PROFILE ?= standalone_vbs
GUARD_PYTHON ?= $(wildcard ../../../.venv/bin/python)
GUARD_INPUTS := ../vbs_uno/guard.py ../vbs_uno/c_header.py ../../vbs_sim/vbs_sim/uno_guard.py \
  $(wildcard ../../vbs_sim/vbs_sim/profiles/*.yaml)

CC := avr-gcc
CXX := avr-g++
AR := avr-gcc-ar
OBJCOPY := avr-objcopy
SIZE := avr-size

DEFS := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -DARDUINO=10807 -DARDUINO_AVR_UNO -DARDUINO_ARCH_AVR
INCS := -I$(CORE_DIR) -I$(VARIANT_DIR) -I.
COMMON := -g -Os -ffunction-sections -fdata-sections -MMD -flto
# DECIMAL_DIG: the Debian core's WString.cpp needs it, avr-gcc 5.4 defines it for C99 only.
CXXFLAGS_CORE := $(COMMON) -w -std=gnu++11 -fpermissive -fno-exceptions -fno-threadsafe-statics \
  -Wno-error=narrowing -DDECIMAL_DIG=__DECIMAL_DIG__
CFLAGS_CORE := $(COMMON) -w -std=gnu11 -fno-fat-lto-objects
SFLAGS_CORE := -g -x assembler-with-cpp -flto -MMD
CXXFLAGS_APP := $(COMMON) -Wall -Wextra -std=gnu++11 -fno-exceptions -fno-threadsafe-statics
CFLAGS_APP := $(COMMON) -Wall -Wextra -std=gnu11
LDFLAGS := -Os -g -flto -fuse-linker-plugin -Wl,--gc-sections -mmcu=$(MCU)

CORE_C := $(wildcard $(CORE_DIR)/*.c)
CORE_CPP := $(wildcard $(CORE_DIR)/*.cpp)
CORE_S := $(wildcard $(CORE_DIR)/*.S)
CORE_OBJS := $(patsubst $(CORE_DIR)/%,$(BUILD)/core/%.o,$(CORE_C) $(CORE_CPP) $(CORE_S))
APP_OBJS := $(BUILD)/vbs_firmware.ino.o $(BUILD)/vbs_command.c.o

.PHONY: all clean flash size check-header

all: $(BUILD)/vbs_firmware.hex

# protocol_gen.h is committed (so the Arduino IDE builds too) and regenerated here from the
# Python definition whenever that is newer; tests/test_protocol_header.py checks they agree.
protocol_gen.h: $(GENERATOR_INPUTS)
	@if command -v python3 >/dev/null; then \
	  python3 $(GENERATOR_PY) > $@.tmp && \
	  { cmp -s $@.tmp $@ && rm -f $@.tmp && touch $@ || mv $@.tmp $@; }; \
	else echo "python3 missing: using the committed $@"; touch $@; fi

# guard_gen.h: regenerated when its inputs change, always when GUARD_PROFILE is given
ifeq ($(origin GUARD_PROFILE),command line)
GUARD_FORCE := FORCE_GUARD
endif
guard_gen.h: $(GUARD_INPUTS) $(GUARD_FORCE)
	@if [ -n "$(GUARD_PYTHON)" ]; then \
	  $(GUARD_PYTHON) -m vbs_sim.uno_guard --header $(GUARD_PROFILE) > $@.tmp && \
	  { cmp -s $@.tmp $@ && rm -f $@.tmp || mv $@.tmp $@; }; \
	else echo "no venv python: using the committed $@ ($$(grep -o 'header [^ ]*' $@))"; fi
.PHONY: FORCE_GUARD
FORCE_GUARD:

$(BUILD)/core/%.c.o: $(CORE_DIR)/%.c | $(BUILD)/core
	$(CC) -c $(CFLAGS_CORE) $(DEFS) $(INCS) $< -o $@
$(BUILD)/core/%.cpp.o: $(CORE_DIR)/%.cpp | $(BUILD)/core
	$(CXX) -c $(CXXFLAGS_CORE) $(DEFS) $(INCS) $< -o $@
$(BUILD)/core/%.S.o: $(CORE_DIR)/%.S | $(BUILD)/core
	$(CC) -c $(SFLAGS_CORE) $(DEFS) $(INCS) $< -o $@
$(BUILD)/core.a: $(CORE_OBJS)
	rm -f $@ && $(AR) rcs $@ $^

$(BUILD)/vbs_firmware.ino.o: vbs_firmware.ino protocol_gen.h guard_gen.h vbs_command.h | $(BUILD)
	$(CXX) -c $(CXXFLAGS_APP) $(DEFS) $(INCS) -x c++ -include Arduino.h $< -o $@
$(BUILD)/vbs_command.c.o: vbs_command.c protocol_gen.h vbs_command.h | $(BUILD)
	$(CC) -c $(CFLAGS_APP) $(DEFS) $(INCS) $< -o $@

$(BUILD)/vbs_firmware.elf: $(APP_OBJS) $(BUILD)/core.a
	$(CC) $(LDFLAGS) -o $@ $(APP_OBJS) $(BUILD)/core.a -L$(BUILD) -lm
$(BUILD)/vbs_firmware.hex: $(BUILD)/vbs_firmware.elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@
	@$(SIZE) $< | tail -1 | awk '{printf "[firmware] %s: flash %d B of 32256, RAM %d B of 2048\n", "$@", $$1+$$2, $$2+$$3}'

$(BUILD) $(BUILD)/core:
	mkdir -p $@

size: $(BUILD)/vbs_firmware.elf
	$(SIZE) -C --mcu=$(MCU) $<

flash: $(BUILD)/vbs_firmware.hex
	avrdude -p $(MCU) -c arduino -P $(PORT) -b 115200 -D -U flash:w:$<:i

clean:
	rm -rf $(BUILD)

-include $(wildcard $(BUILD)/*.d $(BUILD)/core/*.d)
