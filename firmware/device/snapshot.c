/*
 * snapshot.c - the snapshot block (see snapshot.h). Integers only.
 *
 * Layout of the caller's block (regs[i] at address PLIM_SNAP_BASE + i):
 * the header (PLIM_SNAP_HEADER registers, docs/registers.md), then the
 * profile, edges, cells and thumbnail sections at fixed places given by
 * the capacities: a section's address never moves, only its count.
 */
#include <string.h>

#include "snapshot.h"

#define H(reg) ((reg) - PLIM_SNAP_BASE) /* a header register's index in the block */

static void put(uint16_t *regs, uint32_t at, unsigned words, uint64_t v)
{
    for (unsigned i = words; i-- > 0;) {
        regs[at + i] = (uint16_t)(v & 0xFFFFu);
        v >>= 16;
    }
}

static uint16_t u16_sat(uint64_t v)
{
    return v > 65535u ? 65535u : (uint16_t)v;
}

int plim_snapshot_init(plim_snapshot_t *sn, uint16_t *regs, size_t size, uint32_t profile_cap,
                       uint32_t edge_cap, uint32_t cell_cap, uint32_t thumb_cap)
{
    if (sn == NULL || regs == NULL || profile_cap == 0u || profile_cap > 65535u ||
        edge_cap > 65535u || cell_cap > 65535u || thumb_cap > 2u * 65535u)
        return -1;
    const size_t need = PLIM_SNAP_REGS(profile_cap, edge_cap, cell_cap, thumb_cap);
    if (size < need || (size_t)PLIM_SNAP_BASE + need > 65536u)
        return -1;
    memset(sn, 0, sizeof *sn);
    sn->regs = regs;
    sn->size = (uint32_t)need;
    sn->profile_cap = profile_cap;
    sn->edge_cap = edge_cap;
    sn->cell_cap = cell_cap;
    sn->thumb_cap = thumb_cap;
    memset(regs, 0, need * sizeof *regs);
    const uint32_t profile_at = PLIM_SNAP_HEADER, edges_at = profile_at + profile_cap,
                   cells_at = edges_at + PLIM_SNAP_EDGE_REGS * edge_cap,
                   thumb_at = cells_at + PLIM_SNAP_CELL_REGS * cell_cap;
    put(regs, H(PLIM_REG_SNAP_LAYOUT), 1, PLIM_SNAP_LAYOUT);
    put(regs, H(PLIM_REG_SNAP_PROFILE_ADDR), 1, PLIM_SNAP_BASE + profile_at);
    put(regs, H(PLIM_REG_SNAP_EDGES_ADDR), 1, PLIM_SNAP_BASE + edges_at);
    put(regs, H(PLIM_REG_SNAP_CELLS_ADDR), 1, PLIM_SNAP_BASE + cells_at);
    put(regs, H(PLIM_REG_SNAP_THUMB_ADDR), 1, PLIM_SNAP_BASE + thumb_at);
    put(regs, H(PLIM_REG_SNAP_BLOCK_REGS), 1, need);
    return 0;
}

int plim_snapshot_due(plim_snapshot_t *sn, plim_sensor_t *s)
{
    s->port.lock(s->port.arg);
    const uint32_t req = s->snapshot_requests;
    const int due = req != sn->served;
    if (due)
        sn->taking = req;
    s->port.unlock(s->port.arg);
    return due;
}

int plim_snapshot_holds(const plim_snapshot_t *sn, uint32_t addr)
{
    return addr >= PLIM_SNAP_BASE && addr - PLIM_SNAP_BASE < sn->size;
}

/* ------------------------------------------------------------ store */

/* The profile section: ceil(n / d) samples, each the mean of d. */
static void store_profile(plim_snapshot_t *sn, uint16_t *at, const uint16_t *p, uint32_t n,
                          uint32_t *dec, uint32_t *len)
{
    const uint32_t d = (n + sn->profile_cap - 1u) / sn->profile_cap;
    uint32_t k = 0;
    for (uint32_t i = 0; i < n; i += d, k++) {
        const uint32_t end = n - i < d ? n : i + d, c = end - i; /* c >= 1 */
        uint32_t sum = 0; /* d <= 4096 samples of 65535: below 2^28 */
        for (uint32_t j = i; j < end; j++)
            sum += p[j];
        at[k] = (uint16_t)(c > 0u ? (sum + c / 2u) / c : 0u);
    }
    *dec = d;
    *len = k;
}

