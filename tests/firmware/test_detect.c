/*
 * test_detect.c - the detector (firmware/src/det), stage by stage and whole,
 * with cmocka. Golden profiles come from tools/gen_golden.py (the renderer
 * in host/plim/render.py): tests/firmware/golden/det_cases.txt.
 *
 * Error bounds, stated per check:
 *  - coarse pitch within 1 % of the truth;
 *  - kept grid edges within 0.2 bit of a bit boundary (clean linear cases);
 *  - bits of clean cases: no disagreement with the sequence;
 *  - position: within the case's tol_bits of the truth when valid; never
 *    more than 0.5 bit off when valid (a wrong reading fails every case).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <limits.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>

#include <cmocka.h>

#include "det_internal.h"
#include "plim/detect.h"
#include "plim/seq.h"

#ifndef PLIM_GOLDEN
#define PLIM_GOLDEN "tests/firmware/golden/det_cases.txt"
#endif

#define MAX_CASES 32

typedef struct golden {
    char name[64];
    uint32_t n;
    double ppb, position;
    int reverse, linear;
    char expect[16];
    double tol;
    unsigned degree;
    uint32_t poly;
    uint16_t p[PLIM_DET_MAX_SAMPLES];
} golden_t;

static golden_t cases[MAX_CASES];
static int ncases;
static plim_seq_t seq16;
static uint64_t work[(PLIM_DET_WORK_BYTES(PLIM_DET_MAX_SAMPLES) + 7u) / 8u + 1u];

static int load_golden(void **state)
{
    (void)state;
    FILE *f = fopen(PLIM_GOLDEN, "r");
    if (f == NULL) {
        fprintf(stderr, "cannot open %s\n", PLIM_GOLDEN);
        return -1;
    }
    static char line[65536];
    golden_t *g = NULL;
    while (fgets(line, sizeof line, f)) {
        if (strncmp(line, "# case ", 7) == 0 && ncases < MAX_CASES) {
            g = &cases[ncases];
            if (sscanf(line + 7, "%63s %u %lf %lf %d %d %15s %lf %u %x", g->name, &g->n, &g->ppb,
                       &g->position, &g->reverse, &g->linear, g->expect, &g->tol, &g->degree,
                       &g->poly) != 10)
                return -1;
            continue;
        }
        if (line[0] == '#' || g == NULL)
            continue;
        uint32_t i = 0;
        for (char *tok = strtok(line, " \n"); tok && i < g->n; tok = strtok(NULL, " \n"))
            g->p[i++] = (uint16_t)strtoul(tok, NULL, 10);
        if (i != g->n)
            return -1;
        ncases++;
        g = NULL;
    }
    fclose(f);
    return plim_seq_init_id(&seq16, 16, 0) == PLIM_OK && ncases >= 10 ? 0 : -1;
}

/* Tape coordinate of sensor coordinate u for a linear case. */
static double tape_at(const golden_t *g, double u)
{
    double t = (u - g->n / 2.0) / g->ppb;
    return g->reverse ? g->position - t : g->position + t;
}

static double wrap(double e)
{
    while (e > 32767.5)
        e -= 65535.0;
    while (e < -32767.5)
        e += 65535.0;
    return e;
}

/* --- stages ------------------------------------------------------------ */

static void front(det_ctx_t *c, const golden_t *g)
{
    c->cfg = NULL;
    c->fit_terms = 4;
    int st;
    assert_int_equal(det_front(c, g->p, g->n, work, sizeof work, &st), PLIM_OK);
    assert_int_equal(st, PLIM_DET_OK);
}

/* Conditioning, edges, grid and slicing on the clean linear cases. */
static void test_stages_on_clean_profiles(void **state)
{
    (void)state;
    int checked = 0;
    for (int k = 0; k < ncases; k++) {
        const golden_t *g = &cases[k];
        if (strncmp(g->name, "clean", 5) != 0)
            continue;
        det_ctx_t c;
        front(&c, g);
        /* coarse pitch within 1 % */
        double ppb0 = c.ppb0_q16 / 65536.0;
        assert_true(ppb0 > g->ppb * 0.99 && ppb0 < g->ppb * 1.01);
        /* every kept edge within 0.2 bit of a boundary; boundaries consistent */
        uint32_t kept = 0;
        for (uint32_t j = 0; j < c.ne; j++) {
            if (c.eflag[j] & DET_EDGE_DROP)
                continue;
            double t = tape_at(g, c.epos[j] / 65536.0);
            double off = t - (double)(long)(t + 0.5);
            assert_true(off > -0.2 && off < 0.2);
            kept++;
        }
        assert_true(kept * 10u >= c.ne * 9u);
        /* bits: cell g spans grid [g, g+1); its centre's tape bit */
        det_cursor_t cur;
        det_cursor_init(&c, &cur);
        for (uint32_t j = 0; j < c.ncells; j++) {
            int32_t uc = det_cursor_u(&c, &cur, (c.gfirst + (int32_t)j) * Q16 + Q16_HALF);
            double t = tape_at(g, uc / 65536.0);
            uint32_t bit = (uint32_t)plim_seq_bit(&seq16, (uint32_t)((long)t % 65535));
            assert_int_equal(det_bit(c.bits, j), bit);
        }
        assert_int_equal(c.nerased, 0);
        checked++;
    }
    assert_int_equal(checked, 2);
}

/* Decode: bits straight from the sequence, then flipped. */
static void fill_bits(det_ctx_t *c, uint32_t k0, int reverse, uint32_t L, uint32_t *bits,
                      uint32_t *erased)
{
    memset(bits, 0, 4u * ((L + 31u) / 32u));
    memset(erased, 0, 4u * ((L + 31u) / 32u));
    for (uint32_t j = 0; j < L; j++) {
        uint32_t t = reverse ? (k0 + 65535u - j) % 65535u : (k0 + j) % 65535u;
        bits[j >> 5] |= (uint32_t)plim_seq_bit(&seq16, t) << (j & 31u);
    }
    c->bits = bits;
    c->erased = erased;
    c->ncells = L;
    c->nerased = 0;
}

static void test_decode_exhaustive_flips(void **state)
{
    (void)state;
    static uint32_t bits[8], erased[8];
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &seq16);
    det_ctx_t c;
    memset(&c, 0, sizeof c); /* cold: no prior, no window */
    c.cfg = &cfg;
    const uint32_t k0 = 41234u;
    for (int rev = 0; rev < 2; rev++) {
        /* no flip */
        det_decode_t d;
        fill_bits(&c, k0, rev, 64, bits, erased);
        assert_int_equal(det_decode(&c, &d), PLIM_DET_OK);
        assert_int_equal(d.k, k0);
        assert_int_equal(d.reverse, (uint32_t)rev);
        assert_int_equal(d.errors, 0);
        /* one flip anywhere in a 64-bit view */
        for (uint32_t a = 0; a < 64u; a++) {
            fill_bits(&c, k0, rev, 64, bits, erased);
            bits[a >> 5] ^= 1u << (a & 31u);
            assert_int_equal(det_decode(&c, &d), PLIM_DET_OK);
            assert_int_equal(d.k, k0);
            assert_int_equal(d.reverse, (uint32_t)rev);
            assert_int_equal(d.errors, 1);
        }
        /* every pair of flips in a 48-bit view */
        for (uint32_t a = 0; a < 48u; a++) {
            for (uint32_t b = a + 1u; b < 48u; b++) {
                fill_bits(&c, k0, rev, 48, bits, erased);
                bits[a >> 5] ^= 1u << (a & 31u);
                bits[b >> 5] ^= 1u << (b & 31u);
                assert_int_equal(det_decode(&c, &d), PLIM_DET_OK);
                assert_int_equal(d.k, k0);
                assert_int_equal(d.errors, 2);
                /* a random offset disagrees in about half of the 48 bits */
                if (d.runner_up < 6u)
                    fail_msg("flips %u %u rev %d: runner-up %u", a, b, rev, d.runner_up);
            }
        }
        /* an erased bit is not counted */
        fill_bits(&c, k0, rev, 64, bits, erased);
        bits[0] ^= 2u;
        erased[0] |= 2u;
        assert_int_equal(det_decode(&c, &d), PLIM_DET_OK);
        assert_int_equal(d.errors, 0);
    }
}

