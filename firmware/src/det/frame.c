/*
 * frame.c - from a camera frame to the line profile along the tape.
 *
 * 1. Band per strip: in each of PLIM_FRAME_STRIPS column strips, every row
 *    scores the sum of |p[x+1] - p[x]| over the strip (bars make the tape's
 *    rows vary strongly along x; background does not, but noise makes every
 *    row score). Scores are smoothed over three rows and measured above the
 *    quietest row; the rows around the best reaching half of it form the
 *    band, whose centre is their weighted mean row (Q16). A strip whose band
 *    touches the top or bottom of the frame is left out (its centre would be
 *    pulled inwards).
 * 2. Centre line: weighted least squares y = y0 + t (x - W/2) through the
 *    strips' centres (weights: their best scores); strips more than a
 *    quarter band off the line are dropped once and the line refitted.
 * 3. Profile: for each column x the centre line is at yc(x); the band's
 *    inner rows v = -hb..hb (hb = a quarter of the median band height, so
 *    that the band's blurred edges stay out) are read at row round(yc + v)
 *    and column x - v t, linearly interpolated, so that the sum follows the
 *    bars, which are perpendicular to the tape. The sum is shifted right to
 *    fit 16 bits.
 * 4. The reference point C = (W/2, H/2) and the foot F of the perpendicular
 *    from it to the centre line lie on one bar. The centre-line point under
 *    column W/2 is lateral * tan(angle) along the tape from F, so the foot
 *    is at profile position N/2 + foot, foot = -lateral * sin(angle)
 *    (tan for sin: 0.14 % at 3 degrees).
 *
 * Formats: y, lateral, foot Q16 pixels; t Q16; scores uint32 (at most
 * 65535 * 4096 / 8 per strip); column sums int64. Time: two passes over the
 * pixels (scores, then the band rows).
 */
#include "det_internal.h"

size_t plim_frame_work_bytes(uint32_t h)
{
    return (size_t)h * sizeof(uint32_t);
}

static uint32_t px(const uint8_t *base, uint32_t bpp, size_t stride, uint32_t x, uint32_t y)
{
    const uint8_t *row = base + (size_t)y * stride;
    if (bpp == 1u)
        return row[x];
    const uint16_t *r16 = (const uint16_t *)(const void *)row;
    return r16[x];
}

typedef struct strip {
    int64_t x_q16;   /* strip centre column */
    int64_t y_q16;   /* band centre row */
    uint32_t weight; /* best row score */
    uint32_t height; /* band rows */
} strip_t;

/* Band of one strip [x0, x1). Returns 0 when the strip shows no band. */
static int strip_band(const uint8_t *base, uint32_t bpp, size_t stride, uint32_t h,
                      uint32_t x0, uint32_t x1, uint32_t *score, strip_t *out)
{
    for (uint32_t y = 0; y < h; y++) {
        uint32_t s = 0;
        uint32_t prev = px(base, bpp, stride, x0, y);
        for (uint32_t x = x0 + 1u; x < x1; x++) {
            uint32_t v = px(base, bpp, stride, x, y);
            s += v > prev ? v - prev : prev - v;
            prev = v;
        }
        score[y] = s;
    }
    /* smooth over three rows, in place (keep the previous raw value) */
    uint32_t before = score[0], best = 0, at = 0, floor = UINT32_MAX;
    for (uint32_t y = 0; y < h; y++) {
        uint32_t here = score[y];
        uint32_t after = y + 1u < h ? score[y + 1u] : here;
        uint32_t sm = (uint32_t)(((uint64_t)before + here + after) / 3u);
        before = here;
        score[y] = sm;
        if (sm > best) {
            best = sm;
            at = y;
        }
        if (sm < floor)
            floor = sm;
    }
    /* noise makes every row score: measure the band above the quietest row */
    if (best <= floor)
        return 0;
    const uint32_t half = floor + (best - floor) / 2u;
    uint32_t lo = at, hi = at + 1u;
    while (lo > 0u && score[lo - 1u] >= half)
        lo--;
    while (hi < h && score[hi] >= half)
        hi++;
    /* a band cut by the frame's edge has its centre pulled inwards */
    if (lo == 0u || hi == h)
        return 0;
    uint64_t sw = 0, swy = 0;
    for (uint32_t y = lo; y < hi; y++) {
        uint64_t wgt = score[y] - floor;
        sw += wgt;
        swy += wgt * (2u * y + 1u); /* row centre y + 1/2, doubled */
    }
    if (sw == 0u)
        return 0;
    out->x_q16 = (int64_t)(x0 + x1) * Q16_HALF;
    out->y_q16 = (int64_t)((swy * (uint64_t)Q16_HALF) / sw);
    out->weight = best - floor;
    out->height = hi - lo;
    return 1;
}

