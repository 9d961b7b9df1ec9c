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
        if (c == 's' || c == '%') {
            for (const char *t = c == 's' ? va_arg(ap, const char *) : "%"; *t != '\0'; t++)
                out_c(&o, *t);
            continue;
        }
        const int sgn = c == 'd';
        if (!sgn && c != 'u' && c != 'x' && c != 'X') { /* not one of ours: as it stands */
            for (; spec <= fmt && *spec != '\0'; spec++)
                out_c(&o, *spec);
            if (*fmt == '\0')
                break;
            continue;
        }
        /* long and size_t as wide as int (Cortex-M) are read as int is */
        uint64_t u;
        if (size == 2u) {
            u = va_arg(ap, unsigned long long);
        } else if (size == 1u && sizeof(long) > sizeof(int)) {
            u = va_arg(ap, unsigned long);
            if (sgn && sizeof(long) < sizeof(u))
                u = (uint64_t)(int64_t)(long)u;
        } else if (size == 3u && sizeof(size_t) > sizeof(int)) {
            u = va_arg(ap, size_t);
        } else {
            const unsigned v = va_arg(ap, unsigned);
            u = sgn ? (uint64_t)(int64_t)(int)v : (uint64_t)v;
        }
        const int neg = sgn && (int64_t)u < 0;
        if (neg)
            u = 0u - u;
        const unsigned base = c == 'x' || c == 'X' ? 16u : 10u;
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

size_t plim_strlen(const char *s)
{
    const char *p = s;
    while (*p != '\0')
        p++;
    return (size_t)(p - s);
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
    const uint64_t cut = 922337203685477580u; /* INT64_MAX / 10 */
    const unsigned last = neg ? 8u : 7u;      /* the last digit of 2^63, of INT64_MAX */
    uint64_t u = 0;
    const char *digits = p;
    for (; *p >= '0' && *p <= '9'; p++) {
        const unsigned d = (unsigned)(*p - '0');
        u = u > cut || (u == cut && d > last) ? cut * 10u + last : u * 10u + d;
    }
    *end = p == digits ? s : p;
    return neg ? (int64_t)(0u - u) : (int64_t)u;
}
