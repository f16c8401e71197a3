/* fuzz.h - what the libFuzzer targets share: the entry point libFuzzer
 * calls, and the input as a NUL-terminated string for parsers of text.
 * Each target feeds one parser of outside input (a config, a scan request,
 * a points CSV, an NDF spec, a USB device's answers, HTTP requests); the
 * sanitizers (address, undefined) turn any misstep into a crash. */
#ifndef FUZZ_FUZZ_H
#define FUZZ_FUZZ_H

#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* Once before the first input (targets that need a config or a server). */
int LLVMFuzzerInitialize(int *argc, char ***argv);

/* data as a C string (malloc'd; NULL when out of memory). */
static inline char *fuzz_text(const uint8_t *data, size_t size)
{
    char *s = malloc(size + 1);
    if (s) {
        memcpy(s, data, size);
        s[size] = '\0';
    }
    return s;
}

#endif