/* Weighted line through the strips flagged in use; 0 when too few. */
static int fit_line(const strip_t *st, const uint8_t *use, uint32_t n, int64_t xc,
                    int64_t *y0, int64_t *t)
{
    int64_t sw = 0, sx = 0, sy = 0;
    uint32_t k = 0;
    for (uint32_t i = 0; i < n; i++) {
        if (!use[i])
            continue;
        int64_t w = st[i].weight >> 8; /* keep the products in range */
        if (w < 1)
            w = 1;
        sw += w;
        sx += w * ((st[i].x_q16 - xc) >> 8);
        sy += w * (st[i].y_q16 >> 8);
        k++;
    }
    if (k < 2u || sw == 0)
        return 0;
    int64_t mx = sx / sw, my = sy / sw, sxx = 0, sxy = 0;
    for (uint32_t i = 0; i < n; i++) {
        if (!use[i])
            continue;
        int64_t w = st[i].weight >> 8;
        if (w < 1)
            w = 1;
        int64_t dx = ((st[i].x_q16 - xc) >> 8) - mx, dy = (st[i].y_q16 >> 8) - my;
        sxx += w * dx * dx;
        sxy += w * dx * dy;
    }
    *t = sxx > 0 ? (sxy * Q16) / sxx : 0;
    /* y at x = xc: my - t mx, back to Q16 */
    *y0 = my * 256 - ((*t * (mx * 256)) >> 16); /* mx, my may be negative: no shifts */
    return 1;
}

