/*
 * grid.c - the bit grid: which bit boundary each transition lies on, and a
 * smooth model G(u) of the grid coordinate across the view.
 *
 * 1. Coarse pitch: half the runs of an m-sequence are one bit long, so the
 *    30th percentile of the spacings between neighbouring transitions is a
 *    one-bit spacing; the mean of the spacings within 0.6..1.45 of it is the
 *    coarse pixels per bit (Q16).
 * 2. Whole bits between transitions, walking out from the reference point
 *    with a local pitch that follows the scale change across the view (tilt
 *    and lens distortion change it by several percent at the ends, which a
 *    global pitch would turn into miscounted long runs).
 * 3. G(u) = polynomial of degree cfg->fit_degree in r = (u - N/2)/(N/2),
 *    least squares through the (u, boundary) pairs in one pass over them:
 *    the samples' own interval of r is mapped to x in [-1, 1], where the
 *    Chebyshev polynomials T_k(x) are a well-conditioned basis; the pass
 *    sums the moments sum T_k(x) (k < 2 terms - 1, which give every entry
 *    of the normal matrix by T_i T_k = (T_(i+k) + T_|i-k|) / 2) and
 *    sum v T_k(x); an LDL^T solve of the normal equations, refined once
 *    against the exact integer residual, gives the coefficients (fit_samples()).
 *    Every edge is then re-assigned to the nearest boundary of the model,
 *    outliers (over 0.3 bit) dropped, and refitted.
 *
 * Scaling: inside the fit r, x, T_k(x) and the coefficients are Q24
 * (|x|, |T_k| <= 1 over the samples; moments over at most 1040 edges below
 * 2^36, sums of v T_k with integer |v| < 2^15 below 2^51); the factor L is
 * Q24, D and the normal matrix are sums of Q24 values. Every product that
 * could leave int64 is checked (a degenerate fit). The interface is Q16.
 */
#include "det_internal.h"

#define SPACING_BINS 256u /* quarter pixels, 0..64 px */

/* A function kept out of its caller, so that the caller's common path
 * saves no registers for it (GCC and Clang; elsewhere a plain function). */
#if defined(__GNUC__)
#define GRID_NOINLINE __attribute__((noinline))
#else
#define GRID_NOINLINE
#endif

static int64_t iabs64(int64_t v)
{
    return v < 0 ? -v : v;
}

/* Integer square root of a uint64_t (floor), digit by digit from the
 * highest power of 4 not above v (2^(2 floor(msb / 2))). */
