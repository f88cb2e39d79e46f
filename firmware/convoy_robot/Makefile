# Arduino-Makefile (Debian: arduino-mk, arduino-core-avr, gcc-avr, avr-libc) build of the
# robot firmware. `make` builds build-uno/convoy_robot.elf and .hex and prints flash/RAM use;
# `make upload` flashes a board on MONITOR_PORT (default /dev/ttyACM0).
BOARD_TAG ?= uno
ARDUINO_DIR ?= /usr/share/arduino
ARDMK_DIR ?= /usr/share/arduino
AVR_TOOLS_DIR ?= /usr
MONITOR_PORT ?= /dev/ttyACM0
ARDUINO_LIBS :=
TARGET := convoy_robot
# LINK_KEY=<32 hex digits> builds an authenticated firmware (into its own build directory).
# A different key rebuilds everything (the directory remembers a hash of the key, never the key).
ifneq ($(LINK_KEY),)
CPPFLAGS += '-DLINK_KEY="$(LINK_KEY)"'
OBJDIR = build-$(BOARD_TAG)-keyed
KEY_STAMP := $(shell printf %s '$(LINK_KEY)' | sha256sum | cut -c1-16)
ifneq ($(shell cat $(OBJDIR)/.key 2>/dev/null),$(KEY_STAMP))
$(shell rm -rf $(OBJDIR) && mkdir -p $(OBJDIR) && echo $(KEY_STAMP) > $(OBJDIR)/.key)
endif
endif
CFLAGS_STD = -std=gnu11
# Debian's avr-gcc 5.4 float.h defines DECIMAL_DIG for C99 only; the Arduino core needs it in C++.
CXXFLAGS_STD = -std=gnu++11 -DDECIMAL_DIG=__DECIMAL_DIG__
include $(ARDMK_DIR)/Arduino.mk
