/*
 * detect.c - the pipeline: condition, edges, grid, slice, decode, refine,
 * then the validity decision and the reading.
 *
 * Valid when all hold: bits in view >= min_bits; log2 of the false-reading
 * bound (integrity.c) <= max_false_log2 (DET_RETRY_LOG2 less for every
 * decode after the first); runner-up offset disagrees in at
 * least min_margin more bits; RMS residual of the transitions about the
 * refined grid <= max_resid.
 *
 * Quality (Q16, 0..1): the evidence, min(1, -log2 P / 64), times the fit,
 * max(0, 1 - resid / (2 max_resid)). 64 bits of evidence and a residual of
 * zero give 1; a reading at the validity limits gives about 0.1-0.2.
 */
#include "det_internal.h"

/* Percentage of disagreeing bits after a re-read beyond which det_back()
 * gives up its later rounds. */
#define DET_HOPELESS_PCT 35u

/* A part of the view read cold may reach the error fraction
 * cfg->max_error_pct / DET_PART_COLD_ERR_DIV (6 % by default): det_choose_part(). */
#define DET_PART_COLD_ERR_DIV 2u

/* The error fraction (percent) a part of the view of c is held to:
 * cfg->max_error_pct tracked, 1 / DET_PART_COLD_ERR_DIV of it cold (no
 * track to hold its scale against). */
static uint32_t part_err_pct(const det_ctx_t *c, const plim_det_config_t *cfg)
{
    return c->prior == NULL ? cfg->max_error_pct / DET_PART_COLD_ERR_DIV : cfg->max_error_pct;
}

/* The sigma of a part of the view's reading, times this / 256 (det_finish()). */
#define DET_PART_SIGMA_Q8 320u

const char *plim_det_status_name(int status)
{
    switch (status) {
    case PLIM_DET_OK: return "ok";
    case PLIM_DET_NO_TAPE: return "no_tape";
    case PLIM_DET_FEW_BITS: return "too_few_bits";
    case PLIM_DET_NOT_FOUND: return "not_found";
    case PLIM_DET_AMBIGUOUS: return "ambiguous";
    case PLIM_DET_BAD_FIT: return "bad_fit";
    case PLIM_DET_FLAT: return "flat";
    case PLIM_DET_SATURATED: return "saturated";
    case PLIM_DET_BAD_INPUT: return "bad_input";
    default: return "unknown";
    }
}

size_t plim_det_work_bytes(uint32_t n)
{
    return PLIM_DET_WORK_BYTES(n);
}

size_t plim_det_sizeof_config(void)
{
    return sizeof(plim_det_config_t);
}

size_t plim_det_sizeof_result(void)
{
    return sizeof(plim_det_result_t);
}

void plim_det_config_default(plim_det_config_t *cfg, const plim_seq_t *seq)
{
    if (cfg == NULL)
        return;
    cfg->seq = seq;
    cfg->pitch_um = 1000;
    cfg->min_bits = 24;
    cfg->max_false_log2_q16 = -14 * Q16;
    cfg->max_resid_q16 = (Q16 * 15) / 100;
    cfg->min_margin = 4;
    cfg->fit_degree = 4;
    cfg->max_error_pct = 12;
    cfg->min_coverage_pct = 70;
}

void det_clear(plim_det_result_t *res, int status)
{
    res->status = status;
    res->valid = 0;
    res->reverse = 0;
    res->position_q16 = 0;
    res->position_nm = 0;
    res->bit_index = -1;
    res->ppb_q16 = 0;
    res->quality_q16 = 0;
    res->bits = 0;
    res->errors = 0;
    res->erased = 0;
    res->edges = 0;
    res->resid_q16 = 0;
    res->false_log2_q16 = 0;
    res->margin = 0;
    res->candidates = 0;
    res->sigma_q16 = 0;
    res->tracked = 0;
}

int det_config_ok(const plim_det_config_t *cfg)
{
    return cfg->seq != NULL && cfg->pitch_um > 0u && cfg->pitch_um <= 100000u &&
           cfg->fit_degree >= 1u && cfg->fit_degree <= 5u && cfg->min_bits >= cfg->seq->degree &&
           cfg->min_bits <= PLIM_DET_MAX_CELLS(PLIM_DET_MAX_SAMPLES) &&
           cfg->max_false_log2_q16 <= 0 && cfg->max_resid_q16 > 0u && cfg->max_resid_q16 <= Q16 &&
           cfg->max_error_pct <= 50u && cfg->min_coverage_pct <= 100u;
}

int plim_det_config_check(const plim_det_config_t *cfg)
{
    if (cfg == NULL || cfg->seq == NULL)
        return PLIM_E_NULL;
    return det_config_ok(cfg) ? PLIM_OK : PLIM_E_CONFIG;
}

/* Carve the workspace: 4-byte arrays first, then 2-byte, then bytes. */
void det_layout(det_ctx_t *c, void *work)
{
    const size_t e = PLIM_DET_MAX_EDGES(c->n), k = PLIM_DET_MAX_CELLS(c->n);
    uint8_t *w = (uint8_t *)work;
    c->max_edges = (uint32_t)e;
    c->max_cells = (uint32_t)k;
    c->epos = (int32_t *)(void *)w;
    w += 4u * e;
    c->bits = (uint32_t *)(void *)w;
    w += 4u * ((k + 31u) / 32u);
    c->erased = (uint32_t *)(void *)w;
    w += 4u * ((k + 31u) / 32u);
    c->egi = (int16_t *)(void *)w;
    w += 2u * e;
    c->level = (uint16_t *)(void *)w;
    w += 2u * k;
    c->eamp = (int8_t *)(void *)w;
    w += e;
    c->eflag = w;
    c->part_lo = c->part_hi = c->nexcl = 0;
    c->part_choices = 1;
}

