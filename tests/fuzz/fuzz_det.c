/*
 * fuzz_det.c - libFuzzer target: plim_det_run() (and plim_det_markers())
 * on arbitrary profiles and configuration fields (plim/detect.h).
 *
 * Input (every byte string is a valid input; missing bytes read as 0):
 *   [0]      flags: bits 0-1 tape: 0 the default tape (plim_seq_default),
 *                     1 family 16 ID [1], 2 family 7 + [1] % 18 ID 0,
 *                     3 no sequence (cfg.seq = NULL: must be PLIM_E_CONFIG)
 *                   bits 2-3 configuration: 0 or 3 the defaults, 1 the eight
 *                     fields raw from [2..33], 2 each field mapped into its
 *                     documented range (then PLIM_E_CONFIG is a finding)
 *                   bit 4: workspace 8 bytes short (must be PLIM_E_WORKSPACE)
 *                   bit 5: also plim_det_markers()
 *                   bit 6: workspace 4-byte aligned only (allowed, header)
 *   [1]      tape selector
 *   [2..33]  pitch_um, min_bits, max_false_log2_q16, max_resid_q16,
 *            min_margin, fit_degree, max_error_pct, min_coverage_pct
 *            (uint32 little-endian; also the marker patterns, see below)
 *   [34]     marker len_check (0: default M + 20)
 *   [35]     marker pattern count - 1 (mod 3)
 *   [36..]   the profile: uint16 little-endian samples, N = what is left / 2
 *
 * Every buffer is a heap block of exactly its size (profile: 2N bytes,
 * workspace: plim_det_work_bytes(N)), so AddressSanitizer reports any
 * access past it. Properties checked (FUZZ_CHECK), from detect.h:
 *  - the return value is PLIM_OK or one of the documented errors, and
 *    the documented error for a bad length, workspace or configuration;
 *  - *res is always filled; valid == (status == PLIM_DET_OK); an error
 *    return is never valid;
 *  - a valid reading meets every validity limit of the configuration
 *    (bits >= min_bits, bound <= max_false_log2, errors <= max_error_pct
 *    of the bits used, margin >= min_margin, residual <= max_resid), its
 *    position lies in [0, period) bits with bit_index its floor and
 *    position_nm = position * pitch_um * 1000 (Q16), quality <= 1;
 *  - the same input read twice, with the workspace filled with 0x00 then
 *    0xFF before, gives the same result (no read of the workspace before
 *    it is written), and the profile is left as it was;
 *  - markers: found <= max_out, each run inside the profile, at least
 *    len_check bits long, with a loaded ID and degree.
 */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz_common.h"
#include "plim/detect.h"
#include "plim/seq.h"

#define Q16 65536

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static int same_result(const plim_det_result_t *a, const plim_det_result_t *b)
{
    return a->status == b->status && a->valid == b->valid && a->reverse == b->reverse &&
           a->position_q16 == b->position_q16 && a->position_nm == b->position_nm &&
           a->bit_index == b->bit_index && a->ppb_q16 == b->ppb_q16 &&
           a->quality_q16 == b->quality_q16 && a->bits == b->bits && a->erased == b->erased &&
           a->errors == b->errors && a->edges == b->edges && a->resid_q16 == b->resid_q16 &&
           a->false_log2_q16 == b->false_log2_q16 && a->margin == b->margin;
}