void plim_snapshot_store(plim_snapshot_t *sn, plim_sensor_t *s, const plim_snap_frame_t *f)
{
    s->port.lock(s->port.arg);
    uint16_t *r = sn->regs;
    /* the body: everything after the fixed fields of init */
    const uint16_t keep[] = {H(PLIM_REG_SNAP_LAYOUT), H(PLIM_REG_SNAP_PROFILE_ADDR),
                             H(PLIM_REG_SNAP_EDGES_ADDR), H(PLIM_REG_SNAP_CELLS_ADDR),
                             H(PLIM_REG_SNAP_THUMB_ADDR), H(PLIM_REG_SNAP_BLOCK_REGS)};
    uint16_t kept[sizeof keep / sizeof keep[0]];
    for (size_t i = 0; i < sizeof keep / sizeof keep[0]; i++)
        kept[i] = r[keep[i]];
    memset(r, 0, sn->size * sizeof *r);
    for (size_t i = 0; i < sizeof keep / sizeof keep[0]; i++)
        r[keep[i]] = kept[i];
    const uint32_t profile_at = r[H(PLIM_REG_SNAP_PROFILE_ADDR)] - PLIM_SNAP_BASE,
                   edges_at = r[H(PLIM_REG_SNAP_EDGES_ADDR)] - PLIM_SNAP_BASE,
                   cells_at = r[H(PLIM_REG_SNAP_CELLS_ADDR)] - PLIM_SNAP_BASE,
                   thumb_at = r[H(PLIM_REG_SNAP_THUMB_ADDR)] - PLIM_SNAP_BASE;

    uint16_t flags = 0;
    const plim_reading_t *rd = f->reading;
    if (rd) {
        put(r, H(PLIM_REG_SNAP_FRAME), 2, rd->seq & 0xFFFFFFFFu);
        put(r, H(PLIM_REG_SNAP_TIMESTAMP), 4, rd->t_us);
        put(r, H(PLIM_REG_SNAP_ERROR_CODE), 1, (uint64_t)(uint32_t)rd->status);
        flags |= (uint16_t)((rd->valid ? PLIM_SNAP_FLAGS_VALID : 0u) |
                            (rd->reverse ? PLIM_SNAP_FLAGS_REVERSE : 0u) |
                            (rd->tracking ? PLIM_SNAP_FLAGS_TRACKING : 0u) |
                            (rd->candidate ? PLIM_SNAP_FLAGS_CANDIDATE : 0u));
        if (rd->valid || rd->candidate) {
            put(r, H(PLIM_REG_SNAP_POSITION_NM), 4, (uint64_t)(rd->position_nm < 0 ? 0 : rd->position_nm));
            put(r, H(PLIM_REG_SNAP_POSITION_Q16), 4, (uint64_t)(rd->position_q16 < 0 ? 0 : rd->position_q16));
        }
        put(r, H(PLIM_REG_SNAP_SIGMA_NM), 2, rd->sigma_nm);
        put(r, H(PLIM_REG_SNAP_LATERAL_Q16), 2, (uint32_t)rd->lateral_q16);
        put(r, H(PLIM_REG_SNAP_ANGLE_MDEG), 2, (uint32_t)rd->angle_mdeg);
    }
    put(r, H(PLIM_REG_SNAP_FRAME_W), 1, u16_sat(f->frame_w));
    put(r, H(PLIM_REG_SNAP_FRAME_H), 1, u16_sat(f->frame_h));
    if (f->frame_h > 1u)
        flags |= PLIM_SNAP_FLAGS_FRAME;
    if (f->band) {
        put(r, H(PLIM_REG_SNAP_BAND_TAN_Q16), 2, (uint32_t)f->band->tan_q16);
        /* the centre line's y at x = w/2: the frame centre plus the vertical offset */
        const int64_t y = (int64_t)f->frame_h * 32768 + f->band->lateral_q16;
        put(r, H(PLIM_REG_SNAP_BAND_Y_Q16), 2, (uint32_t)(int32_t)y);
        put(r, H(PLIM_REG_SNAP_BAND_ROWS), 1, u16_sat(f->band->rows));
    }
    uint32_t dec = 0, len = 0;
    if (f->profile && f->n > 0u)
        store_profile(sn, &r[profile_at], f->profile, f->n, &dec, &len);
    put(r, H(PLIM_REG_SNAP_N), 1, u16_sat(f->profile ? f->n : 0u));
    put(r, H(PLIM_REG_SNAP_DECIMATION), 1, dec);
    put(r, H(PLIM_REG_SNAP_PROFILE_LEN), 1, len);

    const plim_det_result_t *vr = f->view_res;
    const plim_det_view_t *v = f->view;
    if (vr && v) {
        put(r, H(PLIM_REG_SNAP_VIEW_STATUS), 1, (uint64_t)(uint32_t)vr->status);
        put(r, H(PLIM_REG_SNAP_PPB_Q16), 2, vr->ppb_q16);
        put(r, H(PLIM_REG_SNAP_FALSE_LOG2_Q16), 2, (uint32_t)vr->false_log2_q16);
        put(r, H(PLIM_REG_SNAP_QUALITY_Q16), 2, vr->quality_q16);
        put(r, H(PLIM_REG_SNAP_BITS), 1, u16_sat(vr->bits));
        put(r, H(PLIM_REG_SNAP_ERASED), 1, u16_sat(vr->erased));
        put(r, H(PLIM_REG_SNAP_ERRORS), 1, u16_sat(vr->errors));
        put(r, H(PLIM_REG_SNAP_FIT_EDGES), 1, u16_sat(vr->edges));
        put(r, H(PLIM_REG_SNAP_MARGIN), 1, u16_sat(vr->margin));
        put(r, H(PLIM_REG_SNAP_RESID_Q16), 2, vr->resid_q16);
        put(r, H(PLIM_REG_SNAP_CANDIDATES), 2, vr->candidates);
        const uint32_t ne = v->edges < sn->edge_cap ? v->edges : sn->edge_cap;
        for (uint32_t j = 0; j < ne; j++) {
            uint16_t *e = &r[edges_at + PLIM_SNAP_EDGE_REGS * j];
            put(e, 0, 2, (uint32_t)(v->edge_q16[j]));
            e[2] = v->edge_flags[j];
        }
        const uint32_t nc = v->cells < sn->cell_cap ? v->cells : sn->cell_cap;
        for (uint32_t j = 0; j < nc; j++) {
            uint16_t *c = &r[cells_at + PLIM_SNAP_CELL_REGS * j];
            put(c, 0, 2, (uint32_t)(v->cell_q16[j]));
            c[2] = v->cell_flags[j];
        }
        if (nc > 0u)
            put(r, H(PLIM_REG_SNAP_CELLS_END), 2, (uint32_t)(v->cell_q16[nc]));
        put(r, H(PLIM_REG_SNAP_EDGES_COUNT), 1, ne);
        put(r, H(PLIM_REG_SNAP_CELLS_COUNT), 1, nc);
        if (ne < v->edges || nc < v->cells)
            flags |= PLIM_SNAP_FLAGS_TRUNCATED;
        put(r, H(PLIM_REG_SNAP_G_REF_Q16), 2, (uint32_t)(int32_t)v->g_ref_q16);
        put(r, H(PLIM_REG_SNAP_GFIRST), 1, (uint16_t)(int16_t)v->gfirst);
        if (v->decoded) {
            flags |= PLIM_SNAP_FLAGS_DECODED;
            if (v->reverse)
                flags |= PLIM_SNAP_FLAGS_VIEW_REVERSE;
            put(r, H(PLIM_REG_SNAP_K_FIRST), 2, v->k_first);
        }
    }
    if (f->thumb && f->thumb_w > 0u && f->thumb_h > 0u &&
        (uint64_t)f->thumb_w * f->thumb_h <= sn->thumb_cap) {
        const uint32_t px = f->thumb_w * f->thumb_h;
        for (uint32_t i = 0; i < px; i += 2u)
            r[thumb_at + i / 2u] =
                (uint16_t)((uint32_t)f->thumb[i] << 8 | (i + 1u < px ? f->thumb[i + 1u] : 0u));
        put(r, H(PLIM_REG_SNAP_THUMB_W), 1, f->thumb_w);
        put(r, H(PLIM_REG_SNAP_THUMB_H), 1, f->thumb_h);
        put(r, H(PLIM_REG_SNAP_THUMB_STEP), 1, u16_sat(f->thumb_step));
    }
    put(r, H(PLIM_REG_SNAP_FLAGS), 1, flags);
    sn->seq++;
    sn->served = sn->taking;
    s->port.unlock(s->port.arg);
}

