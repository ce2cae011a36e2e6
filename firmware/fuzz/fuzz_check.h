// The fuzz targets' check: a failed property aborts, so libFuzzer saves the input as a crash.
#ifndef PCR_FUZZ_CHECK_H
#define PCR_FUZZ_CHECK_H

#include <cstdio>
#include <cstdlib>

#define FUZZ_CHECK(cond)                                                             \
    do {                                                                             \
        if (!(cond)) {                                                               \
            std::fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #cond); \
            std::abort();                                                            \
        }                                                                            \
    } while (0)

#endif
