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
#include <string.h>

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

/* --- det_fit_edges() against its plain form -------------------------- */

/* The fit as grid.c first wrote it, the plain form of every step: the
 * samples through a function, r = ((u - u0) 2^8 inv) >> 32 in 64 bits,
 * the moments k by k, each product checked against its running bound,
 * the Q24 quotient in two divisions and the divisions by powers of two
 * as divisions. det_fit_edges() must give the same fit, field for field,
 * also when it fails. */
#define PFQ 24
#define PFONE ((int64_t)1 << PFQ)
#define PMOMENTS (2 * DET_FIT_TERMS - 1)

static uint32_t p_msb64(uint64_t x)
{
    uint32_t n = 0;
    while (x >>= 1)
        n++;
    return n;
}

static int64_t p_div_q(int64_t num, int64_t den)
{
    return (num / den) * PFONE + ((num % den) * PFONE) / den;
}

static int64_t p_mul_q_checked(int64_t a, int64_t b, int *ok)
{
    const uint64_t ua = a < 0 ? 0u - (uint64_t)a : (uint64_t)a;
    const uint64_t ub = b < 0 ? 0u - (uint64_t)b : (uint64_t)b;
    if (ua == 0u || ub == 0u)
        return 0;
    if (p_msb64(ua) + p_msb64(ub) >= 62u && ua > (uint64_t)INT64_MAX / ub) {
        *ok = 0;
        return 0;
    }
    return (a * b) >> PFQ;
}

static int64_t p_mul_q_bounded(int64_t a, int64_t b, int64_t lim, int *ok)
{
    const int64_t v = p_mul_q_checked(a, b, ok);
    if (v > lim || v < -lim)
        *ok = 0;
    return *ok ? v : 0;
}

static int64_t p_div_q_checked(int64_t num, int64_t den, int *ok)
{
    const uint64_t un = num < 0 ? 0u - (uint64_t)num : (uint64_t)num;
    if (den <= 0 || (un != 0u && p_msb64(un) >= p_msb64((uint64_t)den) + 37u &&
                     un / (uint64_t)den >= ((uint64_t)1 << 38))) {
        *ok = 0;
        return 0;
    }
    return p_div_q(num, den);
}

static const int8_t p_cheb_pow[DET_FIT_TERMS][DET_FIT_TERMS] = {
    {1, 0, 0, 0, 0, 0},  {0, 1, 0, 0, 0, 0},   {-1, 0, 2, 0, 0, 0},
    {0, -3, 0, 4, 0, 0}, {1, 0, -8, 0, 8, 0}, {0, 5, 0, -20, 0, 16},
};

static int p_to_power_series(det_fit_t *f, int64_t mid, int64_t s)
{
    int ok = 1;
    const uint32_t t = f->terms;
    int64_t b[DET_FIT_TERMS] = {0}, sp = PFONE;
    for (uint32_t i = 0; i < t; i++) {
        int64_t a = 0;
        for (uint32_t k = i; k < t; k++)
            a += f->c[k] * p_cheb_pow[k][i];
        b[i] = p_mul_q_bounded(a, sp, (int64_t)1 << 56, &ok);
        if (i + 1u < t)
            sp = p_mul_q_bounded(sp, s, (int64_t)1 << 56, &ok);
    }
    int64_t m[DET_FIT_TERMS] = {0};
    for (uint32_t i = t; i-- > 0u && ok;) {
        for (uint32_t j = t - 1u; j > 0u; j--)
            m[j] = m[j - 1u] - p_mul_q_bounded(mid, m[j], (int64_t)1 << 56, &ok);
        m[0] = b[i] - p_mul_q_bounded(mid, m[0], (int64_t)1 << 56, &ok);
    }
    for (uint32_t i = 0; i < DET_FIT_TERMS; i++) {
        const int64_t lim = i < 2u ? (int64_t)1 << 35 : (int64_t)1 << 31;
        if (i < t && (m[i] > lim || m[i] < -lim))
            ok = 0;
        f->m[i] = ok && i < t ? m[i] : 0;
    }
    return ok;
}

typedef int (*p_sample_fn)(const void *src, uint32_t j, int64_t *r, int64_t *v, int64_t *w);