static void test_integrity_bound(void **state)
{
    (void)state;
    /* log2(2 (2^16-1) / 2^32) = -15.00002 */
    int32_t l = det_false_log2_q16(16, 32, 0);
    assert_true(l <= -15 * 65536 + 2 && l >= -15 * 65536 - 4);
    /* one error in 40: 1 + log2(65535) + log2(1 + 40) - 40 = -17.6425 */
    l = det_false_log2_q16(16, 40, 1);
    assert_true(l >= (int32_t)(-17.6425 * 65536) && l - (int32_t)(-17.6425 * 65536) < 40);
    /* four in 50: log2(sum_{i<=4} C(50, i) = 251176) + 17 - 50 = -15.0617 */
    l = det_false_log2_q16(16, 50, 4);
    assert_true(l >= (int32_t)(-15.0617 * 65536) && l - (int32_t)(-15.0617 * 65536) < 40);
    /* 24 in 200: -80.4504 */
    l = det_false_log2_q16(16, 200, 24);
    assert_true(l >= (int32_t)(-80.4504 * 65536) && l - (int32_t)(-80.4504 * 65536) < 80);
    assert_int_equal(det_false_log2_q16(16, 40, 20), 0); /* half wrong: no evidence */
    /* 31 clean bits of family 16 reach the default limit: 2 (2^16 - 1) /
     * 2^31 = 2^-14.00002 */
    assert_true(det_false_log2_q16(16, 31, 0) <= -14 * 65536);
    /* an upper bound everywhere, and a tight one: against the exact sum,
     * by log-sum-exp over lgamma in double (error far below 2^-16) */
    double worst_low = 0.0, worst_high = 0.0;
    for (uint32_t m = 7; m <= 16; m += 9) {
        for (uint32_t L = 8; L <= 2100; L += 13) {
            const uint32_t step = L / 40u + 1u;
            for (uint32_t e = 0; 2u * e < L; e += step) {
                const double lc = lgamma((double)L + 1.0);
                double top = -1e300, acc = 0.0;
                for (uint32_t i = 0; i <= e; i++) {
                    double t = (lc - lgamma((double)i + 1.0) - lgamma((double)(L - i) + 1.0)) /
                               log(2.0);
                    if (t > top) {
                        acc = acc * exp2(top - t) + 1.0;
                        top = t;
                    } else {
                        acc += exp2(t - top);
                    }
                }
                double exact = 1.0 + log2((double)((1u << m) - 1u)) + top + log2(acc) - (double)L;
                if (exact > 0.0)
                    exact = 0.0;
                const double got = det_false_log2_q16(m, L, e) / 65536.0;
                if (exact - got > worst_low)
                    worst_low = exact - got;
                if (got - exact > worst_high)
                    worst_high = got - exact;
            }
        }
    }
    printf("  false-reading bound against the exact sum: at most %.2g bit low, %.2g bit high\n",
           worst_low, worst_high);
    assert_true(worst_low < 1e-9);   /* never below: an upper bound */
    assert_true(worst_high < 2e-3);  /* and no looser than the rounding */
    assert_int_equal(det_log2_q16(1), 0);
    assert_int_equal(det_log2_q16(1024), 10 * 65536);
    assert_true(abs(det_log2_q16(3) - 103872) < 4); /* log2 3 = 1.58496 */
}

/* det_log2_q32() against its plain form (the integer part by a shift
 * loop, the mantissa squared in 64 bits) on every x below 2^20, around
 * every power of two and on 1e7 random 64-bit operands of every size. */
static int64_t ref_log2_q32(uint64_t x)
{
    int32_t ip = 0;
    while ((x >> ip) > 1u)
        ip++;
    uint64_t m = ip >= 30 ? x >> (ip - 30) : x << (30 - ip);
    uint64_t frac = 0;
    for (int b = 31; b >= 0; b--) {
        m = (m * m) >> 30;
        if (m >= ((uint64_t)2 << 30)) {
            m >>= 1;
            frac |= (uint64_t)1 << b;
        }
    }
    return ((int64_t)ip << 32) + (int64_t)frac;
}

static uint64_t rnd64(uint64_t *x)
{
    *x ^= *x << 13;
    *x ^= *x >> 7;
    *x ^= *x << 17;
    return *x;
}

static void test_log2_plain(void **state)
{
    (void)state;
    uint64_t bad = 0;
    for (uint64_t x = 1; x < ((uint64_t)1 << 20); x++)
        bad += det_log2_q32(x) != ref_log2_q32(x);
    for (uint32_t k = 0; k < 64u; k++)
        for (int64_t d = -3; d <= 3; d++) {
            const uint64_t x = ((uint64_t)1 << k) + (uint64_t)d;
            if (x >= 1u)
                bad += det_log2_q32(x) != ref_log2_q32(x);
        }
    bad += det_log2_q32(UINT64_MAX) != ref_log2_q32(UINT64_MAX);
    uint64_t r = 0x9E3779B97F4A7C15u;
    for (uint32_t i = 0; i < 10000000u; i++) {
        const uint64_t x = rnd64(&r) >> (i % 64u);
        if (x >= 1u)
            bad += det_log2_q32(x) != ref_log2_q32(x);
    }
    assert_int_equal(bad, 0);
}

/* det_condition() against its plain form: the levels by a loop over
 * every sample, the histogram of |g| and the threshold figures in 64
 * bits, on every golden profile and on made-up ones (any length from
 * 128, starting at an even or an odd sample, level ranges from a count
 * or two, where a bin is wider than 2^32 units of scale, up to full
 * scale), at half-widths 1 to 3. */
