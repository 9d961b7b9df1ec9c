/*
 * test_track.c - decoding against a prior (plim_det_run_prior) and the
 * reading's uncertainty, with cmocka.
 *
 * Profiles: tests/firmware/golden/track_cases.txt (tools/gen_golden_track.py,
 * the renderer of host/plim/render.py) and the golden cases of test_detect.c.
 * A "wrong" reading is a valid one more than 0.5 bit from the truth; every
 * valid reading here must be within TOL_BITS of it.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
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
/* track_cases.txt lies beside det_cases.txt (the Makefile names that one) */
#define TRACK_FILE "track_cases.txt"

#define MAX_CASES 64
#define PERIOD 65535.0
#define TOL_BITS 0.2
#define Q16D 65536.0

typedef struct tcase {
    char kind[16], name[64];
    uint32_t n;
    double ppb, position;
    int reverse;
    uint16_t p[PLIM_DET_MAX_SAMPLES];
} tcase_t;

static tcase_t cases[MAX_CASES];
static int ncases;
static uint16_t golden[16][PLIM_DET_MAX_SAMPLES];
static uint32_t golden_n[16];
static double golden_pos[16], golden_ppb[16];
static int golden_rev[16], golden_valid[16];
static int ngolden;
static plim_seq_t seq16;
static uint64_t work[(PLIM_DET_WORK_BYTES(PLIM_DET_MAX_SAMPLES) + 7u) / 8u + 1u];
static char line[65536];

static int read_samples(FILE *f, uint16_t *p, uint32_t n)
{
    if (!fgets(line, sizeof line, f))
        return -1;
    uint32_t i = 0;
    for (char *tok = strtok(line, " \n"); tok && i < n; tok = strtok(NULL, " \n"))
        p[i++] = (uint16_t)strtoul(tok, NULL, 10);
    return i == n ? 0 : -1;
}

static int load(void **state)
{
    (void)state;
    static char path[4096];
    const char *slash = strrchr(PLIM_GOLDEN, '/');
    const size_t dir = slash ? (size_t)(slash - PLIM_GOLDEN) + 1u : 0u;
    if (dir + sizeof TRACK_FILE > sizeof path)
        return -1;
    memcpy(path, PLIM_GOLDEN, dir);
    memcpy(path + dir, TRACK_FILE, sizeof TRACK_FILE);
    FILE *f = fopen(path, "r");
    if (f == NULL) {
        fprintf(stderr, "cannot open %s\n", path);
        return -1;
    }
    while (fgets(line, sizeof line, f)) {
        if (strncmp(line, "# track ", 8) != 0 || ncases >= MAX_CASES)
            continue;
        tcase_t *c = &cases[ncases];
        if (sscanf(line + 8, "%15s %63s %u %lf %lf %d", c->kind, c->name, &c->n, &c->ppb,
                   &c->position, &c->reverse) != 6 || read_samples(f, c->p, c->n) != 0)
            return -1;
        ncases++;
    }
    fclose(f);
    f = fopen(PLIM_GOLDEN, "r");
    if (f == NULL)
        return -1;
    while (fgets(line, sizeof line, f)) {
        char name[64], expect[16];
        int linear;
        double tol;
        unsigned degree;
        uint32_t poly;
        if (strncmp(line, "# case ", 7) != 0 || ngolden >= 16)
            continue;
        const int k = ngolden;
        if (sscanf(line + 7, "%63s %u %lf %lf %d %d %15s %lf %u %x", name, &golden_n[k],
                   &golden_ppb[k], &golden_pos[k], &golden_rev[k], &linear, expect, &tol, &degree,
                   &poly) != 10 || read_samples(f, golden[k], golden_n[k]) != 0)
            return -1;
        golden_valid[k] = strcmp(expect, "valid") == 0;
        ngolden++;
    }
    fclose(f);
    return plim_seq_init_id(&seq16, 16, 0) == PLIM_OK && ncases >= 37 && ngolden >= 10 ? 0 : -1;
}

static double wrap(double e)
{
    while (e > PERIOD / 2)
        e -= PERIOD;
    while (e < -PERIOD / 2)
        e += PERIOD;
    return e;
}

static plim_det_prior_t window(double lo, double hi, int reverse, double ppb)
{
    plim_det_prior_t pr;
    pr.lo_q16 = (int64_t)floor(lo * Q16D);
    pr.hi_q16 = (int64_t)floor(hi * Q16D);
    pr.ppb_q16 = (uint32_t)(ppb * Q16D + 0.5);
    pr.reverse = (uint8_t)reverse;
    return pr;
}

static int run(const plim_det_config_t *cfg, const plim_det_prior_t *pr, const uint16_t *p,
               uint32_t n, plim_det_result_t *r)
{
    int err = plim_det_run_prior(cfg, pr, p, n, work, sizeof work, r);
    assert_true(err == PLIM_OK || err == PLIM_E_FLAT || err == PLIM_E_SATURATED);
    return err;
}

static int same(const plim_det_result_t *a, const plim_det_result_t *b)
{
    return a->status == b->status && a->valid == b->valid && a->reverse == b->reverse &&
           a->position_q16 == b->position_q16 && a->position_nm == b->position_nm &&
           a->bit_index == b->bit_index && a->ppb_q16 == b->ppb_q16 &&
           a->quality_q16 == b->quality_q16 && a->bits == b->bits && a->erased == b->erased &&
           a->errors == b->errors && a->edges == b->edges && a->resid_q16 == b->resid_q16 &&
           a->false_log2_q16 == b->false_log2_q16 && a->margin == b->margin &&
           a->candidates == b->candidates && a->sigma_q16 == b->sigma_q16 &&
           a->tracked == b->tracked;
}

/* What every valid reading must satisfy: the limits of the configuration
 * with the bound of its own candidates, sigma > 0, and for a tracked one
 * the prior's range and direction. */
static void check_valid(const plim_det_config_t *cfg, const plim_det_prior_t *pr,
                        const plim_det_result_t *r, const char *what)
{
    const uint32_t used = r->bits - r->erased;
    if (r->sigma_q16 == 0u || r->bits < cfg->min_bits || r->margin < cfg->min_margin ||
        r->resid_q16 > cfg->max_resid_q16 || r->false_log2_q16 > cfg->max_false_log2_q16 ||
        (uint64_t)r->errors * 100u > (uint64_t)cfg->max_error_pct * used ||
        r->erased * 4u > r->bits ||
        (r->candidates != UINT32_MAX &&
         r->false_log2_q16 != det_false_log2_cand_q16(r->candidates, used, r->errors)) ||
        r->false_log2_q16 > det_false_log2_cand_q16(r->candidates, used, r->errors))
        fail_msg("%s: a valid reading outside the limits", what);
    if (pr == NULL) {
        /* every offset, or every offset times the parts a part of the
         * view was chosen from (test_part_of_view_cold; the count stops
         * at 2^32 - 1, the bound does not) */
        assert_int_equal(r->tracked, 0);
        assert_true(r->candidates == UINT32_MAX || r->candidates % (2u * 65535u) == 0u);
        return;
    }
    assert_int_equal(r->tracked, 1);
    assert_int_equal(r->reverse, pr->reverse);
    if ((uint64_t)pr->hi_q16 - (uint64_t)pr->lo_q16 < 65535u * (uint64_t)65536u)
        if (r->position_q16 < pr->lo_q16 || r->position_q16 > pr->hi_q16)
            fail_msg("%s: a reading outside the range", what);
}

/* --- prior == NULL is plim_det_run() ------------------------------------ */

