/* text.c - the device layer's formatter and string helpers (see text.h). */
#include "text.h"

typedef struct {
    char *buf;
    size_t cap, n;
} out_t;

static void out_c(out_t *o, char c)
{
    if (o->n + 1u < o->cap)
        o->buf[o->n] = c;
    o->n++;
}

int plim_vfmt(char *buf, size_t cap, const char *fmt, va_list ap)
{
    out_t o = {buf, cap, 0};
    for (; *fmt != '\0'; fmt++) {
        if (*fmt != '%' || fmt[1] == '\0') {
            out_c(&o, *fmt);
            continue;
        }
        const char *spec = fmt++;
        const char pad = *fmt == '0' ? '0' : ' ';
        unsigned width = 0, size = 0; /* size: 0 int, 1 long, 2 long long, 3 size_t */
        while (*fmt >= '0' && *fmt <= '9')
            width = width * 10u + (unsigned)(*fmt++ - '0');
        while (*fmt == 'l' && size < 2u) {
            size++;
            fmt++;
        }
        if (*fmt == 'z') {
            size = 3u;
            fmt++;
        }
        const char c = *fmt;
        if (c == 's' || c == 'c' || c == '%') {
            const char one[2] = {c == 'c' ? (char)va_arg(ap, int) : '%', '\0'};
            for (const char *s = c == 's' ? va_arg(ap, const char *) : one; *s != '\0'; s++)
                out_c(&o, *s);
            continue;
        }
        uint64_t u;
        int neg = 0;
        if (c == 'd' || c == 'i') {
            const int64_t v = size == 2u   ? (int64_t)va_arg(ap, long long)
                              : size == 1u ? (int64_t)va_arg(ap, long)
                              : size == 3u ? (int64_t)va_arg(ap, size_t)
                                           : (int64_t)va_arg(ap, int);
            neg = v < 0;
            u = neg ? 0u - (uint64_t)v : (uint64_t)v;
        } else if (c == 'u' || c == 'x' || c == 'X') {
            u = size == 2u   ? (uint64_t)va_arg(ap, unsigned long long)
                : size == 1u ? (uint64_t)va_arg(ap, unsigned long)
                : size == 3u ? (uint64_t)va_arg(ap, size_t)
                             : (uint64_t)va_arg(ap, unsigned);
        } else { /* not one of ours: the text as it stands */
            for (; spec <= fmt && *spec != '\0'; spec++)
                out_c(&o, *spec);
            if (*fmt == '\0')
                break;
            continue;
        }
        const unsigned base = c == 'd' || c == 'i' || c == 'u' ? 10u : 16u;
        char digits[20];
        unsigned nd = 0;
        do {
            const unsigned d = (unsigned)(u % base);
            digits[nd++] = (char)(d < 10u ? '0' + d : (c == 'X' ? 'A' : 'a') + d - 10u);
            u /= base;
        } while (u != 0u);
        if (neg && pad == '0')
            out_c(&o, '-');
        for (unsigned k = nd + (unsigned)neg; k < width; k++)
            out_c(&o, pad);
        if (neg && pad == ' ')
            out_c(&o, '-');
        while (nd > 0u)
            out_c(&o, digits[--nd]);
    }
    if (cap > 0u)
        buf[o.n < cap ? o.n : cap - 1u] = '\0';
    return (int)o.n;
}

int plim_fmt(char *buf, size_t cap, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    const int n = plim_vfmt(buf, cap, fmt, ap);
    va_end(ap);
    return n;
}

int plim_streq(const char *a, const char *b)
{
    while (*a != '\0' && *a == *b) {
        a++;
        b++;
    }
    return *a == *b;
}

int64_t plim_parse_i64(const char *s, const char **end)
{
    const char *p = s;
    while (*p == ' ' || (*p >= '\t' && *p <= '\r'))
        p++;
    const int neg = *p == '-';
    if (*p == '-' || *p == '+')
        p++;
    /* the magnitude, up to 2^63 (INT64_MIN's); beyond it saturates */
    const uint64_t limit = neg ? (uint64_t)1 << 63 : ((uint64_t)1 << 63) - 1u;
    uint64_t u = 0;
    const char *digits = p;
    for (; *p >= '0' && *p <= '9'; p++) {
        const unsigned d = (unsigned)(*p - '0');
        u = u > (limit - d) / 10u ? limit : u * 10u + d;
    }
    *end = p == digits ? s : p;
    return neg ? (int64_t)(0u - u) : (int64_t)u;
}
