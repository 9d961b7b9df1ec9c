/*
 * rtu_framer.c - Modbus RTU framing by silent intervals (see rtu_framer.h).
 */
#include <string.h>

#include "rtu_framer.h"

void plim_rtu_intervals(uint32_t baud, unsigned bits_per_char, uint32_t *t15_us, uint32_t *t35_us)
{
    if (baud > 19200u || baud == 0u) {
        *t15_us = 750u;
        *t35_us = 1750u;
        return;
    }
    /* n/2 character times, us, rounded up: n * bits * 1e6 / (2 * baud) */
    const uint64_t bits_us = (uint64_t)bits_per_char * 1000000u, two_baud = 2u * (uint64_t)baud;
    *t15_us = (uint32_t)((3u * bits_us + two_baud - 1u) / two_baud);
    *t35_us = (uint32_t)((7u * bits_us + two_baud - 1u) / two_baud);
}

void plim_rtu_init(plim_rtu_framer_t *f, uint32_t baud, unsigned bits_per_char, uint32_t slack_us,
                   plim_rtu_crc_fn crc, void *crc_arg)
{
    uint32_t t15, t35;
    memset(f, 0, sizeof *f);
    plim_rtu_intervals(baud, bits_per_char, &t15, &t35);
    f->gap_us = t15 + slack_us;
    f->silence_us = t35 + slack_us;
    f->crc = crc;
    f->crc_arg = crc_arg;
}

int64_t plim_rtu_wait_us(const plim_rtu_framer_t *f, uint64_t now_us)
{
    if (f->len == 0u && !f->broken)
        return -1;
    const uint64_t end = f->last_us + f->silence_us;
    return now_us >= end ? 0 : (int64_t)(end - now_us);
}

/* Do buf[0..n-3] and the CRC in buf[n-2..n-1] agree? */
static int crc_right(const plim_rtu_framer_t *f, const uint8_t *buf, size_t n)
{
    uint8_t c[2];
    return n >= PLIM_RTU_MIN_ADU && f->crc(f->crc_arg, buf, n - 2u, c) == 0 && c[0] == buf[n - 2u] &&
           c[1] == buf[n - 1u];
}

static size_t deliver(plim_rtu_framer_t *f, size_t n, uint8_t *out)
{
    memcpy(out, f->buf, n);
    f->frames++;
    f->len = 0;
    f->broken = 0;
    return n;
}

size_t plim_rtu_silence(plim_rtu_framer_t *f, uint64_t now_us, uint8_t *out)
{
    if (plim_rtu_wait_us(f, now_us) != 0)
        return 0;
    if (!f->broken && crc_right(f, f->buf, f->len))
        return deliver(f, f->len, out);
    const int want = plim_rtu_request_length(f->buf, f->len);
    if (f->broken || f->len < PLIM_RTU_MIN_ADU || (want > 0 && f->len < (size_t)want))
        f->framing_errors++; /* broken, or cut short */
    else
        f->bad_crc++;
    f->len = 0;
    f->broken = 0;
    return 0;
}

int plim_rtu_request_length(const uint8_t *adu, size_t have)
{
    if (have < 2u)
        return 0;
    switch (adu[1]) {
    case 0x01: case 0x02: case 0x03: case 0x04: case 0x05: case 0x06:
    case 0x08: /* diagnostics: sub-function and one data word */
        return 8;
    case 0x07: case 0x0B: case 0x0C: case 0x11:
        return 4;
    case 0x0F: case 0x10: /* address, quantity, byte count at [6], values */
        return have < 7u ? 0 : 9 + adu[6];
    case 0x14: case 0x15: /* file records: byte count at [2] */
        return have < 3u ? 0 : 5 + adu[2];
    case 0x16: /* mask write */
        return 10;
    case 0x17: /* read/write: byte count at [10] */
        return have < 11u ? 0 : 13 + adu[10];
    case 0x18: /* FIFO queue */
        return 6;
    case 0x2B: /* encapsulated interface: 14 (device identification) is fixed */
        return have < 3u ? 0 : adu[2] == 0x0E ? 7 : -1;
    default:
        return -1;
    }
}

size_t plim_rtu_feed(plim_rtu_framer_t *f, const uint8_t *bytes, size_t n, uint64_t now_us,
                     uint8_t *out, size_t *used)
{
    size_t i = 0;
    if (n > 0u && (f->len > 0u || f->broken) && now_us - f->last_us > f->gap_us)
        f->broken = 1; /* a silence over t1.5 inside the frame */
    if (n > 0u)
        f->last_us = now_us;
    while (i < n) {
        if (f->len == PLIM_RTU_MAX_ADU) {
            f->broken = 1; /* too long for an RTU frame: take the rest until the silence */
            i = n;
            break;
        }
        f->buf[f->len++] = bytes[i++];
        if (f->broken)
            continue;
        const int want = plim_rtu_request_length(f->buf, f->len);
        if (want > 0 && (size_t)want == f->len && crc_right(f, f->buf, f->len)) {
            *used = i;
            return deliver(f, f->len, out);
        }
    }
    *used = i;
    return 0;
}