static void test_null_prior_is_cold(void **state)
{
    (void)state;
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &seq16);
    plim_det_result_t a, b;
    for (int k = 0; k < ngolden + ncases; k++) {
        const uint16_t *p = k < ngolden ? golden[k] : cases[k - ngolden].p;
        const uint32_t n = k < ngolden ? golden_n[k] : cases[k - ngolden].n;
        memset(&a, 0x5A, sizeof a);
        memset(&b, 0xA5, sizeof b);
        const int ea = plim_det_run(&cfg, p, n, work, sizeof work, &a);
        const int eb = plim_det_run_prior(&cfg, NULL, p, n, work, sizeof work, &b);
        assert_int_equal(ea, eb);
        if (!same(&a, &b))
            fail_msg("profile %d: plim_det_run_prior(NULL) differs from plim_det_run", k);
        assert_int_equal(a.tracked, 0);
        if (a.valid)
            check_valid(&cfg, NULL, &a, "cold");
        else
            assert_int_equal(a.sigma_q16, 0);
    }
}

/* --- a window around the truth ------------------------------------------ */

static void test_window_around_truth(void **state)
{
    (void)state;
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &seq16);
    plim_det_result_t c, t;
    int compared = 0;
    for (int k = 0; k < ngolden; k++) {
        if (!golden_valid[k])
            continue;
        /* without a pitch the grid is the cold one: the same bits, errors
         * and reading, and the bound log2(2 (2^16 - 1) / W) smaller */
        const plim_det_prior_t pr = window(golden_pos[k] - 2.0, golden_pos[k] + 2.0,
                                           golden_rev[k], 0.0);
        run(&cfg, NULL, golden[k], golden_n[k], &c);
        run(&cfg, &pr, golden[k], golden_n[k], &t);
        assert_true(c.valid && t.valid);
        check_valid(&cfg, &pr, &t, "window around the truth");
        assert_int_equal(t.candidates, 5); /* a range of 4 bits, half a bit either side */
        assert_int_equal(t.bits, c.bits);
        assert_int_equal(t.errors, c.errors);
        assert_true(t.position_q16 == c.position_q16);
        const double gain = (c.false_log2_q16 - t.false_log2_q16) / Q16D;
        const double want = log2(2.0 * 65535.0 / 5.0);
        if (fabs(gain - want) > 3.0 / Q16D)
            fail_msg("golden %d: bound %.5f bits smaller, expected %.5f", k, gain, want);
        /* with the pitch: the right reading */
        const plim_det_prior_t pp = window(golden_pos[k] - 2.0, golden_pos[k] + 2.0,
                                           golden_rev[k], golden_ppb[k]);
        run(&cfg, &pp, golden[k], golden_n[k], &t);
        assert_true(t.valid);
        check_valid(&cfg, &pp, &t, "window around the truth, with the pitch");
        assert_true(fabs(wrap((double)t.position_q16 / Q16D - golden_pos[k])) < TOL_BITS);
        compared++;
    }
    assert_true(compared >= 7);
    /* every view of the set, windows of every width around the truth: the
     * count of candidates follows the width, and no reading is wrong */
    uint32_t x = 99u;
    int valid = 0, runs = 0;
    for (int k = 0; k < ncases; k++) {
        const tcase_t *g = &cases[k];
        for (int w = 0; w < 12; w++) {
            x = x * 1103515245u + 12345u;
            const double width = (w == 0) ? 0.3 : (double)(x >> 16) / 65536.0 * 40.0;
            x = x * 1103515245u + 12345u;
            const double below = 0.05 + (double)(x >> 16) / 65536.0 * (width - 0.1 > 0 ? width - 0.1 : 0);
            double lo = g->position - below, hi = lo + width;
            if (lo < 0.0 || hi >= PERIOD)
                continue;
            const plim_det_prior_t pr = window(lo, hi, g->reverse, g->ppb);
            run(&cfg, &pr, g->p, g->n, &t);
            runs++;
            const double span = (double)(pr.hi_q16 - pr.lo_q16) / Q16D + 1.0;
            /* a part of the view read (test_part_of_view): the window's
             * offsets times an even number of parts */
            const uint32_t w0 = (uint32_t)floor(span), w1 = (uint32_t)ceil(span);
            const int part = t.candidates > w1 &&
                             ((t.candidates % w0 == 0u && (t.candidates / w0) % 2u == 0u) ||
                              (t.candidates % w1 == 0u && (t.candidates / w1) % 2u == 0u));
            if (t.bits >= cfg.min_bits && t.candidates != 0u && !part &&
                (t.candidates < w0 || t.candidates > w1))
                fail_msg("%s: %u candidates for a range of %.3f bits", g->name, t.candidates,
                         span - 1.0);
            if (!t.valid) {
                assert_int_equal(t.sigma_q16, 0);
                continue;
            }
            check_valid(&cfg, &pr, &t, g->name);
            if (fabs(wrap((double)t.position_q16 / Q16D - g->position)) > TOL_BITS)
                fail_msg("%s: error %.4f bit", g->name, wrap((double)t.position_q16 / Q16D - g->position));
            valid++;
        }
    }
    printf("  windows around the truth: %d of %d valid\n", valid, runs);
    assert_true(valid * 10 >= runs * 9);
}

/* --- small dirty views: not valid cold, valid tracked ------------------- */

static void test_small_dirty_views(void **state)
{
    (void)state;
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &seq16);
    plim_det_result_t c, t;
    int seen = 0;
    for (int k = 0; k < ncases; k++) {
        const tcase_t *g = &cases[k];
        if (strcmp(g->kind, "dirty32") != 0)
            continue;
        const plim_det_prior_t pr = window(g->position - 2.0, g->position + 2.0, g->reverse,
                                           g->ppb);
        run(&cfg, NULL, g->p, g->n, &c);
        run(&cfg, &pr, g->p, g->n, &t);
        assert_false(c.valid);
        if (!t.valid)
            fail_msg("%s: not valid tracked (%s)", g->name, plim_det_status_name(t.status));
        check_valid(&cfg, &pr, &t, g->name);
        assert_true(t.bits >= 32u && t.bits <= 42u);
        assert_true(fabs(wrap((double)t.position_q16 / Q16D - g->position)) < TOL_BITS);
        /* the bound: 5 candidates, sum_{i<=e} C(L, i) / 2^L, as a double */
        const uint32_t L = t.bits - t.erased;
        double sum = 0.0;
        for (uint32_t i = 0; i <= t.errors; i++)
            sum += exp(lgamma(L + 1.0) - lgamma(i + 1.0) - lgamma(L - i + 1.0));
        const double exact = log2(5.0) + log2(sum) - L;
        const double got = t.false_log2_q16 / Q16D;
        if (got < exact || got > exact + 2e-3)
            fail_msg("%s: bound %.5f, formula %.5f", g->name, got, exact);
        assert_int_equal(t.candidates, 5);
        /* the same bits against every offset of both directions would not do */
        assert_true(det_false_log2_q16(16, L, t.errors) > cfg.max_false_log2_q16 ||
                    c.status != PLIM_DET_NOT_FOUND);
        seen++;
    }
    assert_int_equal(seen, 3);
}

/* --- wrong windows: never a reading ------------------------------------- */

