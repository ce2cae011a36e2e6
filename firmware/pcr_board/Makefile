# Arduino Mega 2560 build of the actuator-board firmware (Debian arduino-mk + arduino-core-avr).
BOARD_TAG    = mega
BOARD_SUB    = atmega2560
ARDUINO_DIR  = /usr/share/arduino
ARDUINO_LIBS = Wire
# gcc-avr 5.4's float.h lacks DECIMAL_DIG for C++.
CPPFLAGS    += -DDECIMAL_DIG=__DECIMAL_DIG__ -Wall -Wextra
# Serial baud rate: 115200 (really 117647 at 16 MHz), 250000 or 500000 (exact).
PCR_BAUD    ?= 115200
CPPFLAGS    += -DPCR_BAUD=$(PCR_BAUD)
# The board logic; board_c.cpp is the C API for foreign hosts and needs <new>.
CORE_DIR       = ../core
LOCAL_CPP_SRCS = $(filter-out $(CORE_DIR)/board_c.cpp,$(wildcard $(CORE_DIR)/*.cpp))
# Two levels deep so that the core objects land in build/core-src, not outside build/.
OBJDIR         = build/mega
TARGET         = pcr_board
include /usr/share/arduino/Arduino.mk