static void check_result(const plim_det_config_t *cfg, int rc, const plim_det_result_t *r)
{
    FUZZ_CHECK(rc == PLIM_OK || rc == PLIM_E_NULL || rc == PLIM_E_LENGTH ||
               rc == PLIM_E_WORKSPACE || rc == PLIM_E_CONFIG || rc == PLIM_E_FLAT ||
               rc == PLIM_E_SATURATED);
    FUZZ_CHECK(r->status >= PLIM_DET_OK && r->status <= PLIM_DET_BAD_INPUT);
    FUZZ_CHECK(r->valid == (r->status == PLIM_DET_OK));
    if (rc != PLIM_OK) {
        FUZZ_CHECK(!r->valid);
        return;
    }
    FUZZ_CHECK(r->status != PLIM_DET_BAD_INPUT);
    if (!r->valid)
        return;
    const uint32_t used = r->bits - r->erased;
    FUZZ_CHECK(r->erased <= r->bits);
    FUZZ_CHECK(r->bits >= cfg->min_bits);
    FUZZ_CHECK(r->false_log2_q16 <= cfg->max_false_log2_q16);
    FUZZ_CHECK((uint64_t)r->errors * 100u <= (uint64_t)cfg->max_error_pct * used);
    FUZZ_CHECK(r->margin >= cfg->min_margin);
    FUZZ_CHECK(r->resid_q16 <= cfg->max_resid_q16);
    FUZZ_CHECK(r->quality_q16 <= (uint32_t)Q16);
    FUZZ_CHECK(r->ppb_q16 > 0u);
    FUZZ_CHECK(r->position_q16 >= 0 && r->position_q16 < (int64_t)cfg->seq->period * Q16);
    FUZZ_CHECK(r->bit_index == (int32_t)(r->position_q16 >> 16));
    FUZZ_CHECK(r->position_nm == (r->position_q16 * (int64_t)cfg->pitch_um * 1000) >> 16);
}