static void test_wrong_windows(void **state)
{
    (void)state;
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &seq16);
    plim_det_result_t t;
    uint32_t x = 7u;
    int runs = 0, other = 0;
    for (int k = 0; k < ncases; k++) {
        const tcase_t *g = &cases[k];
        for (int w = 0; w < 40; w++) {
            x = x * 1103515245u + 12345u;
            const double width = (double)(x >> 16) / 65536.0 * 64.0 * ((w & 3) == 0 ? 0.05 : 1.0);
            x = x * 1103515245u + 12345u;
            const double u = (double)(x >> 16) / 65536.0;
            double lo;
            int rev = g->reverse;
            switch (w % 4) {
            case 0: /* just above the truth */
                lo = g->position + 0.6 + 2.4 * u;
                break;
            case 1: /* just below */
                lo = g->position - 0.6 - 2.4 * u - width;
                break;
            case 2: /* anywhere else on the tape */
                lo = u * (PERIOD - width - 1.0);
                if (lo <= g->position + 0.6 && lo + width >= g->position - 0.6)
                    lo = fmod(lo + width + 100.0, PERIOD - width - 1.0);
                break;
            default: /* around the truth, the other direction */
                lo = g->position - width / 2.0;
                rev = !rev;
                break;
            }
            if (lo < 0.0 || lo + width >= PERIOD)
                continue;
            const plim_det_prior_t pr = window(lo, lo + width, rev, g->ppb);
            run(&cfg, &pr, g->p, g->n, &t);
            runs++;
            if (t.valid)
                fail_msg("%s: valid against [%.2f, %.2f] %s, truth %.2f %s (read %.2f)",
                         g->name, lo, lo + width, rev ? "reverse" : "forward", g->position,
                         g->reverse ? "reverse" : "forward", (double)t.position_q16 / Q16D);
            assert_int_equal(t.sigma_q16, 0);
            assert_int_equal(t.tracked, 1);
            if (t.status != PLIM_DET_NOT_FOUND) {
                other++;
                if (getenv("TRACK_VERBOSE"))
                    printf("  %s w%d: %s fl %.1f bits %u errors %u margin %u\n", g->name, w,
                           plim_det_status_name(t.status), t.false_log2_q16 / Q16D, t.bits,
                           t.errors, t.margin);
            }
        }
    }
    printf("  wrong windows: %d runs, 0 valid, %d not not_found\n", runs, other);
    assert_int_equal(other, 0);
    assert_true(runs > 1000);
}

/* --- the rules of a tracked reading, one fixture each ------------------- */

static const tcase_t *find(const char *name)
{
    for (int k = 0; k < ncases; k++)
        if (strcmp(cases[k].name, name) == 0)
            return &cases[k];
    fail_msg("no case %s", name);
    return NULL;
}

/* The case read with the prior +-2 bits around the truth under cfg. */
static int rule_status(const plim_det_config_t *cfg, const tcase_t *g, plim_det_result_t *r)
{
    const plim_det_prior_t pr = window(g->position - 2.0, g->position + 2.0, g->reverse, g->ppb);
    run(cfg, &pr, g->p, g->n, r);
    if (r->valid)
        check_valid(cfg, &pr, r, g->name);
    return r->status;
}

static void test_rules(void **state)
{
    (void)state;
    plim_det_config_t def, cfg;
    plim_det_config_default(&def, &seq16);
    plim_det_result_t r, base;
    const tcase_t *d1 = find("dirty32_1");
    assert_int_equal(rule_status(&def, d1, &base), PLIM_DET_OK);
    assert_true(base.errors >= 1u);
    /* the bound, with the window's candidates */
    cfg = def;
    cfg.max_false_log2_q16 = base.false_log2_q16 - 1;
    assert_int_equal(rule_status(&cfg, d1, &r), PLIM_DET_NOT_FOUND);
    cfg.max_false_log2_q16 = base.false_log2_q16;
    assert_int_equal(rule_status(&cfg, d1, &r), PLIM_DET_OK);
    /* the error fraction */
    cfg = def;
    cfg.max_error_pct = (100u * base.errors) / (base.bits - base.erased) - 1u;
    assert_int_equal(rule_status(&cfg, d1, &r), PLIM_DET_NOT_FOUND);
    /* the margin over the window's runner-up */
    cfg = def;
    cfg.min_margin = base.margin + 1u;
    assert_int_equal(rule_status(&cfg, d1, &r), PLIM_DET_AMBIGUOUS);
    /* the residual */
    cfg = def;
    cfg.max_resid_q16 = 1u; /* below every look's (a second look may fit better) */
    assert_int_equal(rule_status(&cfg, d1, &r), PLIM_DET_BAD_FIT);
    /* the bits in view */
    cfg = def;
    cfg.min_bits = base.bits + 10u; /* beyond the cells of any other look's grid */
    assert_int_equal(rule_status(&cfg, d1, &r), PLIM_DET_FEW_BITS);
    /* the coverage of the predicted transitions */
    cfg = def;
    cfg.min_coverage_pct = 95u;
    const tcase_t *d0 = find("dirty32_2");
    assert_int_equal(rule_status(&def, d0, &base), PLIM_DET_OK);
    assert_int_equal(rule_status(&cfg, d0, &r), PLIM_DET_BAD_FIT);
    /* erasures: over a quarter of the cells grey (coverage left out) */
    const tcase_t *er = find("erased0");
    cfg = def;
    cfg.min_coverage_pct = 0u;
    assert_int_equal(rule_status(&cfg, er, &r), PLIM_DET_NOT_FOUND);
    assert_true(r.erased * 4u > r.bits && r.errors == 0u);
    assert_true(r.false_log2_q16 < def.max_false_log2_q16);
    /* a reading from a later decode must reach DET_RETRY_LOG2 (4) more */
    const tcase_t *rt = find("retry0");
    assert_int_equal(rule_status(&def, rt, &base), PLIM_DET_OK);
    cfg = def;
    cfg.max_false_log2_q16 = base.false_log2_q16 + 2 * 65536;
    assert_int_not_equal(rule_status(&cfg, rt, &r), PLIM_DET_OK);
    cfg.max_false_log2_q16 = base.false_log2_q16 + 4 * 65536;
    assert_int_equal(rule_status(&cfg, rt, &r), PLIM_DET_OK);
    /* the range: a reading just past its end is not the window's */
    plim_det_result_t t;
    const plim_det_prior_t past = window(d1->position - 3.0, d1->position - 0.3, d1->reverse, d1->ppb);
    run(&def, &past, d1->p, d1->n, &t);
    assert_int_equal(t.status, PLIM_DET_NOT_FOUND);
    assert_int_equal(t.valid, 0);
    const plim_det_prior_t upto = window(d1->position - 3.0, d1->position + 0.3, d1->reverse, d1->ppb);
    run(&def, &upto, d1->p, d1->n, &t);
    assert_int_equal(t.status, PLIM_DET_OK);
    /* the direction */
    const plim_det_prior_t other = window(d1->position - 2.0, d1->position + 2.0, !d1->reverse,
                                          d1->ppb);
    run(&def, &other, d1->p, d1->n, &t);
    assert_int_equal(t.status, PLIM_DET_NOT_FOUND);
}

/* --- large ranges -------------------------------------------------------- */

static void test_large_ranges(void **state)
{
    (void)state;
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &seq16);
    plim_det_result_t c, t;
    const int k = 0; /* clean_forward */
    run(&cfg, NULL, golden[k], golden_n[k], &c);
    assert_true(c.valid);
    /* anywhere, in one direction: every offset of it */
    plim_det_prior_t pr = window(0.0, 1e9, golden_rev[k], 0.0);
    run(&cfg, &pr, golden[k], golden_n[k], &t);
    assert_true(t.valid);
    check_valid(&cfg, &pr, &t, "anywhere");
    assert_int_equal(t.candidates, 65535);
    assert_true(t.position_q16 == c.position_q16);
    assert_int_equal(c.false_log2_q16 - t.false_log2_q16, 65536); /* one bit: one direction */
    pr.reverse = (uint8_t)!golden_rev[k];
    run(&cfg, &pr, golden[k], golden_n[k], &t);
    assert_false(t.valid);
    /* over PLIM_DET_WINDOW_SCAN offsets: the lookup kept to the range */
    pr = window(golden_pos[k] - 3000.0, golden_pos[k] + 2000.0, golden_rev[k], 0.0);
    run(&cfg, &pr, golden[k], golden_n[k], &t);
    assert_true(t.valid);
    check_valid(&cfg, &pr, &t, "5000 bits");
    assert_true(t.candidates >= 5000u && t.candidates <= 5002u);
    assert_true(t.position_q16 == c.position_q16);
    pr = window(golden_pos[k] + 1.0, golden_pos[k] + 5000.0, golden_rev[k], 0.0);
    run(&cfg, &pr, golden[k], golden_n[k], &t);
    assert_false(t.valid);
    pr = window(golden_pos[k] - 5000.0, golden_pos[k] - 1.0, golden_rev[k], 0.0);
    run(&cfg, &pr, golden[k], golden_n[k], &t);
    assert_false(t.valid);
    /* just at the scan's limit and one past it: both find the reading */
    for (int extra = 0; extra < 2; extra++) {
        const double w = PLIM_DET_WINDOW_SCAN - 1.0 + extra;
        pr = window(golden_pos[k] - w / 2.0, golden_pos[k] + w / 2.0, golden_rev[k], 0.0);
        run(&cfg, &pr, golden[k], golden_n[k], &t);
        assert_true(t.valid);
        assert_true(t.position_q16 == c.position_q16);
    }
}

