/*
 * board_io.c - text profiles, PGM frames and frame readings, shared by
 * plim-detect and plim-sensor (see board_io.h).
 */
#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "board_io.h"

long plim_io_control_byte(const char *line, size_t len)
{
    for (size_t i = 0; i < len; i++) {
        const unsigned char c = (unsigned char)line[i];
        if ((c < 0x20u && c != '\t' && c != '\r' && c != '\n') || c == 0x7Fu)
            return (long)i;
    }
    return -1;
}

int plim_io_skip_line(const char *line)
{
    const char *s = line + strspn(line, " \t\r\n");
    return *s == '\0' || *s == '#';
}

int plim_io_time_token(char *line, uint64_t *t_us, char **rest)
{
    char *p = line + strspn(line, " \t");
    if (strncmp(p, "t=", 2) != 0)
        return 0;
    p += 2;
    if (*p < '0' || *p > '9')
        return -1;
    uint64_t v = 0;
    for (; *p >= '0' && *p <= '9'; p++) {
        if (v > (UINT64_MAX - 9u) / 10u)
            return -1;
        v = v * 10u + (uint64_t)(*p - '0');
    }
    if (*p != ' ' && *p != '\t' && *p != ',')
        return -1;
    *t_us = v;
    *rest = p;
    return 1;
}

/* A sample: plain decimal digits (leading zeros allowed), 0..65535. */
static int parse_sample(const char *s, uint32_t *out)
{
    uint32_t v = 0;
    if (*s == '\0')
        return 0;
    for (; *s; s++) {
        if (*s < '0' || *s > '9')
            return 0;
        v = v * 10u + (uint32_t)(*s - '0');
        if (v > 65535u)
            return 0;
    }
    *out = v;
    return 1;
}

/* Split a line into samples. Returns the count, or -1 with *bad naming the
 * offending token (1-based) and *why the reason. */
long plim_io_parse_profile(char *line, uint16_t *out, size_t max, size_t *bad, const char **why)
{
    size_t n = 0;
    for (char *tok = strtok(line, " \t,\r\n"); tok; tok = strtok(NULL, " \t,\r\n")) {
        uint32_t v;
        if (!parse_sample(tok, &v)) {
            *bad = n + 1u;
            *why = "is not an integer 0..65535";
            return -1;
        }
        if (n == max) {
            *bad = n + 1u;
            *why = "is beyond 4096 samples";
            return -1;
        }
        out[n++] = (uint16_t)v;
    }
    return (long)n;
}

/* A binary PGM (P5): 8-bit (maxval < 256) or 16-bit big-endian samples,
 * returned as a malloc'd buffer of w*h samples of *bpp bytes (16-bit ones
 * in host order); NULL with *why set. (Board code: the core has no heap.) */
void *plim_io_read_pgm(const char *path, uint32_t *w, uint32_t *h, uint32_t *bpp,
                      const char **why)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        *why = strerror(errno);
        return NULL;
    }
    char magic[3] = {0};
    unsigned long vals[3];
    int c, got = 0;
    if (fread(magic, 1, 2, f) != 2 || strcmp(magic, "P5") != 0) {
        *why = "not a binary PGM (P5)";
        fclose(f);
        return NULL;
    }
    while (got < 3) {
        c = fgetc(f);
        if (c == '#') {
            while (c != '\n' && c != EOF)
                c = fgetc(f);
            continue;
        }
        if (c == EOF) {
            *why = "truncated PGM header";
            fclose(f);
            return NULL;
        }
        if (c >= '0' && c <= '9') {
            unsigned long v = 0;
            while (c >= '0' && c <= '9' && v <= 1000000u) {
                v = v * 10u + (unsigned long)(c - '0');
                c = fgetc(f);
            }
            vals[got++] = v; /* the byte after maxval (c) is its one whitespace */
        }
    }
    if (vals[0] == 0u || vals[1] == 0u || vals[0] > 65535u || vals[1] > 65535u ||
        vals[2] == 0u || vals[2] > 65535u) {
        *why = "bad PGM size or maxval";
        fclose(f);
        return NULL;
    }
    const size_t n = (size_t)vals[0] * vals[1];
    *bpp = vals[2] < 256u ? 1u : 2u;
    uint8_t *raw = malloc(n * *bpp);
    if (!raw || fread(raw, *bpp, n, f) != n) {
        *why = raw ? "truncated PGM data" : "out of memory";
        free(raw);
        fclose(f);
        return NULL;
    }
    fclose(f);
    if (*bpp == 2u) {
        uint16_t *s16 = (uint16_t *)(void *)raw;
        for (size_t i = 0; i < n; i++)
            s16[i] = (uint16_t)((raw[2u * i] << 8) | raw[2u * i + 1u]);
    }
    *w = (uint32_t)vals[0];
    *h = (uint32_t)vals[1];
    return raw;
}
