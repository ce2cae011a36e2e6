# libFuzzer targets of the firmware core (docs/fuzzing.md): clang with -fsanitize=fuzzer plus
# ASan and UBSan (every UB check fatal). `make -C firmware/fuzz` builds them into build/;
# tools/fuzz runs them. Needs clang and its runtimes (Debian: clang, libclang-rt-14-dev).
CXX      := clang++
SAN      := -fsanitize=address,undefined,float-divide-by-zero -fno-sanitize-recover=all
CXXFLAGS := -std=c++11 -O1 -g -fno-omit-frame-pointer -Wall -Wextra -Werror $(SAN)
BUILD    := build
CORE_SRC := $(wildcard ../core/*.cpp)
CORE_OBJ := $(patsubst ../core/%.cpp,$(BUILD)/core/%.o,$(CORE_SRC))
TEST_OBJ := $(BUILD)/test/fake_board.o
TARGETS  := fuzz_frame fuzz_messages fuzz_board
HEADERS  := $(wildcard ../core/*.h) $(wildcard ../test/*.h) fuzz_check.h

.PHONY: all clean
all: $(addprefix $(BUILD)/,$(TARGETS)) $(BUILD)/session_stream

# Not a fuzz target: writes one real session's bytes, the seeds of the corpora (fuzz/make-seeds).
$(BUILD)/session_stream: $(BUILD)/session_stream.o $(CORE_OBJ) $(TEST_OBJ)
	$(CXX) $(CXXFLAGS) -o $@ $^

$(BUILD)/%: $(BUILD)/%.o $(CORE_OBJ) $(TEST_OBJ)
	$(CXX) $(CXXFLAGS) -fsanitize=fuzzer -o $@ $^

$(BUILD)/%.o: %.cpp $(HEADERS)
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -fsanitize=fuzzer-no-link -I../core -I../test -c $< -o $@

$(BUILD)/core/%.o: ../core/%.cpp $(HEADERS)
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -fsanitize=fuzzer-no-link -I../core -c $< -o $@

$(BUILD)/test/%.o: ../test/%.cpp $(HEADERS)
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -fsanitize=fuzzer-no-link -I../core -I../test -c $< -o $@

clean:
	rm -rf $(BUILD)