/* --- the pitch hint ------------------------------------------------------ */

/* The grid starts from the prior's pitch: a hint a few percent off still
 * reads (the pitch is refined from it), one at twice the pitch does not
 * (the grid then counts every other bit), and 0 is the pitch search. */
static void test_pitch_hint(void **state)
{
    (void)state;
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &seq16);
    plim_det_result_t t;
    int checked = 0;
    for (int k = 0; k < ngolden; k++) {
        if (!golden_valid[k])
            continue;
        static const double scale[] = {0.0, 1.0, 0.95, 1.05};
        for (int h = 0; h < 4; h++) {
            const plim_det_prior_t pr = window(golden_pos[k] - 2.0, golden_pos[k] + 2.0,
                                               golden_rev[k], scale[h] * golden_ppb[k]);
            run(&cfg, &pr, golden[k], golden_n[k], &t);
            if (!t.valid)
                fail_msg("golden %d: not valid with a pitch hint of %.2f x", k, scale[h]);
            assert_true(fabs(wrap((double)t.position_q16 / Q16D - golden_pos[k])) < TOL_BITS);
        }
        const plim_det_prior_t twice = window(golden_pos[k] - 2.0, golden_pos[k] + 2.0,
                                              golden_rev[k], 2.0 * golden_ppb[k]);
        run(&cfg, &twice, golden[k], golden_n[k], &t);
        if (t.valid)
            fail_msg("golden %d: valid with a pitch hint of twice the pitch", k);
        checked++;
    }
    assert_true(checked >= 7);
}

/* --- the bound with a candidate count ----------------------------------- */

static void test_bound_candidates(void **state)
{
    (void)state;
    /* 2 (2^M - 1) candidates: the cold bound exactly */
    static const uint32_t degrees[] = {7, 10, 16, 24};
    for (uint32_t mi = 0; mi < 4u; mi++)
        for (uint32_t L = 1, m = degrees[mi]; L <= 2100u; L += 37u)
            for (uint32_t e = 0; e * 2u <= L; e += 1u + L / 20u)
                assert_int_equal(det_false_log2_cand_q16(2u * ((1u << m) - 1u), L, e),
                                 det_false_log2_q16(m, L, e));
    /* any count: an upper bound, and tight */
    double worst_low = 0.0, worst_high = 0.0;
    /* beyond 32 bits: a cold part of the view, every offset of M = 16 and
     * 24 times L (L + 2) parts (detect.c, choose_around()) */
    static const uint64_t counts[] = {1, 2, 3, 5, 16, 100, 1024, 65535,
                                      131070ull * 2100u * 2102u, 33554430ull * 2100u * 2102u};
    for (uint32_t ci = 0; ci < sizeof counts / sizeof counts[0]; ci++) {
        for (uint32_t L = 8; L <= 600u; L += 11u) {
            for (uint32_t e = 0; 2u * e < L; e += 1u + L / 30u) {
                double top = -1e300, acc = 0.0;
                for (uint32_t i = 0; i <= e; i++) {
                    const double v = (lgamma(L + 1.0) - lgamma(i + 1.0) - lgamma(L - i + 1.0)) /
                                     log(2.0);
                    if (v > top) {
                        acc = acc * exp2(top - v) + 1.0;
                        top = v;
                    } else {
                        acc += exp2(v - top);
                    }
                }
                double exact = log2((double)counts[ci]) + top + log2(acc) - (double)L;
                if (exact > 0.0)
                    exact = 0.0;
                const double got = det_false_log2_cand_q16(counts[ci], L, e) / Q16D;
                if (exact - got > worst_low)
                    worst_low = exact - got;
                if (got - exact > worst_high)
                    worst_high = got - exact;
            }
        }
    }
    printf("  bound with a candidate count against the exact sum: %.2g bit low, %.2g high\n",
           worst_low, worst_high);
    assert_true(worst_low < 1e-9);
    assert_true(worst_high < 2e-3);
    assert_int_equal(det_false_log2_cand_q16(0, 40, 0), det_false_log2_cand_q16(1, 40, 0));
    /* 32 clean bits, 16 candidates: 4 - 32 */
    assert_true(abs(det_false_log2_cand_q16(16, 32, 0) + 28 * 65536) <= 2);
}

/* --- bad priors, the workspace ------------------------------------------ */

static void test_bad_priors(void **state)
{
    (void)state;
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &seq16);
    plim_det_result_t r;
    const uint16_t *p = golden[0];
    const uint32_t n = golden_n[0];
    const plim_det_prior_t good = window(100.0, 104.0, 0, 6.3);
    plim_det_prior_t bad;
    bad = good;
    bad.lo_q16 = bad.hi_q16 + 1;
    assert_int_equal(plim_det_run_prior(&cfg, &bad, p, n, work, sizeof work, &r), PLIM_E_CONFIG);
    assert_int_equal(r.valid, 0);
    bad = good;
    bad.lo_q16 = -1;
    assert_int_equal(plim_det_run_prior(&cfg, &bad, p, n, work, sizeof work, &r), PLIM_E_CONFIG);
    bad = good;
    bad.hi_q16 = 65535 * (int64_t)65536;
    assert_int_equal(plim_det_run_prior(&cfg, &bad, p, n, work, sizeof work, &r), PLIM_E_CONFIG);
    bad.hi_q16 -= 1;
    assert_int_equal(plim_det_run_prior(&cfg, &bad, p, n, work, sizeof work, &r), PLIM_OK);
    bad = good;
    bad.reverse = 2;
    assert_int_equal(plim_det_run_prior(&cfg, &bad, p, n, work, sizeof work, &r), PLIM_E_CONFIG);
    bad = good;
    bad.ppb_q16 = 65535;
    assert_int_equal(plim_det_run_prior(&cfg, &bad, p, n, work, sizeof work, &r), PLIM_E_CONFIG);
    bad.ppb_q16 = 64u * 65536u + 1u;
    assert_int_equal(plim_det_run_prior(&cfg, &bad, p, n, work, sizeof work, &r), PLIM_E_CONFIG);
    /* a range of a period or more: anywhere, whatever its ends */
    bad = good;
    bad.lo_q16 = -((int64_t)1 << 40);
    bad.hi_q16 = (int64_t)1 << 40;
    assert_int_equal(plim_det_run_prior(&cfg, &bad, p, n, work, sizeof work, &r), PLIM_OK);
    assert_int_equal(r.candidates, 65535);
    bad.lo_q16 = INT64_MIN;
    bad.hi_q16 = INT64_MAX;
    assert_int_equal(plim_det_run_prior(&cfg, &bad, p, n, work, sizeof work, &r), PLIM_OK);
    assert_int_equal(plim_det_run_prior(&cfg, &good, NULL, n, work, sizeof work, &r), PLIM_E_NULL);
    assert_int_equal(plim_det_run_prior(&cfg, &good, p, n, work, sizeof work, NULL), PLIM_E_NULL);
    assert_int_equal(plim_det_run_prior(&cfg, &good, p, 100, work, sizeof work, &r), PLIM_E_LENGTH);
    assert_int_equal(r.tracked, 1);
    /* nothing written past the workspace */
    static uint8_t buf[PLIM_DET_WORK_BYTES(1024) + 64];
    memset(buf, 0xA5, sizeof buf);
    uint8_t *w = buf + (8u - ((uintptr_t)buf & 7u)) % 8u;
    const size_t need = plim_det_work_bytes(n);
    const plim_det_prior_t around = window(golden_pos[0] - 2.0, golden_pos[0] + 2.0, 0, 0.0);
    assert_int_equal(plim_det_run_prior(&cfg, &around, p, n, w, need, &r), PLIM_OK);
    assert_int_equal(r.valid, 1);
    for (size_t i = need; i < need + 32u; i++)
        assert_int_equal(w[i], 0xA5);
}