uint64_t det_isqrt64(uint64_t v)
{
    uint64_t r = 0, bit = v != 0u ? (uint64_t)1 << (plim_msb64(v) & ~1u) : 0u;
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

/* The fit works in Q24 (FQ) so that rounding stays below 1e-4 bit with
 * coefficients of up to 2048 bits; r, x, T_k(x) and c_k are Q24.
 * Products of two Q24 values are below 2^52, sums over edges below 2^62. */
#define FQ 24
#define FONE ((int64_t)1 << FQ)

/* v / 2^k truncated (C's division by a power of two) by shifts, for
 * |v| < 2^62 */
DET_NOINLINE static int64_t div_pow2(int64_t v, uint32_t k)
{
    return v < 0 ? -(int64_t)((0u - (uint64_t)v) >> k) : (int64_t)((uint64_t)v >> k);
}

/* Horner on the power series: |m_k| < 2^36, |r| <= 2^25 in Q24: products
 * < 2^61 (2^53 with r in Q16, as fit_value() multiplies). */
/* Bounds that keep every product in det_fit_eval() below 2^60 (with
 * |r| <= 1.25: v and dv stay below 2^36.5 by Horner's rule): the constant
 * and linear power-series coefficients at most 2048 bits, the others at
 * most 128 bits (tilt and lens distortion give a few bits over a view of
 * 2048). A fit beyond them is degenerate and refused (fit_samples()). */
#define FIT_M01_MAX ((int64_t)1 << 35)
#define FIT_MK_MAX ((int64_t)1 << 31)
#define FIT_R_MAX (Q16 + Q16 / 4)

/* r clamped to |r| <= FIT_R_MAX (the model is evaluated over the view,
 * |r| <= 1, plus a block of extrapolation in det_cursor_u), so that the
 * bounds hold; Q16 in and out */
static inline int32_t fit_r16(int32_t r_q16)
{
    /* one comparison for the common case, |r| <= FIT_R_MAX */
    if ((uint32_t)r_q16 + (uint32_t)FIT_R_MAX > 2u * (uint32_t)FIT_R_MAX)
        r_q16 = r_q16 > 0 ? FIT_R_MAX : -FIT_R_MAX;
    return r_q16;
}

/* G at r (Q16 in and out), without the derivative: Horner on the power
 * series (Q24) with r in Q16, v = ((v r) >> 16) + m_k, which is the Q24
 * step ((v r 2^8) >> FQ) exactly (those products stay in int64: the
 * bounds above). */
static inline int64_t fit_value(const det_fit_t *f, int32_t r_q16)
{
    const int64_t r = fit_r16(r_q16);
    const int64_t *m = &f->m[f->terms - 1u];
    int64_t v = *m;
    for (uint32_t n = f->terms - 1u; n != 0u; n--) {
        --m;
        v = ((v * r) >> 16) + *m;
    }
    return v >> (FQ - 16);
}

int64_t det_fit_eval(const det_fit_t *f, int32_t r_q16, int64_t *deriv_q16)
{
    if (deriv_q16 == NULL)
        return fit_value(f, r_q16);
    const int64_t r = fit_r16(r_q16); /* as in fit_value() */
    int64_t v = f->m[f->terms - 1u], dv = 0;
    for (uint32_t k = f->terms - 1u; k-- > 0u;) {
        dv = ((dv * r) >> 16) + v;
        v = ((v * r) >> 16) + f->m[k];
    }
    *deriv_q16 = dv >> (FQ - 16);
    return v >> (FQ - 16);
}

/* (a * b) >> FQ, or 0 with *ok cleared when the product would leave int64
 * (a degenerate fit), and 0 once *ok is cleared (mul_q_bounded()'s slow
 * path). */
static GRID_NOINLINE int64_t mul_q_checked(int64_t a, int64_t b, int *ok)
{
    const uint64_t ua = a < 0 ? 0u - (uint64_t)a : (uint64_t)a;
    const uint64_t ub = b < 0 ? 0u - (uint64_t)b : (uint64_t)b;
    if (ua == 0u || ub == 0u)
        return 0;
    /* below 2^62 by the magnitudes alone; only a larger pair needs the
     * division */
    if (plim_msb64(ua) + plim_msb64(ub) >= 62u && ua > (uint64_t)INT64_MAX / ub) {
        *ok = 0;
        return 0;
    }
    return *ok ? (a * b) >> FQ : 0;
}

/* (a * b) >> FQ checked, or 0 once *ok is cleared (by this product or an
 * earlier one). A product that stays in int64 is below 2^63, so the value
 * is below 2^39: within every bound the fit keeps on these products
 * (2^40 and more), which need no check of their own. Two factors in
 * int32 (most, in a fit that is not degenerate) give one 32 x 32-bit
 * product, below 2^62 and so never out of range. */
static int64_t mul_q_bounded(int64_t a, int64_t b, int *ok)
{
    if (a == (int32_t)a && b == (int32_t)b) /* |a b| <= 2^62: no check */
        return *ok ? ((int64_t)(int32_t)a * (int32_t)b) >> FQ : 0;
    return mul_q_checked(a, b, ok);
}

/* num / den in Q24 for den > 0 (below 2^36), truncated (C's division)
 * like num 2^24 / den, or 0 with *ok cleared when the quotient reaches
 * 2^38 (it would leave int64 in Q24). The common case, |num| < 2^39 and
 * den >= 2, needs no check (the quotient is below 2^62 / den) and one
 * division: the magnitudes' un 2^24 / den with num's sign. Else the
 * checks, and the quotient in two parts without overflow: den < 2^36, so
 * the remainder shifted by FQ stays below 2^60; with num = q den + r (r of
 * num's sign) num 2^24 / den = q 2^24 + r 2^24 / den. */
static int64_t div_q_checked(int64_t num, int64_t den, int *ok)
{
    const uint64_t un = num < 0 ? 0u - (uint64_t)num : (uint64_t)num;
    if (un < ((uint64_t)1 << 39) && den >= 2) {
        const int64_t q = (int64_t)((un << FQ) / (uint64_t)den);
        return num < 0 ? -q : q;
    }
    if (den <= 0 || (un != 0u && plim_msb64(un) >= plim_msb64((uint64_t)den) + 37u &&
                     un / (uint64_t)den >= ((uint64_t)1 << 38))) {
        *ok = 0;
        return 0;
    }
    return (num / den) * FONE + ((num % den) * FONE) / den;
}

/* The integer coefficients of T_k(x) in powers of x */
static const int8_t cheb_pow[DET_FIT_TERMS][DET_FIT_TERMS] = {
    {1, 0, 0, 0, 0, 0},    {0, 1, 0, 0, 0, 0},      {-1, 0, 2, 0, 0, 0},
    {0, -3, 0, 4, 0, 0},   {1, 0, -8, 0, 8, 0},     {0, 5, 0, -20, 0, 16},
};

#define FIT_MOMENTS (2 * DET_FIT_TERMS - 1)

/* The model as a power series in r from its Chebyshev coefficients c_k in
 * x = (r - mid) * s (s Q24: 1 / half the samples' interval): the power
 * series in x (integer coefficients of T_k), each term scaled by s^i,
 * then shifted from r - mid to r. Returns 0 for a degenerate fit: a
 * product out of range, or coefficients beyond FIT_M01_MAX / FIT_MK_MAX. */
static int to_power_series(det_fit_t *f, int64_t mid, int64_t s)
{
    int ok = 1;
    const uint32_t t = f->terms;
    int64_t b[DET_FIT_TERMS], sp = FONE; /* b_i for i < t */
    for (uint32_t i = 0; i < t; i++) {
        int64_t a = 0;
        for (uint32_t k = i; k < t; k++)
            a += f->c[k] * cheb_pow[k][i]; /* |c_k| < 2^41, |T_k coefficient| <= 20 */
        b[i] = mul_q_bounded(a, sp, &ok);
        if (i + 1u < t)
            sp = mul_q_bounded(sp, s, &ok);
    }
    /* p(r - mid) by Horner on polynomials: m = m * (r - mid) + b_i */
    int64_t m[DET_FIT_TERMS];
    for (uint32_t i = 0; i < DET_FIT_TERMS; i++)
        m[i] = 0;
    /* after n steps only m_0 .. m_(n-1) can be nonzero: m_j for j > n
     * stays 0 (the products by m_j = 0 are 0, and leave ok) */
    for (uint32_t i = t, n = 0; i-- > 0u && ok; n++) {
        for (uint32_t j = n; j > 0u; j--)
            m[j] = m[j - 1u] - mul_q_bounded(mid, m[j], &ok);
        m[0] = b[i] - mul_q_bounded(mid, m[0], &ok);
    }
    for (uint32_t i = 0; i < DET_FIT_TERMS; i++) {
        const int64_t lim = i < 2u ? FIT_M01_MAX : FIT_MK_MAX;
        if (i < t && (m[i] > lim || m[i] < -lim))
            ok = 0;
        f->m[i] = ok && i < t ? m[i] : 0;
    }
    return ok;
}

/* The fit's samples: the edges not flagged DET_EDGE_DROP or DET_EDGE_ASIDE,
 * edge j giving r = (pos[j] - u0) / half (Q24) and the value v = gi[j]
 * (whole bits; the coefficients come out in Q24 of them). */
typedef struct edge_src {
    const int32_t *pos;
    const int16_t *gi;
    const uint8_t *flag;
    int32_t u0;
    int32_t inv_half; /* 2^32 / half, below 2^26 (half >= 64) */
} edge_src_t;

#define EDGE_OUT (DET_EDGE_DROP | DET_EDGE_ASIDE)

/* r = (u - u0) / half (Q24) by a multiplication: |u - u0| < 2^28 (Q16 px
 * within the view), the reciprocal below 2^26, so the 32 x 32-bit product
 * fits, and r is below 2^29; (d inv) >> 24 is (d 2^8 inv) >> 32, the
 * reciprocal's Q32. Its error is below 1e-6. */
static int32_t r24(const edge_src_t *e, int32_t u)
{
    return (int32_t)(((int64_t)(u - e->u0) * e->inv_half) >> 24);
}

/* The normal equations A c = y of the Chebyshev basis, A = LDL^T (L unit
 * lower triangular, Q24): solve for y >> shift, giving c Q24 of that.
 * Returns 0 when a product leaves int64. */
static int ldl_solve(int64_t L[DET_FIT_TERMS][DET_FIT_TERMS], const int64_t *D,
                     uint32_t t, const int64_t *y, uint32_t shift, int64_t *c)
{
    int ok = 1;
    int64_t z[DET_FIT_TERMS];
    for (uint32_t i = 0; i < t; i++) {
        int64_t v = div_pow2(y[i], shift);
        for (uint32_t j = 0; j < i; j++)
            v -= mul_q_bounded(L[i][j], z[j], &ok);
        z[i] = v;
    }
    for (uint32_t i = t; i-- > 0u && ok;) {
        int64_t v = div_q_checked(z[i], D[i], &ok);
        for (uint32_t k = i + 1u; k < t; k++)
            v -= mul_q_bounded(L[k][i], c[k], &ok);
        c[i] = v;
    }
    return ok;
}

/* The smallest shift that brings every |y_i| below 2^36. */
static uint32_t solve_shift(const int64_t *y, uint32_t t)
{
    uint64_t big = 0;
    for (uint32_t i = 0; i < t; i++) {
        const uint64_t a = y[i] < 0 ? 0u - (uint64_t)y[i] : (uint64_t)y[i];
        big |= a;
    }
    const uint32_t msb = big ? plim_msb64(big) : 0u;
    return msb >= 36u ? msb - 35u : 0u;
}

/* The Chebyshev recurrence T_(k+1) = 2 x T_k - T_(k-1) (Q24, the product
 * shifted down: floor) on u_k = 16 T_k (Q28) with x32 = 32 x (Q29): the
 * high word of x32 u_k is (x T_k 2^9) >> 32 = (x T_k) >> 23, so one
 * multiplication gives it, the same integer. |x| <= 2^24 and |T_k| stays
 * within 2^24 and the rounding: the factors below 2^30, u_k below 2^29. */
static inline int32_t cheb_next(int32_t x32, int32_t uk, int32_t um)
{
    return (int32_t)(((int64_t)x32 * uk) >> 32) * 16 - um;
}

/* The moments pass: used, mu_k = sum T_k(x) (k < 2 nv - 1) and nu_k =
 * sum v T_k(x) (k < nv) over the samples, x = (r - mid) * s, in mom[k] and
 * mom[FIT_MOMENTS + k]; the pass takes k in pairs, so for an even nv
 * mom[FIT_MOMENTS + nv] holds 16 sum v T_nv as well (not used). Returns 0
 * when a sample lies outside [rlo, rhi] (the interval the caller took:
 * then the sums are incomplete). The sums are exact integers, in any
 * order: the pass sums u_k = 16 T_k (cheb_next()) and takes out the 16 at
 * the end (below 2^29 per edge, at most 4096 edges: below 2^56 with v);
 * mu_0 = used 2^24 and nu_0 = 2^24 sum v come from the count and sum v
 * (|v| < 2^15: below 2^27). */
static int fit_moments(const edge_src_t *e, uint32_t n, int32_t rlo, int32_t rhi, int32_t mid,
                       int64_t s, uint32_t nv, int64_t mom[2 * FIT_MOMENTS], uint32_t *used)
{
    for (uint32_t k = 0; k < 2u * FIT_MOMENTS; k++)
        mom[k] = 0;
    /* k = 1 .. 2 nv - 2 in nv - 1 pairs: both sums up to k = nv - 1 (or
     * nv), then mu alone */
    int64_t *const mu = mom;
    const uint32_t n_both = 1u + 2u * (nv / 2u), n_m = 2u * nv - 1u;
    int64_t *const end_both = mu + n_both, *const end_m = mu + n_m;
    const uint8_t *flag = e->flag;
    const uint32_t span = (uint32_t)rhi - (uint32_t)rlo;
    /* x = (d s) >> 24 (d = r - mid) with s = sh 2^24 + sl: d sh + (d sl) >>
     * 24, the same floor; |d| <= hw and s <= 2^48 / hw, so |d sh| <= 2^24,
     * and |d sl| < 2^53 */
    const int32_t sh = (int32_t)(s >> FQ), sl = (int32_t)(s & (FONE - 1));
    uint32_t out = 0; /* samples left out */
    int32_t sv = 0;
    for (uint32_t j = 0; j < n; j++) {
        if (flag[j] & EDGE_OUT) {
            out++;
            continue;
        }
        const int32_t r = r24(e, e->pos[j]);
        if ((uint32_t)r - (uint32_t)rlo > span)
            return 0; /* r outside [rlo, rhi] */
        /* |r - mid| <= hw: |x| <= 2^24 */
        const int32_t d = r - mid;
        const int32_t x = d * sh + (int32_t)(((int64_t)d * sl) >> FQ), x32 = x * 32;
        const int32_t v = e->gi[j];
        sv += v;
        /* u_k two at a time: ua and ub take turns as u_k. p[0] is mu_k,
         * p[FIT_MOMENTS] nu_k (16 times). */
        int32_t ua = (int32_t)FONE * 16, ub = x * 16; /* u_(k-1), u_k */
        int64_t *p = mu + 1;
        for (; p < end_both; p += 2) {
            p[0] += ub;
            p[FIT_MOMENTS] += (int64_t)v * ub;
            ua = cheb_next(x32, ub, ua);
            p[1] += ua;
            p[FIT_MOMENTS + 1] += (int64_t)v * ua;
            ub = cheb_next(x32, ua, ub);
        }
        for (; p < end_m; p += 2) {
            p[0] += ub;
            ua = cheb_next(x32, ub, ua);
            p[1] += ua;
            ub = cheb_next(x32, ua, ub);
        }
    }
    for (uint32_t k = 1; k + 1u < 2u * nv; k++) {
        mom[k] >>= 4; /* exact: sums of multiples of 16 */
        if (k < nv)
            mom[FIT_MOMENTS + k] >>= 4;
    }
    const uint32_t cnt = n - out;
    mom[0] = (int64_t)cnt * FONE;
    mom[FIT_MOMENTS] = (int64_t)sv * FONE;
    *used = cnt;
    return 1;
}

/* Least squares of v against r over the edges (module comment, step 3);
 * sets f->terms, the Chebyshev coefficients c, the leverage of r = 0
 * (when want_lev; else f->lev0 is left as it was) and the power series m.
 * Returns the number of samples used, 0 when too few or degenerate.
 * [rlo, rhi] (Q24) is the caller's word for the samples' interval of r
 * (the first and last edge kept, the edges being in order): one pass over
 * the samples, which checks it; without it (rlo > rhi), or when a sample
 * lies outside, a first pass finds the interval. */
static uint32_t fit_samples(det_fit_t *f, uint32_t terms, const edge_src_t *src, uint32_t n,
                            int32_t rlo, int32_t rhi, int want_lev)
{
    uint32_t used = 0;
    int64_t mom[2 * FIT_MOMENTS];
    const int64_t *const mu = mom, *const nu = mom + FIT_MOMENTS;
    int32_t mid = 0;
    int64_t s = 0;
    for (int pass = 0; pass < 2; pass++) {
        if (pass == 1 || rlo > rhi) {
            rlo = INT32_MAX;
            rhi = INT32_MIN;
            for (uint32_t j = 0; j < n; j++) {
                if (src->flag[j] & EDGE_OUT)
                    continue;
                const int32_t r = r24(src, src->pos[j]);
                rlo = r < rlo ? r : rlo;
                rhi = r > rhi ? r : rhi;
            }
            if (rlo > rhi)
                return 0; /* no sample */
            pass = 1;
        }
        /* x = (r - mid) * s in [-1, 1]; samples within 2^-12 of one r
         * carry a constant only (s = 0) */
        mid = rlo + (rhi - rlo) / 2;
        const int32_t hw = rhi - mid;
        s = hw >= (1 << 12) ? ((int64_t)1 << 48) / hw : 0;
        if (fit_moments(src, n, rlo, rhi, mid, s, terms, mom, &used))
            break;
        if (pass == 1)
            return 0; /* not reached: the interval holds every sample */
    }
    while (terms > 1u && used < 3u * terms)
        terms--;
    if (used < 2u)
        return 0;
    for (uint32_t k = 0; k < DET_FIT_TERMS; k++)
        f->c[k] = 0;
    /* the normal matrix, doubled: A_ik = mu_(i+k) + mu_|i-k| (below 2^37),
     * and the right side 2 nu; LDL^T with E = L D */
    int64_t L[DET_FIT_TERMS][DET_FIT_TERMS], E[DET_FIT_TERMS][DET_FIT_TERMS], D[DET_FIT_TERMS];
    int64_t y[DET_FIT_TERMS];
    int ok = 1;
    uint32_t t = 0;
    for (uint32_t i = 0; i < terms; i++) {
        for (uint32_t k = 0; k < i; k++) {
            int64_t e = mu[i + k] + mu[i - k];
            for (uint32_t j = 0; j < k; j++)
                e -= mul_q_bounded(E[i][j], L[k][j], &ok);
            E[i][k] = e;
            L[i][k] = ok ? div_q_checked(e, D[k], &ok) : 0;
        }
        int64_t d = mu[(size_t)2u * i] + mu[0];
        const int64_t aii = d;
        for (uint32_t j = 0; j < i; j++)
            d -= mul_q_bounded(E[i][j], L[i][j], &ok);
        /* degenerate: the data cannot carry this term */
        if (!ok || d <= 0 || d < (aii >> 30))
            break;
        L[i][i] = FONE;
        D[i] = d;
        t = i + 1u;
    }
    if (t == 0u)
        return 0;
    f->terms = t;
    for (uint32_t i = 0; i < t; i++)
        y[i] = 2 * nu[i];
    /* a first solve of y scaled down, its coefficients rounded to whole
     * units, then the exact residual y - A c_int solved for the rest */
    int64_t c1[DET_FIT_TERMS], y2[DET_FIT_TERMS], c2[DET_FIT_TERMS];
    int32_t cint[DET_FIT_TERMS];
    const uint32_t sh1 = solve_shift(y, t);
    if (!ldl_solve(L, D, t, y, sh1, c1))
        return 0;
    for (uint32_t i = 0; i < t; i++) {
        /* c1 is Q(24 - sh1) of whole units, sh1 <= 16 (|y| < 2^52) */
        const int64_t half = (int64_t)1 << (FQ - sh1 - 1u);
        const int64_t ci = div_pow2(c1[i] + (c1[i] >= 0 ? half : -half), FQ - sh1);
        if (ci > ((int64_t)1 << 16) || ci < -((int64_t)1 << 16))
            return 0;
        cint[i] = (int32_t)ci;
    }
    for (uint32_t i = 0; i < t; i++) {
        /* A_ik = mu_(i+k) + mu_|i-k| */
        int64_t e = y[i];
        const int64_t *up = mu + i, *dn = mu + i;
        for (uint32_t k = 0; k < t; k++) {
            e -= (*up++ + *dn) * cint[k]; /* < 2^37 * 2^16 */
            dn = k < i ? dn - 1 : dn + 1;
        }
        y2[i] = e;
    }
    const uint32_t sh2 = solve_shift(y2, t);
    if (sh2 > 20u || !ldl_solve(L, D, t, y2, sh2, c2))
        return 0;
    for (uint32_t i = 0; i < t; i++)
        f->c[i] = (int64_t)cint[i] * FONE + c2[i] * ((int64_t)1 << sh2);
    /* leverage of r = 0: 2 sum_i q_i^2 / D_i with L q = T(x0) (the doubled
     * normal matrix); far outside the samples it is left large. Its ok is
     * the factorization's, read by nothing after. */
    const int64_t x0 = ((0 - mid) * s) >> FQ;
    if (want_lev)
        f->lev0 = (int64_t)16 << FQ;
    if (want_lev && x0 <= 2 * FONE && x0 >= -2 * FONE) {
        int64_t q[DET_FIT_TERMS], tm = FONE, tk = x0, lev = 0;
        for (uint32_t i = 0; i < t && ok; i++) {
            int64_t e = i == 0u ? FONE : tk;
            if (i > 0u) {
                const int64_t tn = ((2 * x0 * tk) >> FQ) - tm;
                tm = tk;
                tk = tn;
            }
            for (uint32_t j = 0; j < i; j++)
                e -= mul_q_bounded(L[i][j], q[j], &ok);
            q[i] = e;
            lev += 2 * div_q_checked(mul_q_bounded(e, e, &ok), D[i], &ok);
        }
        if (ok)
            f->lev0 = lev;
    }
    if (!to_power_series(f, mid, s))
        return 0; /* degenerate: no model */
    return used;
}

/* The edges as the fit's samples, r by the reciprocal of half: floor(2^32 /
 * half) in 32 bits, 2^32 - 1 = q half + rem and one more when rem =
 * half - 1 */
static edge_src_t edge_source(int32_t half, int32_t u0_q16, const int32_t *pos,
                              const int16_t *gi, const uint8_t *flag)
{
    uint32_t inv = UINT32_MAX / (uint32_t)half;
    inv += UINT32_MAX - inv * (uint32_t)half == (uint32_t)half - 1u;
    const edge_src_t src = {pos, gi, flag, u0_q16, (int32_t)inv};
    return src;
}

/* det_fit_edges() but the RMS residual: f->rms_q16 is left as it was, for
 * the fits whose residual nobody reads (a later fit replaces them, or the
 * grid fails: merge_fit(), fit_and_reassign(), det_refine()); and without
 * the leverage unless want_lev (f->lev0 left as it was): the grid's fits,
 * which det_refine()'s replace before det_finish() reads lev0. */
static int fit_model(det_fit_t *f, uint32_t terms, int32_t half, int32_t u0_q16,
                     const int32_t *pos, const int16_t *gi, const uint8_t *flag, uint32_t ne,
                     int want_lev)
{
    const edge_src_t src = edge_source(half, u0_q16, pos, gi, flag);
    f->half = half;
    /* the edges are in order: the first and last kept bound r */
    uint32_t j0 = 0, j1 = ne;
    while (j0 < ne && (flag[j0] & EDGE_OUT))
        j0++;
    while (j1 > j0 && (flag[j1 - 1u] & EDGE_OUT))
        j1--;
    const int32_t rlo = j0 < j1 ? r24(&src, pos[j0]) : 1;
    const int32_t rhi = j0 < j1 ? r24(&src, pos[j1 - 1u]) : 0;
    f->used = fit_samples(f, terms, &src, ne, rlo, rhi, want_lev);
    return f->used == 0u ? PLIM_E_COUNT : PLIM_OK;
}

int det_fit_model(det_fit_t *f, uint32_t terms, int32_t half, int32_t u0_q16,
                  const int32_t *pos, const int16_t *gi, const uint8_t *flag, uint32_t ne)
{
    return fit_model(f, terms, half, u0_q16, pos, gi, flag, ne, 1);
}

/* f->rms_q16 of the fit f (det_fit_model()) over the same edges,
 * unchanged since */
void det_fit_rms(det_fit_t *f, int32_t u0_q16, const int32_t *pos, const int16_t *gi,
                 const uint8_t *flag, uint32_t ne)
{
    const edge_src_t src = edge_source(f->half, u0_q16, pos, gi, flag);
    uint64_t ss = 0;
    for (uint32_t j = 0; j < ne; j++) {
        if (flag[j] & EDGE_OUT)
            continue;
        const int32_t r = r24(&src, pos[j]) >> (FQ - 16);
        /* gi Q16 in int32: |gi| < 2^15 */
        const int64_t e = fit_value(f, r) - (int32_t)(gi[j] * Q16);
        ss += (uint64_t)(e * e);
    }
    f->rms_q16 = (int64_t)det_isqrt64(ss / f->used);
}

int det_fit_edges(det_fit_t *f, uint32_t terms, int32_t half, int32_t u0_q16,
                  const int32_t *pos, const int16_t *gi, const uint8_t *flag,
                  uint32_t ne)
{
    const int err = fit_model(f, terms, half, u0_q16, pos, gi, flag, ne, 1);
    if (err == PLIM_OK)
        det_fit_rms(f, u0_q16, pos, gi, flag, ne);
    return err;
}

uint64_t det_fit_var0_q32(const det_fit_t *f)
{
    if (f->used <= f->terms)
        return (uint64_t)1 << 32; /* no degree of freedom left: one bit squared */
    /* rms clamped to 2 bits and lev0 to 16: the product stays below 2^62 */
    const uint64_t rms = f->rms_q16 < (int64_t)2 * Q16 ? (uint64_t)f->rms_q16 : (uint64_t)2 * Q16;
    const uint64_t lev = f->lev0 < ((int64_t)16 << FQ) ? (uint64_t)f->lev0 : (uint64_t)16 << FQ;
    const uint64_t v = ((rms * rms) * lev) >> FQ; /* one edge's variance times lev0, Q32 */
    return v / (f->used - f->terms) * f->used +
           (v % (f->used - f->terms)) * f->used / (f->used - f->terms);
}

int32_t det_r_of_u(const det_ctx_t *c, int32_t u_q16)
{
    /* (u - N/2) / (N/2) by the reciprocal set in det_front() */
    return (int32_t)((((int64_t)u_q16 - (int64_t)c->n * Q16_HALF) * c->inv_half) >> 32);
}


/* DET_CURSOR_STEP pixels per rise dg (Q16 bits), Q32: floor(2^51 / dg),
 * 0 for dg <= 0 (a flat or falling block). The common case, 0 < dg < 2^22
 * (always, for a block of 8 pixels rising below 64 bits), without a library
 * call on a core that divides 32 bits only: a long division of 2^31 then
 * two digits of 10 bits, each partial dividend r 2^10 < dg 2^10 below 2^32:
 * 2^51 = (q1 2^20 + q2 2^10 + q3) dg + r3. The same value as the 64-bit
 * division. dg = e1 - e0 of two int32: when e1 > e0 it lies in (0, 2^32),
 * so the 32-bit unsigned difference is dg itself. */
static PLIM_ALWAYS_INLINE int64_t cursor_recip(int32_t e0, int32_t e1)
{
    const uint32_t dd = (uint32_t)e1 - (uint32_t)e0;
    if (e1 <= e0)
        return 0;
    if (dd >= (1u << 22))
        return ((int64_t)DET_CURSOR_STEP << 48) / (int64_t)dd;
    const uint32_t q1 = 0x80000000u / dd, r1 = 0x80000000u - q1 * dd;
    const uint32_t q2 = (r1 << 10) / dd, r2 = (r1 << 10) - q2 * dd;
    const uint32_t q3 = (r2 << 10) / dd;
    return (int64_t)(((uint64_t)q1 << 20) | (q2 << 10) | q3);
}

/* The next block's ends and inverse rise: e1 moves to e0, the new e1 is G
 * (Q16 bits) at the next block end, from the product k->rp = (u - N/2)
 * inv_half there (u Q16 px), which then steps to the end after it: it
 * steps by DET_CURSOR_STEP pixels times inv_half (k->rstep) from block to
 * block exactly, so r = rp >> 32 is det_r_of_u() there. k->base is the
 * caller's. */
static PLIM_ALWAYS_INLINE void cursor_next(const det_ctx_t *c, det_cursor_t *k)
{
    const int32_t e0 = k->e1, e1 = (int32_t)fit_value(&c->fit, (int32_t)(k->rp >> 32));
    k->rp += k->rstep;
    k->e0 = e0;
    k->e1 = e1;
    k->inv = cursor_recip(e0, e1);
}

void det_cursor_init(const det_ctx_t *c, det_cursor_t *k)
{
    k->base = 0;
    k->rp = -(int64_t)c->n * Q16_HALF * c->inv_half; /* det_r_of_u() at u = 0 */
    k->rstep = c->inv_half * ((int64_t)DET_CURSOR_STEP * Q16);
    k->e0 = (int32_t)fit_value(&c->fit, (int32_t)(k->rp >> 32)); /* G at u = 0 */
    k->rp += k->rstep;
    k->e1 = (int32_t)fit_value(&c->fit, (int32_t)(k->rp >> 32));
    k->rp += k->rstep;
    /* cursor_recip()'s value by the plain division: once a walk, and
     * cursor_next() inline in det_cursor_u() alone */
    const int64_t dg = (int64_t)k->e1 - k->e0;
    k->inv = dg > 0 ? ((int64_t)DET_CURSOR_STEP << 48) / dg : 0;
}

int32_t det_cursor_u(const det_ctx_t *c, det_cursor_t *k, int32_t g_q16)
{
    /* blocks beyond the profile's end extrapolate the last one */
    while (k->e1 <= g_q16 && k->base + DET_CURSOR_STEP < (int32_t)c->n) {
        k->base += DET_CURSOR_STEP;
        cursor_next(c, k);
    }
    if (g_q16 >= k->e0 && g_q16 < k->e1)
        return det_cursor_in_block(k, g_q16); /* the common case */
    if (k->inv == 0)
        return k->base * Q16;
    /* g - e0 is below a block's rise in the view, but the last block
     * extrapolates and a flat one has a large inv: clamp d so that d * inv
     * stays below 2^62, and the answer to +-2^30 (beyond any profile).
     * |d| <= 2^(62 - bits of inv) needs no clamp, and no division to
     * know it. */
    int64_t d = (int64_t)g_q16 - k->e0;
    const int64_t dsafe = (int64_t)1 << (62u - 1u - plim_msb64((uint64_t)k->inv));
    if (d > dsafe || d < -dsafe) {
        const int64_t dmax = ((int64_t)1 << 62) / k->inv;
        if (d > dmax)
            d = dmax;
        if (d < -dmax)
            d = -dmax;
    }
    int64_t du = (d * k->inv) >> 32;
    const int64_t lim = (int64_t)1 << 30;
    if (du > lim)
        du = lim;
    if (du < -lim)
        du = -lim;
    return k->base * Q16 + (int32_t)du;
}

/* floor(2^40 / p): 1/p in Q40 px^-1 for a pitch p in Q16 px, 2^9 <= p < 2^24
 * (a quotient below 2^31). For p < 2^23 by two 32-bit divisions: 2^40 =
 * a 2^k with k = 32 - bits(p) >= 9, a = 2^(40 - k) < 2^32, a = q1 p + r1, so
 * the quotient is q1 2^k + (r1 2^k) / p, with r1 2^k < p 2^k <= 2^32; beyond
 * that the 64-bit division. */
static uint32_t recip40(uint32_t p)
{
    const uint32_t bits = plim_msb64(p) + 1u; /* p < 2^bits */
    if (bits > 23u)
        return (uint32_t)(((uint64_t)1 << 40) / p);
    const uint32_t k = 32u - bits;
    const uint32_t a = 1u << (40u - k);
    const uint32_t q1 = a / p, r1 = a - q1 * p;
    return (q1 << k) + (r1 << k) / p;
}

/* Whole bits m = floor((sp + p/2) / p) of a spacing sp (Q16 px, 0 <= sp <
 * 2^28) at pitch p, by the reciprocal inv = recip40(p) and half = p / 2:
 * floor((sp + half) inv / 2^40), the product of two 32-bit values. */
static inline uint32_t pair_bits(uint32_t sp, uint32_t half, uint32_t inv)
{
    return (uint32_t)(((uint64_t)(sp + half) * inv) >> 40);
}

/* Refine a pitch hypothesis *p (Q16 px) as the mean over same-sign edge
 * pairs of 2..6 bits, three times; return the fraction (Q16) of pairs of
 * up to 6 bits that lie within a quarter bit of a whole number >= 2.
 *
 * In 32 bits: the edges are det_find_edges()' (det_grid() runs right after
 * it), in increasing order, so a spacing sp = epos[j+2] - epos[j] lies in
 * [0, 2^28) (N <= 4096 px). The pitch starts in [1, 128) px (Q16: below
 * 2^23; pitch_at_percentile(), coarse_pitch()) and each step is the mean of
 * sp / m over pairs with (m - 1/2) p <= sp < (m + 1/2) p (1 + 2^-16),
 * 2 <= m <= 6, so within 3/4 .. 5/4 (1 + 2^-16) of the step before: it stays
 * in [2^9, 2^24) over the three steps, where recip40() and pair_bits() hold,
 * and the residual r = sp - m p of a pair of m >= 2 bits is below 2^25. */
static int64_t refine_pitch(const det_ctx_t *c, int64_t *p_io)
{
    const int32_t *e = c->epos;
    const uint32_t pairs = c->ne > 2u ? c->ne - 2u : 0u;
    uint32_t p = (uint32_t)*p_io;
    for (int it = 0; it < 3; it++) {
        /* The spacings of all pairs sum to e[ne-1] + e[ne-2] - e[1] - e[0]
         * (every edge but the first two and the last two enters once with
         * each sign), below 2 * 2^28: any part of them fits 32 bits. */
        uint32_t ss = 0, sm = 0;
        const uint32_t inv = recip40(p), half = p / 2u;
        const int32_t *x = e;
        for (uint32_t k = pairs; k != 0u; k--, x++) {
            const uint32_t sp = (uint32_t)(x[2] - x[0]);
            const uint32_t m = pair_bits(sp, half, inv);
            if (m - 2u <= 4u) { /* 2 <= m <= 6 */
                ss += sp;
                sm += m;
            }
        }
        if (sm == 0u)
            return 0;
        const uint32_t q = ss / sm;
        const uint32_t moved = q > p ? q - p : p - q;
        p = q;
        if ((uint64_t)moved * 1000u < p)
            break; /* settled to 0.1 % */
    }
    *p_io = p;
    uint32_t good = 0, all = 0;
    const uint32_t inv = recip40(p), half = p / 2u;
    const int32_t *x = e;
    for (uint32_t k = pairs; k != 0u; k--, x++) {
        const uint32_t sp = (uint32_t)(x[2] - x[0]);
        const uint32_t m = pair_bits(sp, half, inv);
        all += m <= 6u;
        if (m - 2u <= 4u) /* 2 <= m <= 6 */
            good += det_within_quarter(sp, m * p, p);
    }
    return all ? (int64_t)((good * (uint32_t)Q16) / all) : 0;
}

/* Step 1: coarse pixels per bit (Q16), and the bias of dark runs.
 * Ink spread (and asymmetric blur) lengthen every dark run by 2e and
 * shorten every bright run by as much, whatever its length, so the pitch is
 * taken from spacings between edges of the same sign (a dark plus a bright
 * run: a whole number of bits, free of e). A quarter of those pairs are two
 * one-bit runs: the 15th percentile lies in that two-bit cluster. The pitch
 * is then refined over all pairs of up to 6 bits, and e measured from the
 * runs of up to 4 bits; edges are moved by -+e to the bit boundaries. */
static int32_t ink_spread(det_ctx_t *c, int64_t p);

/* The pitch (Q16 px) from percentile pct of the same-sign spacings in
 * hist (count of them), or 0 when no hypothesis holds: the percentile is
 * taken as 2 bits, and the hypotheses x2, x3/2, x1, x2/3 and x1/2 of it
 * are refined (refine_pitch) and chosen by the rule below. */
DET_NOINLINE static int64_t pitch_at_percentile(const det_ctx_t *c, const uint16_t *hist, uint32_t count,
                                   uint32_t pct)
{
    uint32_t acc = 0, bq = 0;
    for (uint32_t b = 0; b < SPACING_BINS; b++) {
        acc += hist[b];
        if (acc * 100u >= count * pct) {
            bq = b;
            break;
        }
    }
    const int64_t pq = (((int64_t)bq * 2 + 1) << 14) / 2; /* half the bin centre, Q16 */
    /* Try the hypotheses from the largest pitch down; see the tie rule
     * below. */
    static const int32_t num[5] = {2, 3, 1, 2, 1}, den[5] = {1, 2, 1, 3, 2};
    int64_t score[5], ph[5], best = 0;
    for (uint32_t h = 0; h < 5u; h++) {
        ph[h] = (int32_t)pq * num[h] / den[h]; /* pq < 2^22: in 32 bits */
        /* once a larger hypothesis explains 9/10 of the pairs, half the
         * pitch cannot win the rule below */
        score[h] = (h >= 4u && best >= (90 * Q16) / 100) ? 0
                   : ph[h] >= Q16                   ? refine_pitch(c, &ph[h])
                                                    : 0;
        if (score[h] > best)
            best = score[h];
    }
    /* a smaller pitch explains whole multiples of a larger one at least as
     * well (and false edges better): keep the largest hypothesis that
     * explains 3/4 of the pairs and comes within 0.15 of the best */
    for (uint32_t h = 0; h < 5u; h++) {
        /* the hypotheses above the percentile's own must explain 9/10: with
         * few pairs, whole multiples of twice the pitch happen by chance */
        const int64_t need = h < 2u ? (90 * Q16) / 100 : (75 * Q16) / 100;
        if (score[h] < need || score[h] < best - (15 * Q16) / 100)
            continue;
        /* but 2/3 of a pitch explains only its even multiples: when it
         * explains clearly more pairs than x1, the percentile was the 3-bit
         * cluster */
        if (h == 2u && score[3] >= score[2] + (5 * Q16) / 100)
            return ph[3];
        return ph[h];
    }
    return 0;
}

static int32_t coarse_pitch(det_ctx_t *c)
{
    uint16_t hist[SPACING_BINS];
    if (c->ne < 3u)
        return 0;
    if (c->force_ppb_q16 != 0) { /* a retry at a pitch the caller knows better */
        int64_t pf = c->force_ppb_q16;
        if (refine_pitch(c, &pf) == 0)
            pf = c->force_ppb_q16;
        return ink_spread(c, pf);
    }
    for (uint32_t b = 0; b < SPACING_BINS; b++)
        hist[b] = 0;
    const uint32_t count = c->ne - 2u;
    for (uint32_t j = 0; j + 2u < c->ne; j++) {
        uint32_t q = (uint32_t)(c->epos[j + 2u] - c->epos[j]) >> 15; /* half px */
        hist[q < SPACING_BINS ? q : SPACING_BINS - 1u]++;
    }
    /* The 15th percentile of the spacings lies in the two-bit cluster
     * unless the view holds few pairs of one-bit runs (then it is the 3- or
     * 4-bit cluster) or false edges make short pairs (then it is one bit).
     * When no hypothesis from it holds, the 8th and the 25th percentiles
     * are tried: with few pairs of one-bit runs the 15th can fall between
     * clusters. The choice looks at the edges alone, never the sequence. */
    static const uint8_t pct[3] = {15, 8, 25};
    int64_t p = 0;
    for (uint32_t q = 0; q < 3u && p == 0; q++)
        p = pitch_at_percentile(c, hist, count, pct[q]);
    if (p == 0)
        return 0;
    return ink_spread(c, p);
}

/* Measure the ink spread at pitch p (Q16 px, below 2^24: refine_pitch()),
 * move the edges by it, and return p. In 32 bits: the edges lie in
 * [0, 2^28) (N <= 4096 px, Q16), in increasing order (det_find_edges()',
 * as refine_pitch() has them), so a spacing sp is >= 0; a pair counted
 * has n >= 1, so sp >= pp - half and its excess ex = sp - n pp lies in
 * [-half, pp - half): |ex| <= sp, and the sum of them is below the sum of
 * the spacings of neighbours, at most epos[ne-1] - epos[0] < 2^28. */
static int32_t ink_spread(det_ctx_t *c, int64_t p)
{
    /* ink spread: signed excess of short runs, dark runs positive */
    const int32_t pp = (int32_t)p, half = pp / 2;
    /* in locals: a store into epos could alias c->ne */
    const uint32_t ne = c->ne;
    int32_t *const epos = c->epos;
    const int8_t *const eamp = c->eamp;
    int32_t se = 0, ns = 0;
    for (uint32_t j = 0; j + 1u < ne; j++) {
        if ((eamp[j] > 0) == (eamp[j + 1u] > 0))
            continue;
        const int32_t sp = epos[j + 1u] - epos[j];
        const int32_t n = (sp + half) / pp;
        if (n < 1 || n > 4)
            continue;
        const int32_t ex = sp - n * pp;
        se += eamp[j] < 0 ? ex : -ex; /* from a falling edge: a dark run */
        ns++;
    }
    if (ns != 0) {
        const int32_t e = se / (2 * ns); /* per-edge displacement, Q16 px */
        for (uint32_t j = 0; j < ne; j++)
            epos[j] += eamp[j] < 0 ? e : -e; /* falling edges came early */
    }
    return (int32_t)p;
}

/* floor(num / den) for den > 0. By 32-bit divisions when num < 2^32, or
 * when 2^16 <= den < 2^24 and num < 2^(32 + k), k = 32 - bits(den) (the
 * split of det_div_mean(): num = a 2^k + low with a < 2^32, a = q1 den + r1,
 * the quotient q1 2^k + (r1 2^k + low) / den, below 2^(65 - 2 bits(den)) <=
 * 2^31); else by the 64-bit division. */
static uint64_t div_u64_u32(uint64_t num, uint32_t den)
{
    if ((num >> 32) == 0u)
        return (uint32_t)num / den;
    const uint32_t bits = plim_msb64(den) + 1u; /* den < 2^bits */
    const uint32_t k = 32u - bits;
    if (bits < 17u || bits > 24u || (num >> (32u + k)) != 0u)
        return num / den;
    const uint32_t a = (uint32_t)(num >> k);
    const uint32_t q1 = a / den, r1 = a - q1 * den;
    const uint32_t b = (r1 << k) | ((uint32_t)num & ((1u << k) - 1u));
    return ((uint64_t)q1 << k) + b / den;
}

/* Step 2: whole bits between kept neighbours, walking from edge `jc` in
 * direction `dir` (+1 right, -1 left). */
static void walk(det_ctx_t *c, uint32_t jc, int dir)
{
    int64_t ploc = c->ppb0_q16;
    uint32_t last = jc;
    for (int64_t jj = (int64_t)jc + dir; jj >= 0 && jj < (int64_t)c->ne; jj += dir) {
        uint32_t j = (uint32_t)jj;
        int64_t s = iabs64((int64_t)c->epos[j] - c->epos[last]); /* below 2^29 */
        int64_t q = ploc <= (int64_t)UINT32_MAX ? (int64_t)div_u64_u32((uint64_t)s << 16, (uint32_t)ploc)
                                                : (s * Q16) / ploc;
        int64_t nb = (q + Q16_HALF) >> 16;
        if (nb == 0) {
            /* closer than half a bit: keep the stronger transition */
            int a = c->eamp[j] < 0 ? -c->eamp[j] : c->eamp[j];
            int b = c->eamp[last] < 0 ? -c->eamp[last] : c->eamp[last];
            if (a <= b || last == jc) {
                c->eflag[j] |= DET_EDGE_DROP;
                continue;
            }
            c->eflag[last] |= DET_EDGE_DROP;
            c->egi[j] = c->egi[last];
            last = j;
            continue;
        }
        int64_t frac = iabs64(q - nb * Q16);
        if (frac > (Q16 * 35) / 100)
            c->eflag[j] |= DET_EDGE_WEAK;
        if ((c->eamp[j] > 0) == (c->eamp[last] > 0))
            c->eflag[j] |= DET_EDGE_WEAK; /* two rises in a row: one is false */
        c->egi[j] = (int16_t)(c->egi[last] + dir * (int32_t)nb);
        if (!(c->eflag[j] & DET_EDGE_WEAK)) {
            int64_t w = nb < 4 ? nb : 4;
            ploc += ((int64_t)((uint32_t)s / (uint32_t)nb) - ploc) * w / 8; /* nb < 2^28 */
        }
        last = j;
    }
}

/* Step 2b: the walk is sure of its whole-bit steps except where a spacing
 * was ambiguous (flagged weak: dirt, a lost or a false edge); there the
 * count may be one off, and everything beyond would slip with it. So the
 * edges form segments that start at each weak edge, counted outwards from
 * the anchor. Fit the anchor's segment, then add the others nearest first,
 * each shifted by the whole number of bits that best matches the model over
 * its first six edges, measured against the anchor's last six edges by the
 * junction so that the model's own error there cancels (left as the walk
 * counted it if that match is not within 0.3 bit). */
/* Is the whole-bit count between edges b and b+1 in doubt? The walk flags
 * the spacing towards the anchor jc on the outer edge of the two. */
static int seg_break(const uint8_t *fl, uint32_t jc, int64_t b)
{
    return (b + 1 > (int64_t)jc ? fl[b + 1] : fl[b]) & DET_EDGE_WEAK;
}

/* The edges that merge_segments() may put through its fits at every
 * merge, in units of all the view's edges. */
#define DET_MERGE_BUDGET 32

/* The model over the included edges lo..hi (det_fit_edges() on that part
 * of the arrays): a line for an anchor under 64 bits, else a parabola (a
 * higher degree from one side extrapolates badly), refitted without the
 * edges over 0.25 bit off it (dirt, false edges must not bend it), which
 * are flagged aside. Returns the fit's error, if any. */
static int merge_fit(det_ctx_t *c, int64_t lo, int64_t hi)
{
    const int32_t u0 = (int32_t)(c->n * (uint32_t)Q16_HALF), half = (int32_t)(c->n / 2u);
    uint8_t *fl = c->eflag;
    const uint32_t len = (uint32_t)(hi - lo + 1);
    int64_t span = ((int64_t)c->epos[hi] - c->epos[lo]) / c->ppb0_q16;
    uint32_t terms = span < 64 ? 2u : 3u;
    if (terms > c->fit_terms)
        terms = c->fit_terms;
    /* without the RMS residual: fit_and_reassign() fits again after the
     * merge */
    int err = fit_model(&c->fit, terms, half, u0, c->epos + lo, c->egi + lo, fl + lo, len, 0);
    if (err != PLIM_OK)
        return err;
    uint32_t out = 0;
    for (int64_t j = lo; j <= hi; j++) {
        if (fl[j] & DET_EDGE_DROP)
            continue;
        int64_t e = fit_value(&c->fit, det_r_of_u(c, c->epos[j])) - (int64_t)c->egi[j] * Q16;
        if (iabs64(e) > (Q16 * 25) / 100) {
            fl[j] |= DET_EDGE_ASIDE;
            out++;
        }
    }
    if (out != 0u)
        err = fit_model(&c->fit, terms, half, u0, c->epos + lo, c->egi + lo, fl + lo, len, 0);
    return err;
}

static void merge_segments(det_ctx_t *c, uint32_t jc)
{
    const uint32_t ne = c->ne;
    uint8_t *fl = c->eflag;
    uint32_t weak = 0;
    for (uint32_t j = 0; j < ne; j++)
        weak += (fl[j] & DET_EDGE_WEAK) != 0u;
    if (weak == 0u)
        return; /* one segment: nothing to merge */
    /* anchor: the segment with the most edges. Right of jc a segment starts
     * at a weak edge, left of jc it ends at one (weak flags the spacing
     * towards jc) */
    int64_t lo = 0, hi = 0, best_n = -1;
    for (int64_t a = 0; a < (int64_t)ne;) {
        int64_t b = a;
        while (b + 1 < (int64_t)ne && !seg_break(fl, jc, b))
            b++;
        int64_t kept = 0;
        for (int64_t j = a; j <= b; j++)
            kept += !(fl[j] & DET_EDGE_DROP);
        if (kept > best_n) {
            best_n = kept;
            lo = a;
            hi = b;
        }
        a = b + 1;
    }
    /* Each merge refits the model over the included range. On a view of
     * many segments (a grating, a damaged tape) that costs O(segments x
     * edges): 131 million instructions for one grating of 3519 samples.
     * So it does while the edges of all its fits stay within
     * DET_MERGE_BUDGET times the view's edges; beyond that, only once the
     * range has grown by a quarter since its last fit (those ranges sum to
     * at most 5 times the edges). The merge's fits thus cover at most
     * DET_MERGE_BUDGET + 5 times the view's edges, twice with the refits
     * without the edges aside. */
    int64_t fitted = 0; /* edges in the range at the last fit */
    int64_t work = 0;   /* edges in all the fits so far */
    for (;;) {
        if (lo == 0 && hi == (int64_t)ne - 1)
            break;
        const int64_t len = hi - lo + 1;
        if (work + len <= (int64_t)DET_MERGE_BUDGET * (int64_t)ne || len * 4 >= fitted * 5) {
            fitted = len;
            work += len;
            if (merge_fit(c, lo, hi) != PLIM_OK)
                break;
        }
        /* the nearer next segment */
        int right = hi + 1 < (int64_t)ne &&
                    (lo == 0 || (int64_t)c->epos[hi + 1] - c->epos[jc] <
                                    (int64_t)c->epos[jc] - c->epos[lo - 1]);
        int64_t a = right ? hi + 1 : lo - 1, b = a, dir = right ? 1 : -1;
        while (b + dir >= 0 && b + dir < (int64_t)ne && !seg_break(fl, jc, right ? b : b - 1))
            b += dir;
        /* whole-bit offset: its first six edges against the anchor's last
         * six by the junction, so that the model's own error there cancels */
        int64_t sum = 0, cnt = 0, tsum = 0, tcnt = 0;
        for (int64_t j = a; cnt < 6 && (right ? j <= b : j >= b); j += dir) {
            if (fl[j] & (DET_EDGE_DROP | DET_EDGE_ASIDE))
                continue;
            sum += fit_value(&c->fit, det_r_of_u(c, c->epos[j])) - (int64_t)c->egi[j] * Q16;
            cnt++;
        }
        for (int64_t j = a - dir; tcnt < 6 && j >= lo && j <= hi; j -= dir) {
            if (fl[j] & (DET_EDGE_DROP | DET_EDGE_ASIDE))
                continue;
            tsum += fit_value(&c->fit, det_r_of_u(c, c->epos[j])) - (int64_t)c->egi[j] * Q16;
            tcnt++;
        }
        if (cnt > 0) {
            int64_t mean = sum / cnt - (tcnt ? tsum / tcnt : 0);
            int64_t o = (mean + (mean >= 0 ? Q16_HALF : -Q16_HALF)) / Q16;
            int ok = iabs64(mean - o * Q16) < (Q16 * 30) / 100;
            /* not a clear whole-bit shift: keep the walk's count */
            if (ok && o != 0)
                for (int64_t j = a; right ? j <= b : j >= b; j += dir)
                    c->egi[j] = (int16_t)(c->egi[j] + o);
        }
        if (right)
            hi = b;
        else
            lo = b;
    }
    for (uint32_t j = 0; j < ne; j++)
        fl[j] &= (uint8_t)~DET_EDGE_ASIDE;
}

/* Step 3: fit, re-assign to the nearest boundary, drop outliers, refit. */
static int fit_and_reassign(det_ctx_t *c)
{
    const int32_t u0 = (int32_t)(c->n * (uint32_t)Q16_HALF), half = (int32_t)(c->n / 2u);
    /* the grid needs a third of a bit: a cubic suffices (refine.c fits the
     * full model) */
    uint32_t terms = c->fit_terms < 4u ? c->fit_terms : 4u;
    /* a pass's fit gets its RMS residual when it is the last; no leverage
     * (the grid's fits: fit_model(); but after the third pass) */
    for (int pass = 0; pass < 3; pass++) {
        int err = fit_model(&c->fit, terms, half, u0, c->epos, c->egi, c->eflag, c->ne, 0);
        if (err != PLIM_OK)
            return err;
        uint32_t changed = 0;
        /* the sum of squared residuals over the fit's edges, for the RMS
         * when nothing changes: det_fit_rms()'s sum (its r, r24() >> 8,
         * is det_r_of_u()'s: the same reciprocal of half and shift),
         * without a second pass; each term below 0.3^2 bit^2 (Q32) */
        uint64_t ss = 0;
        for (uint32_t j = 0; j < c->ne; j++) {
            const uint32_t fl = c->eflag[j];
            if (fl & DET_EDGE_DROP)
                continue;
            int64_t g = fit_value(&c->fit, det_r_of_u(c, c->epos[j]));
            int64_t gi = (g + Q16_HALF) >> 16;
            const int64_t e = g - gi * Q16;
            if (iabs64(e) > (Q16 * 30) / 100) {
                c->eflag[j] |= DET_EDGE_DROP;
                changed++;
                continue;
            }
            if (gi != c->egi[j]) {
                c->egi[j] = (int16_t)gi;
                changed++;
            }
            if (!(fl & DET_EDGE_ASIDE))
                ss += (uint32_t)((int32_t)e * (int32_t)e);
        }
        /* two kept edges on one boundary: keep the first */
        int32_t prev = -32768;
        for (uint32_t j = 0; j < c->ne; j++) {
            if (c->eflag[j] & DET_EDGE_DROP)
                continue;
            if (c->egi[j] <= prev) {
                c->eflag[j] |= DET_EDGE_DROP;
                changed++;
                continue;
            }
            prev = c->egi[j];
        }
        if (changed == 0u) {
            /* the fit is the one of these assignments, and ss its sum */
            c->fit.rms_q16 = (int64_t)det_isqrt64(ss / c->fit.used);
            return PLIM_OK;
        }
    }
    return det_fit_edges(&c->fit, terms, half, u0, c->epos, c->egi, c->eflag, c->ne);
}

int det_grid_part(det_ctx_t *c)
{
    /* every edge on a boundary inside the part, by the view's grid, and
     * none outside it; then the fit, re-assigned and refitted, over them */
    for (uint32_t j = 0; j < c->ne; j++) {
        const int64_t g = fit_value(&c->fit, det_r_of_u(c, c->epos[j]));
        const int64_t cell = ((g + Q16_HALF) >> 16) - (int64_t)c->gfirst;
        if (cell > (int64_t)c->part_lo && cell < (int64_t)c->part_hi) {
            c->eflag[j] &= (uint8_t)~DET_EDGE_DROP;
            c->egi[j] = (int16_t)(cell + c->gfirst);
        } else {
            c->eflag[j] |= DET_EDGE_DROP;
        }
    }
    if (fit_and_reassign(c) != PLIM_OK || c->fit.used < 6u)
        return PLIM_DET_NOT_FOUND;
    return PLIM_DET_OK;
}

int det_grid(det_ctx_t *c)
{
    if (c->ne < 6u)
        return PLIM_DET_NO_TAPE;
    c->ppb0_q16 = coarse_pitch(c);
    if (c->ppb0_q16 < (Q16 * 18) / 10 || c->ppb0_q16 > 48 * Q16)
        return PLIM_DET_NO_TAPE;
    /* the edge nearest the reference point anchors the walk */
    const int32_t u0 = (int32_t)(c->n * (uint32_t)Q16_HALF);
    uint32_t jc = 0;
    int64_t best = INT64_MAX;
    for (uint32_t j = 0; j < c->ne; j++) {
        int64_t d = iabs64((int64_t)c->epos[j] - u0);
        if (d < best) {
            best = d;
            jc = j;
        }
    }
    c->egi[jc] = 0;
    walk(c, jc, +1);
    walk(c, jc, -1);
    merge_segments(c, jc);
    if (fit_and_reassign(c) != PLIM_OK)
        return PLIM_DET_NO_TAPE;

    if (c->fit.used < 6u || c->fit.used * 2u < c->ne)
        return PLIM_DET_NO_TAPE;
    /* the model must rise across the whole view */
    int64_t d_lo, d_hi;
    int64_t g_lo = det_fit_eval(&c->fit, -Q16, &d_lo);
    int64_t g_hi = det_fit_eval(&c->fit, Q16, &d_hi);
    if (d_lo <= 0 || d_hi <= 0 || g_hi <= g_lo)
        return PLIM_DET_NO_TAPE;
    /* cells at least 60 % in view: most of their central half is visible */
    int64_t gfirst = (g_lo - (4 * Q16) / 10 + Q16 - 1) >> 16; /* ceil */
    int64_t glast = (g_hi + (4 * Q16) / 10) >> 16;            /* floor */
    if (glast - gfirst < 1)
        return PLIM_DET_FEW_BITS;
    if ((uint64_t)(glast - gfirst) > c->max_cells)
        return PLIM_DET_NO_TAPE;
    c->gfirst = (int32_t)gfirst;
    c->ncells = (uint32_t)(glast - gfirst);
    return PLIM_DET_OK;
}