static int p_ldl_solve(int64_t L[DET_FIT_TERMS][DET_FIT_TERMS], const int64_t *D, uint32_t t,
                       const int64_t *y, uint32_t shift, int64_t *c)
{
    int ok = 1;
    int64_t z[DET_FIT_TERMS];
    for (uint32_t i = 0; i < t; i++) {
        int64_t v = y[i] / ((int64_t)1 << shift);
        for (uint32_t j = 0; j < i; j++)
            v -= p_mul_q_bounded(L[i][j], z[j], (int64_t)1 << 58, &ok);
        z[i] = v;
    }
    for (uint32_t i = t; i-- > 0u && ok;) {
        int64_t v = p_div_q_checked(z[i], D[i], &ok);
        for (uint32_t k = i + 1u; k < t; k++)
            v -= p_mul_q_bounded(L[k][i], c[k], (int64_t)1 << 58, &ok);
        c[i] = v;
    }
    return ok;
}

static uint32_t p_solve_shift(const int64_t *y, uint32_t t)
{
    uint64_t big = 0;
    for (uint32_t i = 0; i < t; i++)
        big |= y[i] < 0 ? 0u - (uint64_t)y[i] : (uint64_t)y[i];
    const uint32_t msb = big ? p_msb64(big) : 0u;
    return msb >= 36u ? msb - 35u : 0u;
}

static int p_fit_moments(p_sample_fn get, const void *src, uint32_t n, int64_t rlo, int64_t rhi,
                         int64_t mid, int64_t s, uint32_t nm, uint32_t nv, int64_t *mu,
                         int64_t *nu, uint32_t *used)
{
    int64_t r, v, w;
    for (uint32_t k = 0; k < PMOMENTS; k++)
        mu[k] = 0;
    for (uint32_t k = 0; k < DET_FIT_TERMS; k++)
        nu[k] = 0;
    *used = 0;
    for (uint32_t j = 0; j < n; j++) {
        if (!get(src, j, &r, &v, &w))
            continue;
        if (r < rlo || r > rhi)
            return 0;
        (*used)++;
        const int32_t x = (int32_t)(((r - mid) * s) >> PFQ);
        const int32_t wi = (int32_t)w, wv = (int32_t)(w * v);
        int32_t tm = (int32_t)PFONE, tk = x;
        mu[0] += (int64_t)wi * PFONE;
        nu[0] += (int64_t)wv * PFONE;
        for (uint32_t k = 1; k < nm; k++) {
            mu[k] += (int64_t)wi * tk;
            if (k < nv)
                nu[k] += (int64_t)wv * tk;
            const int32_t tn = (int32_t)((((int64_t)x * tk) >> (PFQ - 1)) - tm);
            tm = tk;
            tk = tn;
        }
    }
    return 1;
}

