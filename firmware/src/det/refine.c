/*
 * refine.c - the position of the reference point to a fraction of a bit.
 *
 * Once the offset is known, the decoded sequence says exactly where every
 * transition in view must be: at each boundary g whose two cells differ.
 * Each one is re-located where the profile crosses the local mid-level
 * (level[g-1] + level[g]) / 2 (linear interpolation between the two samples
 * that straddle it, Q16), searching half a bit either side of the grid's
 * prediction; transitions the profile does not show (dirt) are skipped,
 * and so are those next to cells that disagree with the sequence or inside
 * a cluster of such cells (a joint, a foreign stretch, a blob of dirt).
 * Rising and falling transitions alternate, so ink spread and asymmetric
 * blur, which move them in opposite directions, cancel in the fit.
 * The grid model is then refitted to these transitions alone (outliers over
 * 0.25 bit dropped once) and evaluated at the reference point: G_ref (Q16
 * bits) and the pixels per bit there (Q16).
 */
#include "det_internal.h"
#if defined(__ARM_FEATURE_SIMD32)
#include <arm_acle.h>
#include <string.h>
#endif

/* det_bit(), always inline (a call at -Os) */
static PLIM_ALWAYS_INLINE uint32_t bit_at(const uint32_t *bits, uint32_t j)
{
    return (bits[j >> 5] >> (j & 31u)) & 1u;
}

/* A function kept out of its caller, so that its stack frame is gone
 * when the caller goes on (GCC and Clang; elsewhere a plain function). */
#if defined(__GNUC__)
#define REFINE_NOINLINE __attribute__((noinline))
#else
#define REFINE_NOINLINE
#endif

/* Crossing of level t between samples i and i+1 that cross it (a < t <= b
 * or a > t >= b), Q16 sensor coordinate. The fraction (t - a) / (b - a)
 * lies in (0, 1]: its two differences have one sign, and the quotient of
 * their magnitudes (the dividend below 2^32) is the same as the signed one. */
static PLIM_ALWAYS_INLINE int32_t crossing(const det_ctx_t *c, uint32_t i, int32_t t)
{
    const int32_t a = c->p[i], b = c->p[i + 1u];
    const uint32_t num = (uint32_t)(t > a ? t - a : a - t) << 16;
    const uint32_t den = (uint32_t)(b > a ? b - a : a - b);
    return (int32_t)(i * (uint32_t)Q16) + Q16_HALF + (int32_t)(num / den);
}

/* Whether the pair of samples i, i+1 crosses level t the way the
 * transition does (rising: dark to bright); if so and its crossing (Q16
 * px) is nearer u than *bestd, it becomes *best. */
static inline void try_pair(const det_ctx_t *c, int32_t i, int32_t t, int rising, int32_t u,
                            int32_t *best, int32_t *bestd)
{
    const int32_t a = c->p[i], b = c->p[i + 1];
    if (rising ? !(a < t && b >= t) : !(a > t && b <= t))
        return;
    const int32_t x = crossing(c, (uint32_t)i, t);
    const int32_t dist = x > u ? x - u : u - x;
    if (dist < *bestd) {
        *bestd = dist;
        *best = x;
    }
}

/* floor(num / den) for den < 2^16 and num < 2^48 (a quotient below 2^32)
 * by 32-bit divisions: num = hi 2^16 + lo, hi = q1 den + r1, so the
 * quotient is q1 2^16 + (r1 2^16 + lo) / den, each dividend below 2^32. */
static uint32_t div_u48(uint64_t num, uint32_t den)
{
    if ((num >> 32) == 0u)
        return (uint32_t)num / den;
    const uint32_t hi = (uint32_t)(num >> 16), q1 = hi / den, r1 = hi - q1 * den;
    return (q1 << 16) + (((r1 << 16) | ((uint32_t)num & 0xFFFFu)) / den);
}

