/*
 * condition.c - profile conditioning: range checks, levels, noise and the
 * derivative used to find transitions.
 *
 * The derivative at sample i is g(i) = sum_{k=1..w} (p[i+k] - p[i-k]), in
 * profile units (at most 2*w*65535, int32), located at the centre of sample
 * i. Illumination changes scale g but not where its extrema are, so nothing
 * here normalises levels: thresholds are relative to the profile's own
 * derivative statistics (a low percentile for the noise, a high one for the
 * edges), which survives the long runs of an m-sequence.
 */
#include "det_internal.h"

static int is_full_scale(uint32_t v)
{
    for (uint32_t k = 8; k <= 16u; k++)
        if (v == (1u << k) - 1u)
            return 1;
    return 0;
}

#if defined(__ARM_FEATURE_SIMD32)
#include <arm_acle.h>
#include <string.h>
/* The smallest and largest sample, two at a time in the halves of a word
 * (the Cortex-M7's DSP instructions: __usub16 sets a half's GE flags when
 * the first operand's half is at least the second's, __sel takes each half
 * from its first operand where they are set): lo and hi hold the least
 * and the largest of the samples seen in each half. p[0] and p[n - 1] go
 * in first, both halves, so that the words read lie at even indices from
 * the first 4-byte aligned sample up to the last before an aligned end. */
static void min_max(const uint16_t *p, uint32_t n, uint32_t *vmin, uint32_t *vmax)
{
    const uint16_t *q = p, *end = p + n;
    uint32_t lo = p[0] * 0x10001u, hi = lo, v = p[n - 1u] * 0x10001u;
    (void)__usub16(lo, v);
    lo = __sel(v, lo);
    (void)__usub16(v, hi);
    hi = __sel(v, hi);
    q += ((uintptr_t)q >> 1) & 1u;
    end -= ((uintptr_t)end >> 1) & 1u;
    do { /* n >= 128: q < end */
        memcpy(&v, q, 4u); /* one aligned load */
        (void)__usub16(lo, v);
        lo = __sel(v, lo);
        (void)__usub16(v, hi);
        hi = __sel(v, hi);
    } while ((q += 2) < end);
    const uint32_t l0 = lo & 0xffffu, l1 = lo >> 16, h0 = hi & 0xffffu, h1 = hi >> 16;
    *vmin = l0 < l1 ? l0 : l1;
    *vmax = h0 > h1 ? h0 : h1;
}
#else
static void min_max(const uint16_t *p, uint32_t n, uint32_t *vmin, uint32_t *vmax)
{
    uint32_t lo = 65535u, hi = 0;
    for (uint32_t i = 0; i < n; i++) { /* a loop the compiler vectorises */
        const uint32_t v = p[i];
        lo = v < lo ? v : lo;
        hi = v > hi ? v : hi;
    }
    *vmin = lo;
    *vmax = hi;
}
#endif

/* Levels and saturation. Errors: PLIM_E_FLAT, PLIM_E_SATURATED. */
static int levels(det_ctx_t *c)
{
    uint32_t vmin, vmax;
    min_max(c->p, c->n, &vmin, &vmax);
    c->vmin = vmin;
    c->vmax = vmax;
    if (vmax == vmin)
        return PLIM_E_FLAT;
    if (is_full_scale(vmax)) { /* count the samples at full scale */
        uint32_t at_max = 0;
        for (uint32_t i = 0; i < c->n; i++)
            at_max += c->p[i] == vmax;
        if (at_max * 2u >= c->n)
            return PLIM_E_SATURATED;
    }
    return PLIM_OK;
}

#define HIST_BINS 128u

/* The histogram of |g| over samples lo..hi-1 (lo < hi) at half-width w,
 * into HIST_BINS bins of 1/scale (Q32 bins per unit) each; over a pointer
 * to the sample, |g| as (g ^ m) - m with m = -(g's sign bit) (all ones when
 * g < 0; by an unsigned shift, which C defines for every g). */
static PLIM_ALWAYS_INLINE void deriv_hist(const uint16_t *p, uint32_t lo, uint32_t hi,
                                          uint64_t scale, uint32_t *hist, uint32_t w)
{
    const uint16_t *q = p + lo, *const end = p + hi;
    do {
        int32_t g = (int32_t)q[1] - (int32_t)q[-1];
        for (uint32_t k = 2; k <= w; k++)
            g += (int32_t)q[k] - (int32_t)q[-(int32_t)k];
        const uint32_t m = 0u - ((uint32_t)g >> 31);
        const uint32_t a = ((uint32_t)g ^ m) - m; /* |g| */
        /* a scale * 2^-32 <= HIST_BINS - 1 */
        hist[(uint32_t)(((uint64_t)a * scale) >> 32)]++;
    } while (++q != end);
}