int plim_frame_profile(const void *pixels, uint32_t bytes_per_px, uint32_t w, uint32_t h,
                       size_t stride, uint16_t *profile, void *work, size_t work_bytes,
                       plim_frame_info_t *info)
{
    if (pixels == NULL || profile == NULL || work == NULL || info == NULL)
        return PLIM_E_NULL;
    if (w < PLIM_DET_MIN_SAMPLES || w > PLIM_DET_MAX_SAMPLES || h < PLIM_FRAME_MIN_ROWS)
        return PLIM_E_LENGTH;
    if (bytes_per_px != 1u && bytes_per_px != 2u)
        return PLIM_E_CONFIG;
    if (stride < (size_t)w * bytes_per_px)
        return PLIM_E_CONFIG;
    if (work_bytes < plim_frame_work_bytes(h) || ((uintptr_t)work & 3u) != 0u)
        return PLIM_E_WORKSPACE;
    const uint8_t *base = (const uint8_t *)pixels;
    uint32_t *score = (uint32_t *)work;

    strip_t st[PLIM_FRAME_STRIPS];
    uint8_t use[PLIM_FRAME_STRIPS];
    uint32_t found = 0;
    for (uint32_t k = 0; k < PLIM_FRAME_STRIPS; k++) {
        uint32_t x0 = (k * w) / PLIM_FRAME_STRIPS, x1 = ((k + 1u) * w) / PLIM_FRAME_STRIPS;
        use[k] = (uint8_t)strip_band(base, bytes_per_px, stride, h, x0, x1, score, &st[k]);
        found += use[k];
    }
    if (found < 2u)
        return PLIM_E_FLAT;
    const int64_t xc = (int64_t)w * Q16_HALF;
    int64_t y0, t;
    if (!fit_line(st, use, PLIM_FRAME_STRIPS, xc, &y0, &t))
        return PLIM_E_FLAT;
    /* median band height of the strips in use */
    uint32_t hs[PLIM_FRAME_STRIPS], nh = 0;
    for (uint32_t k = 0; k < PLIM_FRAME_STRIPS; k++) {
        if (!use[k])
            continue;
        uint32_t v = st[k].height, i = nh++;
        while (i > 0u && hs[i - 1u] > v) {
            hs[i] = hs[i - 1u];
            i--;
        }
        hs[i] = v;
    }
    const uint32_t band = hs[nh / 2u];
    /* strips off the line by more than a quarter band: out, refit */
    uint32_t dropped = 0;
    for (uint32_t k = 0; k < PLIM_FRAME_STRIPS; k++) {
        if (!use[k])
            continue;
        int64_t yl = y0 + ((t * (st[k].x_q16 - xc)) >> 16);
        int64_t d = st[k].y_q16 - yl;
        if ((d < 0 ? -d : d) * 4 > (int64_t)band * Q16) {
            use[k] = 0;
            dropped++;
        }
    }
    if (dropped != 0u && !fit_line(st, use, PLIM_FRAME_STRIPS, xc, &y0, &t))
        return PLIM_E_FLAT;
    /* a tape within +-3 degrees: anything steeper is not the tape */
    if (t > Q16 / 16 || t < -Q16 / 16)
        return PLIM_E_FLAT;

    int32_t hb = (int32_t)(band / 4u);
    if (hb < 1)
        hb = 1;
    uint32_t maxval = bytes_per_px == 1u ? 255u : 65535u;
    uint64_t top = (uint64_t)(2 * hb + 1) * maxval;
    uint32_t shift = 0;
    while ((top >> shift) > 65535u)
        shift++;
    for (uint32_t x = 0; x < w; x++) {
        int64_t yc = y0 + ((t * ((int64_t)x * Q16 + Q16_HALF - xc)) >> 16); /* at column centre */
        int64_t acc = 0;
        for (int32_t v = -hb; v <= hb; v++) {
            int64_t yv = yc + (int64_t)v * Q16;
            int64_t row = yv >> 16; /* the row whose centre (row + 1/2) is nearest */
            if (row < 0)
                row = 0;
            if (row >= (int64_t)h)
                row = (int64_t)h - 1;
            /* column x - v t, as a sample position (centre of column x is x + 1/2) */
            int64_t cx = (int64_t)x * Q16 - (int64_t)v * t;
            int64_t c0 = cx >> 16, f = cx & (Q16 - 1);
            if (c0 < 0) {
                c0 = 0;
                f = 0;
            }
            if (c0 >= (int64_t)w - 1) {
                c0 = (int64_t)w - 1;
                f = 0;
            }
            uint32_t a = px(base, bytes_per_px, stride, (uint32_t)c0, (uint32_t)row);
            uint32_t b = f ? px(base, bytes_per_px, stride, (uint32_t)c0 + 1u, (uint32_t)row) : a;
            acc += (int64_t)a * (Q16 - f) + (int64_t)b * f;
        }
        profile[x] = (uint16_t)((uint64_t)(acc >> 16) >> shift);
    }
    const int64_t lateral = y0 - (int64_t)h * Q16_HALF;
    info->tan_q16 = (int32_t)t;
    info->lateral_q16 = (int32_t)lateral;
    info->foot_q16 = (int32_t)(-((lateral * t) >> 16));
    info->rows = (uint32_t)(2 * hb + 1);
    info->shift = shift;
    return PLIM_OK;
}