/* ------------------------------------------------------------ read */

int plim_snapshot_read(plim_snapshot_t *sn, plim_sensor_t *s, uint16_t addr, uint16_t n,
                       uint16_t *out)
{
    if (n == 0u || !plim_snapshot_holds(sn, addr) || !plim_snapshot_holds(sn, (uint32_t)addr + n - 1u))
        return 2;
    s->port.lock(s->port.arg);
    const uint32_t req = s->snapshot_requests;
    put(sn->regs, H(PLIM_REG_SNAP_STATE), 1,
        req == 0u ? PLIM_SNAP_STATE_NONE
                  : req != sn->served ? PLIM_SNAP_STATE_PENDING : PLIM_SNAP_STATE_READY);
    put(sn->regs, H(PLIM_REG_SNAP_SEQ), 2, sn->seq);
    put(sn->regs, H(PLIM_REG_SNAP_REQUESTS), 2, req);
    memcpy(out, &sn->regs[addr - PLIM_SNAP_BASE], (size_t)n * sizeof *out);
    s->port.unlock(s->port.arg);
    return 0;
}

/* ------------------------------------------------------------ thumbnail */

static uint32_t sample(const void *pixels, uint32_t bpp, size_t stride, uint32_t x, uint32_t y)
{
    const uint8_t *row = (const uint8_t *)pixels + (size_t)y * stride;
    if (bpp == 1u)
        return row[x];
    uint16_t v;
    memcpy(&v, row + 2u * (size_t)x, 2);
    return v;
}