static uint32_t p_fit_samples(det_fit_t *f, uint32_t terms, p_sample_fn get, const void *src,
                              uint32_t n, int64_t rlo, int64_t rhi)
{
    uint32_t used = 0;
    int64_t mu[PMOMENTS], nu[DET_FIT_TERMS];
    const uint32_t nm0 = 2u * terms - 1u;
    for (int pass = 0; pass < 2; pass++) {
        if (pass == 1 || rlo > rhi) {
            int64_t r, v, w;
            rlo = INT64_MAX;
            rhi = INT64_MIN;
            for (uint32_t j = 0; j < n; j++) {
                if (!get(src, j, &r, &v, &w))
                    continue;
                rlo = r < rlo ? r : rlo;
                rhi = r > rhi ? r : rhi;
            }
            if (rlo > rhi)
                return 0;
            pass = 1;
        }
        const int64_t mid = rlo + (rhi - rlo) / 2, hw = rhi - mid;
        const int64_t s = hw >= ((int64_t)1 << 12) ? ((int64_t)1 << 48) / hw : 0;
        if (p_fit_moments(get, src, n, rlo, rhi, mid, s, nm0, terms, mu, nu, &used))
            break;
        if (pass == 1)
            return 0;
    }
    while (terms > 1u && used < 3u * terms)
        terms--;
    if (used < 2u)
        return 0;
    for (uint32_t k = 0; k < DET_FIT_TERMS; k++)
        f->c[k] = 0;
    const int64_t mid = rlo + (rhi - rlo) / 2, hw = rhi - mid;
    const int64_t s = hw >= ((int64_t)1 << 12) ? ((int64_t)1 << 48) / hw : 0;
    int64_t L[DET_FIT_TERMS][DET_FIT_TERMS], E[DET_FIT_TERMS][DET_FIT_TERMS], D[DET_FIT_TERMS];
    int64_t y[DET_FIT_TERMS];
    int ok = 1;
    uint32_t t = 0;
    for (uint32_t i = 0; i < terms; i++) {
        for (uint32_t k = 0; k < i; k++) {
            int64_t e = mu[i + k] + mu[i - k];
            for (uint32_t j = 0; j < k; j++)
                e -= p_mul_q_bounded(E[i][j], L[k][j], (int64_t)1 << 58, &ok);
            E[i][k] = e;
            L[i][k] = ok ? p_div_q_checked(e, D[k], &ok) : 0;
        }
        int64_t d = mu[(size_t)2u * i] + mu[0];
        const int64_t aii = d;
        for (uint32_t j = 0; j < i; j++)
            d -= p_mul_q_bounded(E[i][j], L[i][j], (int64_t)1 << 58, &ok);
        if (!ok || d <= 0 || d < (aii >> 30))
            break;
        L[i][i] = PFONE;
        D[i] = d;
        t = i + 1u;
    }
    if (t == 0u)
        return 0;
    f->terms = t;
    for (uint32_t i = 0; i < t; i++)
        y[i] = 2 * nu[i];
    int64_t c1[DET_FIT_TERMS], cint[DET_FIT_TERMS], y2[DET_FIT_TERMS], c2[DET_FIT_TERMS];
    const uint32_t sh1 = p_solve_shift(y, t);
    if (!p_ldl_solve(L, D, t, y, sh1, c1))
        return 0;
    for (uint32_t i = 0; i < t; i++) {
        const int64_t half = (int64_t)1 << (PFQ - sh1 - 1u);
        cint[i] = (c1[i] + (c1[i] >= 0 ? half : -half)) / ((int64_t)1 << (PFQ - sh1));
        if (cint[i] > ((int64_t)1 << 16) || cint[i] < -((int64_t)1 << 16))
            return 0;
    }
    for (uint32_t i = 0; i < t; i++) {
        int64_t e = y[i];
        for (uint32_t k = 0; k < t; k++)
            e -= (mu[i + k] + mu[i > k ? i - k : k - i]) * cint[k];
        y2[i] = e;
    }
    const uint32_t sh2 = p_solve_shift(y2, t);
    if (sh2 > 20u || !p_ldl_solve(L, D, t, y2, sh2, c2))
        return 0;
    for (uint32_t i = 0; i < t; i++)
        f->c[i] = cint[i] * PFONE + c2[i] * ((int64_t)1 << sh2);
    const int64_t x0 = ((0 - mid) * s) >> PFQ;
    f->lev0 = (int64_t)16 << PFQ;
    if (x0 <= 2 * PFONE && x0 >= -2 * PFONE) {
        int64_t q[DET_FIT_TERMS], tm = PFONE, tk = x0, lev = 0;
        for (uint32_t i = 0; i < t && ok; i++) {
            int64_t e = i == 0u ? PFONE : tk;
            if (i > 0u) {
                const int64_t tn = ((2 * x0 * tk) >> PFQ) - tm;
                tm = tk;
                tk = tn;
            }
            for (uint32_t j = 0; j < i; j++)
                e -= p_mul_q_bounded(L[i][j], q[j], (int64_t)1 << 40, &ok);
            q[i] = e;
            lev += 2 * p_div_q_checked(p_mul_q_bounded(e, e, (int64_t)1 << 50, &ok), D[i], &ok);
        }
        if (ok)
            f->lev0 = lev;
    }
    if (!p_to_power_series(f, mid, s))
        return 0;
    return used;
}

typedef struct p_edge_src {
    const int32_t *pos;
    const int16_t *gi;
    const uint8_t *flag;
    int32_t u0;
    int64_t inv_half;
} p_edge_src_t;

