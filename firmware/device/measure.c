/*
 * measure.c - from a profile or a frame to a reading (see measure.h).
 *
 * Units: positions in bits Q16 (tape coordinates) and nm; pixels Q16;
 * times in us. Every product is taken in int64 (bounds at each step).
 */
#include <string.h>

#include "measure.h"

#define Q16 65536

void plim_track_config_default(plim_track_config_t *t)
{
    t->on = 1;
    t->max_accel_mm_s2 = 20000u;
    t->max_speed_mm_s = 10000u;
    t->max_age_us = 200000u;
    t->cold_every = 8u;
}

size_t plim_measure_sizeof(void)
{
    return sizeof(plim_measure_t);
}

size_t plim_measure_sizeof_reading(void)
{
    return sizeof(plim_reading_t);
}

static size_t round8(size_t x)
{
    return (x + 7u) & ~(size_t)7u;
}

/* The detector's workspace for n samples, then (frames) one profile of w
 * samples and the frame stage's h row scores. */
static size_t need_bytes(uint32_t n, uint32_t w, uint32_t h)
{
    size_t b = round8(plim_det_work_bytes(n));
    if (w > 0u && h > 0u)
        b += round8((size_t)w * 2u) + round8(plim_frame_work_bytes(h));
    return b;
}

size_t plim_measure_work_bytes(uint32_t max_n, uint32_t max_w, uint32_t max_h)
{
    uint32_t n = max_n > max_w ? max_n : max_w;
    if (n < PLIM_DET_MIN_SAMPLES)
        n = PLIM_DET_MIN_SAMPLES;
    return need_bytes(n, max_w, max_h);
}

int plim_measure_init(plim_measure_t *m, const plim_det_config_t *det,
                      const plim_track_config_t *track, void *work, size_t work_bytes)
{
    if (m == NULL || det == NULL || det->seq == NULL || work == NULL)
        return PLIM_E_NULL;
    memset(m, 0, sizeof *m);
    m->det = *det;
    if (track)
        m->track = *track;
    else
        plim_track_config_default(&m->track);
    if (m->track.cold_every == 0u)
        m->track.cold_every = 1u;
    m->work = work;
    m->work_bytes = work_bytes;
    /* the detector checks its configuration on every run; check it once here */
    plim_det_result_t r;
    static const uint16_t flat[PLIM_DET_MIN_SAMPLES];
    const int err = plim_det_run(&m->det, flat, PLIM_DET_MIN_SAMPLES, work, work_bytes, &r);
    return err == PLIM_E_CONFIG ? PLIM_E_CONFIG : PLIM_OK;
}

void plim_measure_set_work(plim_measure_t *m, void *work, size_t work_bytes)
{
    m->work = work;
    m->work_bytes = work_bytes;
}

void plim_measure_reset(plim_measure_t *m)
{
    m->have_track = m->have_prev = 0;
    m->since_cold = 0;
}

/* The reading of a detector result (no frame geometry yet). */
static void from_result(const plim_measure_t *m, const plim_det_result_t *res, uint64_t t_us,
                        plim_reading_t *out)
{
    memset(out, 0, sizeof *out);
    out->t_us = t_us;
    out->status = res->status;
    out->valid = res->valid;
    out->reverse = res->reverse;
    out->ppb_q16 = res->ppb_q16;
    out->quality_q16 = res->quality_q16;
    out->bits = res->bits;
    out->erased = res->erased;
    out->errors = res->errors;
    out->false_log2_q16 = res->false_log2_q16;
    out->edges = res->edges;
    out->resid_q16 = res->resid_q16;
    out->margin = res->margin;
    /* a decoded offset (detect.c: bits, edges and the scale known) */
    if (res->valid || (res->bits && res->edges && res->ppb_q16)) {
        out->position_q16 = res->position_q16;
        out->position_nm = res->position_nm;
        out->candidate = !res->valid;
    }
    (void)m;
}

/* Q16 integer square root of x (x < 2^62): floor(sqrt(x)). */
static uint64_t isqrt64(uint64_t x)
{
    uint64_t r = 0, bit = (uint64_t)1 << 62;
    while (bit > x)
        bit >>= 2;
    while (bit != 0u) {
        if (x >= r + bit) {
            x -= r + bit;
            r = (r >> 1) + bit;
        } else {
            r >>= 1;
        }
        bit >>= 2;
    }
    return r;
}

/* Round a / b (b > 0) to the nearest integer, halves away from zero. */
static int64_t div_round(int64_t a, int64_t b)
{
    return a >= 0 ? (a + b / 2) / b : -((-a + b / 2) / b);
}

/* A frame's geometry into its reading: the position moved from the
 * profile's centre to the foot of the perpendicular (info->foot_q16 px
 * along the profile, at the profile's pixels per bit), the pixels per bit
 * and the lateral offset taken perpendicular to the tape (x sec, x cos of
 * its angle), the angle atan(tan) in millidegrees (its series to the fifth
 * power: under 1e-6 degree off within the frame stage's +-3 degrees). */