void det_ctx_init(det_ctx_t *c, const plim_det_config_t *cfg, const plim_det_prior_t *prior,
                  det_grid_state_t *grid_out)
{
    c->cfg = cfg;
    c->prior = prior;
    c->win = NULL;
    c->have_dec = 0;
    c->grid_out = grid_out;
    c->add_a_q16 = c->add_b_q16 = 0;
    c->seq_known = c->seq_k = c->seq_state = 0;
    c->pred_out = NULL;
    c->var_extra_q32 = 0;
    c->base_var_q32 = UINT64_MAX;
    c->keep_fit = NULL;
    c->part_try = c->part_seen = 0;
    c->hint_ppb_q16 = 0;
}

void det_ctx_view(det_ctx_t *c, const uint16_t *profile, uint32_t n, void *work)
{
    c->p = profile;
    c->n = n;
    c->inv_half = ((int64_t)1 << 32) / (int64_t)(n / 2u);
    c->dw = 1;
    c->force_ppb_q16 = c->hint_ppb_q16;
    c->grid_failed = 0;
    c->ne = 0;
    c->ncells = 0;
    det_layout(c, work);
}

/* One grid over the profile with derivative half-width dw (samples): the
 * conditioning for that width, the edges, the grid, from the coarse pitch
 * force_ppb_q16 (Q16 px) when it is not 0. Returns the grid's status. */
static int grid_pass(det_ctx_t *c, uint32_t dw, int32_t force_ppb_q16)
{
    c->dw = dw;
    c->force_ppb_q16 = force_ppb_q16;
    det_condition(c);
    det_find_edges(c);
    int st = det_grid(c);
    c->force_ppb_q16 = 0;
    /* a derivative spanning more than two bits (2 dw samples) merges
     * one-bit runs. Narrower than that, a clean grid is a clean grid: a
     * bound of 3 dw here lost 0.8 % of the benchmark's views at low
     * contrast-to-noise, where w = 1 is too noisy and w = 2 was refused. */
    if (st == PLIM_DET_OK && dw > 1u && c->ppb0_q16 < (int32_t)(dw * Q16))
        st = PLIM_DET_NO_TAPE;
    return st;
}

/* det_front() with the grids from pitch hint_ppb_q16 (Q16 px) when it is
 * not 0 (tracking: the prior's pitch), instead of the spacing statistics. */
static int det_front_hint(det_ctx_t *c, const uint16_t *profile, uint32_t n, void *work,
                          size_t work_bytes, int32_t hint_ppb_q16, int *status)
{
    c->hint_ppb_q16 = hint_ppb_q16;
    *status = PLIM_DET_BAD_INPUT;
    if (profile == NULL || work == NULL)
        return PLIM_E_NULL;
    if (n < PLIM_DET_MIN_SAMPLES || n > PLIM_DET_MAX_SAMPLES)
        return PLIM_E_LENGTH;
    if (work_bytes < plim_det_work_bytes(n) || ((uintptr_t)work & 3u) != 0u)
        return PLIM_E_WORKSPACE;
    det_ctx_view(c, profile, n, work);

    int err = det_condition(c);
    if (err == PLIM_E_FLAT || err == PLIM_E_SATURATED) {
        *status = err == PLIM_E_FLAT ? PLIM_DET_FLAT : PLIM_DET_SATURATED;
        return err;
    }
    /* The derivative's half-width w trades noise against resolution: wide
     * bars want w ~ ppb/4, narrow bars w = 1. Start narrow; widen when the
     * pitch says so and the narrow grid is not already clean (residual
     * under 0.08 bit with nine edges in ten kept), or when no grid appears
     * (noise at wide bars). A wider try that fails falls back to w = 1. */
    det_find_edges(c);
    int st = det_grid(c);
    c->force_ppb_q16 = 0;
    const int narrow_ok = st == PLIM_DET_OK;
    if (!narrow_ok)
        c->grid_failed |= 1u << 1;
    uint32_t want = 1;
    if (narrow_ok && !(c->fit.rms_q16 < (8 * Q16) / 100 && c->fit.used * 10u >= c->ne * 9u))
        want = (uint32_t)(c->ppb0_q16 / (4 * Q16));
    if (want > 3u)
        want = 3u;
    if (!narrow_ok || want > 1u) {
        for (uint32_t w = 2; w <= 3u; w++) {
            if (narrow_ok && w != want)
                continue;
            st = grid_pass(c, w, c->hint_ppb_q16);
            if (st == PLIM_DET_OK)
                break;
            c->grid_failed |= 1u << w;
        }
        if (st != PLIM_DET_OK && narrow_ok)
            st = grid_pass(c, 1, c->hint_ppb_q16);
    }
    if (st == PLIM_DET_OK)
        det_slice(c);
    *status = st;
    return PLIM_OK;
}

int det_front(det_ctx_t *c, const uint16_t *profile, uint32_t n, void *work,
              size_t work_bytes, int *status)
{
    return det_front_hint(c, profile, n, work, work_bytes, 0, status);
}

/* Another look at the profile det_front() set up: the grid again with
 * derivative half-width dw (samples) and, when force_ppb_q16 != 0, from that
 * coarse pitch (Q16 px) instead of the spacing statistics. */
static void det_front_again(det_ctx_t *c, uint32_t dw, int32_t force_ppb_q16, int *status)
{
    c->ncells = 0;
    const int st = grid_pass(c, dw, force_ppb_q16);
    if (st == PLIM_DET_OK)
        det_slice(c);
    *status = st;
}