int plim_snapshot_thumbnail(const void *pixels, uint32_t bytes_per_px, uint32_t w, uint32_t h,
                            size_t stride, uint32_t max_w, uint32_t max_h, uint8_t *out,
                            uint32_t *tw, uint32_t *th, uint32_t *step)
{
    if (pixels == NULL || out == NULL || tw == NULL || th == NULL || step == NULL ||
        (bytes_per_px != 1u && bytes_per_px != 2u) || w == 0u || h == 0u || max_w == 0u ||
        max_h == 0u || stride < (size_t)w * bytes_per_px)
        return -1;
    uint32_t s = 1;
    while ((w / s) > max_w || (h / s) > max_h)
        s++;
    uint32_t full = 255u;
    if (bytes_per_px == 2u) {
        full = 1u;
        for (uint32_t y = 0; y < h; y++)
            for (uint32_t x = 0; x < w; x++) {
                const uint32_t v = sample(pixels, 2u, stride, x, y);
                if (v > full)
                    full = v;
            }
    }
    const uint32_t ow = w / s, oh = h / s;
    const uint64_t area = (uint64_t)s * s;
    for (uint32_t ty = 0; ty < oh; ty++)
        for (uint32_t tx = 0; tx < ow; tx++) {
            uint64_t sum = 0; /* s^2 samples of 65535 */
            for (uint32_t y = ty * s; y < ty * s + s; y++)
                for (uint32_t x = tx * s; x < tx * s + s; x++)
                    sum += sample(pixels, bytes_per_px, stride, x, y);
            /* the block's mean scaled to 0..255, rounded */
            out[ty * ow + tx] = (uint8_t)((sum * 255u + area * full / 2u) / (area * full));
        }
    *tw = ow;
    *th = oh;
    *step = s;
    return 0;
}
