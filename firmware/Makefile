# Entry points of the firmware (see README.md):
#   make -C firmware        builds the Arduino Mega 2560 ELF (and the simavr host, if present)
#   make -C firmware test   builds and runs the host unit tests of the board logic
#   make -C firmware size   prints the flash/RAM use of the ELF
ELF := pcr_board/build/mega/pcr_board.elf
# `make -C firmware test` must end with the "N passed, N failed" line, not a directory message.
MAKEFLAGS += --no-print-directory

.PHONY: all elf simavr test size clean
all: elf simavr

elf:
	$(MAKE) -C pcr_board

simavr: elf
	@if [ -f simavr/Makefile ]; then $(MAKE) -C simavr; fi

test:
	$(MAKE) -C test run

size: elf
	avr-size --mcu=atmega2560 -C --format=avr $(ELF)

clean:
	rm -rf pcr_board/build
	$(MAKE) -C test clean
