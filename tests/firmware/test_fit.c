/*
 * test_fit.c - the grid model's least-squares fit (grid.c, det_fit_edges()),
 * with cmocka: against a least-squares fit in long double (modified
 * Gram-Schmidt on the edges' own r), on seeded edge sets over the whole
 * view and over parts of it, every model degree the detector fits.
 *
 *  - the model agrees with the long double fit to 1e-3 bit everywhere over
 *    the edges' interval (at r on the Q16 grid, where det_fit_eval() takes
 *    it): the fit solves the normal equations, not an approximation;
 *  - edges left out (flagged) are left out of the fit;
 *  - a degenerate set (every edge at one position) gives a constant model
 *    or none, never a wild one.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <stdio.h>

#include <cmocka.h>

#include "det_internal.h"

#define MAX_EDGES 1040
#define TOL_BITS 1e-3

static uint64_t rng_state = 1;

static double uniform(void)
{
    rng_state = rng_state * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(rng_state >> 11) / 9007199254740992.0;
}

typedef struct edges {
    int32_t pos[MAX_EDGES];
    int16_t gi[MAX_EDGES];
    uint8_t flag[MAX_EDGES];
    uint32_t n;
    int32_t half;
} edges_t;

/* G at `at` of the least-squares polynomial with `terms` coefficients
 * through the kept edges (r exact from the Q16 positions) */
static double lsq_at(const edges_t *e, uint32_t terms, double at)
{
    static long double q[DET_FIT_TERMS][MAX_EDGES];
    long double rr[DET_FIT_TERMS][DET_FIT_TERMS] = {{0}}, y[DET_FIT_TERMS], c[DET_FIT_TERMS];
    static long double r[MAX_EDGES], v[MAX_EDGES];
    uint32_t m = 0;
    for (uint32_t j = 0; j < e->n; j++) {
        if (e->flag[j] & (DET_EDGE_DROP | DET_EDGE_ASIDE))
            continue;
        r[m] = ((long double)e->pos[j] / 65536.0L - (long double)e->half) / (long double)e->half;
        v[m] = e->gi[j];
        m++;
    }
    for (uint32_t k = 0; k < terms; k++) {
        for (uint32_t j = 0; j < m; j++)
            q[k][j] = powl(r[j], (long double)k);
        for (uint32_t i = 0; i < k; i++) {
            long double d = 0;
            for (uint32_t j = 0; j < m; j++)
                d += q[i][j] * q[k][j];
            rr[i][k] = d;
            for (uint32_t j = 0; j < m; j++)
                q[k][j] -= d * q[i][j];
        }
        long double nn = 0;
        for (uint32_t j = 0; j < m; j++)
            nn += q[k][j] * q[k][j];
        nn = sqrtl(nn);
        rr[k][k] = nn;
        for (uint32_t j = 0; j < m; j++)
            q[k][j] /= nn;
    }
    for (uint32_t k = 0; k < terms; k++) {
        long double d = 0;
        for (uint32_t j = 0; j < m; j++)
            d += q[k][j] * v[j];
        y[k] = d;
    }
    for (uint32_t k = terms; k-- > 0u;) {
        long double s = y[k];
        for (uint32_t i = k + 1u; i < terms; i++)
            s -= rr[k][i] * c[i];
        c[k] = s / rr[k][k];
    }
    long double g = 0;
    for (uint32_t k = terms; k-- > 0u;)
        g = g * (long double)at + c[k];
    return (double)g;
}

/* edges of a tape at ppb pixels per bit with tilt, over [lo, hi] of the
 * view of n samples, some bits apart, noise 0.1 bit; every 7th flagged
 * and moved far off when `flagged` */
