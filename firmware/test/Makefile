# Host unit tests of firmware/core (g++, fake HAL, simulated time). `make run` builds and runs.
CXX      ?= g++
CXXFLAGS ?= -std=c++11 -O1 -g -Wall -Wextra -Werror -fsanitize=address,undefined -fno-sanitize-recover=undefined
BUILD    := build
CORE_SRC := $(wildcard ../core/*.cpp)
TEST_SRC := $(wildcard *.cpp)
OBJS     := $(patsubst ../core/%.cpp,$(BUILD)/core/%.o,$(CORE_SRC)) $(patsubst %.cpp,$(BUILD)/%.o,$(TEST_SRC))
VECTORS  := ../../docs/protocol-vectors.txt

.PHONY: run clean
run: $(BUILD)/firmware_tests
	$(BUILD)/firmware_tests $(VECTORS)

$(BUILD)/firmware_tests: $(OBJS)
	$(CXX) $(CXXFLAGS) -o $@ $^

$(BUILD)/core/%.o: ../core/%.cpp $(wildcard ../core/*.h)
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -I../core -c $< -o $@

$(BUILD)/%.o: %.cpp $(wildcard *.h) $(wildcard ../core/*.h)
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -I../core -c $< -o $@

clean:
	rm -rf $(BUILD)