/* sigma_q16, the standard uncertainty of a reading (docs/detector.md,
 * "sigma"): from the refined fit, sigma_fit = sqrt(var0) (det_fit_var0_q32():
 * the transitions' residual with its degrees of freedom nu = used - terms,
 * their number and spread through the leverage of r = 0), then
 *
 *   sigma^2 = (A sigma_fit (1 + C f^2) (1 + P max(0, p0 - ppb)))^2 (1 + D / nu) + B^2,
 *
 * f the fraction of the bits that disagree with the sequence (a view read
 * that badly has transitions located in noise), D / nu for the scatter of
 * the residual itself over few transitions, B a floor. Below p0 = 3.5 px
 * per bit every transition lies within a pixel or two of its neighbours'
 * blur and their errors no longer cancel along the view: the fit residual
 * underrates the error, by P = 0.2 per pixel per bit under p0 (measured on
 * trajectories, docs/detector.md). A, B, C, D were
 * calibrated against the truth over the benchmark's envelope (seeds 1-5,
 * cold and tracked readings): |error| <= 2 sigma for 96.6 %, <= 3 sigma for
 * 99.6 %. The raw sigma_fit covers 98.7 % at 2 sigma: the transitions'
 * errors partly cancel (neighbours are anticorrelated), so it is too large
 * for most views, and A < 1. A full reading's transitions are refitted
 * once only when one was an outlier (refine.c), and its A is 170 / 256
 * (A_FULL: with 174 the single profiles of tools/bench_detector.py had
 * 97.03 % within 2 sigma, beyond the goal's 97 %); the fast path's line
 * over its transitions keeps 174 / 256 (docs/tracking.md, "sigma"). */
/* DET_SIGMA_A_FAST_Q8 and DET_SIGMA_A_FULL_Q8: det_internal.h */
#define DET_SIGMA_C 150u      /* C */
#define DET_SIGMA_D 4u        /* D */
#define DET_SIGMA_B_Q16 39u   /* B = 0.0006 bit */
#define DET_SIGMA_P_Q16 13107u /* P = 0.2 per px per bit */
#define DET_SIGMA_P0_Q16 (7u * (uint32_t)Q16 / 2u) /* p0 = 3.5 px per bit */

/* errors, bits: of the decode; ppb_q16: the reading's pixels per bit, Q16;
 * extra_q32 (bits^2 Q32) added to the fit's variance of G(0); a_q8, A
 * (Q8: DET_SIGMA_A_FULL_Q8 or DET_SIGMA_A_FAST_Q8). Returns sigma in bits,
 * Q16. */
uint32_t det_sigma_q16(const det_fit_t *f, uint32_t errors, uint32_t bits, uint32_t ppb_q16,
                       uint64_t extra_q32, uint32_t a_q8)
{
    /* sigma_fit, bits Q16; extra (bits^2 Q32, < 2^40 from the fast path) added to its square */
    uint64_t v0 = det_fit_var0_q32(f);
    v0 = extra_q32 < ((uint64_t)1 << 62) - v0 ? v0 + extra_q32 : ((uint64_t)1 << 62);
    uint64_t s = det_isqrt64(v0);
    const uint64_t e = errors, l = bits > 0u ? bits : 1u;
    const uint64_t g = Q16 + ((uint64_t)DET_SIGMA_C * Q16 * e * e) / (l * l); /* 1 + C f^2, Q16 */
    const uint64_t under = ppb_q16 < DET_SIGMA_P0_Q16 ? DET_SIGMA_P0_Q16 - ppb_q16 : 0u; /* Q16 px */
    const uint64_t h = Q16 + ((uint64_t)DET_SIGMA_P_Q16 * under >> 16); /* 1 + P (p0 - ppb), Q16 */
    s = (s * a_q8) >> 8;
    if (s > ((uint64_t)1 << 24))
        s = (uint64_t)1 << 24; /* 256 bits: keeps the products below 2^63 */
    s = (s * g) >> 16;
    if (s > ((uint64_t)1 << 24))
        s = (uint64_t)1 << 24;
    s = (s * h) >> 16;
    if (s > ((uint64_t)1 << 24))
        s = (uint64_t)1 << 24;
    const uint64_t nu = f->used > f->terms ? f->used - f->terms : 1u;
    const uint64_t var = (s * s) / nu * (nu + DET_SIGMA_D) + ((s * s) % nu) * (nu + DET_SIGMA_D) / nu +
                         (uint64_t)DET_SIGMA_B_Q16 * DET_SIGMA_B_Q16;
    const uint64_t sd = det_isqrt64(var);
    return sd > UINT32_MAX ? UINT32_MAX : (uint32_t)sd;
}

/* The decode of one round: cold, every offset by lookup (det_decode());
 * tracked, the prior's window (det_window()), checked offset by offset
 * when it is small (det_decode_window()), else the lookup kept to it.
 * *cands: the offsets the bound counts. */
static int det_decode_round(det_ctx_t *c, det_decode_t *d, uint32_t *cands)
{
    const plim_seq_t *s = c->cfg->seq;
    if (c->prior == NULL) {
        *cands = 2u * s->period;
        return det_decode(c, d);
    }
    det_window_t w;
    det_window(c, c->prior, &w);
    *cands = w.count;
    if (w.count <= PLIM_DET_WINDOW_SCAN)
        return det_decode_window(c, &w, d);
    c->win = &w;
    const int st = det_decode(c, d);
    c->win = NULL;
    return st;
}

/* The reading of decode d with the grid's reference point at gref (bits
 * Q16) and ppb pixels per bit there (Q16), the final fit in c->fit (its
 * transitions used and their RMS residual), the bound counting cands
 * offsets, DET_RETRY_LOG2 stricter when retry: the position, the quality,
 * the validity decision and sigma (the rules at the top of this file).
 * Valid with c->grid_out set: the grid is kept there (fast.c). */
