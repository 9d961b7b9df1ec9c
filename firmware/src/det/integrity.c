/*
 * integrity.c - the bound on a false or wrong reading.
 *
 * In the spirit of the report's section 3.5: suppose the L bits in view had
 * nothing to do with the tape (each bit 0 or 1 with probability 1/2, which
 * is the worst case the report argues for). The chance that they agree with
 * the sequence at some offset, in either direction, in all but at most e
 * bits is at most
 *
 *     P = 2 (2^M - 1) sum_{i<=e} C(L, i) / 2^L
 *       = 2 (2^M - 1) C(L, e) S / 2^L,   S = sum_{i<=e} C(L, i) / C(L, e)
 *
 * with 1 <= S <= e + 1 (e < L/2). S is summed term by term, each term
 * rounded up, so the result stays an upper bound.
 *
 * The same bound holds for reading the tape at a wrong offset: those bits
 * are the sequence at another offset, which for an m-sequence agrees with
 * this one like random bits. det_false_log2_q16() returns log2 P, Q16.
 * Erased bits (grey levels, decided from the signal before any comparison
 * with the sequence) are simply not counted in L. The detector reports it
 * and accepts a reading only when it is at most cfg->max_false_log2_q16
 * (default -14: 6.1e-5; 32 clean bits of family 16 give -15). Logarithms
 * are integer (repeated squaring, Q32), summed in Q32 and rounded up to Q16
 * once.
 *
 * Tracking (detect.c, plim_det_run_prior()): a decode that considers only W
 * offsets of one direction (the prior's window) is false only if the bits
 * agree with one of those W, so P = W sum_{i<=e} C(L, i) / 2^L, log2 (2
 * (2^M - 1) / W) bits smaller: det_false_log2_cand_q16(W, L, e), rounded up
 * the same way.
 */
#include "det_internal.h"

/* log2 x (x >= 1) in Q32, at most 2^-29 below the true value: the integer
 * part exactly (the highest set bit), then 32 fraction bits by repeated
 * squaring of the mantissa (Q30; each squaring truncates by under 2^-30,
 * which shrinks by half at every later bit). The mantissa stays in
 * [2^30, 2^31) between squarings: its square, below 2^62, is one 32x32-bit
 * product, and the square >> 30 (below 2^32) a 32-bit value. */
int64_t det_log2_q32(uint64_t x)
{
    const uint32_t ip = plim_msb64(x);
    uint32_t m = (uint32_t)(ip >= 30u ? x >> (ip - 30u) : x << (30u - ip)); /* [1, 2), Q30 */
    if (m == (1u << 30))
        return (int64_t)ip << 32; /* a mantissa of 1 squares to 1: every fraction bit 0 */
    uint32_t frac = 0;
    for (uint32_t b = 0; b < 32u; b++) {
        m = (uint32_t)(((uint64_t)m * m) >> 30);
        const uint32_t top = m >> 31; /* the square is 2 or more: the next bit is 1 */
        m >>= top;
        frac = (frac << 1) | top;
    }
    return ((int64_t)ip << 32) + (int64_t)frac;
}

int32_t det_log2_q16(uint64_t x)
{
    if (x == 0u)
        return INT32_MIN;
    return (int32_t)(det_log2_q32(x) >> 16);
}

/* S = sum_{i<=e} C(L, i) / C(L, e) in Q30, rounded up: the terms
 * t_0 = 1, t_{k+1} = t_k (e - k) / (L - e + 1 + k), each rounded up. Once a
 * term is down to one unit, the e - k terms left are counted as one unit
 * each (at most 2^-19 in all for L <= 2048). Units: Q30 (1 = 2^30), below
 * (e + 1) 2^30 < 2^42. */
static uint64_t tail_sum_q30(uint32_t bits, uint32_t errors)
{
    uint64_t t = (uint64_t)1 << 30, s = t;
    for (uint32_t k = 0; k < errors; k++) {
        if (t <= 1u)
            return s + (uint64_t)(errors - k);
        const uint64_t den = (uint64_t)bits - errors + 1u + k;
        t = (t * (errors - k) + den - 1u) / den;
        s += t;
    }
    return s;
}

/* log2 P (Q16, <= 0) for L = bits counted, e = errors among them, and
 * `candidates` offsets that could have been read (at least 1): the bound
 * with candidates in place of 2 (2^M - 1), for a decode that considered
 * only those (detect.c: tracking, a window of offsets in one direction;
 * a part of the view, every offset times every part it was chosen from).
 * P = candidates sum_{i<=e} C(L, i) / 2^L, rounded up as below. */
int32_t det_false_log2_cand_q16(uint64_t candidates, uint32_t bits, uint32_t errors)
{
    if (bits == 0u || errors * 2u >= bits)
        return 0; /* no evidence at all: P <= 1 */
    if (candidates == 0u)
        candidates = 1u;
    /* in Q32; log2 (2 x) = 1 + log2 x exactly in det_log2_q32() (the same
     * mantissa), so 2 (2^M - 1) candidates give det_false_log2_q16() */
    int64_t l = det_log2_q32(candidates) - ((int64_t)bits << 32);
    for (uint32_t i = 0; i < errors; i++)
        l += det_log2_q32(bits - i) - det_log2_q32(i + 1u);
    l += det_log2_q32(tail_sum_q30(bits, errors)) - ((int64_t)30 << 32);
    /* errors + 2 of the logarithms count positively, each at most 2^-29
     * low: 2^-22 each more keeps the whole an upper bound */
    l += ((int64_t)errors + 2) << 10;
    /* to Q16, rounded up: division truncates a negative value upwards */
    return l >= 0 ? 0 : (int32_t)(l / Q16);
}

/* log2 P (Q16, <= 0) for L = bits counted, e = errors among them, and a
 * sequence of degree M: every offset in either direction, 2 (2^M - 1). */
int32_t det_false_log2_q16(uint32_t degree, uint32_t bits, uint32_t errors)
{
    return det_false_log2_cand_q16((uint64_t)2u * ((1u << degree) - 1u), bits, errors);
}