static int ref_condition(const uint16_t *p, uint32_t n, uint32_t dw, uint32_t *vmin,
                         uint32_t *vmax, int32_t *thr_out, uint32_t *ashift)
{
    uint32_t lo = 65535u, hi = 0;
    for (uint32_t i = 0; i < n; i++) {
        lo = p[i] < lo ? p[i] : lo;
        hi = p[i] > hi ? p[i] : hi;
    }
    *vmin = lo;
    *vmax = hi;
    if (lo == hi)
        return PLIM_E_FLAT;
    for (uint32_t k = 8; k <= 16u; k++) {
        if (hi == (1u << k) - 1u) {
            uint32_t at_max = 0;
            for (uint32_t i = 0; i < n; i++)
                at_max += p[i] == hi;
            if (at_max * 2u >= n)
                return PLIM_E_SATURATED;
        }
    }
    uint32_t hist[128] = {0};
    const int64_t gmax = 2 * (int64_t)dw * (int64_t)(hi - lo);
    const int64_t scale = ((int64_t)127 << 32) / gmax;
    for (uint32_t i = dw; i < n - dw; i++) {
        int64_t g = 0;
        for (uint32_t k = 1; k <= dw; k++)
            g += (int64_t)p[i + k] - (int64_t)p[i - k];
        hist[(((g < 0 ? -g : g) * scale) >> 32)]++;
    }
    const uint32_t total = n - 2u * dw;
    uint32_t acc = 0, b25 = 128, b95 = 128;
    for (uint32_t b = 0; b < 128u; b++) {
        acc += hist[b];
        if (b25 == 128u && acc * 4u >= total)
            b25 = b;
        if (b95 == 128u && acc * 20u >= total * 19u)
            b95 = b;
    }
    const int64_t p25 = ((int64_t)(2u * b25 + 1u) * gmax) / 254;
    const int64_t p95 = ((int64_t)(2u * b95 + 1u) * gmax) / 254;
    int64_t sigma = (p25 * 100) / 32;
    if (sigma < (int64_t)dw)
        sigma = (int64_t)dw;
    int64_t thr = 4 * sigma;
    if (thr < (p95 * 12) / 100)
        thr = (p95 * 12) / 100;
    if (thr > (p95 * 45) / 100)
        thr = (p95 * 45) / 100;
    if (thr < 1)
        thr = 1;
    *thr_out = (int32_t)thr;
    *ashift = 0;
    while ((gmax >> *ashift) > 127)
        (*ashift)++;
    return PLIM_OK;
}

static void check_condition(const uint16_t *p, uint32_t n, uint32_t dw)
{
    det_ctx_t c;
    memset(&c, 0, sizeof c);
    c.p = p;
    c.n = n;
    c.dw = dw;
    uint32_t vmin, vmax, ashift;
    int32_t thr;
    const int want = ref_condition(p, n, dw, &vmin, &vmax, &thr, &ashift);
    assert_int_equal(det_condition(&c), want);
    assert_int_equal(c.vmin, vmin);
    assert_int_equal(c.vmax, vmax);
    if (want == PLIM_OK) {
        assert_int_equal(c.thr, thr);
        assert_int_equal(c.ashift, ashift);
    }
}

static void test_condition_plain(void **state)
{
    (void)state;
    for (int k = 0; k < ncases; k++)
        for (uint32_t dw = 1; dw <= DET_MAX_WIDTH; dw++)
            check_condition(cases[k].p, cases[k].n, dw);
    static uint16_t p[PLIM_DET_MAX_SAMPLES + 1u];
    uint64_t r = 0x2545F4914F6CDD1Du;
    for (uint32_t trial = 0; trial < 3000u; trial++) {
        const uint32_t n = 128u + (uint32_t)(rnd64(&r) % (trial % 2u ? 64u : PLIM_DET_MAX_SAMPLES - 127u));
        const uint32_t odd = (uint32_t)(trial / 2u) % 2u; /* start at p[1] */
        const uint32_t spread = trial % 3u == 0u ? 1u + (uint32_t)(rnd64(&r) % 4u)
                                                 : 1u + (uint32_t)(rnd64(&r) % 65536u);
        const uint32_t base = (uint32_t)(rnd64(&r) % (65537u - spread));
        for (uint32_t i = 0; i < n + 1u; i++)
            p[i] = (uint16_t)(base + (trial % 5u == 0u ? (i / 7u % 2u) * (spread - 1u)
                                                       : (uint32_t)(rnd64(&r) % spread)));
        check_condition(p + odd, n, 1u + trial % DET_MAX_WIDTH);
    }
}

/* det_within_quarter() (refine_pitch()'s quarter-bit test) against the
 * plain signed form over its range: sp < 2^28, m p < 2^27, 2^9 <= p < 2^24,
 * random operands and the edges 4 r = +-p, +-p +- 1. */
static int plain_within_quarter(uint32_t sp, uint32_t mp, uint32_t p)
{
    const int64_t r = (int64_t)sp - (int64_t)mp;
    return r * 4 < (int64_t)p && -r * 4 < (int64_t)p;
}

static void test_within_quarter_plain(void **state)
{
    (void)state;
    uint64_t bad = 0, x = 0x2545F4914F6CDD1Du;
    for (uint32_t i = 0; i < 2000000u; i++) {
        const uint32_t p = 512u + (uint32_t)(rnd64(&x) % ((1u << 24) - 512u));
        const uint32_t m = 2u + (uint32_t)(rnd64(&x) % 5u);
        const uint32_t mp = m * p < (1u << 27) ? m * p : (uint32_t)(rnd64(&x) % (1u << 27));
        uint32_t sp;
        if (i & 1u) { /* near the edges of the quarter */
            const int64_t q = (int64_t)(p / 4u) + (int64_t)(rnd64(&x) % 5u) - 2;
            const int64_t s = (int64_t)mp + ((i & 2u) ? q : -q);
            sp = s < 0 ? 0u : s >= (1 << 28) ? (1u << 28) - 1u : (uint32_t)s;
        } else {
            sp = (uint32_t)(rnd64(&x) % (1u << 28));
        }
        bad += det_within_quarter(sp, mp, p) != (uint32_t)plain_within_quarter(sp, mp, p);
    }
    /* the corners of the range */
    const uint32_t ps[] = {512u, 513u, 515u, 516u, (1u << 23) - 1u, (1u << 24) - 1u};
    const uint32_t sps[] = {0u, 1u, (1u << 27) - 1u, (1u << 28) - 1u};
    for (uint32_t a = 0; a < 6u; a++)
        for (uint32_t b = 0; b < 4u; b++)
            for (uint32_t m = 0; m <= 6u; m++) {
                const uint32_t mp = m * ps[a] < (1u << 27) ? m * ps[a] : (1u << 27) - 1u;
                bad += det_within_quarter(sps[b], mp, ps[a]) !=
                       (uint32_t)plain_within_quarter(sps[b], mp, ps[a]);
                for (int32_t d = -2; d <= 2; d++) {
                    const int64_t s = (int64_t)mp + (int64_t)ps[a] / 4 + d;
                    const int64_t t = (int64_t)mp - (int64_t)ps[a] / 4 + d;
                    if (s >= 0 && s < (1 << 28))
                        bad += det_within_quarter((uint32_t)s, mp, ps[a]) !=
                               (uint32_t)plain_within_quarter((uint32_t)s, mp, ps[a]);
                    if (t >= 0 && t < (1 << 28))
                        bad += det_within_quarter((uint32_t)t, mp, ps[a]) !=
                               (uint32_t)plain_within_quarter((uint32_t)t, mp, ps[a]);
                }
            }
    assert_int_equal(bad, 0);
}

/* det_erase_reach() (the fast path's erasure test, fast.c) against the
 * confidence rule as slice.c states it, k <= 0 or 510 |v - t| < C k: every
 * contrast k, the distances about its reach and at the ends of the range,
 * and random levels and thresholds in the unsigned form. */