void det_finish(det_ctx_t *c, const plim_det_config_t *cfg, const det_decode_t *d,
                int64_t gref, uint32_t ppb, uint32_t cands, int retry, plim_det_result_t *res)
{
    res->edges = c->fit.used;
    res->resid_q16 = (uint32_t)c->fit.rms_q16;
    res->ppb_q16 = ppb;
    res->errors = d->errors;
    res->margin = d->runner_up > d->errors ? d->runner_up - d->errors : 0u;
    const uint32_t used_bits = c->ncells - c->nerased;
    /* a part of the view (det_choose_part()): the bits and erasures are the
     * part's, and the bound counts every part it was chosen from */
    const uint64_t bcands = (uint64_t)cands * c->part_choices;
    res->bits = c->ncells - c->nexcl;
    res->erased = c->nerased - c->nexcl;
    res->candidates = bcands > UINT32_MAX ? UINT32_MAX : (uint32_t)bcands;
    /* cold: every offset in either direction, 2 (2^M - 1) = cands; a cold
     * part of the view, that many times its part_choices (up to 2^41 for
     * M = 24: counted in 64 bits, not the reported 32) */
    res->false_log2_q16 = c->prior == NULL && c->part_hi == 0u
                              ? det_false_log2_q16(cfg->seq->degree, used_bits, d->errors)
                              : det_false_log2_cand_q16(bcands, used_bits, d->errors);

    /* tape coordinate: forward T = K + (G - gfirst), reverse T = K + 1 - (G - gfirst) */
    const int64_t period = (int64_t)cfg->seq->period * Q16;
    int64_t rel = gref - (int64_t)c->gfirst * Q16;
    int64_t t = d->reverse ? (int64_t)d->k * Q16 + Q16 - rel : (int64_t)d->k * Q16 + rel;
    t %= period;
    if (t < 0)
        t += period;
    res->position_q16 = t;
    res->bit_index = (int32_t)(t >> 16);
    res->position_nm = (t * (int64_t)cfg->pitch_um * 1000) >> 16;

    int64_t ev = -(int64_t)res->false_log2_q16 / 64;
    if (ev > Q16)
        ev = Q16;
    int64_t fit = Q16 - ((int64_t)res->resid_q16 * Q16) / (2 * (int64_t)cfg->max_resid_q16);
    if (fit < 0)
        fit = 0;
    res->quality_q16 = (uint32_t)((ev * fit) >> 16);

    /* a later round decoded bits read again, and a second look decodes new
     * bits: either is another chance of a false reading (DET_RETRY_LOG2) */
    int64_t max_false_log2_q16 = cfg->max_false_log2_q16;
    if (retry)
        max_false_log2_q16 -= (int64_t)DET_RETRY_LOG2 * Q16;
    /* tracked: a reading outside the prior's range is not the one the
     * window was for (a range of a period or more holds every reading) */
    const int outside = c->prior != NULL && cands < cfg->seq->period &&
                        (t < c->prior->lo_q16 || t > c->prior->hi_q16);
    /* a part of the view: its own fraction (half of it cold) */
    const uint32_t err_pct = c->part_hi != 0u ? part_err_pct(c, cfg) : cfg->max_error_pct;
    if (outside || (int64_t)res->false_log2_q16 > max_false_log2_q16 ||
        (uint64_t)d->errors * 100u > (uint64_t)err_pct * used_bits ||
        res->erased * 4u > res->bits)
        res->status = PLIM_DET_NOT_FOUND;
    else if ((uint64_t)c->fit.used * 100u < (uint64_t)cfg->min_coverage_pct * c->expected)
        res->status = PLIM_DET_BAD_FIT;
    else if (res->margin < cfg->min_margin)
        res->status = PLIM_DET_AMBIGUOUS;
    else if (res->resid_q16 > cfg->max_resid_q16)
        res->status = PLIM_DET_BAD_FIT;
    else
        res->status = PLIM_DET_OK;
    res->valid = res->status == PLIM_DET_OK;
    if (res->valid) {
        /* a full reading (base_var_q32 unset) or the fast path's */
        res->sigma_q16 = det_sigma_q16(&c->fit, d->errors, used_bits, res->ppb_q16, c->var_extra_q32,
                                       c->base_var_q32 == UINT64_MAX ? DET_SIGMA_A_FULL_Q8
                                                                     : DET_SIGMA_A_FAST_Q8);
        /* a part of the view: its grid fitted over the part alone, the
         * reference point off the part's middle, where a fit's value
         * varies more than its residual says: 5/4 (DET_PART_SIGMA_Q8;
         * chosen on trajectories the benchmark does not use, foreign seeds
         * 301-340: within 3 sigma 99.04 % of 3,650 part readings, 99.59 %
         * with 5/4; docs/tracking.md) */
        if (c->part_hi != 0u)
            res->sigma_q16 = (uint32_t)(((uint64_t)res->sigma_q16 * DET_PART_SIGMA_Q8 + 255u) >> 8);
    }
    /* a part's grid models that part alone: not kept (plim_det_run_grid()) */
    if (res->valid && c->grid_out != NULL && c->part_hi == 0u)
        det_grid_keep(c, d);
}

int det_whole_fails(const det_ctx_t *c, const plim_det_config_t *cfg, const det_decode_t *d,
                    uint32_t cands, int retry)
{
    const uint32_t used = c->ncells - c->nerased;
    int64_t limit = cfg->max_false_log2_q16;
    if (retry)
        limit -= (int64_t)DET_RETRY_LOG2 * Q16;
    return (uint64_t)d->errors * 100u > (uint64_t)cfg->max_error_pct * used ||
           (int64_t)det_false_log2_cand_q16(cands, used, d->errors) > limit;
}