/* --- the fast path (plim_det_run_fast, fast.c) -------------------------- */

typedef struct view {
    const uint16_t *p;
    uint32_t n;
    double pos, ppb;
    int rev;
} view_t;

/* The golden views and the track cases, as one list. */
static int views(view_t *v, int cap)
{
    int m = 0;
    for (int k = 0; k < ngolden && m < cap; k++)
        if (golden_valid[k])
            v[m++] = (view_t){golden[k], golden_n[k], golden_pos[k], golden_ppb[k], golden_rev[k]};
    for (int k = 0; k < ncases && m < cap; k++)
        v[m++] = (view_t){cases[k].p, cases[k].n, cases[k].position, cases[k].ppb, cases[k].reverse};
    return m;
}

/* The grid of a view read against truth +- 2 bits; 0 when not valid. */
static int grid_of(const plim_det_config_t *cfg, const view_t *v, plim_det_grid_t *g)
{
    plim_det_result_t r;
    const plim_det_prior_t pr = window(v->pos - 2.0, v->pos + 2.0, v->rev, v->ppb);
    if (pr.lo_q16 < 0 || pr.hi_q16 >= (int64_t)(65535.0 * Q16D))
        return 0;
    memset(g, 0, sizeof *g);
    assert_int_equal(plim_det_run_grid(cfg, &pr, v->p, v->n, work, sizeof work, &r, g), PLIM_OK);
    return r.valid;
}

/* The pixels per bit of the reading grid_of() keeps the grid of (Q16). */
static uint32_t g_ppb(const plim_det_config_t *cfg, const plim_det_prior_t *pr, const view_t *v)
{
    plim_det_result_t r;
    assert_int_equal(plim_det_run_prior(cfg, pr, v->p, v->n, work, sizeof work, &r), PLIM_OK);
    return r.ppb_q16;
}

static int fast(const plim_det_config_t *cfg, const plim_det_prior_t *pr,
                const plim_det_grid_t *g, double pred, const view_t *v, plim_det_result_t *r)
{
    plim_det_grid_t next;
    const int64_t q = (int64_t)floor(pred * Q16D);
    return plim_det_run_fast(cfg, pr, g, q, v->p, v->n, work, sizeof work, r, &next);
}

/* A view read again from its own grid: valid, right, within the rules;
 * windows away from the truth (the tape elsewhere), the other direction, a
 * grid of another length: never valid. */
static void test_fast_path(void **state)
{
    (void)state;
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &seq16);
    static view_t v[MAX_CASES + 16];
    const int m = views(v, MAX_CASES + 16);
    int tried = 0, valid = 0, wrong_tried = 0;
    for (int k = 0; k < m; k++) {
        plim_det_grid_t g;
        if (!grid_of(&cfg, &v[k], &g))
            continue;
        tried++;
        plim_det_result_t r;
        const plim_det_prior_t pr = window(v[k].pos - 2.0, v[k].pos + 2.0, v[k].rev, v[k].ppb);
        assert_int_equal(fast(&cfg, &pr, &g, v[k].pos, &v[k], &r), PLIM_OK);
        assert_int_equal(r.tracked, 1);
        if (r.valid) {
            valid++;
            check_valid(&cfg, &pr, &r, "fast path");
            if (fabs(wrap((double)r.position_q16 / Q16D - v[k].pos)) > 0.05)
                fail_msg("view %d: fast reading %.4f, truth %.4f", k,
                         (double)r.position_q16 / Q16D, v[k].pos);
        }
        /* the tape elsewhere: windows of 5 offsets 6..400 bits away */
        for (double off = 6.0; off < 401.0; off *= 1.9) {
            for (int sgn = -1; sgn <= 1; sgn += 2) {
                const double c = v[k].pos + sgn * off;
                if (c < 3.0 || c > 65530.0)
                    continue;
                const plim_det_prior_t w = window(c - 2.0, c + 2.0, v[k].rev, v[k].ppb);
                assert_int_equal(fast(&cfg, &w, &g, c, &v[k], &r), PLIM_OK);
                if (r.valid)
                    fail_msg("view %d: fast reading valid %.1f bits away", k, sgn * off);
                wrong_tried++;
            }
        }
        /* the other direction: the grid's is not the window's */
        const plim_det_prior_t o = window(v[k].pos - 2.0, v[k].pos + 2.0, !v[k].rev, v[k].ppb);
        assert_int_equal(fast(&cfg, &o, &g, v[k].pos, &v[k], &r), PLIM_OK);
        assert_false(r.valid);
        /* a profile of another length than the grid's */
        if (v[k].n >= PLIM_DET_MIN_SAMPLES + 2u) {
            view_t shorter = v[k];
            shorter.n = v[k].n - 2u;
            assert_int_equal(fast(&cfg, &pr, &g, v[k].pos, &shorter, &r), PLIM_OK);
            assert_false(r.valid);
        }
    }
    printf("  fast path: %d of %d views valid from their own grid, %d wrong windows none valid\n",
           valid, tried, wrong_tried);
    assert_true(tried >= 20);
    assert_true(valid * 10 >= tried * 9);
    assert_true(wrong_tried >= 200);
    plim_det_result_t r;
    plim_det_prior_t pr = window(100.0, 104.0, 0, 0.0);
    assert_int_equal(plim_det_run_fast(&cfg, &pr, NULL, 0, v[0].p, v[0].n, work, sizeof work, &r,
                                       NULL),
                     PLIM_E_NULL);
    plim_det_grid_t none;
    memset(&none, 0, sizeof none);
    assert_int_equal(fast(&cfg, &pr, &none, 102.0, &v[0], &r), PLIM_OK);
    assert_false(r.valid);
}

/* The fast attempt is one more decode of the view: its bound must be
 * 2^DET_RETRY_LOG2 smaller than the limit. A limit 2 bits above its bound:
 * not valid (the tracked pipeline, first decode, reads it); 5 bits: valid. */
static void test_fast_bound_stricter(void **state)
{
    (void)state;
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &seq16);
    static view_t v[MAX_CASES + 16];
    const int m = views(v, MAX_CASES + 16);
    int checked = 0;
    for (int k = 0; k < m; k++) {
        plim_det_grid_t g;
        if (!grid_of(&cfg, &v[k], &g))
            continue;
        plim_det_result_t r, r2;
        const plim_det_prior_t pr = window(v[k].pos - 2.0, v[k].pos + 2.0, v[k].rev, v[k].ppb);
        assert_int_equal(fast(&cfg, &pr, &g, v[k].pos, &v[k], &r), PLIM_OK);
        if (!r.valid || r.false_log2_q16 > -8 * 65536)
            continue;
        plim_det_config_t tight = cfg;
        tight.max_false_log2_q16 = r.false_log2_q16 + 2 * 65536;
        assert_int_equal(fast(&tight, &pr, &g, v[k].pos, &v[k], &r2), PLIM_OK);
        assert_false(r2.valid);
        assert_int_equal(r2.status, PLIM_DET_NOT_FOUND);
        tight.max_false_log2_q16 = r.false_log2_q16 + 5 * 65536;
        assert_int_equal(fast(&tight, &pr, &g, v[k].pos, &v[k], &r2), PLIM_OK);
        assert_true(r2.valid);
        checked++;
    }
    assert_true(checked >= 10);
}