static void test_erase_reach_plain(void **state)
{
    (void)state;
    uint64_t bad = 0, x = 0x9E3779B97F4A7C15u;
    for (int32_t k = 0; k <= 65535; k++) {
        const int32_t reach = det_erase_reach(k);
        const int32_t ds[] = {0, 1, reach - 1, reach, reach + 1, 65534, 65535};
        for (uint32_t i = 0; i < 7u; i++) {
            const int32_t d = ds[i];
            if (d < 0 || d > 65535)
                continue;
            const int plain = k <= 0 || (int64_t)d * 510 < (int64_t)DET_ERASE_CONF * k;
            bad += (d <= reach) != plain;
        }
    }
    for (uint32_t i = 0; i < 2000000u; i++) {
        const int32_t v = (int32_t)(rnd64(&x) & 0xFFFFu), t = (int32_t)(rnd64(&x) & 0xFFFFu);
        const int32_t k = (i & 1u) ? (int32_t)(rnd64(&x) & 0xFFFFu) : (int32_t)(rnd64(&x) % 64u);
        const int32_t reach = det_erase_reach(k), d = v > t ? v - t : t - v;
        const int plain = k <= 0 || (int64_t)d * 510 < (int64_t)DET_ERASE_CONF * k;
        bad += ((uint32_t)(v - t + reach) <= 2u * (uint32_t)reach) != (uint32_t)plain;
    }
    assert_true(bad == 0u);
}

/* det_predict() against the plain recurrence: cells 0..M-1 the window w0,
 * then forwards c[q + M] = XOR of c[q + i] over the taps i (bit 0
 * included), reversed c[q + M] = c[q] ^ XOR of c[q + M - i] over the taps
 * i >= 1; every degree, several polynomials, both directions, random
 * windows (bits above M too, which do not count) and view lengths. */
static void test_predict_plain(void **state)
{
    (void)state;
    static plim_seq_t s;
    uint64_t bad = 0, x = 0x9E3779B97F4A7C15u;
    for (unsigned m = PLIM_SEQ_MIN_DEGREE; m <= PLIM_SEQ_MAX_DEGREE; m++) {
        const uint32_t ids = plim_seq_shipped_ids(m) < 4u ? plim_seq_shipped_ids(m) : 4u;
        for (uint32_t id = 0; id < (ids ? ids : 1u); id++) {
            if (plim_seq_init_id(&s, m, id) != PLIM_OK)
                continue;
            for (uint32_t t = 0; t < 200u; t++) {
                det_decode_t d;
                memset(&d, 0, sizeof d);
                d.reverse = t & 1u;
                d.has_w0 = 1;
                d.w0 = (uint32_t)rnd64(&x);
                if (t & 2u)
                    d.w0 &= (1u << m) - 1u;
                const uint32_t L = 1u + (uint32_t)(rnd64(&x) % 700u);
                uint32_t got[23], want[23];
                memset(got, 0xA5, sizeof got);
                det_predict(&s, &d, L, got);
                static uint8_t cell[700];
                for (uint32_t q = 0; q < L; q++) {
                    if (q < m) {
                        cell[q] = (uint8_t)((d.w0 >> q) & 1u);
                        continue;
                    }
                    const uint32_t b = q - m; /* c[b + M] */
                    uint32_t v = d.reverse ? cell[b] : 0u;
                    for (uint32_t i = d.reverse ? 1u : 0u; i < m; i++)
                        if ((s.taps >> i) & 1u)
                            v ^= cell[d.reverse ? b + m - i : b + i];
                    cell[q] = (uint8_t)v;
                }
                memset(want, 0, sizeof want);
                for (uint32_t q = 0; q < L; q++)
                    want[q >> 5] |= (uint32_t)cell[q] << (q & 31u);
                bad += memcmp(got, want, ((L + 31u) / 32u) * sizeof(uint32_t)) != 0;
            }
        }
    }
    assert_int_equal(bad, 0);
}

/* --- the whole detector on every golden case --------------------------- */

static void test_golden_cases(void **state)
{
    (void)state;
    plim_det_result_t r;
    int valid = 0;
    for (int k = 0; k < ncases; k++) {
        const golden_t *g = &cases[k];
        plim_det_config_t cfg;
        plim_det_config_default(&cfg, &seq16);
        int err = plim_det_run(&cfg, g->p, g->n, work, sizeof work, &r);
        assert_true(err == PLIM_OK || err == PLIM_E_FLAT);
        if (strcmp(g->expect, "invalid") == 0) {
            if (r.valid)
                fail_msg("%s: read as valid", g->name);
            continue;
        }
        if (strcmp(g->expect, "valid") == 0 && !r.valid)
            fail_msg("%s: not valid (%s)", g->name, plim_det_status_name(r.status));
        if (!r.valid)
            continue;
        double e = wrap((double)r.position_q16 / 65536.0 - g->position);
        if (e > g->tol || e < -g->tol)
            fail_msg("%s: error %.4f bit, bound %.4f", g->name, e, g->tol);
        assert_int_equal(r.reverse, (uint8_t)g->reverse);
        assert_true(r.bit_index == (int32_t)g->position);
        double ppb = r.ppb_q16 / 65536.0;
        assert_true(ppb > g->ppb * 0.98 && ppb < g->ppb * 1.02);
        assert_int_equal(r.position_nm, (r.position_q16 * 1000000) >> 16);
        valid++;
    }
    assert_true(valid >= 7);
}

static void test_markers_family7(void **state)
{
    (void)state;
    const golden_t *g = NULL;
    for (int k = 0; k < ncases; k++)
        if (strcmp(cases[k].name, "marker_7_id11") == 0)
            g = &cases[k];
    assert_non_null(g);
    plim_marker_pattern_t pats[18];
    for (uint32_t id = 0; id < 18u; id++) {
        pats[id].degree = 7;
        pats[id].id = id;
        assert_int_equal(plim_seq_poly(7, id, &pats[id].poly), PLIM_OK);
    }
    plim_marker_config_t mc = {pats, 18, 0};
    plim_marker_t out[8];
    uint32_t found = 99;
    assert_int_equal(plim_det_markers(&mc, g->p, g->n, work, sizeof work, out, 8, &found),
                     PLIM_OK);
    assert_true(found >= 1u);
    int hit = 0;
    for (uint32_t i = 0; i < found; i++) {
        if (out[i].id == 11u && out[i].degree == 7u) {
            hit = 1;
            assert_true(out[i].bits >= 27u);
            assert_true(out[i].last < g->n && out[i].first < out[i].last);
            double ppb = out[i].ppb_q16 / 65536.0;
            assert_true(ppb > 4.0 && ppb < 4.4);
        }
    }
    assert_true(hit);
    /* only ID 3 loaded: marker 11 is not reported */
    plim_marker_config_t one = {&pats[3], 1, 0};
    assert_int_equal(plim_det_markers(&one, g->p, g->n, work, sizeof work, out, 8, &found),
                     PLIM_OK);
    for (uint32_t i = 0; i < found; i++)
        assert_int_equal(out[i].id, 3);
}

/* --- bad input: a named error, never a crash or a valid reading ----------- */