/* A part of the view, for a view that no offset (of a small window, when
 * tracked) reads as a whole: a stretch printed for another position, or a joint's
 * blank, beside the tape's own code. Its bits disagree with the offset of
 * the track in about half its cells, too many for the error limit, while
 * the rest agrees. The part is a prefix [0, hi) or a suffix [lo, L) of the
 * cells that ends DET_PART_GUARD cells before a cell that disagrees with d
 * (the window's best offset over the whole view) and, with hold_ref, holds
 * the reference point's cell at least DET_PART_INSIDE cells inside (the
 * fast path's part, fast.c, needs not: its grid is not fitted over the
 * part, and it asks without hold_ref, which drops the reach rule below
 * with the reference point): the reading stays an
 * interpolation of the grid fitted over the part, never an extrapolation
 * beyond it. The other thing's cells agree by chance, half of them, so the
 * first disagreement may lie a few cells beyond its start: with 6 + 16
 * cells between the reference point and that disagreement, a part reaching
 * the reference point across the other thing needs 22 chance agreements
 * (foreign seed 17 of the benchmark, frames 222-238: with 6 + 6, the part
 * took in cells of a stretch printed 0.4 bit off the tape's phase, next to
 * the reference point, and the readings were 0.2-0.44 bit off with a sigma
 * of 0.03-0.08). Of the parts within the error limit with min_bits cells or
 * more, the one of most evidence (cells used less DET_PART_ERR_COST per
 * disagreement) is chosen. Its grid is fitted again from the edges on its
 * boundaries alone (det_grid_part(): the other thing's edges may lie on
 * another phase), its cells read on it and decoded against the window,
 * and the bound counts every part it could have chosen (2 L: one per
 * disagreeing cell and side) times the window's offsets (cold, every
 * offset), DET_RETRY_LOG2 stricter (a later decode). Between r and the
 * part's end at most DET_PART_REACH_ERR cells disagree (foreign seed 20 of
 * the benchmark: prefixes that reached across a stretch 0.69 bit off the
 * tape's phase, to a reference point 19-28 bits inside it, read 0.51-0.97
 * bit off), and cold, with no track to hold the scale to, the part's
 * errors stay within max_error_pct / DET_PART_COLD_ERR_DIV. Returns 1 with c->part_lo,
 * part_hi, part_choices set. Windows of DET_PART_WINDOW offsets at most (a
 * track in motion: a wider one, after a gap, waits for a view that reads
 * whole); cold, views of DET_PART_COLD_CELLS cells at most (the part's
 * look, a second front end and decode, on a wide view that reads nowhere
 * took a typical N = 4096 tape view past the worst-case bound of
 * tools/arm_count.py). */
#define DET_PART_COLD_CELLS 512u
#define DET_PART_READ 1u
#define DET_PART_PROBE 2u
#define DET_PART_INSIDE 16u
#define DET_PART_REACH_ERR 2u
DET_NOINLINE int det_choose_part(det_ctx_t *c, const plim_det_config_t *cfg, const det_decode_t *d,
                                 int hold_ref)
{
    const uint32_t L = c->ncells;
    uint32_t pred[DET_VIEW_WORDS];
    det_predict(cfg->seq, d, L, pred);
    /* the reference point r = 0: cell G(0) - gfirst */
    const int64_t r = hold_ref ? (det_fit_eval(&c->fit, 0, NULL) >> 16) - (int64_t)c->gfirst : 0;
    const uint32_t inside = hold_ref ? DET_PART_INSIDE : 0u;
    if (hold_ref && (r < (int64_t)DET_PART_INSIDE || r + (int64_t)DET_PART_INSIDE >= (int64_t)L))
        return 0;
    const uint32_t rc = (uint32_t)r;
    const uint32_t err_pct = part_err_pct(c, cfg);
    int64_t best = INT64_MIN;
    uint32_t blo = 0, bhi = 0;
    for (uint32_t side = 0; side < 2u; side++) {
        /* side 0: prefixes [0, hi), cells q < hi counted; side 1: suffixes
         * [lo, L), cells walked from the right. n, e: cells used and those
         * disagreeing over the part so far (cells 0..q-1 of the walk) */
        const uint32_t ri = !hold_ref ? 0u : side == 0u ? rc : L - 1u - rc; /* r's cell in the walk */
        uint32_t q = 0, n = 0, e = 0, e_r = 0;
        for (uint32_t i = 0; i < L; i++) {
            const uint32_t p = side == 0u ? i : L - 1u - i;
            if (det_bit(c->erased, p) || det_bit(pred, p) == det_bit(c->bits, p))
                continue;
            /* the part ends DET_PART_GUARD cells before p: i - GUARD cells of the walk */
            if (i < DET_PART_GUARD + inside + ri)
                continue;
            const uint32_t end = i - DET_PART_GUARD;
            for (; q < end; q++) {
                const uint32_t k = side == 0u ? q : L - 1u - q;
                if (q == ri)
                    e_r = e;
                if (!det_bit(c->erased, k)) {
                    n++;
                    e += det_bit(pred, k) ^ det_bit(c->bits, k);
                }
            }
            /* the cells from r to the part's end hold at most
             * DET_PART_REACH_ERR disagreements (each later end as many or
             * more): a part reaching across the other thing's start to r
             * needs all but that many of its 22 cells or more to agree by
             * chance */
            if (hold_ref && e - e_r > DET_PART_REACH_ERR)
                break;
            if (n < cfg->min_bits || (uint64_t)e * 100u > (uint64_t)err_pct * n)
                continue;
            const int64_t score = (int64_t)n - (int64_t)DET_PART_ERR_COST * e;
            if (score > best) {
                best = score;
                blo = side == 0u ? 0u : L - end;
                bhi = side == 0u ? end : L;
            }
        }
    }
    if (bhi == 0u)
        return 0;
    c->part_lo = blo;
    c->part_hi = bhi;
    /* tracked, the 2 L prefixes and suffixes; cold, 4 L: choose_around()
     * may look at the intervals after them (L (L + 1) / 2 of them, counted
     * as L (L + 2)), and each family keeps to half the limit */
    c->part_choices = (c->prior == NULL ? 4u : 2u) * L;
    return 1;
}

