/*
 * test_text.c - the device layer's formatter and string helpers
 * (firmware/device/text.c), with cmocka, against the C library they
 * replace: plim_fmt against snprintf (every conversion the device layer
 * uses, edge values, every buffer size, truncation and the returned
 * length), plim_parse_i64 against strtoll (value and end, random and
 * overflowing texts), plim_streq against strcmp, plim_strlen against strlen.
 */
#include <errno.h>
#include <limits.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "text.h"

static uint64_t rng = 0x9E3779B97F4A7C15u;

static uint64_t next(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return rng;
}

/* a value with a random number of significant bits, so that every length
 * of number comes up */
static uint64_t some_bits(void)
{
    const unsigned bits = (unsigned)(next() % 65u);
    return bits == 64u ? next() : next() & ((1ull << bits) - 1u);
}

/* plim_fmt and snprintf into every buffer size up to the text's length + 2:
 * the same bytes (the NUL included) and the same return value */
#define SAME(...)                                                                   \
    do {                                                                            \
        char want[160], got[160];                                                   \
        const int n = snprintf(want, sizeof want, __VA_ARGS__);                     \
        assert_true(n >= 0 && (size_t)n < sizeof want);                             \
        for (size_t cap = 0; cap <= (size_t)n + 2u; cap++) {                        \
            memset(want, 'x', sizeof want);                                         \
            memset(got, 'x', sizeof got);                                           \
            const int a = snprintf(want, cap, __VA_ARGS__);                         \
            const int b = plim_fmt(got, cap, __VA_ARGS__);                          \
            if (a != b || memcmp(want, got, sizeof want) != 0)                      \
                fail_msg("cap %zu: snprintf gave %d '%s', plim_fmt %d '%s'", cap, a, \
                         cap ? want : "", b, cap ? got : "");                       \
        }                                                                           \
    } while (0)

static void test_conversions_match_snprintf(void **state)
{
    (void)state;
    static const long long edge[] = {0, 1, -1, 9, 10, -10, 99, 100, 65535, -65536,
                                     INT_MAX, INT_MIN, 1000000000, -1000000000,
                                     LLONG_MAX, LLONG_MIN, LLONG_MIN + 1};
    for (size_t i = 0; i < sizeof edge / sizeof edge[0]; i++) {
        const long long v = edge[i];
        SAME("register %s (%u): %lld is outside %lld..%lld", "offset", 105u, v, v / 3, -(v / 2));
        SAME("%llu ms", (unsigned long long)v);
        SAME("crc32=%08lx\n", (unsigned long)(uint32_t)v);
        SAME("%d %u 0x%04X %x", (int)v, (unsigned)v, (unsigned)(v & 0xFFFF), (unsigned)v);
        SAME("(%zu bytes)", (size_t)(v & 0xFFFFFF));
        SAME("%ld %lu", (long)(int)v, (unsigned long)(unsigned)v);
    }
    for (int k = 0; k < 20000; k++) {
        const uint64_t u = some_bits();
        const int sign = (int)(next() & 1u);
        const long long v = sign ? -(long long)(u >> 1) : (long long)(u >> 1);
        SAME("%s=%lld\n", "tape_id", v);
        SAME("%llu", (unsigned long long)u);
        SAME("%08lx|%lx", (unsigned long)(uint32_t)u, (unsigned long)(uint32_t)(u >> 32));
        SAME("%d|%u|%X|%04X", (int)(uint32_t)u, (unsigned)u, (unsigned)u, (unsigned)(u & 0xFFFFu));
        SAME("%5d|%05u|%3x", (int)(int16_t)u, (unsigned)(u & 0xFFFu), (unsigned)(u & 0xFFFFFu));
    }
    /* the texts, empty ones and %% */
    SAME("%s: save: %s %s: %s", "/a/b.cfg", "fsync", "b.cfg.tmp", "Input/output error");
    SAME("%s%s%s", "", "", "");
    SAME("100%% of %s", "it");
    SAME("no conversion at all");
    SAME("%s", "");
}

static void test_parse_matches_strtoll(void **state)
{
    (void)state;
    static const char *const fixed[] = {
        "0", "-0", "+0", "17", " 17", "\t\v\f\r 17", "17 ", "17x", "x17", "", " ", "+", "-", "+-1",
        "--1", "- 1", "0x10", "007", "9223372036854775807", "9223372036854775808",
        "-9223372036854775808", "-9223372036854775809", "99999999999999999999999",
        "-99999999999999999999999", "922337203685477580", "9223372036854775806",
        "-9223372036854775807", "92233720368547758070", "1e5", "12\n3"};
    char buf[48];
    for (size_t i = 0; i < sizeof fixed / sizeof fixed[0] + 200000u; i++) {
        const char *s = buf;
        if (i < sizeof fixed / sizeof fixed[0]) {
            s = fixed[i];
        } else { /* random texts of white space, signs, digits and others */
            static const char alphabet[] = " \t+-0123456789012345678901234567899x=\n";
            const size_t len = (size_t)(next() % 26u);
            for (size_t k = 0; k < len; k++)
                buf[k] = alphabet[next() % (sizeof alphabet - 1u)];
            buf[len] = '\0';
        }
        char *want_end;
        errno = 0;
        const long long want = strtoll(s, &want_end, 10);
        const char *end;
        const int64_t got = plim_parse_i64(s, &end);
        if (got != want || end != want_end)
            fail_msg("'%s': strtoll %lld (end +%td), plim_parse_i64 %lld (end +%td)", s, want,
                     want_end - s, (long long)got, end - s);
    }
}

static void test_streq_and_strlen(void **state)
{
    (void)state;
    static const char *const words[] = {"", "a", "ab", "abc", "slave", "slav", "slavee", "baud",
                                        ".", "..", "...", "tape_id", "tape_degree"};
    const size_t n = sizeof words / sizeof words[0];
    for (size_t i = 0; i < n; i++) {
        assert_int_equal(plim_strlen(words[i]), strlen(words[i]));
        for (size_t j = 0; j < n; j++)
            assert_int_equal(plim_streq(words[i], words[j]), strcmp(words[i], words[j]) == 0);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_conversions_match_snprintf),
        cmocka_unit_test(test_parse_matches_strtoll),
        cmocka_unit_test(test_streq_and_strlen),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