/* Area estimate of a transition between levels A (left) and B (right)
 * inside [a, b) (0 <= a < b, A != B): the position e of the step with the
 * same integral, e = (B b - A a - integral) / (B - A) (truncated, as int32).
 * Exact for a sharp or symmetrically blurred step (blur moves area across
 * e symmetrically), free of the sample-phase bias of interpolating between
 * two samples. 1 with *x = e when a < e < b, else 0.
 * Without a 64-bit division: the numerator is (B - A) a + r with
 * r = B (b - a) - integral; with D = |B - A| and s = r (B > A) or -r, e
 * lies in (a, b) exactly when D <= s < D (b - a), and is then
 * a + floor(s / D) (s < 2^47, the quotient below b - a: div_u48()).
 * Outside that, e is rejected unless its quotient leaves int32 (|s| of
 * D 2^30 or more, a contrast far below the spread of the samples), where
 * its conversion to int32 is taken as it always was. */
static int area_edge(const det_ctx_t *c, int32_t a, int32_t b, int32_t A, int32_t B, int32_t *x)
{
    const int64_t r = (int64_t)B * (b - a) - det_integral(c, a, b);
    const int64_t s = B > A ? r : -r, D = B > A ? B - A : A - B;
    if (s >= D && s < D * (b - a)) {
        *x = a + (int32_t)div_u48((uint64_t)s, (uint32_t)D);
        return 1;
    }
    if (s > -(D << 30) && s < (D << 30))
        return 0;
    const int32_t e = (int32_t)(((int64_t)(B - A) * a + r) / (B - A));
    *x = e;
    return e > a && e < b;
}

/* Cells of colour `bit` inside runs of at least three: their central half
 * is not lowered by blur from the neighbouring runs. Packed like c->bits. */
static void clean_cells(const uint32_t *pred, uint32_t L, uint32_t bit, uint32_t *out)
{
    const uint32_t words = (L + 31u) / 32u;
    for (uint32_t w = 0; w < words; w++) {
        uint32_t x = bit ? pred[w] : ~pred[w];
        uint32_t prev = w > 0u ? (bit ? pred[w - 1u] : ~pred[w - 1u]) : 0u;
        uint32_t next = w + 1u < words ? (bit ? pred[w + 1u] : ~pred[w + 1u]) : 0u;
        uint32_t left = (x << 1) | (prev >> 31);  /* bit j: cell j-1 */
        uint32_t right = (x >> 1) | (next << 31); /* bit j: cell j+1 */
        out[w] = x & left & right;
    }
    if (L & 31u)
        out[words - 1u] &= (1u << (L & 31u)) - 1u;
    if (L > 0u)
        out[(L - 1u) >> 5] &= ~(1u << ((L - 1u) & 31u)); /* last cell: no right neighbour */
    out[0] &= ~1u;
}

/* The full levels' reach: the clean cells within 24 cells of a boundary
 * count (left: j - l <= 24, right: r - j < 24). */
#define FULL_REACH 24

/* The first clean cell at or after k, L + FULL_REACH when none (beyond
 * the reach of every boundary 0..L): a word scan. */
static uint32_t next_clean(const uint32_t *clean, uint32_t L, uint32_t k)
{
    while (k < L) {
        uint32_t x = clean[k >> 5] & ~((1u << (k & 31u)) - 1u);
        if (x != 0u) {
            k = (k & ~31u) + plim_lsb32(x);
            return k < L ? k : L + FULL_REACH;
        }
        k = (k & ~31u) + 32u;
    }
    return L + FULL_REACH;
}

/* The clean cells of one colour nearest a boundary j that only moves
 * right: the two before it (l1 > l2, -1 - FULL_REACH when none) and the two
 * at or after it (r1 < r2, L + FULL_REACH when none: next_clean()); a cell
 * none is out of reach of every boundary 0..L, so the reach test alone
 * leaves it out. Each clean cell is passed once per view. */
typedef det_near_clean_t near_clean_t;