/* A part around the reference point, for a cold view with no prefix or
 * suffix that agrees with its best offset (det_choose_part()): the reference
 * point inside the other thing (a stretch printed for another position
 * within the view, or one over a view's end), whose own code is then a
 * right reading. The 2 DET_PART_SEED cells around the reference point r
 * are decoded alone (det_decode() votes on their windows only), and the
 * part is the interval [lo, hi) around r that agrees with that offset:
 * each end DET_PART_GUARD cells before a cell that disagrees, or the
 * view's end, at least DET_PART_INSIDE cells from r, with at most
 * DET_PART_REACH_ERR disagreements between r and that end (as in
 * det_choose_part()); on each side the end of most evidence (cells less
 * DET_PART_ERR_COST per disagreement). The bound counts every interval of
 * the L cells, L (L + 1) / 2, as L (L + 2), and the prefixes and suffixes
 * looked at before count 4 L (det_choose_part()): either kind keeps to half the
 * limit, the two together to the limit. Returns 1 with c->part_lo, part_hi,
 * part_choices set; 0 with the whole view's cells as they were. */
#define DET_PART_SEED (DET_PART_INSIDE + DET_PART_GUARD)
static int choose_around(det_ctx_t *c, const plim_det_config_t *cfg)
{
    const uint32_t L = c->ncells;
    const int64_t r = (det_fit_eval(&c->fit, 0, NULL) >> 16) - (int64_t)c->gfirst;
    if (r < (int64_t)DET_PART_INSIDE || r + (int64_t)DET_PART_INSIDE >= (int64_t)L ||
        L < 2u * DET_PART_SEED)
        return 0;
    const uint32_t rc = (uint32_t)r;
    uint32_t slo = rc > DET_PART_SEED ? rc - DET_PART_SEED : 0u;
    if (slo + 2u * DET_PART_SEED > L)
        slo = L - 2u * DET_PART_SEED;
    c->part_lo = slo;
    c->part_hi = slo + 2u * DET_PART_SEED;
    det_slice(c);
    det_decode_t d2;
    const int st = det_decode(c, &d2);
    c->part_lo = c->part_hi = 0;
    det_slice(c); /* the whole view's cells again */
    if (st != PLIM_DET_OK)
        return 0;
    uint32_t pred[DET_VIEW_WORDS];
    det_predict(cfg->seq, &d2, L, pred);
    const uint32_t len[2] = {L - rc, rc};
    uint32_t bend[2] = {0, 0}, bn[2] = {0, 0}, be[2] = {0, 0};
    for (uint32_t side = 0; side < 2u; side++) {
        /* side 0: cells rc, rc + 1, ...; side 1: rc - 1, rc - 2, ... The
         * walk's first `end` cells are the part on that side */
        int64_t best = INT64_MIN;
        /* e: disagreements seen so far; nn, ne: the cells used and those
         * disagreeing among the walk's first q (q follows the ends) */
        uint32_t e = 0, q = 0, nn = 0, ne = 0;
        for (uint32_t i = 0; i <= len[side]; i++) {
            const uint32_t k = side == 0u ? rc + i : rc - 1u - i;
            const int dis = i < len[side] && !det_bit(c->erased, k) &&
                            det_bit(pred, k) != det_bit(c->bits, k);
            if (i == len[side] || dis) {
                /* an end: the view's, or DET_PART_GUARD cells before k */
                const uint32_t end = i == len[side] ? i : (i >= DET_PART_GUARD ? i - DET_PART_GUARD : 0u);
                if (end >= DET_PART_INSIDE) {
                    for (; q < end; q++) {
                        const uint32_t kq = side == 0u ? rc + q : rc - 1u - q;
                        if (!det_bit(c->erased, kq)) {
                            nn++;
                            ne += det_bit(pred, kq) ^ det_bit(c->bits, kq);
                        }
                    }
                    if (ne > DET_PART_REACH_ERR)
                        break;
                    const int64_t score = (int64_t)nn - (int64_t)DET_PART_ERR_COST * ne;
                    if (score > best) {
                        best = score;
                        bend[side] = end;
                        bn[side] = nn;
                        be[side] = ne;
                    }
                }
            }
            /* of e disagreements so far, all but the last DET_PART_GUARD lie
             * before any later end: each holds more than DET_PART_REACH_ERR */
            if (dis && ++e > DET_PART_REACH_ERR + DET_PART_GUARD)
                break;
        }
        if (best == INT64_MIN)
            return 0;
    }
    const uint32_t lo = rc - bend[1], hi = rc + bend[0];
    const uint32_t n = bn[0] + bn[1], e = be[0] + be[1];
    if ((lo == 0u && hi == L) || n < cfg->min_bits ||
        (uint64_t)e * 100u > (uint64_t)part_err_pct(c, cfg) * n)
        return 0;
    c->part_lo = lo;
    c->part_hi = hi;
    c->part_choices = L * (L + 2u);
    return 1;
}

/* From the bits of det_front() (status st) to the reading: decode, refine,
 * validate with the false-reading limit cfg->max_false_log2_q16 (log2, Q16),
 * less DET_RETRY_LOG2 for a second look (second_look != 0) or a later
 * round; in int64, so that the margin below any int32 limit is defined.
 * Tracked (c->prior): the bound counts the window's offsets, and the
 * reading must lie in the prior's range. */