static void frame_geometry(const plim_measure_t *m, const plim_frame_info_t *fi,
                           plim_reading_t *r)
{
    const int64_t t = fi->tan_q16; /* |t| < 2^16: the band is within 45 degrees */
    const int64_t sec = (int64_t)isqrt64(((uint64_t)1 << 32) + (uint64_t)(t * t)); /* Q16 */
    if ((r->valid || r->candidate) && r->ppb_q16 > 0u) {
        const int64_t period = (int64_t)m->det.seq->period * Q16;
        const int64_t shift = div_round((int64_t)fi->foot_q16 * Q16, (int64_t)r->ppb_q16);
        int64_t p = (r->position_q16 + (r->reverse ? -shift : shift)) % period;
        if (p < 0)
            p += period;
        r->position_q16 = p;
        r->position_nm = (p * (int64_t)m->det.pitch_um * 1000) >> 16;
    }
    r->ppb_q16 = (uint32_t)(((int64_t)r->ppb_q16 * sec + Q16 / 2) >> 16);
    r->lateral_q16 = (int32_t)div_round((int64_t)fi->lateral_q16 * Q16, sec);
    /* atan t = t - t^3/3 + t^5/5, Q16 */
    const int64_t t2 = (t * t) >> 16, t3 = (t2 * t) >> 16, t5 = (((t3 * t) >> 16) * t) >> 16;
    const int64_t a = t - div_round(t3, 3) + div_round(t5, 5);
    r->angle_mdeg = (int32_t)div_round(a * 57295780, (int64_t)Q16 * 1000); /* 180000/pi mdeg/rad */
    r->band_rows = fi->rows;
}

/* The detector on a profile, cold (every offset of the tape). */
static int detect_cold(plim_measure_t *m, const uint16_t *profile, uint32_t n,
                       plim_det_result_t *res)
{
    m->cold++;
    return plim_det_run(&m->det, profile, n, m->work, m->work_bytes, res);
}

/* The track after a reading. */
static void track_update(plim_measure_t *m, const plim_reading_t *r)
{
    if (r->status == PLIM_DET_NO_TAPE || r->status == PLIM_DET_FLAT) {
        plim_measure_reset(m); /* a blank gap: the sensor may be anywhere after it */
        return;
    }
    if (!r->valid)
        return;
    m->have_prev = m->have_track;
    m->p0_q16 = m->p1_q16;
    m->t0_us = m->t1_us;
    m->p1_q16 = r->position_q16;
    m->t1_us = r->t_us;
    m->ppb_q16 = r->ppb_q16;
    m->track_reverse = r->reverse;
    m->have_track = 1;
}

/* Detect in a profile whose reading is then r (frames: before the frame
 * geometry). */
static int detect(plim_measure_t *m, const uint16_t *profile, uint32_t n, uint64_t t_us,
                  plim_reading_t *out)
{
    plim_det_result_t res;
    m->frames++;
    const int err = detect_cold(m, profile, n, &res);
    from_result(m, &res, t_us, out);
    return err;
}

int plim_measure_profile(plim_measure_t *m, const uint16_t *profile, uint32_t n, uint64_t t_us,
                         plim_reading_t *out)
{
    if (m == NULL || out == NULL)
        return PLIM_E_NULL;
    if (n >= PLIM_DET_MIN_SAMPLES && n <= PLIM_DET_MAX_SAMPLES &&
        need_bytes(n, 0, 0) > m->work_bytes) {
        memset(out, 0, sizeof *out);
        out->status = PLIM_DET_BAD_INPUT;
        return PLIM_E_WORKSPACE;
    }
    const int err = detect(m, profile, n, t_us, out);
    track_update(m, out);
    return err;
}

int plim_measure_frame(plim_measure_t *m, const void *pixels, uint32_t bytes_per_px, uint32_t w,
                       uint32_t h, size_t stride, uint64_t t_us, plim_reading_t *out)
{
    if (m == NULL || out == NULL)
        return PLIM_E_NULL;
    memset(out, 0, sizeof *out);
    out->t_us = t_us;
    out->status = PLIM_DET_BAD_INPUT;
    if (w < PLIM_DET_MIN_SAMPLES || w > PLIM_DET_MAX_SAMPLES || h == 0u)
        return PLIM_E_LENGTH;
    if (need_bytes(w, w, h) > m->work_bytes)
        return PLIM_E_WORKSPACE;
    uint8_t *base = (uint8_t *)m->work;
    const size_t det_bytes = round8(plim_det_work_bytes(w));
    uint16_t *profile = (uint16_t *)(void *)(base + det_bytes);
    void *rows = base + det_bytes + round8((size_t)w * 2u);
    plim_frame_info_t fi;
    memset(&fi, 0, sizeof fi);
    const int ferr = plim_frame_profile(pixels, bytes_per_px, w, h, stride, profile, rows,
                                        round8(plim_frame_work_bytes(h)), &fi);
    if (ferr != PLIM_OK) {
        m->frames++;
        out->status = ferr == PLIM_E_FLAT ? PLIM_DET_NO_TAPE : PLIM_DET_BAD_INPUT;
        track_update(m, out);
        return ferr;
    }
    /* the detector's workspace is the part before the profile */
    const size_t whole = m->work_bytes;
    m->work_bytes = det_bytes;
    const int err = detect(m, profile, w, t_us, out);
    m->work_bytes = whole;
    frame_geometry(m, &fi, out);
    track_update(m, out);
    return err;
}