/* Start t at boundary 0 of the L cells (cell indices) of mask clean. */
static void near_init(near_clean_t *t, const uint32_t *clean, uint32_t L)
{
    t->clean = clean;
    t->l1 = t->l2 = -1 - FULL_REACH;
    t->r1 = next_clean(clean, L, 0);
    t->r2 = t->r1 < L ? next_clean(clean, L, t->r1 + 1u) : t->r1;
}

/* The full level of a colour near boundary j (between cells j-1 and j),
 * j not below the last call's: the mean level of the two nearest clean
 * cells of that colour on each side within FULL_REACH cells (both sides
 * cancel an illumination gradient to first order); -1 if there are none. */
static int32_t full_level(const det_ctx_t *c, near_clean_t *t, uint32_t j)
{
    const uint32_t L = c->ncells;
    while (t->r1 < j) {
        t->l2 = t->l1;
        t->l1 = (int32_t)t->r1;
        t->r1 = t->r2;
        t->r2 = t->r2 < L ? next_clean(t->clean, L, t->r2 + 1u) : t->r2;
    }
    uint32_t sum = 0, got = 0; /* at most 4 levels below 2^16 */
    if ((int32_t)j - t->l1 <= FULL_REACH) {
        sum += c->level[t->l1];
        got++;
        if ((int32_t)j - t->l2 <= FULL_REACH) {
            sum += c->level[t->l2];
            got++;
        }
    }
    if (t->r1 - j < (uint32_t)FULL_REACH) {
        sum += c->level[t->r1];
        got++;
        if (t->r2 - j < (uint32_t)FULL_REACH) {
            sum += c->level[t->r2];
            got++;
        }
    }
    return got == 0u ? -1 : (int32_t)(sum / got);
}

/* Cells read the other colour than the sequence says (not erased ones:
 * dirt erases runs of cells, and the cells between two blobs are clean).
 * Packed like c->bits; words past the view are 0. */
static uint32_t bad_word(const det_ctx_t *c, const uint32_t *pred, uint32_t w)
{
    const uint32_t L = c->ncells;
    if (w * 32u >= L)
        return 0u;
    uint32_t x = ~c->erased[w] & (c->bits[w] ^ pred[w]);
    if (L - w * 32u < 32u)
        x &= (1u << (L - w * 32u)) - 1u;
    return x;
}

/* The first bad cell at or after k (L when none): a word scan. */
static uint32_t next_bad(const det_ctx_t *c, const uint32_t *pred, uint32_t k)
{
    const uint32_t L = c->ncells;
    while (k < L) {
        uint32_t x = bad_word(c, pred, k >> 5) & ~((1u << (k & 31u)) - 1u);
        if (x != 0u) {
            k = (k & ~31u) + plim_lsb32(x);
            return k < L ? k : L;
        }
        k = (k & ~31u) + 32u;
    }
    return L;
}

/* Cells read the other colour closer than this (cells) mark the cells
 * between them as a cluster: a stretch printed for another position or
 * the edge of a joint reads a run of disagreeing cells with agreeing ones
 * among them (half of a foreign stretch agrees by chance). The transitions
 * between those agreeing cells are not the tape's either: they sit on the
 * other stretch's grid and pull the fit. */
#define DET_CLUSTER_GAP 6u

void det_cluster_mask(const det_ctx_t *c, const uint32_t *pred, uint32_t *out)
{
    const uint32_t L = c->ncells;
    for (uint32_t w = 0; w < (L + 31u) / 32u; w++)
        out[w] = 0u;
    int32_t prev = -1;
    for (uint32_t k = next_bad(c, pred, 0); k < L; k = next_bad(c, pred, k + 1u)) {
        /* k itself, and the cells since the last bad one when it is close */
        uint32_t from = prev >= 0 && k - (uint32_t)prev <= DET_CLUSTER_GAP ? (uint32_t)prev + 1u : k;
        for (uint32_t i = from; i <= k; i++)
            out[i >> 5] |= 1u << (i & 31u);
        prev = (int32_t)k;
    }
}

void det_locate_init(const det_ctx_t *c, const det_decode_t *d, int32_t half_bit_q16,
                     det_locate_t *l)
{
    det_predict(c->cfg->seq, d, c->ncells, l->pred);
    det_locate_init_pred(c, NULL, half_bit_q16, l);
}

