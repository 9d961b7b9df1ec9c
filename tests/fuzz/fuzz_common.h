/*
 * fuzz_common.h - what the libFuzzer targets in tests/fuzz/ share.
 *
 * FUZZ_CHECK(cond): a property the code under test promises (its header
 * says so); when it does not hold, the input is a finding: print what
 * failed and abort(), which libFuzzer records as a crash like any
 * sanitizer report.
 *
 * fuzz_reader_t: the input consumed front to back; past the end every
 * read gives zeros, so every input is valid for every target.
 */
#ifndef PLIM_FUZZ_COMMON_H
#define PLIM_FUZZ_COMMON_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define FUZZ_CHECK(cond)                                                              \
    do {                                                                              \
        if (!(cond)) {                                                                \
            fprintf(stderr, "FUZZ_CHECK failed: %s at %s:%d\n", #cond, __FILE__,      \
                    __LINE__);                                                        \
            abort();                                                                  \
        }                                                                             \
    } while (0)

typedef struct fuzz_reader {
    const uint8_t *p;
    size_t left;
} fuzz_reader_t;

static inline uint8_t fuzz_u8(fuzz_reader_t *r)
{
    if (r->left == 0u)
        return 0u;
    r->left--;
    return *r->p++;
}

static inline uint16_t fuzz_u16(fuzz_reader_t *r)
{
    const uint16_t lo = fuzz_u8(r);
    return (uint16_t)(lo | (uint16_t)(fuzz_u8(r) << 8));
}

static inline uint32_t fuzz_u32(fuzz_reader_t *r)
{
    const uint32_t lo = fuzz_u16(r);
    return lo | ((uint32_t)fuzz_u16(r) << 16);
}

/* Up to n bytes into a fresh heap block of exactly the length taken (so
 * that AddressSanitizer sees any read past it); *len gets that length.
 * Never NULL (a zero-length request gives a 1-byte block, len 0). */
static inline uint8_t *fuzz_take(fuzz_reader_t *r, size_t n, size_t *len)
{
    const size_t k = n < r->left ? n : r->left;
    uint8_t *b = malloc(k ? k : 1u);
    if (!b)
        abort();
    if (k)
        memcpy(b, r->p, k);
    r->p += k;
    r->left -= k;
    *len = k;
    return b;
}

#endif /* PLIM_FUZZ_COMMON_H */