static int64_t p_r24(const p_edge_src_t *e, int32_t u)
{
    return ((((int64_t)u - e->u0) * 256) * e->inv_half) >> 32;
}

static int p_edge_sample(const void *src, uint32_t j, int64_t *r, int64_t *v, int64_t *w)
{
    const p_edge_src_t *e = (const p_edge_src_t *)src;
    if (e->flag[j] & (DET_EDGE_DROP | DET_EDGE_ASIDE))
        return 0;
    *r = p_r24(e, e->pos[j]);
    *v = e->gi[j];
    *w = 1;
    return 1;
}

static int p_fit_edges(det_fit_t *f, uint32_t terms, int32_t half, int32_t u0_q16,
                       const int32_t *pos, const int16_t *gi, const uint8_t *flag, uint32_t ne)
{
    const p_edge_src_t src = {pos, gi, flag, u0_q16, ((int64_t)1 << 32) / half};
    f->half = half;
    uint32_t j0 = 0, j1 = ne;
    while (j0 < ne && (flag[j0] & (DET_EDGE_DROP | DET_EDGE_ASIDE)))
        j0++;
    while (j1 > j0 && (flag[j1 - 1u] & (DET_EDGE_DROP | DET_EDGE_ASIDE)))
        j1--;
    const int64_t rlo = j0 < j1 ? p_r24(&src, pos[j0]) : 1;
    const int64_t rhi = j0 < j1 ? p_r24(&src, pos[j1 - 1u]) : 0;
    f->used = p_fit_samples(f, terms, p_edge_sample, &src, ne, rlo, rhi);
    if (f->used == 0u)
        return PLIM_E_COUNT;
    uint64_t ss = 0;
    for (uint32_t j = 0; j < ne; j++) {
        if (flag[j] & (DET_EDGE_DROP | DET_EDGE_ASIDE))
            continue;
        const int32_t r = (int32_t)(p_r24(&src, pos[j]) >> (PFQ - 16));
        int64_t e = det_fit_eval(f, r, NULL) - (int64_t)gi[j] * 65536;
        ss += (uint64_t)(e * e);
    }
    f->rms_q16 = (int64_t)det_isqrt64(ss / f->used);
    return PLIM_OK;
}

static uint64_t p_rng = 7;

static uint32_t rnd(uint32_t n) /* 0 .. n - 1 */
{
    p_rng = p_rng * 6364136223846793005ull + 1442695040888963407ull;
    return (uint32_t)((p_rng >> 33) % n);
}

/* the same fit, field for field, from the same starting contents */
static void same_fit(const edges_t *e, uint32_t terms, int32_t u0)
{
    det_fit_t a, b;
    memset(&a, 0x5a, sizeof a);
    memset(&b, 0x5a, sizeof b);
    const int ea = det_fit_edges(&a, terms, e->half, u0, e->pos, e->gi, e->flag, e->n);
    const int eb = p_fit_edges(&b, terms, e->half, u0, e->pos, e->gi, e->flag, e->n);
    assert_int_equal(ea, eb);
    assert_int_equal(a.terms, b.terms);
    assert_int_equal(a.half, b.half);
    assert_int_equal(a.used, b.used);
    assert_true(a.rms_q16 == b.rms_q16);
    assert_true(a.lev0 == b.lev0);
    for (uint32_t k = 0; k < DET_FIT_TERMS; k++) {
        assert_true(a.c[k] == b.c[k]);
        assert_true(a.m[k] == b.m[k]);
    }
}

/* Made-up edge sets over every case the fit meets: N = 128..4096, every
 * number of terms, a few edges or a thousand, in order or not, edges left
 * out (both flags), bits far from 0, a span of one point (s = 0) or of a
 * few pixels, noise large enough for degenerate and refused fits. */