void det_locate_init_pred(const det_ctx_t *c, const uint32_t *pred, int32_t half_bit_q16,
                          det_locate_t *l)
{
    const uint32_t L = c->ncells;
    if (pred != NULL)
        for (uint32_t w = 0; w < (L + 31u) / 32u; w++)
            l->pred[w] = pred[w];
    clean_cells(l->pred, L, 0, l->clean[0]);
    clean_cells(l->pred, L, 1, l->clean[1]);
    near_init(&l->near[0], l->clean[0], L);
    near_init(&l->near[1], l->clean[1], L);
    l->half_bit = half_bit_q16;
}

/* A transition next to a cell that is not what the sequence says (erased,
 * or read the other colour: dirt, a joint's grey, cells beyond a slip of
 * the grid) is not located: its levels are not the tape's, and it would
 * pull the fit towards whatever is there. Nor one inside a cluster of
 * cells read the other colour. A word of boundaries at a time. */
void det_wanted_mask(const det_ctx_t *c, const uint32_t *pred, uint32_t *out)
{
    const uint32_t L = c->ncells, words = (L + 31u) / 32u;
    /* the clusters into out first, each word replaced by its boundaries
     * once read (no second array on the stack) */
    det_cluster_mask(c, pred, out);
    uint32_t pprev = 0, okprev = 0;
    for (uint32_t w = 0; w < words; w++) {
        const uint32_t ok = ~c->erased[w] & ~out[w];
        const uint32_t pl = (pred[w] << 1) | (pprev >> 31), okl = (ok << 1) | (okprev >> 31);
        uint32_t tr = pred[w] ^ pl;
        if (w == 0u)
            tr &= ~1u;
        if (w + 1u == words && (L & 31u))
            tr &= (1u << (L & 31u)) - 1u;
        out[w] = tr & ok & okl;
        pprev = pred[w];
        okprev = ok;
    }
}

/* The crossing of the mid-level t of a transition near u within the
 * half-bit reach of l (refine.c's search): every sample pair of the reach,
 * the crossing nearest u; or (near != 0, the fast path) outward from u, the
 * first sample pair that crosses (within a pixel of the nearest). Returns
 * that crossing (Q16 px, above half a pixel), or -1 when none crosses. */
static REFINE_NOINLINE int32_t find_crossing(const det_ctx_t *c, const det_locate_t *l,
                                              int rising, int32_t t, int32_t u, int near)
{
    const int32_t half_bit = l->half_bit;
    int32_t lo = (u - half_bit) >> 16, hi = (u + half_bit) >> 16;
    if (lo < 0)
        lo = 0;
    if (hi > (int32_t)c->n - 2)
        hi = (int32_t)c->n - 2;
    int32_t best = 0, bestd = INT32_MAX;
    if (near) {
        /* pair i spans the sample centres i + 1/2 .. i + 3/2 */
        const int32_t i0 = (u - Q16_HALF) >> 16;
        for (int32_t k = 0; bestd == INT32_MAX && (i0 + k <= hi || i0 - k >= lo); k++) {
            for (int32_t side = 0; side < (k > 0 ? 2 : 1); side++) {
                const int32_t i = side ? i0 - k : i0 + k;
                if (i < lo || i > hi)
                    continue;
                try_pair(c, i, t, rising, u, &best, &bestd);
            }
        }
    } else if (lo <= hi) {
        /* every pair of the reach, left to right. The levels of a falling
         * transition are flipped (65535 - v reverses their order), so that
         * one test serves both: a < t <= b. The crossings of successive
         * pairs lie in successive pixels, so once one lies at or right of
         * u, those after it are further away: the scan stops there.
         * Over the samples lo..hi+1 in two steps per crossing: to the next
         * sample below t, then to the next one at or above it, the pair
         * that ends there crossing. */
        const uint16_t *const p = c->p, *const qe = p + hi + 1;
        const uint32_t f = rising ? 0u : 0xFFFFu, tf = (uint32_t)t ^ f;
        const uint16_t *q = p + lo;
        for (;;) {
            while ((*q ^ f) >= tf) /* not the start of a crossing pair */
                if (++q == qe)
                    goto scanned;
            do /* below t: the pair from q crosses if q + 1 is not below it */
                if (++q > qe)
                    goto scanned;
            while ((*q ^ f) < tf);
            const int32_t x = crossing(c, (uint32_t)(q - p) - 1u, t);
            const int32_t dist = x > u ? x - u : u - x;
            if (dist < bestd) {
                bestd = dist;
                best = x;
            }
            if (x >= u || q == qe)
                break;
        }
    scanned:;
    }
    return bestd != INT32_MAX ? best : -1;
}