static void make_edges(edges_t *e, uint32_t n, double ppb, double lo, double hi, int flagged)
{
    const double half = n / 2.0, tilt = (uniform() - 0.5) * 0.04;
    e->half = (int32_t)(n / 2u);
    e->n = 0;
    for (double u = half + lo * half; u < half + hi * half && e->n < MAX_EDGES;
         u += ppb * (1.0 + (double)(uniform() < 0.5))) {
        const double r = (u - half) / half;
        const double g = (u - half) / ppb * (1.0 + tilt * r) + (uniform() - 0.5) * 0.2;
        const uint32_t j = e->n++;
        e->pos[j] = (int32_t)lround(u * 65536.0);
        e->gi[j] = (int16_t)lround(g);
        e->flag[j] = 0;
        if (flagged && j % 7u == 3u) {
            e->flag[j] = DET_EDGE_DROP;
            e->gi[j] = (int16_t)(e->gi[j] + 40);
        }
    }
}

static void check_fit(edges_t *e, uint32_t terms, double lo, double hi)
{
    det_fit_t f;
    assert_int_equal(det_fit_edges(&f, terms, e->half, e->half * 65536, e->pos, e->gi, e->flag, e->n),
                     PLIM_OK);
    assert_true(f.terms >= 1u && f.terms <= terms);
    for (int k = 0; k <= 16; k++) {
        const double at = round((lo + (hi - lo) * k / 16.0) * 65536.0) / 65536.0;
        const double want = lsq_at(e, f.terms, at);
        const double got = (double)det_fit_eval(&f, (int32_t)lround(at * 65536.0), NULL) / 65536.0;
        if (fabs(got - want) > TOL_BITS)
            fail_msg("n %u, %u terms, r in [%.3f, %.3f]: G(%.4f) = %.6f, least squares %.6f", e->n,
                     f.terms, lo, hi, at, got, want);
    }
}

static void test_fit_whole_view(void **state)
{
    (void)state;
    static edges_t e;
    rng_state = 11;
    for (int t = 0; t < 60; t++) {
        const uint32_t n = 256u << (t % 5), terms = 2u + (uint32_t)(t % 5);
        make_edges(&e, n, 2.5 + 9.5 * uniform(), -0.99, 0.99, t % 2);
        check_fit(&e, terms, -0.95, 0.95);
    }
}

static void test_fit_part_of_view(void **state)
{
    (void)state;
    static edges_t e;
    rng_state = 12;
    for (int t = 0; t < 120; t++) {
        const uint32_t n = 256u << (t % 5), terms = 2u + (uint32_t)(t % 2);
        const double lo = -1.0 + 1.4 * uniform(), hi = lo + 0.1 + (0.95 - lo - 0.1) * uniform();
        make_edges(&e, n, 2.5 + 5.0 * uniform(), lo, hi, t % 3 == 0);
        if (e.n < 12u)
            continue;
        const double r0 = ((double)e.pos[0] / 65536.0 - e.half) / e.half;
        const double r1 = ((double)e.pos[e.n - 1u] / 65536.0 - e.half) / e.half;
        check_fit(&e, terms, r0, r1);
    }
}

static void test_fit_degenerate(void **state)
{
    (void)state;
    static edges_t e;
    e.half = 512;
    e.n = 20;
    for (uint32_t j = 0; j < e.n; j++) {
        e.pos[j] = 600 * 65536;
        e.gi[j] = (int16_t)(j % 2u ? 7 : 8);
        e.flag[j] = 0;
    }
    det_fit_t f;
    const int err = det_fit_edges(&f, 4, e.half, e.half * 65536, e.pos, e.gi, e.flag, e.n);
    if (err == PLIM_OK) {
        assert_int_equal(f.terms, 1);
        const int64_t g = det_fit_eval(&f, 0, NULL);
        assert_true(g > 7 * 65536 && g < 8 * 65536); /* the mean, 7.5 */
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_fit_whole_view),
        cmocka_unit_test(test_fit_part_of_view),
        cmocka_unit_test(test_fit_degenerate),
    };
    return cmocka_run_group_tests_name("fit", tests, NULL, NULL);
}