static void test_fit_plain_form(void **state)
{
    (void)state;
    static edges_t e;
    static const uint32_t sizes[] = {128, 256, 512, 958, 1024, 2048, 4096};
    uint32_t fits = 0, refused = 0;
    for (uint32_t it = 0; it < 20000; it++) {
        const uint32_t n = sizes[rnd(7)];
        e.half = (int32_t)(n / 2u);
        const uint32_t kind = rnd(8);
        uint32_t ne = kind == 0u ? 1u + rnd(8) : kind == 1u ? 1u + rnd(1040) : 2u + rnd(120);
        const double ppb = 1.8 + (double)rnd(4600) / 100.0;
        const int32_t base = (int32_t)rnd(40000) - 20000;
        const double lo = (double)rnd(n), width = kind == 2u ? (double)rnd(8) : (double)rnd(n + 1u);
        const double noise = kind == 3u ? 3.0 : kind == 4u ? 0.0 : 0.2;
        e.n = ne;
        for (uint32_t j = 0; j < ne; j++) {
            double u = lo + width * (double)j / (double)ne;
            if (kind == 5u)
                u = (double)rnd(n * 16u) / 16.0; /* out of order */
            if (kind == 6u && j % 5u == 0u)
                u = (double)rnd(n); /* some out of order */
            e.pos[j] = (int32_t)lround(u * 65536.0) + (int32_t)rnd(65536) - 32768;
            if (e.pos[j] < 0)
                e.pos[j] = 0;
            const double g = u / ppb + noise * ((double)rnd(2001) / 1000.0 - 1.0);
            long gi = (long)base + lround(g);
            if (kind == 7u)
                gi = (long)rnd(65535) - 32767; /* anything */
            e.gi[j] = (int16_t)(gi > 32767 ? 32767 : gi < -32767 ? -32767 : gi);
            const uint32_t fl = rnd(16);
            e.flag[j] = fl == 0u ? DET_EDGE_DROP : fl == 1u ? DET_EDGE_ASIDE
                      : fl == 2u ? (uint8_t)DET_EDGE_WEAK : 0u;
        }
        const uint32_t terms = 1u + rnd(DET_FIT_TERMS);
        same_fit(&e, terms, e.half * 65536);
        det_fit_t f;
        if (det_fit_edges(&f, terms, e.half, e.half * 65536, e.pos, e.gi, e.flag, e.n) == PLIM_OK)
            fits++;
        else
            refused++;
    }
    /* both outcomes seen */
    assert_true(fits > 1000u && refused > 100u);
}

/* det_isqrt64() against its plain form (the digits from 2^62 down) on
 * every square and its neighbours by 2^k steps, and random operands of
 * every size */
static uint64_t p_isqrt64(uint64_t v)
{
    uint64_t r = 0, bit = (uint64_t)1 << 62;
    while (bit > v)
        bit >>= 2;
    while (bit != 0u) {
        if (v >= r + bit) {
            v -= r + bit;
            r = (r >> 1) + bit;
        } else {
            r >>= 1;
        }
        bit >>= 2;
    }
    return r;
}

static void test_isqrt_plain_form(void **state)
{
    (void)state;
    for (uint64_t v = 0; v < 70000u; v++)
        assert_true(det_isqrt64(v) == p_isqrt64(v));
    for (uint32_t k = 0; k < 64u; k++) {
        const uint64_t p = (uint64_t)1 << k;
        const uint64_t q = k < 32u ? p * p : p;
        const uint64_t vs[6] = {p - 1u, p, p + 1u, q - 1u, q, q + 1u};
        for (uint32_t i = 0; i < 6u; i++)
            assert_true(det_isqrt64(vs[i]) == p_isqrt64(vs[i]));
    }
    assert_true(det_isqrt64(UINT64_MAX) == p_isqrt64(UINT64_MAX));
    for (uint32_t it = 0; it < 200000u; it++) {
        p_rng = p_rng * 6364136223846793005ull + 1442695040888963407ull;
        const uint64_t v = p_rng >> (p_rng >> 58); /* every size */
        assert_true(det_isqrt64(v) == p_isqrt64(v));
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_fit_whole_view),
        cmocka_unit_test(test_fit_part_of_view),
        cmocka_unit_test(test_fit_degenerate),
        cmocka_unit_test(test_fit_plain_form),
        cmocka_unit_test(test_isqrt_plain_form),
    };
    return cmocka_run_group_tests_name("fit", tests, NULL, NULL);
}