/* The steepest step |p[i+1] - p[i]| of the pairs i = ia..ib, at least 1
 * (1 when ia > ib), profile units. On the Cortex-M7 the five pairs of the
 * usual case (samples ia..ia+5) two at a time in the halves of a word
 * (condition.c's DSP instructions: __usub16 sets a half's GE flags when
 * the first operand's half is at least the second's, __sel takes each half
 * from its first operand where they are set): |b - a| per half is b - a
 * where b >= a, else a - b; the larger halves of two words the same way.
 * Elsewhere the five pairs one by one, without the loop. */
static int32_t steepest(const uint16_t *p, int32_t ia, int32_t ib)
{
    int32_t steep = 1;
#if defined(__ARM_FEATURE_SIMD32)
    if (ib - ia == 4) {
        const uint16_t *q = p + ia;
        uint32_t w0, w1, w2, w3, w4; /* samples k, k + 1 of q in word k */
        memcpy(&w0, q, 4u);
        memcpy(&w1, q + 1, 4u);
        memcpy(&w2, q + 2, 4u);
        memcpy(&w3, q + 3, 4u);
        memcpy(&w4, q + 4, 4u);
        const uint32_t n01 = __usub16(w0, w1), d01 = __sel(__usub16(w1, w0), n01);
        const uint32_t n23 = __usub16(w2, w3), d23 = __sel(__usub16(w3, w2), n23);
        const uint32_t n34 = __usub16(w3, w4), d34 = __sel(__usub16(w4, w3), n34);
        (void)__usub16(d01, d23); /* pairs 0, 2, 3 and 1, 3, 4 in the halves */
        const uint32_t m = __sel(d01, d23);
        (void)__usub16(m, d34);
        const uint32_t mm = __sel(m, d34), lo = mm & 0xFFFFu, hi = mm >> 16;
        const uint32_t all = lo > hi ? lo : hi;
        return all > 1u ? (int32_t)all : 1;
    }
#else
    if (ib - ia == 4) { /* the usual case: its five steps without a loop, */
        const uint16_t *q = p + ia; /* the largest |step| of the largest and the smallest step */
        const int32_t d0 = q[1] - q[0], d1 = q[2] - q[1], d2 = q[3] - q[2], d3 = q[4] - q[3],
                      d4 = q[5] - q[4];
        const int32_t hi01 = d0 > d1 ? d0 : d1, hi23 = d2 > d3 ? d2 : d3;
        const int32_t lo01 = d0 < d1 ? d0 : d1, lo23 = d2 < d3 ? d2 : d3;
        const int32_t hi03 = hi01 > hi23 ? hi01 : hi23, lo03 = lo01 < lo23 ? lo01 : lo23;
        const int32_t hi = hi03 > d4 ? hi03 : d4, lo = lo03 < d4 ? lo03 : d4;
        const int32_t all = hi > -lo ? hi : -lo;
        return all > 1 ? all : 1;
    }
#endif
    if (ia <= ib) {
        int32_t prev = p[ia];
        for (int32_t i = ia; i <= ib; i++) {
            const int32_t v = p[i + 1], dv = v > prev ? v - prev : prev - v;
            steep = dv > steep ? dv : steep;
            prev = v;
        }
    }
    return steep;
}