static void test_bad_inputs(void **state)
{
    (void)state;
    static uint16_t p[PLIM_DET_MAX_SAMPLES + 1];
    plim_det_config_t cfg;
    plim_det_result_t r;
    plim_det_config_default(&cfg, &seq16);
    const golden_t *g = &cases[0];
    assert_int_equal(plim_det_run(NULL, g->p, g->n, work, sizeof work, &r), PLIM_E_NULL);
    assert_int_equal(r.valid, 0);
    assert_int_equal(plim_det_run(&cfg, NULL, g->n, work, sizeof work, &r), PLIM_E_NULL);
    assert_int_equal(plim_det_run(&cfg, g->p, g->n, NULL, sizeof work, &r), PLIM_E_NULL);
    assert_int_equal(plim_det_run(&cfg, g->p, g->n, work, sizeof work, NULL), PLIM_E_NULL);
    assert_int_equal(plim_det_run(&cfg, g->p, 127, work, sizeof work, &r), PLIM_E_LENGTH);
    assert_int_equal(r.status, PLIM_DET_BAD_INPUT);
    assert_int_equal(plim_det_run(&cfg, p, 4097, work, sizeof work, &r), PLIM_E_LENGTH);
    assert_int_equal(plim_det_run(&cfg, g->p, g->n, work, plim_det_work_bytes(g->n) - 1u, &r),
                     PLIM_E_WORKSPACE);
    assert_int_equal(plim_det_run(&cfg, g->p, g->n, (uint8_t *)work + 1, sizeof work - 8u, &r),
                     PLIM_E_WORKSPACE);
    plim_det_config_t bad = cfg;
    bad.fit_degree = 9;
    assert_int_equal(plim_det_run(&bad, g->p, g->n, work, sizeof work, &r), PLIM_E_CONFIG);
    bad = cfg;
    bad.seq = NULL;
    assert_int_equal(plim_det_run(&bad, g->p, g->n, work, sizeof work, &r), PLIM_E_CONFIG);
    bad = cfg;
    bad.pitch_um = 0;
    assert_int_equal(plim_det_run(&bad, g->p, g->n, work, sizeof work, &r), PLIM_E_CONFIG);
    bad = cfg;
    bad.max_false_log2_q16 = 1;
    assert_int_equal(plim_det_run(&bad, g->p, g->n, work, sizeof work, &r), PLIM_E_CONFIG);
    /* the most negative limit is a valid configuration that nothing reaches
     * (the retry margins below it stay defined: UBSan checks) */
    bad = cfg;
    bad.max_false_log2_q16 = INT32_MIN;
    assert_int_equal(plim_det_run(&bad, g->p, g->n, work, sizeof work, &r), PLIM_OK);
    assert_int_equal(r.valid, 0);
    /* all constant */
    for (uint32_t i = 0; i < 1024u; i++)
        p[i] = 1234;
    assert_int_equal(plim_det_run(&cfg, p, 1024, work, sizeof work, &r), PLIM_E_FLAT);
    assert_int_equal(r.status, PLIM_DET_FLAT);
    assert_int_equal(r.valid, 0);
    /* saturated: the tape clipped at an 8-bit full scale over most samples */
    for (uint32_t i = 0; i < 1024u; i++)
        p[i] = (uint16_t)(i % 7u == 0u ? 40u : 255u);
    assert_int_equal(plim_det_run(&cfg, p, 1024, work, sizeof work, &r), PLIM_E_SATURATED);
    assert_int_equal(r.status, PLIM_DET_SATURATED);
    assert_int_equal(r.valid, 0);
    /* the extremes of the sample range are not errors by themselves */
    for (uint32_t i = 0; i < 1024u; i++)
        p[i] = (uint16_t)((i / 5u) % 2u ? 65535u : 0u);
    assert_int_equal(plim_det_run(&cfg, p, 1024, work, sizeof work, &r), PLIM_OK);
    assert_int_equal(r.valid, 0);
    /* markers */
    plim_marker_t out[4];
    uint32_t found;
    plim_marker_pattern_t pat = {7, 0x83, 0};
    plim_marker_config_t mc = {&pat, 1, 0};
    assert_int_equal(plim_det_markers(&mc, g->p, g->n, work, sizeof work, out, 4, NULL),
                     PLIM_E_NULL);
    assert_int_equal(plim_det_markers(&mc, g->p, 100, work, sizeof work, out, 4, &found),
                     PLIM_E_LENGTH);
    mc.len_check = 5;
    assert_int_equal(plim_det_markers(&mc, g->p, g->n, work, sizeof work, out, 4, &found),
                     PLIM_E_CONFIG);
    pat.poly = 0x13; /* degree 4 word for degree 7 */
    mc.len_check = 0;
    assert_int_equal(plim_det_markers(&mc, g->p, g->n, work, sizeof work, out, 4, &found),
                     PLIM_E_CONFIG);
    assert_string_equal(plim_det_status_name(PLIM_DET_NO_TAPE), "no_tape");
    assert_string_equal(plim_det_status_name(PLIM_DET_BAD_INPUT), "bad_input");
    assert_string_equal(plim_strerror(PLIM_E_WORKSPACE), "workspace too small");
}

/* Frames: a band of the golden clean profile across rows 30..59 of a
 * 64-row frame (angle 0) gives that profile back, the band centred 13 px
 * below the reference point; bad frames get named errors. */
static void test_frame_profile(void **state)
{
    (void)state;
    const golden_t *g = &cases[0]; /* clean_forward, n = 1024 */
    static uint16_t img[64][1024], prof[1024];
    uint32_t score[64];
    for (uint32_t y = 0; y < 64u; y++)
        for (uint32_t x = 0; x < 1024u; x++)
            img[y][x] = (uint16_t)(y >= 30u && y < 60u ? g->p[x] / 2u : 3000u);
    plim_frame_info_t fi;
    assert_int_equal(plim_frame_profile(img, 2, 1024, 64, sizeof img[0], prof, score,
                                        sizeof score, &fi), PLIM_OK);
    assert_int_equal(fi.tan_q16, 0);
    /* band centre 45, reference 32: 13 px below */
    assert_true(abs(fi.lateral_q16 - 13 * 65536) < 65536 / 8);
    assert_int_equal(fi.foot_q16, 0);
    for (uint32_t x = 0; x < 1024u; x++)
        assert_int_equal(prof[x], (uint16_t)(((g->p[x] / 2u) * fi.rows) >> fi.shift));
    plim_det_config_t cfg;
    plim_det_result_t r;
    plim_det_config_default(&cfg, &seq16);
    assert_int_equal(plim_det_run(&cfg, prof, 1024, work, sizeof work, &r), PLIM_OK);
    assert_int_equal(r.valid, 1);
    assert_true(fabs((double)r.position_q16 / 65536.0 - g->position) < g->tol);
    /* bad input */
    assert_int_equal(plim_frame_profile(NULL, 2, 1024, 64, 2048, prof, score, sizeof score, &fi),
                     PLIM_E_NULL);
    assert_int_equal(plim_frame_profile(img, 2, 100, 64, 2048, prof, score, sizeof score, &fi),
                     PLIM_E_LENGTH);
    assert_int_equal(plim_frame_profile(img, 2, 1024, 4, 2048, prof, score, sizeof score, &fi),
                     PLIM_E_LENGTH);
    assert_int_equal(plim_frame_profile(img, 3, 1024, 64, 4096, prof, score, sizeof score, &fi),
                     PLIM_E_CONFIG);
    assert_int_equal(plim_frame_profile(img, 2, 1024, 64, 100, prof, score, sizeof score, &fi),
                     PLIM_E_CONFIG);
    assert_int_equal(plim_frame_profile(img, 2, 1024, 64, 2048, prof, score, 8, &fi),
                     PLIM_E_WORKSPACE);
    for (uint32_t y = 0; y < 64u; y++)
        for (uint32_t x = 0; x < 1024u; x++)
            img[y][x] = 1234;
    assert_int_equal(plim_frame_profile(img, 2, 1024, 64, 2048, prof, score, sizeof score, &fi),
                     PLIM_E_FLAT);
}