static void det_back(det_ctx_t *c, const plim_det_config_t *cfg, int st,
                     int second_look, plim_det_result_t *res)
{
    det_clear(res, st);
    res->tracked = c->prior != NULL;
    res->edges = c->ne;
    res->bits = c->ncells;
    if (st != PLIM_DET_OK)
        return;
    if (c->ncells < cfg->min_bits) {
        res->status = PLIM_DET_FEW_BITS;
        return;
    }
    det_decode_t d;
    int64_t gref = 0;
    uint32_t ppb = 0, cands = 0;
    /* Decode, refine, then re-read the bits on the refined grid and count
     * again: a grid that slipped somewhere reads wrong bits there, which
     * the first count (made on the grid that slipped) may not show. Where
     * the two grids agree within 0.05 bit across the view the bits cannot
     * differ and the first count stands. When the re-read bits disagree too
     * much, the refined grid (fitted to the transitions the majority of the
     * view predicts) may be the right one: decode and refine again on it, at
     * most twice. */
    int round;
    for (round = 0; round < 3; round++) {
        st = det_decode_round(c, &d, &cands);
        if (st == PLIM_DET_OK && c->part_try && round == 0 && c->part_hi == 0u &&
            (c->prior == NULL ? c->ncells <= DET_PART_COLD_CELLS : cands <= DET_PART_WINDOW) &&
            det_whole_fails(c, cfg, &d, cands, 0) &&
            (det_choose_part(c, cfg, &d, 1) || (c->prior == NULL && choose_around(c, cfg)))) {
            if (c->part_try == DET_PART_PROBE) {
                /* the first look: the part is read after every other look
                 * (part_look(), the same front end again), only when this
                 * view has one; the whole view goes on as it was */
                c->part_seen = 1;
                c->part_lo = c->part_hi = 0;
                c->part_choices = 1;
            } else {
                /* the part alone: its own grid, from its own edges (the
                 * other thing's may be on another phase), its cells read
                 * on it and decoded */
                st = det_grid_part(c);
                if (st == PLIM_DET_OK) {
                    det_slice(c);
                    st = det_decode_round(c, &d, &cands);
                }
            }
        }
        if (st != PLIM_DET_OK) {
            res->status = st;
            return;
        }
        c->dec_k = d.k;
        c->dec_reverse = d.reverse;
        c->have_dec = 1;
        res->reverse = (uint8_t)d.reverse;
        const det_fit_t grid_fit = c->fit;
        st = det_refine(c, &d, &gref, &ppb);
        if (st != PLIM_DET_OK) {
            /* tracked: when the window's best offset is not within the
             * bound either, no offset of the window is: not a bad fit of
             * the tape, but the tape elsewhere */
            if (c->prior != NULL) {
                res->errors = d.errors;
                res->erased = c->nerased;
                res->candidates = cands;
                res->false_log2_q16 =
                    det_false_log2_cand_q16(cands, c->ncells - c->nerased, d.errors);
                if ((int64_t)res->false_log2_q16 >
                    (int64_t)cfg->max_false_log2_q16 -
                        (round > 0 || second_look ? (int64_t)DET_RETRY_LOG2 * Q16 : 0))
                    st = PLIM_DET_NOT_FOUND;
            }
            res->status = st;
            return;
        }
        int32_t moved = 0;
        for (int32_t k = -4; k <= 4; k++) {
            int64_t dd = det_fit_eval(&c->fit, k * (Q16 / 4), NULL) -
                         det_fit_eval(&grid_fit, k * (Q16 / 4), NULL);
            if (dd > Q16 / 20 || dd < -Q16 / 20)
                moved = 1;
        }
        if (!moved)
            break;
        det_slice(c);
        uint32_t pred[(PLIM_DET_MAX_CELLS(PLIM_DET_MAX_SAMPLES) + 31u) / 32u], e = 0;
        det_predict(cfg->seq, &d, c->ncells, pred);
        for (uint32_t j = 0; j < c->ncells; j++)
            e += (det_bit(pred, j) ^ det_bit(c->bits, j)) & (det_bit(c->erased, j) ^ 1u);
        if (e > d.errors)
            d.errors = e;
        if ((uint64_t)d.errors * 100u <= (uint64_t)cfg->max_error_pct * (c->ncells - c->nerased))
            break;
        /* over DET_HOPELESS_PCT of the re-read bits disagree: the offset is
         * not the tape's, and a grid fitted to what it predicts leads
         * nowhere (at 35 %, no view of the benchmark that a later round
         * made valid; at 25 %, other synthetic views lost 2 in 21,000) */
        if ((uint64_t)e * 100u > (uint64_t)DET_HOPELESS_PCT * (c->ncells - c->nerased))
            break;
    }
    det_finish(c, cfg, &d, gref, ppb, cands, round > 0 || second_look || c->part_hi != 0u, res);
}

/* A prior the caller may pass: 0 <= lo <= hi < period (Q16) or a range of a
 * period or more, a direction 0 or 1, a pitch of 0 (unknown) or 1..64 px. */
int det_prior_ok(const plim_det_prior_t *p, uint32_t period)
{
    if (p->lo_q16 > p->hi_q16 || p->reverse > 1u ||
        (p->ppb_q16 != 0u && (p->ppb_q16 < (uint32_t)Q16 || p->ppb_q16 > 64u * (uint32_t)Q16)))
        return 0;
    if ((uint64_t)p->hi_q16 - (uint64_t)p->lo_q16 >= (uint64_t)period * Q16)
        return 1; /* anywhere */
    return p->lo_q16 >= 0 && p->hi_q16 < (int64_t)period * Q16;
}

/* The last look of a tracked view that is not_found as a whole (*res),
 * after every other look: a part of it (det_choose_part()), from the first
 * look's front end again, when the window
 * holds at most DET_PART_WINDOW offsets. *res becomes the part's reading
 * when that is valid, and stays as it was otherwise. */
static int part_look(det_ctx_t *c, const plim_det_config_t *cfg, const uint16_t *profile,
                     uint32_t n, void *work, size_t work_bytes, plim_det_result_t *res, int *st)
{
    if (c->prior != NULL) {
        det_window_t w;
        det_window(c, c->prior, &w);
        if (w.count > DET_PART_WINDOW)
            return PLIM_OK;
    }
    c->part_try = DET_PART_READ;
    const int err = det_front_hint(c, profile, n, work, work_bytes,
                                   c->prior != NULL ? (int32_t)c->prior->ppb_q16 : 0, st);
    if (err != PLIM_OK) {
        c->part_try = 0;
        return err;
    }
    plim_det_result_t part;
    det_back(c, cfg, *st, 0, &part);
    c->part_try = 0;
    if (part.valid)
        *res = part;
    return PLIM_OK;
}