int det_locate_edge_how(const det_ctx_t *c, det_locate_t *l, uint32_t j, int32_t u, int near,
                        int32_t *pos)
{
    const uint32_t b0 = bit_at(l->pred, j - 1u), b1 = bit_at(l->pred, j);
    const int32_t half_bit = l->half_bit;
    const int rising = b0 == 1u; /* black to white: dark to bright */
    const int32_t t = ((int32_t)c->level[j - 1u] + (int32_t)c->level[j]) / 2;
    int32_t best = find_crossing(c, l, rising, t, u, near);
    if (best < 0)
        return 0;
    /* area estimate over the transition itself: the crossing +- (1 px +
     * the edge width, (B - A) / steepest step), within half a bit */
    int32_t A = full_level(c, &l->near[b0], j), B = full_level(c, &l->near[b1], j);
    if (A < 0)
        A = c->level[j - 1u];
    if (B < 0)
        B = c->level[j];
    /* the steepest step of the pairs i0 - 2 .. i0 + 2 inside the profile */
    const int32_t i0 = best >> 16, ia = i0 < 2 ? 0 : i0 - 2;
    const int32_t ib = i0 + 2 > (int32_t)c->n - 2 ? (int32_t)c->n - 2 : i0 + 2;
    const int32_t steep = steepest(c->p, ia, ib);
    int32_t contrast = B > A ? B - A : A - B;
    /* contrast below 2^16: the dividend below 2^32, unsigned */
    int64_t hw = Q16 + (int64_t)(((uint32_t)contrast << 16) / (uint32_t)steep);
    if (hw > half_bit)
        hw = half_bit;
    int32_t a = best - (int32_t)hw, b = best + (int32_t)hw;
    if (a >= 0 && b <= (int32_t)(c->n * (uint32_t)Q16) && A != B) {
        int32_t x;
        if (area_edge(c, a, b, A, B, &x))
            best = x;
    }
    *pos = best;
    return 1;
}

/* The transitions the decoded offset d predicts, located one by one into
 * c->epos, egi, eflag, eamp (det_wanted_mask(): the boundaries whose two
 * cells were read as predicted, outside clusters); the count of those
 * wanted into *expected. Returns the edges located. Apart from
 * det_refine() (noinline) so that its workspace on the stack is gone when
 * the grid is fitted. */
static REFINE_NOINLINE uint32_t locate_all(det_ctx_t *c, const det_decode_t *d,
                                           uint32_t *expected)
{
    const uint32_t words = (c->ncells + 31u) / 32u;
    det_locate_t loc;
    det_locate_init(c, d, (int32_t)(c->ppb0_q16 / 2), &loc);
    uint32_t want[DET_VIEW_WORDS];
    det_wanted_mask(c, loc.pred, want);
    uint32_t ne = 0, n = 0;
    det_cursor_t cur;
    det_cursor_init(c, &cur);
    /* the edge arrays and their bound in hand: the byte stores below could
     * alias c's fields, which would be read again after each */
    int32_t *const epos = c->epos;
    int16_t *const egi = c->egi;
    uint8_t *const eflag = c->eflag;
    int8_t *const eamp = c->eamp;
    const uint32_t max_edges = c->max_edges;
    const int32_t gfirst = c->gfirst;
    for (uint32_t wd = 0; wd < words; wd++) {
        for (uint32_t x = want[wd]; x != 0u; x &= x - 1u) {
            if (ne >= max_edges)
                goto done;
            const uint32_t j = wd * 32u + plim_lsb32(x);
            n++;
            const int32_t u = det_cursor_u(c, &cur, (gfirst + (int32_t)j) * Q16);
            if (!det_locate_edge_how(c, &loc, j, u, 0, &epos[ne]))
                continue;
            egi[ne] = (int16_t)(gfirst + (int32_t)j);
            eflag[ne] = 0;
            eamp[ne] = (int8_t)(bit_at(loc.pred, j - 1u) == 1u ? 1 : -1);
            ne++;
        }
    }
done:
    *expected = n;
    return ne;
}