/* A prediction half a bit off, inside the window: not valid, or right. */
static void test_fast_half_bit_off(void **state)
{
    (void)state;
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &seq16);
    static view_t v[MAX_CASES + 16];
    const int m = views(v, MAX_CASES + 16);
    int tried = 0, valid = 0;
    for (int k = 0; k < m; k++) {
        plim_det_grid_t g;
        if (!grid_of(&cfg, &v[k], &g))
            continue;
        for (double off = 0.35; off < 0.66; off += 0.15) {
            plim_det_result_t r;
            const plim_det_prior_t pr = window(v[k].pos - 2.0, v[k].pos + 2.0, v[k].rev, v[k].ppb);
            assert_int_equal(fast(&cfg, &pr, &g, v[k].pos + off, &v[k], &r), PLIM_OK);
            tried++;
            if (!r.valid)
                continue;
            valid++;
            if (fabs(wrap((double)r.position_q16 / Q16D - v[k].pos)) > 0.05)
                fail_msg("view %d, prediction %.2f bit off: reading %.4f, truth %.4f", k, off,
                         (double)r.position_q16 / Q16D, v[k].pos);
        }
    }
    printf("  fast path, prediction 0.35..0.65 bit off: %d of %d valid, all right\n", valid, tried);
    assert_true(tried >= 60);
}

/* det_cluster_mask(), which det_refine()'s and the fast path's choice of
 * transitions uses (det_wanted_mask()): a cell read the other colour (not
 * erased) is in a cluster, and so is every cell between two of them at
 * most 6 apart; an erased cell starts none. */
static void test_cluster_mask(void **state)
{
    (void)state;
    enum { L = 200 };
    uint32_t pred[(L + 31) / 32] = {0}, bits[(L + 31) / 32] = {0}, erased[(L + 31) / 32] = {0};
    uint32_t x = 12345u;
    for (uint32_t i = 0; i < L; i++) {
        x = x * 1103515245u + 12345u;
        if ((x >> 16) & 1u)
            pred[i >> 5] |= 1u << (i & 31u);
    }
    memcpy(bits, pred, sizeof bits);
    /* bad cells: a pair 6 apart (10, 16: a cluster), 7 apart (30, 37: two
     * single cells), a run across a word boundary (62, 64, 66), a lone one
     * at the end; erased cells 100 and 104 between bad ones 98 and 106 (8
     * apart: no cluster), an erased cell 120 next to a bad one 123 */
    const uint32_t bad[] = {10, 16, 30, 37, 62, 64, 66, 98, 106, 123, 199};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++)
        bits[bad[k] >> 5] ^= 1u << (bad[k] & 31u);
    const uint32_t er[] = {100, 104, 120};
    for (size_t k = 0; k < sizeof er / sizeof er[0]; k++) {
        erased[er[k] >> 5] |= 1u << (er[k] & 31u);
        bits[er[k] >> 5] ^= 1u << (er[k] & 31u); /* read wrong, but erased */
    }
    det_ctx_t c;
    memset(&c, 0, sizeof c);
    c.ncells = L;
    c.bits = bits;
    c.erased = erased;
    uint32_t mask[DET_VIEW_WORDS];
    det_cluster_mask(&c, pred, mask);
    uint32_t in = 0;
    for (uint32_t i = 0; i < L; i++) {
        int want = 0;
        for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
            if (bad[k] == i)
                want = 1;
            for (size_t m = 0; m < sizeof bad / sizeof bad[0]; m++)
                if (bad[k] < i && i < bad[m] && bad[m] - bad[k] <= 6u)
                    want = 1;
        }
        const int got = (int)((mask[i >> 5] >> (i & 31u)) & 1u);
        if (got != want)
            fail_msg("cell %u: in a cluster %d, want %d", i, got, want);
        in += (uint32_t)got;
    }
    /* 10..16 (7), 30, 37, 62..66 (5), 98, 106, 123, 199 */
    assert_int_equal(in, 7u + 2u + 5u + 4u);
}

/* --- a part of the view ---------------------------------------------------
 * A stretch whose bits are not the track's beside the tape's own code: the
 * profile's colours inverted over part of each view (its transitions stay
 * where they were, every cell there disagrees). Over one end of the view
 * (a third of it) the tracked decode reads the rest (choose_part(),
 * detect.c): valid, within TOL_BITS, fewer bits than the view holds, and
 * the bound counting the window's offsets times 2 L parts. Over the middle
 * (the reference point inside it) no part may be read: never valid. */

/* The lowest and highest sample of p[0..n). */
static void level_range(const uint16_t *p, uint32_t n, uint16_t *lo, uint16_t *hi)
{
    *lo = UINT16_MAX;
    *hi = 0;
    for (uint32_t i = 0; i < n; i++) {
        *lo = p[i] < *lo ? p[i] : *lo;
        *hi = p[i] > *hi ? p[i] : *hi;
    }
}

static void invert(uint16_t *p, uint32_t n, uint32_t a, uint32_t b)
{
    uint16_t lo, hi;
    level_range(p, n, &lo, &hi);
    for (uint32_t i = a; i < b; i++)
        p[i] = (uint16_t)(lo + hi - p[i]);
}

/* Tracked (cold == 0, the window around the truth) or cold (no prior: a
 * part of the view is read there too, detect.c, part_look() after a cold
 * decode, its bound counting every offset of both directions times the
 * parts). */
static void part_of_view(int cold)
{
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &seq16);
    static uint16_t p[PLIM_DET_MAX_SAMPLES];
    plim_det_result_t whole, t;
    int tried = 0, valid = 0;
    for (int k = 0; k < ncases; k++) {
        const tcase_t *g = &cases[k];
        if (strcmp(g->kind, "view") != 0)
            continue;
        const plim_det_prior_t pr = window(g->position - 2.0, g->position + 2.0, g->reverse,
                                           g->ppb);
        const plim_det_prior_t *pp = cold ? NULL : &pr;
        run(&cfg, pp, g->p, g->n, &whole);
        /* views of 64 bits or more: two thirds of them hold min_bits and more */
        if (!whole.valid || whole.bits < 64u)
            continue;
        for (int end = 0; end < 2; end++) {
            memcpy(p, g->p, g->n * sizeof p[0]);
            if (end == 0)
                invert(p, g->n, 0, g->n / 3u);
            else
                invert(p, g->n, g->n - g->n / 3u, g->n);
            run(&cfg, pp, p, g->n, &t);
            tried++;
            if (!t.valid)
                continue;
            valid++;
            check_valid(&cfg, pp, &t, g->name);
            const double e = wrap((double)t.position_q16 / Q16D - g->position);
            if (fabs(e) > TOL_BITS)
                fail_msg("%s, end %d, cold %d: %.3f bit off", g->name, end, cold, e);
            const uint32_t base = cold ? 2u * 65535u : 5u;
            if (t.bits >= whole.bits || t.candidates <= base)
                fail_msg("%s, end %d, cold %d: %u of %u bits, %u candidates: not a part", g->name,
                         end, cold, t.bits, whole.bits, t.candidates);
            assert_true(t.candidates == UINT32_MAX || t.candidates % base == 0u);
            if (cold) {
                /* a prefix or a suffix read cold counts 4 L parts (half the
                 * limit; choose_around()'s intervals the other half), an
                 * interval L (L + 2): either way a multiple of 4 when L is
                 * even, of 4 or L + 2 odd when not; 2 L (tracked) fails for
                 * odd L */
                const uint32_t parts = t.candidates / base;
                uint32_t L = 1;
                while (L * (L + 2u) < parts)
                    L++;
                if (parts % 4u != 0u && L * (L + 2u) != parts)
                    fail_msg("%s, end %d: %u parts counted cold", g->name, end, parts);
                continue;
            }
            /* a part's grid models that part alone: the caller's is left
             * as it was (no fast path from it) */
            plim_det_grid_t grid, before;
            memset(&grid, 0xA5, sizeof grid);
            before = grid;
            plim_det_result_t tg;
            assert_int_equal(plim_det_run_grid(&cfg, &pr, p, g->n, work, sizeof work, &tg, &grid),
                             PLIM_OK);
            assert_true(same(&tg, &t));
            if (memcmp(&grid, &before, sizeof grid) != 0)
                fail_msg("%s, end %d: a part's grid kept", g->name, end);
        }
        /* the middle third: the reference point among the inverted cells */
        memcpy(p, g->p, g->n * sizeof p[0]);
        invert(p, g->n, g->n / 3u, g->n - g->n / 3u);
        run(&cfg, pp, p, g->n, &t);
        if (t.valid)
            fail_msg("%s, cold %d: valid with the middle third inverted (%.3f bit off)", g->name,
                     cold, wrap((double)t.position_q16 / Q16D - g->position));
    }
    printf("  views with an inverted end, %s: %d of %d valid\n", cold ? "cold" : "tracked", valid,
           tried);
    /* the views where a third of the cells, inverted, leaves the rest
     * readable. Cold, the bound counts 2 (2^16 - 1) offsets where a track
     * counts 5: 14.7 bits more to clear, which the smaller views lack */
    if (tried < 10 || (cold ? valid * 2 < tried : valid * 4 < tried * 3))
        fail_msg("%d of %d views with an inverted end valid (cold %d)", valid, tried, cold);
}

