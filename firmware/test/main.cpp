// Runs every registered test case; exits non-zero if any check failed.
#include <cstdio>

#include "check.h"

namespace pcrtest {

namespace {
int failures_in_case = 0;
std::string vectors;
}  // namespace

std::vector<Case> &registry() {
    static std::vector<Case> cases;
    return cases;
}

void fail(const char *file, int line, const std::string &what) {
    if (failures_in_case < 5) std::printf("    %s:%d: %s\n", file, line, what.c_str());
    ++failures_in_case;
}

const std::string &vectors_path() { return vectors; }

}  // namespace pcrtest

int main(int argc, char **argv) {
    pcrtest::vectors = argc > 1 ? argv[1] : "../../docs/protocol-vectors.txt";
    int passed = 0;
    int failed = 0;
    for (const pcrtest::Case &c : pcrtest::registry()) {
        pcrtest::failures_in_case = 0;
        c.fn();
        if (pcrtest::failures_in_case == 0) {
            ++passed;
            std::printf("ok   %s\n", c.name);
        } else {
            ++failed;
            std::printf("FAIL %s (%d failed checks)\n", c.name, pcrtest::failures_in_case);
        }
    }
    std::printf("%d passed, %d failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}