/* The integral of stage 4 (whole samples summed, partial ends weighted)
 * against the sample-by-sample definition, and the model's value with and
 * without its derivative: both exact, on random profiles and intervals
 * (ends inside one sample, on sample boundaries, and across the profile). */
static void test_integral_and_eval(void **state)
{
    (void)state;
    static uint16_t p[4096];
    uint32_t x = 12345u;
    for (uint32_t i = 0; i < 4096u; i++) {
        x = x * 1103515245u + 12345u;
        p[i] = (uint16_t)(x >> 16);
    }
    det_ctx_t c;
    memset(&c, 0, sizeof c);
    c.p = p;
    c.n = 4096;
    for (int t = 0; t < 20000; t++) {
        x = x * 1103515245u + 12345u;
        int32_t a = (int32_t)(x % (4096u * 65536u));
        x = x * 1103515245u + 12345u;
        int32_t len = (int32_t)(x % (t % 3 == 0 ? 65536u : 64u * 65536u));
        if (t % 5 == 0)
            a &= ~0xFFFF; /* on a sample boundary */
        int32_t b = a + len > 4096 * 65536 ? 4096 * 65536 : a + len;
        if (t % 7 == 0 && (b & ~0xFFFF) > a)
            b &= ~0xFFFF; /* the end on a sample boundary inside the profile */
        int64_t want = 0;
        for (int32_t i = a >> 16; i < 4096 && i * 65536 < b; i++) {
            int32_t lo = i * 65536 > a ? i * 65536 : a;
            int32_t hi = (i + 1) * 65536 < b ? (i + 1) * 65536 : b;
            if (hi > lo)
                want += (int64_t)p[i] * (hi - lo);
        }
        assert_true(det_integral(&c, a, b) == want);
    }
    const golden_t *g = &cases[0];
    c.cfg = NULL;
    c.fit_terms = 5;
    int st;
    assert_int_equal(det_front(&c, g->p, g->n, work, sizeof work, &st), PLIM_OK);
    assert_int_equal(st, PLIM_DET_OK);
    for (int32_t r = -Q16 - Q16 / 2; r <= Q16 + Q16 / 2; r += 97) {
        int64_t d;
        assert_true(det_fit_eval(&c.fit, r, NULL) == det_fit_eval(&c.fit, r, &d));
    }
}

/* --- the cursor, the model's value and slicing against plain forms ---- */

/* The model's value by Horner in Q24 (r clamped to 1.25), as Q16. */
static int64_t ref_fit_value(const det_fit_t *f, int32_t r_q16, int64_t *deriv_q16)
{
    if (r_q16 > Q16 + Q16 / 4)
        r_q16 = Q16 + Q16 / 4;
    if (r_q16 < -(Q16 + Q16 / 4))
        r_q16 = -(Q16 + Q16 / 4);
    const int64_t r = (int64_t)r_q16 * 256;
    int64_t v = f->m[f->terms - 1u], dv = 0;
    for (uint32_t k = f->terms - 1u; k-- > 0u;) {
        dv = ((dv * r) >> 24) + v;
        v = ((v * r) >> 24) + f->m[k];
    }
    if (deriv_q16 != NULL)
        *deriv_q16 = dv >> 8;
    return v >> 8;
}

/* The cursor in its plain form: G at every block end from det_r_of_u(),
 * the reciprocal by a 64-bit division, every clamp taken. */
typedef struct ref_cursor {
    int32_t base, e0, e1;
    int64_t inv;
} ref_cursor_t;

static int32_t ref_g(const det_ctx_t *c, int32_t boundary)
{
    return (int32_t)ref_fit_value(&c->fit, det_r_of_u(c, boundary * Q16), NULL);
}

static void ref_block(const det_ctx_t *c, ref_cursor_t *k)
{
    k->e1 = ref_g(c, k->base + DET_CURSOR_STEP);
    const int64_t dg = (int64_t)k->e1 - k->e0;
    k->inv = dg > 0 ? ((int64_t)DET_CURSOR_STEP << 48) / dg : 0;
}

static int32_t ref_u(const det_ctx_t *c, ref_cursor_t *k, int32_t g)
{
    while (k->e1 <= g && k->base + DET_CURSOR_STEP < (int32_t)c->n) {
        k->base += DET_CURSOR_STEP;
        k->e0 = k->e1;
        ref_block(c, k);
    }
    if (k->inv == 0)
        return k->base * Q16;
    int64_t d = (int64_t)g - k->e0;
    const int64_t dmax = ((int64_t)1 << 62) / k->inv;
    if (d > dmax)
        d = dmax;
    if (d < -dmax)
        d = -dmax;
    int64_t du = (d * k->inv) >> 32;
    if (du > ((int64_t)1 << 30))
        du = (int64_t)1 << 30;
    if (du < -((int64_t)1 << 30))
        du = -((int64_t)1 << 30);
    return k->base * Q16 + (int32_t)du;
}

/* Slicing in its plain form (levels from ref_u(), the threshold and
 * contrast by C's division at every cell, the bits set one by one). */
static void ref_slice(const det_ctx_t *c, uint16_t *level, uint32_t *bits, uint32_t *erased,
                      uint32_t *nerased)
{
    const uint32_t L = c->ncells;
    memset(bits, 0, 4u * ((L + 31u) / 32u));
    memset(erased, 0, 4u * ((L + 31u) / 32u));
    *nerased = 0;
    ref_cursor_t k = {0, ref_g(c, 0), 0, 0};
    ref_block(c, &k);
    for (uint32_t j = 0; j < L; j++) {
        const int32_t g = (c->gfirst + (int32_t)j) * Q16;
        const int32_t ua = ref_u(c, &k, g + Q16 / 4), ub = ref_u(c, &k, g + 3 * Q16 / 4);
        level[j] = (uint16_t)det_mean_over(c, ua, ub);
    }
    int32_t lg = -1, lt = 0, lc = 0;
    uint32_t e = 0, j = 0;
    while (j < L) {
        int32_t rg = -1, rt = 0, rc = 0;
        for (; e < c->ne; e++) {
            const int32_t cell = c->egi[e] - c->gfirst;
            if (!(c->eflag[e] & DET_EDGE_DROP) && cell >= 1 && cell < (int32_t)L && cell > lg) {
                const int32_t a = level[cell - 1], b = level[cell];
                rg = cell;
                rt = (a + b) / 2;
                rc = abs(b - a);
                break;
            }
        }
        for (; j < (rg >= 0 ? (uint32_t)rg : L); j++) {
            int32_t t, kk;
            if (lg < 0 && rg < 0) {
                t = (int32_t)((c->vmin + c->vmax) / 2u);
                kk = (int32_t)(c->vmax - c->vmin);
            } else if (lg < 0) {
                t = rt;
                kk = rc;
            } else if (rg < 0) {
                t = lt;
                kk = lc;
            } else {
                const int32_t span = 2 * (rg - lg), pos = 2 * ((int32_t)j - lg) + 1;
                t = lt + ((rt - lt) * pos) / span;
                kk = lc + ((rc - lc) * pos) / span;
            }
            const int32_t v = level[j];
            if (v < t)
                bits[j >> 5] |= 1u << (j & 31u);
            if (kk <= 0 || (int64_t)abs(v - t) * 510 < (int64_t)DET_ERASE_CONF * kk) {
                erased[j >> 5] |= 1u << (j & 31u);
                (*nerased)++;
            }
        }
        if (rg < 0)
            break;
        lg = rg;
        lt = rt;
        lc = rc;
        e++;
    }
}