/* The residual of edge j about c->fit, bits Q16. */
static PLIM_ALWAYS_INLINE int64_t residual(const det_ctx_t *c, uint32_t j)
{
    return det_fit_eval(&c->fit, det_r_of_u(c, c->epos[j]), NULL) - (int64_t)c->egi[j] * Q16;
}

/* Ink spread moves rising and falling transitions apart by 2e: measure e
 * from the mean residual of each kind about c->fit (the grid the
 * transitions were predicted from) and take it out of the ne edges'
 * positions. Rising and falling transitions alternate, so the grid's own
 * error there is common to both kinds and leaves their difference. Apart
 * from det_refine() (noinline), as outliers(). */
static REFINE_NOINLINE void spread(det_ctx_t *c, uint32_t ne)
{
    int64_t sr = 0, sf = 0;
    uint32_t nr = 0, nf = 0; /* at most ne < 2^31 */
    for (uint32_t j = 0; j < ne; j++) {
        const int64_t e = residual(c, j);
        if (c->eamp[j] > 0) {
            sr += e;
            nr++;
        } else {
            sf += e;
            nf++;
        }
    }
    /* Q16 bits, then px Q16 */
    const int64_t e_bits = (nr > 0u && nf > 0u) ? (sr / (int64_t)nr - sf / (int64_t)nf) / 2 : 0;
    const int32_t e_px = (int32_t)((e_bits * c->ppb0_q16) >> 16);
    for (uint32_t j = 0; j < ne; j++)
        c->epos[j] += c->eamp[j] > 0 ? -e_px : e_px;
}

/* The edges over 0.25 bit off c->fit (dirt, a false crossing) flagged
 * DET_EDGE_DROP; 1 when there was one (a refit). */
static REFINE_NOINLINE uint32_t outliers(det_ctx_t *c, uint32_t ne)
{
    uint32_t changed = 0;
    for (uint32_t j = 0; j < ne; j++) {
        if (c->eflag[j] & DET_EDGE_DROP)
            continue;
        const int64_t e = residual(c, j);
        if (e > Q16 / 4 || e < -Q16 / 4) {
            c->eflag[j] |= DET_EDGE_DROP;
            changed = 1;
        }
    }
    return changed;
}

int det_refine(det_ctx_t *c, const det_decode_t *d, int64_t *g_ref_q16,
               uint32_t *ppb_q16)
{
    uint32_t expected;
    const uint32_t ne = locate_all(c, d, &expected);
    c->ne = ne;
    const int32_t u0 = (int32_t)(c->n * (uint32_t)Q16_HALF), half = (int32_t)(c->n / 2u);
    const uint32_t terms = c->fit_terms;
    /* the ink spread out (about the grid that predicted the transitions),
     * one fit, and a refit only when edges off it were dropped; the RMS residual
     * of the fit kept: of the refit, or of this one when none was dropped
     * (the same edges) */
    spread(c, ne);
    int err = det_fit_model(&c->fit, terms, half, u0, c->epos, c->egi, c->eflag, ne);
    if (err != PLIM_OK)
        return PLIM_DET_NO_TAPE;
    const uint32_t changed = outliers(c, ne);
    if (changed) {
        err = det_fit_edges(&c->fit, terms, half, u0, c->epos, c->egi, c->eflag, ne);
        if (err != PLIM_OK)
            return PLIM_DET_NO_TAPE;
    } else {
        det_fit_rms(&c->fit, u0, c->epos, c->egi, c->eflag, ne);
    }
    c->expected = expected;
    int64_t dg;
    *g_ref_q16 = det_fit_eval(&c->fit, 0, &dg);
    if (dg <= 0)
        return PLIM_DET_BAD_FIT;
    /* dG/dr bits per unit r; r = 1 is N/2 pixels */
    *ppb_q16 = (uint32_t)(((int64_t)half * Q16 * Q16) / dg);
    return PLIM_DET_OK;
}