static void run_markers(fuzz_reader_t *hdr, uint8_t len_check, uint8_t npat,
                        const uint16_t *profile, uint32_t n)
{
    plim_marker_pattern_t pat[3];
    const uint32_t count = 1u + npat % 3u;
    for (uint32_t i = 0; i < count; i++) {
        const unsigned degree = 7u + fuzz_u8(hdr) % 4u; /* families 7..10: all shipped */
        const uint32_t fam = plim_seq_family_size(degree);
        pat[i].degree = degree;
        pat[i].id = fuzz_u8(hdr) % fam;
        FUZZ_CHECK(plim_seq_poly(degree, pat[i].id, &pat[i].poly) == PLIM_OK);
    }
    plim_marker_config_t mc = {pat, count, len_check};
    const size_t wb = plim_det_work_bytes(n);
    void *work = malloc(wb ? wb : 1u);
    plim_marker_t out[8];
    uint32_t found = 99;
    const int rc = plim_det_markers(&mc, profile, n, work, wb, out, 8, &found);
    free(work);
    int config_bad = 0;
    for (uint32_t i = 0; i < count; i++)
        if (len_check != 0u && len_check < pat[i].degree + 1u)
            config_bad = 1;
    if (config_bad) {
        FUZZ_CHECK(rc == PLIM_E_CONFIG);
        return;
    }
    if (n < PLIM_DET_MIN_SAMPLES || n > PLIM_DET_MAX_SAMPLES)
        FUZZ_CHECK(rc == PLIM_E_LENGTH);
    FUZZ_CHECK(found <= 8u);
    if (rc != PLIM_OK) {
        FUZZ_CHECK(found == 0u);
        return;
    }
    for (uint32_t k = 0; k < found; k++) {
        const plim_marker_t *m = &out[k];
        FUZZ_CHECK(m->first <= m->last && m->last < n);
        int loaded = 0;
        for (uint32_t i = 0; i < count; i++)
            if (pat[i].id == m->id && pat[i].degree == m->degree)
                loaded = 1;
        FUZZ_CHECK(loaded);
        FUZZ_CHECK(m->bits >= (len_check ? len_check : m->degree + 20u));
        FUZZ_CHECK(m->reverse <= 1u);
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static plim_seq_t seq;
    fuzz_reader_t r = {data, size};
    const uint8_t flags = fuzz_u8(&r), sel = fuzz_u8(&r);
    const fuzz_reader_t cfg_bytes = r; /* the 32 configuration bytes, again for markers */
    uint32_t raw[8];
    for (int i = 0; i < 8; i++)
        raw[i] = fuzz_u32(&r);
    const uint8_t len_check = fuzz_u8(&r), npat = fuzz_u8(&r);

    /* the tape */
    const plim_seq_t *sp = &plim_seq_default;
    switch (flags & 3u) {
    case 1:
        if (plim_seq_init_id(&seq, 16, sel % plim_seq_shipped_ids(16)) != PLIM_OK)
            abort();
        sp = &seq;
        break;
    case 2:
        if (plim_seq_init_id(&seq, 7u + sel % 18u, 0) != PLIM_OK)
            abort();
        sp = &seq;
        break;
    case 3:
        sp = NULL;
        break;
    default:
        break;
    }

    /* the configuration */
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, sp);
    const unsigned cmode = (flags >> 2) & 3u;
    if (cmode == 1u) {
        cfg.pitch_um = raw[0];
        cfg.min_bits = raw[1];
        cfg.max_false_log2_q16 = (int32_t)raw[2];
        cfg.max_resid_q16 = raw[3];
        cfg.min_margin = raw[4];
        cfg.fit_degree = raw[5];
        cfg.max_error_pct = raw[6];
        cfg.min_coverage_pct = raw[7];
    } else if (cmode == 2u) {
        const uint32_t degree = sp ? sp->degree : 16u;
        const uint32_t max_cells = (uint32_t)PLIM_DET_MAX_CELLS(PLIM_DET_MAX_SAMPLES);
        cfg.pitch_um = 1u + raw[0] % 100000u;
        cfg.min_bits = degree + raw[1] % (max_cells - degree + 1u);
        cfg.max_false_log2_q16 = -(int32_t)(raw[2] % (64u * Q16));
        cfg.max_resid_q16 = 1u + raw[3] % (uint32_t)Q16;
        cfg.min_margin = raw[4] % 64u;
        cfg.fit_degree = 1u + raw[5] % 5u;
        cfg.max_error_pct = raw[6] % 51u;
        cfg.min_coverage_pct = raw[7] % 101u;
    }

    /* the profile: an exact-size heap copy */
    const uint32_t n = (uint32_t)(r.left / 2u);
    uint16_t *profile = malloc(n ? (size_t)n * 2u : 1u);
    uint16_t *orig = malloc(n ? (size_t)n * 2u : 1u);
    if (!profile || !orig)
        abort();
    for (uint32_t i = 0; i < n; i++)
        profile[i] = fuzz_u16(&r);
    memcpy(orig, profile, (size_t)n * 2u);

    /* the workspace: exactly plim_det_work_bytes(n), ending where the block ends */
    const size_t wb = plim_det_work_bytes(n);
    const size_t give = (flags & 0x10u) ? wb - 8u : wb;
    const size_t lead = (flags & 0x40u) ? 4u : 0u;
    uint8_t *block = malloc(lead + wb);
    if (!block)
        abort();
    void *work = block + lead;

    plim_det_result_t a, b;
    memset(block, 0x00, lead + wb);
    const int rc = plim_det_run(&cfg, profile, n, work, give, &a);
    memset(block, 0xFF, lead + wb);
    const int rc2 = plim_det_run(&cfg, profile, n, work, give, &b);
    free(block);

    FUZZ_CHECK(rc == rc2 && same_result(&a, &b));
    FUZZ_CHECK(memcmp(orig, profile, (size_t)n * 2u) == 0);
    if (sp == NULL)
        FUZZ_CHECK(rc == PLIM_E_CONFIG);
    else if (cmode == 0u || cmode == 2u || cmode == 3u)
        FUZZ_CHECK(rc != PLIM_E_CONFIG);
    if (rc != PLIM_E_CONFIG) {
        if (n < PLIM_DET_MIN_SAMPLES || n > PLIM_DET_MAX_SAMPLES)
            FUZZ_CHECK(rc == PLIM_E_LENGTH);
        else if (flags & 0x10u)
            FUZZ_CHECK(rc == PLIM_E_WORKSPACE);
        else
            FUZZ_CHECK(rc != PLIM_E_LENGTH && rc != PLIM_E_WORKSPACE);
    }
    check_result(&cfg, rc, &a);

    if (flags & 0x20u) {
        fuzz_reader_t pr = cfg_bytes;
        run_markers(&pr, len_check, npat, profile, n);
    }
    free(profile);
    free(orig);
    return 0;
}
