// A tiny test harness for the firmware host tests: TEST() registers a case, CHECK*() record
// failures without aborting the case, main() runs all and prints "N passed, N failed".
#ifndef PCR_TEST_CHECK_H
#define PCR_TEST_CHECK_H

#include <cstdio>
#include <string>
#include <vector>

namespace pcrtest {

struct Case {
    const char *name;
    void (*fn)();
};

std::vector<Case> &registry();
void fail(const char *file, int line, const std::string &what);
/// Path of docs/protocol-vectors.txt (argv[1] of the test binary).
const std::string &vectors_path();

struct Register {
    Register(const char *name, void (*fn)()) { registry().push_back(Case{name, fn}); }
};

}  // namespace pcrtest

#define TEST(name)                                              \
    static void name();                                         \
    static pcrtest::Register register_##name(#name, &name);     \
    static void name()

#define CHECK(cond)                                                       \
    do {                                                                  \
        if (!(cond)) pcrtest::fail(__FILE__, __LINE__, "CHECK(" #cond ")"); \
    } while (0)

#define CHECK_EQ(a, b)                                                                         \
    do {                                                                                       \
        auto va_ = (a);                                                                        \
        auto vb_ = (b);                                                                        \
        if (!(va_ == vb_))                                                                     \
            pcrtest::fail(__FILE__, __LINE__,                                                  \
                          std::string("CHECK_EQ(" #a ", " #b "): ") + std::to_string(va_) + " != " + \
                              std::to_string(vb_));                                            \
    } while (0)

#define CHECK_STR(a, b)                                                                          \
    do {                                                                                         \
        std::string va_ = (a);                                                                   \
        std::string vb_ = (b);                                                                   \
        if (va_ != vb_)                                                                          \
            pcrtest::fail(__FILE__, __LINE__, std::string(#a " != " #b ": '") + va_ + "' vs '" + vb_ + "'"); \
    } while (0)

#endif
