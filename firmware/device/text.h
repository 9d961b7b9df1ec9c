/*
 * text.h - the device layer's text: a small formatter for its messages and
 * the configuration text, and the string helpers it needs, so that a board
 * links no printf, strtoll or strerror (integers only, no heap, no locale).
 */
#ifndef PLIM_DEVICE_TEXT_H
#define PLIM_DEVICE_TEXT_H

#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

/*
 * snprintf's contract for a subset of its conversions: %s, %d, %u, %x, %X
 * (length modifiers l, ll; z with u, x, X), %%; a flag 0 and a width for
 * the numbers. Writes at most cap - 1 characters and a NUL (nothing when cap is
 * 0); returns the length the whole text has. Any other conversion is
 * copied as it stands.
 */
int plim_fmt(char *buf, size_t cap, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
int plim_vfmt(char *buf, size_t cap, const char *fmt, va_list ap);

/* strlen's answer (newlib's strlen is ten times the size). */
size_t plim_strlen(const char *s);

/* 1 when the strings a and b are equal, else 0. */
int plim_streq(const char *a, const char *b);

/* strtoll(s, end, 10) in the C locale: white space, a sign, decimal
 * digits; saturated at INT64_MIN / INT64_MAX; *end after the last digit,
 * or s when there is none. */
int64_t plim_parse_i64(const char *s, const char **end);

/* A helper called from many places, smaller called than copied in (GCC's
 * -Os copies it in at every call). */
#if defined(__GNUC__)
#define PLIM_NOINLINE __attribute__((noinline))
#else
#define PLIM_NOINLINE
#endif

#endif /* PLIM_DEVICE_TEXT_H */