/* det_cursor_u(), det_cursor_u_in(), det_fit_eval(), det_slice() and the
 * grid's RMS residual give the values of their plain forms (above, and
 * det_fit_rms()), on every golden profile with a grid, at 2 to 5 terms:
 * queries before the view, through it (steps of a quarter bit and of
 * several bits) and beyond its end. */
static void test_cursor_and_slice_plain(void **state)
{
    (void)state;
    static uint16_t level[PLIM_DET_MAX_CELLS(PLIM_DET_MAX_SAMPLES)];
    static uint32_t bits[DET_VIEW_WORDS], erased[DET_VIEW_WORDS];
    int grids = 0;
    for (int k = 0; k < ncases; k++) {
        const golden_t *g = &cases[k];
        for (uint32_t terms = 2; terms <= 5u; terms++) {
            det_ctx_t c;
            c.cfg = NULL;
            c.fit_terms = terms;
            int st;
            if (det_front(&c, g->p, g->n, work, sizeof work, &st) != PLIM_OK || st != PLIM_DET_OK)
                continue;
            grids++;
            /* the grid's RMS residual (det_grid(): summed in its last pass
             * over the edges when that pass changes nothing) against
             * det_fit_rms()'s own pass over the same edges and fit */
            det_fit_t f = c.fit;
            f.rms_q16 = -1;
            det_fit_rms(&f, (int32_t)(c.n * (uint32_t)Q16_HALF), c.epos, c.egi, c.eflag, c.ne);
            assert_true(f.rms_q16 == c.fit.rms_q16);
            for (int32_t r = -2 * Q16; r <= 2 * Q16; r += 61) {
                int64_t d, dref;
                assert_true(det_fit_eval(&c.fit, r, NULL) == ref_fit_value(&c.fit, r, NULL));
                assert_true(det_fit_eval(&c.fit, r, &d) == ref_fit_value(&c.fit, r, &dref));
                assert_true(d == dref);
            }
            for (int step = 0; step < 3; step++) {
                det_cursor_t cur, cin;
                ref_cursor_t ref = {0, ref_g(&c, 0), 0, 0};
                ref_block(&c, &ref);
                det_cursor_init(&c, &cur);
                det_cursor_init(&c, &cin);
                const int32_t g1 = (c.gfirst + (int32_t)c.ncells + 3) * Q16;
                int32_t q = (c.gfirst - 3) * Q16 + step;
                for (uint32_t i = 0; q < g1; i++) {
                    const int32_t want = ref_u(&c, &ref, q);
                    assert_int_equal(det_cursor_u(&c, &cur, q), want);
                    assert_int_equal(det_cursor_u_in(&c, &cin, q), want);
                    q += step == 0 ? Q16 / 4 : step == 1 ? (int32_t)(i * 7919u % 40000u) + 1
                                                         : 5 * Q16 + 12345;
                }
            }
            uint32_t nerased;
            ref_slice(&c, level, bits, erased, &nerased);
            c.part_hi = 0;
            assert_int_equal(det_slice(&c), PLIM_OK);
            assert_memory_equal(c.level, level, c.ncells * sizeof level[0]);
            assert_memory_equal(c.bits, bits, 4u * ((c.ncells + 31u) / 32u));
            assert_memory_equal(c.erased, erased, 4u * ((c.ncells + 31u) / 32u));
            assert_int_equal(c.nerased, nerased);
        }
    }
    assert_true(grids >= 30);
}

/* plim_reverse_bits() (swaps of halves, quarters, ... for 1..32 bits)
 * against the plain loop, bit i to bits - 1 - i, on edge values and
 * random words for every width 1..32 (the sequences' degree + 1 is at
 * most 25) */
static uint32_t reverse_plain(uint32_t v, uint32_t bits)
{
    uint32_t r = 0;
    for (uint32_t i = 0; i < bits; i++) {
        r = (r << 1) | (v & 1u);
        v >>= 1;
    }
    return r;
}

static void test_reverse_bits_plain(void **state)
{
    (void)state;
    static const uint32_t edge[] = {0u, 1u, 2u, 0x8000u, 0xFFFFu, 0x10000u, 0x7FFFFFFFu,
                                    0x80000000u, 0xFFFFFFFFu, 0xA5A5A5A5u};
    uint32_t x = 12345u;
    for (uint32_t bits = 1; bits <= 32u; bits++) {
        for (size_t e = 0; e < sizeof edge / sizeof edge[0]; e++)
            assert_int_equal(plim_reverse_bits(edge[e], bits), reverse_plain(edge[e], bits));
        for (int k = 0; k < 20000; k++) {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            assert_int_equal(plim_reverse_bits(x, bits), reverse_plain(x, bits));
        }
    }
}

/* det_twice() (a hash of the entries, the values seen again sorted by
 * insertion) against the plain way: each value occurring two or more
 * times, in increasing order, by its first entry; random entries from
 * ranges small and large (few and many repeats), 0 to 255 of them */
static void test_twice_plain(void **state)
{
    (void)state;
    static uint32_t kd[255];
    uint8_t out[128], want[128];
    uint32_t x = 777u;
    for (int k = 0; k < 1500; k++) {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        const uint32_t n = x % 256u, range = 1u + (x >> 8) % (k % 2 ? 300u : 140000u);
        for (uint32_t a = 0; a < n; a++) {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            kd[a] = (x % range) * (k % 3 == 0 ? 65536u : 1u); /* the hash's high bits too */
        }
        uint32_t nw = 0;
        uint32_t last = 0;
        int have = 0;
        for (;;) { /* the next larger value that occurs twice or more */
            uint32_t best = 0, first = 0;
            int found = 0;
            for (uint32_t a = 0; a < n; a++) {
                if ((have && kd[a] <= last) || (found && kd[a] >= best))
                    continue;
                uint32_t count = 0;
                for (uint32_t b = 0; b < n; b++)
                    count += kd[b] == kd[a];
                if (count >= 2u) {
                    best = kd[a];
                    first = a; /* the first entry: a is the lowest index of that value */
                    found = 1;
                }
            }
            if (!found)
                break;
            want[nw++] = (uint8_t)first;
            last = best;
            have = 1;
        }
        const uint32_t nd = det_twice(kd, n, out);
        assert_int_equal(nd, nw);
        assert_memory_equal(out, want, nd);
    }
}