/* The fast path's own part of the view and blanks (fast.c, det_choose_part() without the reference point,
 * read_bits()), on views of 64 bits or more that it reads whole from their
 * own grid:
 *  - one end inverted (a stretch that is not this code): valid from the
 *    other end alone, right, fewer bits, the bound over the window's 5
 *    offsets times the 2 L parts, the scale of the grid it started from
 *    (b kept: a part's transitions lie to one side), and the next
 *    frame's grid the last one (a part's line models the part); the third
 *    case inverts all but the last 9/16 of the view, so that the part's
 *    transitions all lie to one side of the reference point;
 *  - a flat stretch in the middle (a joint's surface, a quarter of the
 *    view, read as black): valid, right, its cells not counted as bits;
 *    without the blank rule they disagree with the code in about half
 *    their cells, and no prefix or suffix holds the rest. */
static void flat(uint16_t *p, uint32_t n, uint32_t a, uint32_t b)
{
    uint16_t lo, hi;
    level_range(p, n, &lo, &hi);
    for (uint32_t i = a; i < b; i++)
        p[i] = (uint16_t)(lo + (hi - lo) / 4u + (i & 1u));
}

static void test_fast_part_and_blank(void **state)
{
    (void)state;
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &seq16);
    static view_t v[MAX_CASES + 16];
    static uint16_t p[PLIM_DET_MAX_SAMPLES];
    const int m = views(v, MAX_CASES + 16);
    int tried = 0, valid = 0, btried = 0, bvalid = 0, across = 0, moved = 0;
    for (int k = 0; k < m; k++) {
        plim_det_grid_t g;
        if (!grid_of(&cfg, &v[k], &g))
            continue;
        const plim_det_prior_t pr = window(v[k].pos - 2.0, v[k].pos + 2.0, v[k].rev, v[k].ppb);
        plim_det_result_t whole, r;
        assert_int_equal(fast(&cfg, &pr, &g, v[k].pos, &v[k], &whole), PLIM_OK);
        if (!whole.valid || whole.bits < 64u || whole.bits > 320u)
            continue;
        view_t t = v[k];
        t.p = p;
        /* the reference point inside an inverted stretch (9/16 of the view
         * from one end): code that says another thing there, never read
         * across by the fast path (a cold decode reads that code) */
        memcpy(p, v[k].p, v[k].n * sizeof p[0]);
        invert(p, v[k].n, 0, v[k].n / 2u + v[k].n / 16u);
        assert_int_equal(fast(&cfg, &pr, &g, v[k].pos, &t, &r), PLIM_OK);
        if (r.valid)
            fail_msg("view %d: read across code that says another thing (%.3f bit off)", k,
                     wrap((double)r.position_q16 / Q16D - v[k].pos));
        across++;
        for (int end = 0; end < 3; end++) {
            memcpy(p, v[k].p, v[k].n * sizeof p[0]);
            if (end == 0)
                invert(p, v[k].n, 0, v[k].n / 4u);
            else if (end == 1)
                invert(p, v[k].n, v[k].n - v[k].n / 4u, v[k].n);
            else
                invert(p, v[k].n, 0, v[k].n / 2u - v[k].n / 16u);
            plim_det_grid_t next;
            memset(&next, 0x5A, sizeof next);
            const int64_t q = (int64_t)floor(v[k].pos * Q16D);
            assert_int_equal(plim_det_run_fast(&cfg, &pr, &g, q, p, v[k].n, work, sizeof work, &r,
                                               &next),
                             PLIM_OK);
            tried++;
            if (!r.valid)
                continue;
            valid++;
            check_valid(&cfg, &pr, &r, "fast part");
            const double e = wrap((double)r.position_q16 / Q16D - v[k].pos);
            if (fabs(e) > 0.05)
                fail_msg("view %d, end %d: fast part %.4f bit off", k, end, e);
            if (r.bits >= whole.bits || r.candidates % 5u != 0u || r.candidates / 5u < 2u * r.bits)
                fail_msg("view %d, end %d: %u of %u bits, %u candidates: not a part", k, end,
                         r.bits, whole.bits, r.candidates);
            if (r.ppb_q16 != g_ppb(&cfg, &pr, &v[k]))
                fail_msg("view %d, end %d: the part's scale %.5f, the grid's %.5f", k, end,
                         r.ppb_q16 / Q16D, g_ppb(&cfg, &pr, &v[k]) / Q16D);
            if (memcmp(&next, &g, sizeof g) != 0)
                fail_msg("view %d, end %d: a part's grid kept", k, end);
        }
        /* a blank over all but 10 bits at either end: fewer bits of code
         * than min_bits */
        memcpy(p, v[k].p, v[k].n * sizeof p[0]);
        const uint32_t keep = (uint32_t)(10.0 * v[k].ppb);
        flat(p, v[k].n, keep, v[k].n - keep);
        assert_int_equal(fast(&cfg, &pr, &g, v[k].pos, &t, &r), PLIM_OK);
        if (r.status != PLIM_DET_FEW_BITS)
            fail_msg("view %d: %u bits of code beside a blank, status %d", k, r.bits, r.status);
        memcpy(p, v[k].p, v[k].n * sizeof p[0]);
        const uint32_t a = (v[k].n * 3u) / 8u, b = (v[k].n * 5u) / 8u;
        flat(p, v[k].n, a, b);
        assert_int_equal(fast(&cfg, &pr, &g, v[k].pos, &t, &r), PLIM_OK);
        btried++;
        if (!r.valid)
            continue;
        bvalid++;
        check_valid(&cfg, &pr, &r, "fast blank");
        const double e = wrap((double)r.position_q16 / Q16D - v[k].pos);
        if (fabs(e) > 0.05)
            fail_msg("view %d: across a blank %.4f bit off", k, e);
        if (r.bits + 17u > whole.bits)
            fail_msg("view %d: %u of %u bits across a blank", k, r.bits, whole.bits);
        /* the blank's cells left out, not erased as well; the scale kept */
        if (r.erased > whole.erased + 2u || r.ppb_q16 != g_ppb(&cfg, &pr, &v[k]))
            fail_msg("view %d: across a blank %u erased (%u whole), scale %.5f", k, r.erased,
                     whole.erased, r.ppb_q16 / Q16D);
        /* a prediction 0.1 bit off: the grid moves, the cells are read
         * again on it, the blank's still left out */
        assert_int_equal(fast(&cfg, &pr, &g, v[k].pos + 0.1, &t, &r), PLIM_OK);
        if (r.valid) {
            moved++;
            if (fabs(wrap((double)r.position_q16 / Q16D - v[k].pos)) > 0.05)
                fail_msg("view %d: across a blank, predicted 0.1 bit off: %.4f bit off", k,
                         wrap((double)r.position_q16 / Q16D - v[k].pos));
        }
    }
    printf("  fast path: %d of %d views with an inverted end valid, %d of %d across a blank "
           "(%d with the prediction 0.1 bit off), none of %d across code\n",
           valid, tried, bvalid, btried, moved, across);
    if (tried < 10 || valid * 4 < tried * 3 || btried < 5 || bvalid * 4 < btried * 3 ||
        moved * 4 < btried * 3)
        fail_msg("%d of %d parts, %d (%d) of %d blanks valid", valid, tried, bvalid, moved, btried);
}