/* plim_det_run_prior(); with record != NULL the view behind the result
 * it keeps (record(), det_view_record(), after that look's det_back()), a
 * pointer, so that a program that never asks for a view does not link it;
 * and a valid reading's grid into *grid when grid is not NULL (left as it
 * was otherwise) */
typedef void det_record_fn(const det_ctx_t *c, int have_grid, plim_det_view_t *v);
static int run(const plim_det_config_t *cfg, const plim_det_prior_t *prior,
               const uint16_t *profile, uint32_t n, void *work, size_t work_bytes,
               plim_det_result_t *res, plim_det_view_t *view, det_record_fn *record,
               det_grid_state_t *grid)
{
    if (res == NULL)
        return PLIM_E_NULL;
    det_clear(res, PLIM_DET_BAD_INPUT);
    if (cfg == NULL)
        return PLIM_E_NULL;
    if (!det_config_ok(cfg) || (prior != NULL && !det_prior_ok(prior, cfg->seq->period)))
        return PLIM_E_CONFIG;
    det_ctx_t c;
    det_ctx_init(&c, cfg, prior, grid);
    /* over a short view the quartic term of tilt times distortion is below
     * 0.01 bit: a cubic carries less noise */
    c.fit_terms = cfg->fit_degree + 1u;
    if (n < 512u && c.fit_terms > 4u)
        c.fit_terms = 4u;
    int st;
    int err = det_front_hint(&c, profile, n, work, work_bytes,
                             prior != NULL ? (int32_t)prior->ppb_q16 : 0, &st);
    res->status = st;
    res->tracked = prior != NULL;
    if (err != PLIM_OK)
        return err;
    c.part_try = DET_PART_PROBE;
    det_back(&c, cfg, st, 0, res);
    c.part_try = 0;
    if (record)
        record(&c, st == PLIM_DET_OK, view);
    /* the first look's front end read the view, and a part of it was
     * chosen: it is read after every other look (part_look()) */
    const int part = st == PLIM_DET_OK && c.part_seen;
    if (res->valid || !(res->status == PLIM_DET_NOT_FOUND || res->status == PLIM_DET_NO_TAPE ||
                        res->status == PLIM_DET_FEW_BITS || res->status == PLIM_DET_BAD_FIT))
        return PLIM_OK;
    /* Second looks, for a view that gave no reading: the other derivative
     * widths, and twice the coarse pitch (noise edges between the true ones
     * can make the spacing statistics pick half the pitch). Each look may
     * be false on its own: like every decode after the first, it must reach
     * a bound 2^DET_RETRY_LOG2 times smaller (det_back()). Tracked with a
     * pitch: the other widths from that pitch, and not twice it. */
    uint32_t alt_dw[3];
    int32_t alt_ppb[3];
    uint32_t na = 0;
    const int32_t ppb0 = st == PLIM_DET_OK ? c.ppb0_q16 : 0;
    for (uint32_t w = 1; w <= 3u; w++) {
        if (w != c.dw) {
            alt_dw[na] = w;
            alt_ppb[na++] = c.hint_ppb_q16;
        }
    }
    if (c.hint_ppb_q16 == 0 && ppb0 > 0 && ppb0 <= 24 * Q16) {
        uint32_t w = (uint32_t)((2 * (int64_t)ppb0) / (4 * Q16));
        alt_dw[na - 1u] = w < 1u ? 1u : w > 3u ? 3u : w; /* instead of the last width */
        alt_ppb[na - 1u] = 2 * ppb0;
    }
    plim_det_result_t again;
    for (uint32_t a = 0; a < na; a++) {
        /* the same width from the same start fails the same way again */
        if (alt_ppb[a] == c.hint_ppb_q16 && (c.grid_failed >> alt_dw[a]) & 1u)
            continue;
        c.have_dec = 0;
        det_front_again(&c, alt_dw[a], alt_ppb[a], &st);
        det_back(&c, cfg, st, 1, &again);
        if (again.valid) {
            *res = again;
            if (record)
                record(&c, 1, view);
            return PLIM_OK;
        }
    }
    if (part && res->status == PLIM_DET_NOT_FOUND) {
        c.have_dec = 0;
        err = part_look(&c, cfg, profile, n, work, work_bytes, res, &st);
        if (err != PLIM_OK)
            return err;
        if (res->valid && record)
            record(&c, 1, view);
    }
    return PLIM_OK;
}

int plim_det_run_prior(const plim_det_config_t *cfg, const plim_det_prior_t *prior,
                       const uint16_t *profile, uint32_t n, void *work, size_t work_bytes,
                       plim_det_result_t *res)
{
    return run(cfg, prior, profile, n, work, work_bytes, res, NULL, NULL, NULL);
}

int plim_det_run_view(const plim_det_config_t *cfg, const plim_det_prior_t *prior,
                      const uint16_t *profile, uint32_t n, void *work, size_t work_bytes,
                      plim_det_result_t *res, plim_det_view_t *view)
{
    if (view == NULL)
        return PLIM_E_NULL;
    view->edges = view->cells = 0;
    view->decoded = 0;
    return run(cfg, prior, profile, n, work, work_bytes, res, view, det_view_record, NULL);
}

int plim_det_run_grid(const plim_det_config_t *cfg, const plim_det_prior_t *prior,
                      const uint16_t *profile, uint32_t n, void *work, size_t work_bytes,
                      plim_det_result_t *res, plim_det_grid_t *grid)
{
    return run(cfg, prior, profile, n, work, work_bytes, res, NULL, NULL,
               grid != NULL ? (det_grid_state_t *)(void *)grid : NULL);
}

int plim_det_run(const plim_det_config_t *cfg, const uint16_t *profile,
                 uint32_t n, void *work, size_t work_bytes,
                 plim_det_result_t *res)
{
    return plim_det_run_prior(cfg, NULL, profile, n, work, work_bytes, res);
}