#if defined(__ARM_FEATURE_SIMD32)
/* deriv_hist() at half-width 1 over samples 1..n-2 for p 4-byte aligned,
 * n even and scale below 2^32 (Q32 bins per unit), two samples a word:
 * the words of samples i-1, i and of i+1, i+2 (i odd: aligned, one load a
 * pair) give g(i) and g(i+1) in their halves, |g| of each as the larger
 * sample less the smaller (__usub16 sets the halves' GE flags, __sel
 * takes the larger or the smaller there), 0..65535 in a half each. Apart
 * (noinline), where the registers are its own. */
static __attribute__((noinline)) void deriv_hist_pairs(const uint16_t *p, uint32_t n,
                                                       uint32_t scale, uint32_t *hist)
{
    uint32_t a, b;
    memcpy(&a, p, 4u);
    for (uint32_t k = (n - 2u) / 2u; k != 0u; k--) {
        memcpy(&b, p += 2, 4u);
        (void)__usub16(b, a);
        const uint32_t d = __usub16(__sel(b, a), __sel(a, b)); /* |g(i)|, |g(i+1)| */
        hist[(uint32_t)(((uint64_t)(d & 0xffffu) * scale) >> 32)]++;
        hist[(uint32_t)(((uint64_t)(d >> 16) * scale) >> 32)]++;
        a = b;
    }
}
#endif

/* Edge threshold from the distribution of |g|: noise sigma from the 25th
 * percentile (0.32 sigma for Gaussian noise), edge strength from the 95th.
 * thr = clamp(4 sigma, 0.12 g95, 0.45 g95). */
static void threshold(det_ctx_t *c)
{
    uint32_t hist[HIST_BINS];
    /* |g| <= 2 w (vmax - vmin): one pass, bins fixed by the level range.
     * gmax in 2..6 * 65535 (vmax > vmin, w <= 3): below 2^19, so the
     * figures from it below stay in 32 bits (non-negative: the same
     * values as in 64) */
    const uint32_t gmax = 2u * c->dw * (c->vmax - c->vmin);
    const uint32_t lo = c->dw, hi = c->n - c->dw;
    for (uint32_t b = 0; b < HIST_BINS; b++)
        hist[b] = 0;
    const uint64_t scale = ((uint64_t)(HIST_BINS - 1u) << 32) / gmax; /* bins per unit, Q32 */
#if defined(__ARM_FEATURE_SIMD32)
    /* the common case two samples at a time, the same counts */
    if (c->dw == 1u && scale >> 32 == 0u && ((uintptr_t)c->p & 3u) == 0u && (c->n & 1u) == 0u)
        deriv_hist_pairs(c->p, c->n, (uint32_t)scale, hist);
    else
#endif
        DET_FOR_WIDTH(c->dw, deriv_hist, c->p, lo, hi, scale, hist);
    const uint32_t total = hi - lo;
    /* the bins up to the 95th percentile's: b25 <= b95 (acc >= 0.95 total
     * holds acc >= 0.25 total), so both are found there */
    uint32_t acc = 0, b25 = HIST_BINS, b95 = HIST_BINS;
    for (uint32_t b = 0; b < HIST_BINS && b95 == HIST_BINS; b++) {
        acc += hist[b];
        if (b25 == HIST_BINS && acc * 4u >= total)
            b25 = b;
        if (acc * 20u >= total * 19u)
            b95 = b;
    }
    /* bin centres in derivative units (bins <= HIST_BINS: below 2^27) */
    const uint32_t p25 = ((2u * b25 + 1u) * gmax) / (2u * (HIST_BINS - 1u));
    const uint32_t p95 = ((2u * b95 + 1u) * gmax) / (2u * (HIST_BINS - 1u));
    uint32_t sigma = (p25 * 100u) / 32u;
    /* integer samples: never below the quantisation of the difference */
    if (sigma < c->dw)
        sigma = c->dw;
    uint32_t thr = 4u * sigma;
    if (thr < (p95 * 12u) / 100u)
        thr = (p95 * 12u) / 100u;
    if (thr > (p95 * 45u) / 100u)
        thr = (p95 * 45u) / 100u;
    if (thr < 1u)
        thr = 1u;
    c->thr = (int32_t)thr;
    c->ashift = 0;
    while ((gmax >> c->ashift) > 127)
        c->ashift++;
}

int det_condition(det_ctx_t *c)
{
    int err = levels(c);
    if (err != PLIM_OK)
        return err;
    threshold(c);
    return PLIM_OK;
}