/* det_fast_line(): the line through transitions at r (Q14 in egi) with y
 * (bits Q16 in epos); with b kept, a = mean(y - b r) and the leverage of
 * r = 0 that of the free line (1 / n + mean(r)^2 / crr: transitions to one
 * side of r = 0 carry b's error there), not 1 / n. */
static void test_fast_line(void **state)
{
    (void)state;
    det_ctx_t c;
    memset(&c, 0, sizeof c);
    static int32_t epos[16];
    static int16_t egi[16];
    static uint8_t eflag[16];
    static int8_t eamp[16];
    c.epos = epos;
    c.egi = egi;
    c.eflag = eflag;
    c.eamp = eamp;
    c.ne = 10;
    double sr = 0, srr = 0;
    for (uint32_t j = 0; j < c.ne; j++) {
        const double r = 0.2 + 0.07 * j; /* one side of r = 0 */
        egi[j] = (int16_t)lround(r * 16384.0);
        const double rq = egi[j] / 16384.0;
        epos[j] = (int32_t)lround((0.1 + 0.02 * rq + ((j & 1u) ? 0.003 : -0.003)) * Q16D);
        eamp[j] = (int8_t)((j & 1u) ? 1 : -1);
        sr += rq;
        srr += rq * rq;
    }
    const double n = c.ne, rbar = sr / n, crr = srr - sr * sr / n;
    const double lev = 1.0 / n + rbar * rbar / crr;
    int64_t a, b, lev_free, lev_kept;
    uint32_t used;
    assert_int_equal(det_fast_line(&c, 0, &a, &b, &used, &lev_free, 0), 1);
    assert_int_equal(used, 10);
    assert_true(fabs((double)lev_free / 16777216.0 - lev) < 1e-3 * lev);
    assert_true(fabs((double)b / Q16D - 0.02) < 0.01);
    const int64_t kept = (int64_t)(0.05 * Q16D);
    b = kept;
    assert_int_equal(det_fast_line(&c, 0, &a, &b, &used, &lev_kept, 1), 1);
    assert_int_equal(b, kept);
    assert_int_equal(lev_kept, lev_free);
    double sa = 0;
    for (uint32_t j = 0; j < c.ne; j++)
        sa += epos[j] / Q16D - ((double)kept / Q16D) * (egi[j] * 4 / Q16D);
    assert_true(fabs((double)a / Q16D - sa / n) < 2e-4);
    /* fewer than 8 transitions: no line */
    eflag[0] = eflag[1] = eflag[2] = DET_EDGE_DROP;
    assert_int_equal(det_fast_line(&c, 0, &a, &b, &used, &lev_kept, 1), 0);
}

static void test_part_of_view(void **state)
{
    (void)state;
    part_of_view(0);
}

static void test_part_of_view_cold(void **state)
{
    (void)state;
    part_of_view(1);
}

/* --- sigma's formula (detect.c, det_sigma_q16()) ------------------------
 * sigma^2 = (A sqrt(v0 + x) (1 + C f^2) (1 + P max(0, p0 - ppb)))^2 (1 + D / nu) + B^2
 * against the same in double, term by term: each case differs from the
 * first in one input, so that a term left out or changed shows. */

static double sigma_model(const det_fit_t *f, uint32_t errors, uint32_t bits, double ppb,
                          double extra, uint32_t a_q8)
{
    const double v0 = (double)det_fit_var0_q32(f) / 4294967296.0;
    const double fr = (double)errors / (double)(bits ? bits : 1u);
    /* the constants as the firmware holds them: A = a_q8 / 256, P in Q16 */
    const double A = a_q8 / 256.0, P = 13107.0 / Q16D;
    double s = A * sqrt(v0 + extra);
    s *= 1.0 + 150.0 * fr * fr;
    s *= 1.0 + P * (ppb < 3.5 ? 3.5 - ppb : 0.0);
    const double nu = f->used > f->terms ? (double)(f->used - f->terms) : 1.0;
    const double b = 39.0 / Q16D;
    return sqrt(s * s * (1.0 + 4.0 / nu) + b * b);
}

static void test_sigma_formula(void **state)
{
    (void)state;
    struct {
        uint32_t used, terms;
        double rms, lev, ppb, extra;
        uint32_t errors, bits;
    } k[] = {
        {40, 5, 0.02, 0.05, 6.0, 0.0, 0, 100},  /* the fit alone */
        {40, 5, 0.10, 0.05, 6.0, 0.0, 0, 100},  /* a larger residual */
        {40, 5, 0.02, 0.05, 6.0, 0.0, 8, 100},  /* errors */
        {40, 5, 0.02, 0.05, 2.5, 0.0, 0, 100},  /* under p0 pixels per bit */
        {40, 5, 0.02, 0.05, 6.0, 1e-4, 0, 100}, /* carried variance (the fast path) */
        {12, 2, 0.02, 0.20, 6.0, 1e-4, 0, 100}, /* the fast path's line */
        {7, 5, 0.02, 0.05, 6.0, 0.0, 0, 100},   /* few degrees of freedom */
    };
    double first = 0.0;
    for (size_t i = 0; i < sizeof k / sizeof k[0]; i++) {
        det_fit_t f;
        memset(&f, 0, sizeof f);
        f.used = k[i].used;
        f.terms = k[i].terms;
        f.rms_q16 = (int64_t)(k[i].rms * Q16D);
        f.lev0 = (int64_t)(k[i].lev * 16777216.0);
        const uint32_t ppb = (uint32_t)(k[i].ppb * Q16D);
        const uint64_t x = (uint64_t)(k[i].extra * 4294967296.0);
        /* the fast path's A where a variance is carried, a full reading's elsewhere */
        const uint32_t a = x != 0u ? DET_SIGMA_A_FAST_Q8 : DET_SIGMA_A_FULL_Q8;
        const double got = det_sigma_q16(&f, k[i].errors, k[i].bits, ppb, x, a) / Q16D;
        const double want = sigma_model(&f, k[i].errors, k[i].bits, ppb / Q16D,
                                        (double)x / 4294967296.0, a);
        if (fabs(got - want) > 2e-4 * want + 3.0 / Q16D)
            fail_msg("case %zu: sigma %.6f bit, the formula %.6f", i, got, want);
        if (i == 0)
            first = got;
        else if (fabs(got - first) < 0.05 * first)
            fail_msg("case %zu: sigma %.6f bit, hardly the first case's %.6f", i, got, first);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_null_prior_is_cold),
        cmocka_unit_test(test_window_around_truth),
        cmocka_unit_test(test_small_dirty_views),
        cmocka_unit_test(test_wrong_windows),
        cmocka_unit_test(test_rules),
        cmocka_unit_test(test_large_ranges),
        cmocka_unit_test(test_pitch_hint),
        cmocka_unit_test(test_bound_candidates),
        cmocka_unit_test(test_bad_priors),
        cmocka_unit_test(test_fast_path),
        cmocka_unit_test(test_fast_bound_stricter),
        cmocka_unit_test(test_fast_half_bit_off),
        cmocka_unit_test(test_fast_part_and_blank),
        cmocka_unit_test(test_fast_line),
        cmocka_unit_test(test_cluster_mask),
        cmocka_unit_test(test_part_of_view),
        cmocka_unit_test(test_part_of_view_cold),
        cmocka_unit_test(test_sigma_formula),
    };
    return cmocka_run_group_tests_name("track", tests, load, NULL);
}
