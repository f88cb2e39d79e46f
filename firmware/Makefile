# Robot firmware and its firmware-in-the-loop harness.
#   make          build convoy_robot (ATmega328P .elf/.hex, flash and RAM use printed) and
#                 the simavr harness build/convoy-simavr
#   make size     print flash and RAM use of the built firmware
#   make upload   flash a board (MONITOR_PORT=/dev/ttyUSB0 for a Nano)
#   LINK_KEY=<32 hex digits> (with any of them): the authenticated firmware, in
#                 convoy_robot/build-uno-keyed/
# Debian packages: gcc-avr avr-libc arduino-core-avr arduino-mk simavr libsimavr-dev.

SHELL := /bin/bash
ELF := convoy_robot/build-uno$(if $(LINK_KEY),-keyed)/convoy_robot.elf
HARNESS := build/convoy-simavr

.PHONY: all firmware harness size upload clean check-toolchain

all: firmware harness size

check-toolchain:
	@missing=""; \
	command -v avr-gcc >/dev/null || missing="$$missing gcc-avr"; \
	[ -f /usr/lib/avr/include/avr/io.h ] || missing="$$missing avr-libc"; \
	[ -d /usr/share/arduino/hardware/arduino/avr/cores/arduino ] || missing="$$missing arduino-core-avr"; \
	[ -f /usr/share/arduino/Arduino.mk ] || missing="$$missing arduino-mk"; \
	[ -f /usr/include/simavr/sim_avr.h ] || missing="$$missing libsimavr-dev"; \
	if [ -n "$$missing" ]; then \
	  echo "firmware toolchain missing, install the Debian packages:$$missing (or run 'make deps')" >&2; \
	  exit 1; \
	fi

firmware: check-toolchain
	@$(MAKE) --no-print-directory -C convoy_robot >build-firmware.log 2>&1 \
	  || { cat build-firmware.log >&2; exit 1; }

harness: $(HARNESS)

$(HARNESS): sim/convoy_simavr.c | check-toolchain
	@mkdir -p build
	cc -O2 -Wall -Wextra -Werror -I/usr/include/simavr -o $@ $< -lsimavr

## Flash (.text + .data) and RAM (.data + .bss) of the firmware, against the ATmega328P's
## 32 KiB flash (0.5 KiB of it the Uno bootloader's) and 2 KiB RAM.
size: firmware
	@avr-size --mcu=atmega328p -C $(ELF) | grep -E "Program|Data"

upload: firmware
	$(MAKE) -C convoy_robot upload

clean:
	rm -rf build build-firmware.log convoy_robot/build-uno
