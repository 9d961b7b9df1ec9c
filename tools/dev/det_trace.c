/* det_trace.c - development aid: print the detector's grid-stage edges and
 * cells for one profile (one line of samples on stdin). Not part of the
 * product. Build after `make`:
 *   gcc -std=c11 -O2 -Ifirmware/include -Ifirmware/src -Ifirmware/src/det \
 *       -Ifirmware/src/seq tools/dev/det_trace.c build/lib/libplim.a -o build/bin/det-trace
 * Usage: det-trace [W] < profile.txt   (W: one pass with derivative half-width W)
 * Environment: TERMS (grid model terms, default 4). */
#include <stdio.h>
#include <stdlib.h>

#include "det_internal.h"

int main(int argc, char **argv)
{
    static uint16_t p[4096];
    static uint64_t work[(PLIM_DET_WORK_BYTES(4096) + 7) / 8];
    uint32_t n = 0;
    unsigned v;
    while (n < 4096 && scanf("%u", &v) == 1)
        p[n++] = (uint16_t)v;
    det_ctx_t c;
    c.cfg = NULL;
    c.fit_terms = getenv("TERMS") ? (uint32_t)atoi(getenv("TERMS")) : 4u;
    int st;
    int err;
    if (argc > 1) { /* one pass with the given derivative half-width */
        err = det_front(&c, p, n, work, sizeof work, &st);
        c.dw = (uint32_t)atoi(argv[1]);
        det_condition(&c);
        det_find_edges(&c);
        st = det_grid(&c);
    } else {
        err = det_front(&c, p, n, work, sizeof work, &st);
    }
    printf("err %d status %d dw %u thr %d ppb0 %.3f ne %u ncells %u gfirst %d rms %.4f used %u\n", err, st, c.dw,
           c.thr, c.ppb0_q16 / 65536.0, c.ne, c.ncells, c.gfirst, c.fit.rms_q16 / 65536.0, c.fit.used);
    for (uint32_t j = 0; j < c.ne; j++) {
        int64_t g = det_fit_eval(&c.fit, det_r_of_u(&c, c.epos[j]), NULL);
        printf("E %.3f %d %d %u %.3f\n", c.epos[j] / 65536.0, c.eamp[j], c.egi[j], c.eflag[j],
               g / 65536.0 - c.egi[j]);
    }
    for (uint32_t j = 0; j < c.ncells; j++)
        printf("C %u %u %u\n", det_bit(c.bits, j), c.level[j], det_bit(c.erased, j));
    return 0;
}