/* The same on made-up views, where the golden ones do not go: models
 * that are steep (a block of 8 pixels rising up to 256 bits), flat or
 * falling somewhere; levels a count or two apart, so that thresholds and
 * confidences fall on and next to their limits; zero contrast; dropped
 * edges and edges on the same boundary. */
static uint32_t rnd(uint32_t *x)
{
    *x ^= *x << 13;
    *x ^= *x >> 17;
    *x ^= *x << 5;
    return *x;
}

static void test_cursor_and_slice_made_up(void **state)
{
    (void)state;
    static uint16_t p[1024], level[1200], clevel[1200];
    static uint32_t bits[40], erased[40], cbits[40], cerased[40];
    static int32_t epos[256];
    static int16_t egi[256];
    static uint8_t eflag[256];
    uint32_t x = 2463534242u;
    for (int trial = 0; trial < 3000; trial++) {
        const uint32_t ns[3] = {128, 256, 1024};
        det_ctx_t c;
        memset(&c, 0, sizeof c);
        c.n = ns[rnd(&x) % 3u];
        c.p = p;
        c.inv_half = ((int64_t)1 << 32) / (int64_t)(c.n / 2u);
        const uint32_t base = 200u + rnd(&x) % 60000u, spread = 1u + rnd(&x) % (trial % 2 ? 4u : 5000u);
        for (uint32_t i = 0; i < c.n; i++)
            p[i] = (uint16_t)(base + rnd(&x) % spread);
        c.vmin = base;
        c.vmax = base + spread - 1u;
        /* G(r) = m0 + m1 r + m2 r^2 + m3 r^3 (Q24), within the fit's bounds */
        c.fit.terms = 1u + rnd(&x) % 4u;
        c.fit.half = (int32_t)(c.n / 2u);
        const int64_t slope = (int64_t)(rnd(&x) % (trial % 3 == 0 ? 2048u : 300u)) << 24;
        c.fit.m[0] = ((int64_t)(rnd(&x) % 4000u) << 24) + (rnd(&x) & 0xFFFFFFu);
        c.fit.m[1] = trial % 10 == 0 ? -slope / 4 : slope + (rnd(&x) & 0xFFFFFFu);
        if (trial % 7 == 1) /* nearly flat: a block rises by a few Q16 units */
            c.fit.m[1] = (int64_t)(rnd(&x) % (1u << (8u + rnd(&x) % 14u)));
        for (uint32_t t = 2; t < c.fit.terms; t++)
            c.fit.m[t] = (int64_t)(int32_t)rnd(&x) >> (rnd(&x) % 8u);
        /* cursor against the plain form */
        det_cursor_t cur, cin;
        ref_cursor_t ref = {0, ref_g(&c, 0), 0, 0};
        ref_block(&c, &ref);
        det_cursor_init(&c, &cur);
        det_cursor_init(&c, &cin);
        /* from a few bits before G(0) (or far before it), to far beyond
         * the end (the last block extrapolates, up to the clamps) */
        int32_t q = ref.e0 - (trial % 5 == 0 ? (int32_t)(rnd(&x) % (1u << 28)) : 3 * Q16);
        for (int i = 0; i < 400 && q < (1 << 30); i++) {
            const int32_t want = ref_u(&c, &ref, q);
            assert_int_equal(det_cursor_u(&c, &cur, q), want);
            assert_int_equal(det_cursor_u_in(&c, &cin, q), want);
            q += (int32_t)(rnd(&x) % (i % 5 == 0 ? (trial % 4 == 0 ? 1u << 26 : 40u * Q16)
                                                 : Q16 / 2u));
        }
        /* slicing: cells and kept transitions */
        c.gfirst = (int32_t)(c.fit.m[0] >> 24) + (int32_t)(rnd(&x) % 3u);
        c.ncells = 1u + rnd(&x) % 1100u;
        c.level = clevel;
        c.bits = cbits;
        c.erased = cerased;
        c.ne = rnd(&x) % 256u;
        c.epos = epos;
        c.egi = egi;
        c.eflag = eflag;
        int32_t gi = c.gfirst - 2;
        for (uint32_t e = 0; e < c.ne; e++) {
            gi += (int32_t)(rnd(&x) % 9u);
            egi[e] = (int16_t)gi;
            eflag[e] = (uint8_t)(rnd(&x) % 4u == 0u ? DET_EDGE_DROP : 0u);
        }
        uint32_t nerased;
        ref_slice(&c, level, bits, erased, &nerased);
        assert_int_equal(det_slice(&c), PLIM_OK);
        assert_memory_equal(c.level, level, c.ncells * sizeof level[0]);
        assert_memory_equal(c.bits, bits, 4u * ((c.ncells + 31u) / 32u));
        assert_memory_equal(c.erased, erased, 4u * ((c.ncells + 31u) / 32u));
        assert_int_equal(c.nerased, nerased);
    }
}

/* Nothing is written past the documented workspace. */
static void test_workspace_bound(void **state)
{
    (void)state;
    const golden_t *g = NULL;
    for (int k = 0; k < ncases; k++)
        if (cases[k].n == 4096u)
            g = &cases[k];
    assert_non_null(g);
    static uint8_t buf[PLIM_DET_WORK_BYTES(4096) + 64];
    size_t need = plim_det_work_bytes(4096);
    assert_int_equal(need, PLIM_DET_WORK_BYTES(4096));
    memset(buf, 0xA5, sizeof buf);
    plim_det_config_t cfg;
    plim_det_result_t r;
    plim_det_config_default(&cfg, &seq16);
    uint8_t *w = buf + (8u - ((uintptr_t)buf & 7u)) % 8u;
    assert_int_equal(plim_det_run(&cfg, g->p, g->n, w, need, &r), PLIM_OK);
    assert_int_equal(r.valid, 1);
    for (size_t i = need; i < need + 32u; i++)
        assert_int_equal(w[i], 0xA5);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_stages_on_clean_profiles),
        cmocka_unit_test(test_decode_exhaustive_flips),
        cmocka_unit_test(test_integrity_bound),
        cmocka_unit_test(test_log2_plain),
        cmocka_unit_test(test_condition_plain),
        cmocka_unit_test(test_within_quarter_plain),
        cmocka_unit_test(test_erase_reach_plain),
        cmocka_unit_test(test_predict_plain),
        cmocka_unit_test(test_golden_cases),
        cmocka_unit_test(test_markers_family7),
        cmocka_unit_test(test_bad_inputs),
        cmocka_unit_test(test_workspace_bound),
        cmocka_unit_test(test_integral_and_eval),
        cmocka_unit_test(test_cursor_and_slice_plain),
        cmocka_unit_test(test_reverse_bits_plain),
        cmocka_unit_test(test_twice_plain),
        cmocka_unit_test(test_cursor_and_slice_made_up),
        cmocka_unit_test(test_frame_profile),
    };
    return cmocka_run_group_tests_name("detect", tests, load_golden, NULL);
}
