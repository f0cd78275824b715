# Build the libsimavr harness that runs build/vbs_firmware.elf with a pty as UART0.
# Needs libsimavr-dev and libelf-dev (scripts/setup_avr.sh).
CC ?= cc
BUILD := build
FIRMWARE_DIR := ../firmware
CFLAGS ?= -O2 -g
CFLAGS += -std=gnu11 -Wall -Wextra -I/usr/include/simavr -I$(FIRMWARE_DIR)
LDLIBS := -lsimavr -lelf -lutil -lm

.PHONY: all clean

all: $(BUILD)/vbs_harness

$(BUILD)/vbs_harness: vbs_harness.c $(FIRMWARE_DIR)/protocol_gen.h | $(BUILD)
	$(CC) $(CFLAGS) -o $@ $< $(LDLIBS)

$(FIRMWARE_DIR)/protocol_gen.h:
	$(MAKE) -C $(FIRMWARE_DIR) protocol_gen.h

$(BUILD):
	mkdir -p $@

clean:
	rm -rf $(BUILD)
