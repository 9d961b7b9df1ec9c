/*
 * measure.c - from a profile or a frame to a reading (see measure.h).
 *
 * Units: positions in bits Q16 (tape coordinates) and nm; pixels Q16;
 * times in us. Every product is taken in int64 (bounds at each step).
 */
#include <string.h>

#include "measure.h"
#include "text.h"

#define Q16 65536

void plim_track_config_default(plim_track_config_t *t)
{
    t->on = 1;
    t->max_accel_mm_s2 = 20000u;
    t->max_speed_mm_s = 10000u;
    t->max_age_us = 250000u; /* a stall of the envelope (200 ms) and a frame at 25 fps */
    t->cold_every = 16u;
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
    /* the detector checks its configuration on every run; check it once
     * here, as a run would (det->seq is not NULL) */
    return plim_det_config_check(&m->det) == PLIM_E_CONFIG ? PLIM_E_CONFIG : PLIM_OK;
}

void plim_measure_set_work(plim_measure_t *m, void *work, size_t work_bytes)
{
    m->work = work;
    m->work_bytes = work_bytes;
}

void plim_measure_reset(plim_measure_t *m)
{
    m->have_track = m->have_prev = m->have_grid = 0;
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
    out->candidates = res->candidates;
    if (res->valid) /* bits Q16 to nm; < 2^32 for any pitch the detector takes */
        out->sigma_nm = (uint32_t)(((uint64_t)res->sigma_q16 * m->det.pitch_um * 1000u +
                                    Q16 / 2) >> 16);
    /* a decoded offset (detect.c: bits, edges and the scale known) */
    if (res->valid || (res->bits && res->edges && res->ppb_q16)) {
        out->position_q16 = res->position_q16;
        out->position_nm = res->position_nm;
        out->candidate = !res->valid;
    }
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

int64_t plim_div_round(int64_t a, int64_t b)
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
        const int64_t shift = plim_div_round((int64_t)fi->foot_q16 * Q16, (int64_t)r->ppb_q16);
        int64_t p = (r->position_q16 + (r->reverse ? -shift : shift)) % period;
        if (p < 0)
            p += period;
        r->position_q16 = p;
        r->position_nm = (p * (int64_t)m->det.pitch_um * 1000) >> 16;
    }
    r->ppb_q16 = (uint32_t)(((int64_t)r->ppb_q16 * sec + Q16 / 2) >> 16);
    r->lateral_q16 = (int32_t)plim_div_round((int64_t)fi->lateral_q16 * Q16, sec);
    /* atan t = t - t^3/3 + t^5/5, Q16 */
    const int64_t t2 = (t * t) >> 16, t3 = (t2 * t) >> 16, t5 = (((t3 * t) >> 16) * t) >> 16;
    const int64_t a = t - plim_div_round(t3, 3) + plim_div_round(t5, 5);
    r->angle_mdeg = (int32_t)plim_div_round(a * 57295780, (int64_t)Q16 * 1000); /* 180000/pi mdeg/rad */
    r->band_rows = fi->rows;
}

/* Tracking (docs/tracking.md). The track holds the detector's own
 * coordinate (the profile's reference point, before a frame's move to the
 * foot of the perpendicular) of the last two valid readings. */

/* Bounds that keep every product below 2^63 (units as the config's). */
#define TRACK_MAX_AGE_US 10000000u /* 10 s */
#define TRACK_MAX_ACCEL 1000000u   /* 1000 m/s^2, mm/s^2 */
#define TRACK_MAX_SPEED 1000000u   /* 1000 m/s, mm/s */
/* A reading's own error, for the window's margin: a quarter of a bit (the
 * detector's error is far below it over the envelope, docs/detector.md). */
#define TRACK_EPS_Q16 (Q16 / 4)

static uint64_t min_u64(uint64_t a, uint64_t b)
{
    return a < b ? a : b;
}

/* nm to bits Q16, rounded up; x_nm < 2^46 (a call: track_window() takes
 * three). */
PLIM_NOINLINE static int64_t nm_to_q16_up(const plim_measure_t *m, uint64_t x_nm)
{
    const uint64_t per_bit = (uint64_t)m->det.pitch_um * 1000u;
    return (int64_t)((x_nm * Q16 + per_bit - 1u) / per_bit);
}

/* The offsets the motion allows at t_us, as the detector's prior: from the
 * last reading p1 at t1, the window [p1 - vmax dt, p1 + vmax dt]; with the
 * one before it (p0 at t0, T = t1 - t0) as well, the speed they give
 * predicts p1 + (p1 - p0) dt / T, off by at most
 *
 *     a dt (T + dt / 2)
 *
 * (the speed was the mean one somewhere in [t0, t1], and changes by at
 * most a per unit time), plus the two readings' own error carried forward,
 * eps (1 + 2 dt / T). The window is the intersection, kept on the tape.
 * Returns 1 with *pr set, 0 when there is no track to decode against (none,
 * off, older than max_age: then dropped, or a window as wide as the tape).
 * A call of its own: detect() is the smaller for it. */
PLIM_NOINLINE static int track_window(plim_measure_t *m, uint64_t t_us, plim_det_prior_t *pr,
                        int64_t *pred_q16)
{
    if (!m->track.on || !m->have_track)
        return 0;
    const uint64_t max_age = min_u64(m->track.max_age_us, TRACK_MAX_AGE_US);
    if (t_us < m->t1_us || t_us - m->t1_us > max_age) {
        plim_measure_reset(m); /* a stall, or the clock went back */
        m->drops++;
        return 0;
    }
    const int64_t period = (int64_t)m->det.seq->period * Q16;
    const uint64_t dt = t_us - m->t1_us; /* <= 10 s */
    /* mm/s times us is nm */
    const uint64_t vmax_nm = min_u64(m->track.max_speed_mm_s, TRACK_MAX_SPEED) * dt;
    const uint64_t tape_nm = (uint64_t)m->det.seq->period * m->det.pitch_um * 1000u;
    if (vmax_nm >= tape_nm)
        return 0;
    int64_t centre = m->p1_q16; /* the prediction: the last reading, or its speed's */
    int64_t lo = m->p1_q16 - nm_to_q16_up(m, vmax_nm) - TRACK_EPS_Q16;
    int64_t hi = m->p1_q16 + nm_to_q16_up(m, vmax_nm) + TRACK_EPS_Q16;
    if (m->have_prev) {
        const uint64_t T = m->t1_us - m->t0_us; /* 1 .. 10 s */
        /* mm/s^2 times us^2 is 1e-6 nm */
        const uint64_t a = min_u64(m->track.max_accel_mm_s2, TRACK_MAX_ACCEL);
        const uint64_t acc_nm = ((dt * (T + dt / 2u) + 999u) / 1000u * a + 999u) / 1000u;
        if (acc_nm < tape_nm) {
            const int64_t pred = m->p1_q16 + (m->p1_q16 - m->p0_q16) * (int64_t)dt / (int64_t)T;
            const int64_t eps = TRACK_EPS_Q16 + (int64_t)((uint64_t)2 * TRACK_EPS_Q16 * dt / T);
            const int64_t half = nm_to_q16_up(m, acc_nm) + eps;
            centre = pred;
            if (pred - half > lo)
                lo = pred - half;
            if (pred + half < hi)
                hi = pred + half;
        }
    }
    if (lo < 0)
        lo = 0;
    if (hi > period - 1)
        hi = period - 1;
    if (lo > hi)
        return 0; /* the track ran off the tape */
    pr->lo_q16 = lo;
    pr->hi_q16 = hi;
    centre %= period;
    *pred_q16 = centre < 0 ? centre + period : centre;
    pr->reverse = m->track_reverse;
    /* the grid from the last pitch (the detector takes 1..64 px) */
    pr->ppb_q16 =
        m->ppb_q16 >= (uint32_t)Q16 && m->ppb_q16 <= 64u * (uint32_t)Q16 ? m->ppb_q16 : 0u;
    return 1;
}

/* A valid reading at t_us into the track; fresh: it starts a new one. */
static void track_take(plim_measure_t *m, const plim_det_result_t *res, uint64_t t_us, int fresh)
{
    m->have_prev = (uint8_t)(m->have_track && !fresh && t_us > m->t1_us);
    m->p0_q16 = m->p1_q16;
    m->t0_us = m->t1_us;
    m->p1_q16 = res->position_q16;
    m->t1_us = t_us;
    m->ppb_q16 = res->ppb_q16;
    m->track_reverse = res->reverse;
    m->have_track = 1;
    m->have_grid = 1; /* m->grid holds this reading's grid (detect()) */
}

/* A tracked reading's pixels per bit within TRACK_PPB_PCT of the last
 * reading's (docs/tracking.md): the magnification is the mount's, and does
 * not jump from one frame to the next. A view half taken up by something
 * else (a joint, a lifted edge: grey, noisy) can give a grid stretched to
 * fit it, whose bits still agree with the sequence and whose position is
 * then off by most of a bit; its scale gives it away. A cold reading is
 * not held to it (the scale may really have changed: a new standoff). */
#define TRACK_PPB_PCT 8u

/* (a call: detect() makes two) */
PLIM_NOINLINE static int scale_follows(const plim_measure_t *m, const plim_det_result_t *r)
{
    if (m->ppb_q16 == 0u)
        return 1;
    const uint64_t a = r->ppb_q16, b = m->ppb_q16;
    const uint64_t d = a > b ? a - b : b - a;
    return d * 100u <= b * TRACK_PPB_PCT;
}

/* A view without tape: nothing to decode, whatever the track says. */
static int blank_status(int32_t status)
{
    return status == PLIM_DET_NO_TAPE || status == PLIM_DET_FLAT || status == PLIM_DET_SATURATED;
}

/* Detect in a profile, exposed until t_us, whose reading is then out
 * (frames: before the frame geometry), and keep the track:
 *
 *  - no track (or tracking off): a cold decode (every offset of the tape);
 *  - a track: the window's decode, except on every cold_every-th frame,
 *    which is decoded cold first; a valid cold reading wins, and if it
 *    lies outside the window (or reads the other way) the track it
 *    replaces was wrong or the axis left the envelope: `jump`, and a new
 *    track starts from it;
 *  - the tracked decode starts its grid from the last pitch, and its
 *    reading must keep that scale within TRACK_PPB_PCT (scale_follows());
 *    a scale that really changed (a new standoff) is taken up from the
 *    next valid cold reading;
 *  - a tracked decode that is not valid falls back to a cold one in the
 *    same frame (jump as above), unless this frame's cold one ran already;
 *    when neither reads, the reading gives the tracked attempt's reasons,
 *    or the cold one's when it saw no tape (no_tape, flat, saturated);
 *  - a frame more than max_age after the last valid reading drops the
 *    track (track_window()): a stall, or a blank gap (no tape in view:
 *    a joint, a lifted sensor) longer than that. Across a shorter blank
 *    the track ages like across dropped frames, its window widening with
 *    the time since the last reading: a sensor set down elsewhere (a
 *    kidnap) is then either outside the window (the tracked decode finds
 *    nothing there, the cold decode reads it: a jump) or inside it (read
 *    right); either way a tracked reading still has to agree with the bits
 *    in view under the bound for the window (docs/tracking.md).
 */
static int detect(plim_measure_t *m, const uint16_t *profile, uint32_t n, uint64_t t_us,
                  plim_reading_t *out)
{
    plim_det_result_t res;
    plim_det_prior_t pr;
    memset(&res, 0, sizeof res);
    memset(&pr, 0, sizeof pr);
    m->frames++;
    int64_t pred = 0;
    const int have = track_window(m, t_us, &pr, &pred);
    int err = PLIM_OK, cold_done = 0, tracked = 0;
    /* a valid cold reading is always taken: its grid straight into m->grid
     * (plim_det_run_grid() leaves it as it was otherwise) */
    if (!have || ++m->since_cold >= m->track.cold_every) {
        m->since_cold = 0;
        m->cold++;
        cold_done = 1;
        err = plim_det_run_grid(&m->det, NULL, profile, n, m->work, m->work_bytes, &res, &m->grid);
    }
    if (have && err == PLIM_OK && !res.valid) {
        plim_det_result_t tr;
        plim_det_grid_t grid; /* a tracked reading's grid, kept only if it is taken */
        int terr = PLIM_OK, got = 0;
        if (m->have_grid) {
            /* the fast path from the last reading's grid; any check of its
             * own that fails sends the frame on to the tracked pipeline */
            m->fast_runs++;
            terr = plim_det_run_fast(&m->det, &pr, &m->grid, pred, profile, n, m->work,
                                     m->work_bytes, &tr, &grid);
            got = terr == PLIM_OK && tr.valid && scale_follows(m, &tr);
            if (!got)
                m->fast_fallbacks++;
        }
        if (!got) {
            /* the last reading's grid again after a reading that leaves it
             * as it was (a part of the view: plim_det_run_grid()), not a
             * fast reading's that was not taken; none (all zero: no fast
             * path from it) when there is no last one */
            if (m->have_grid)
                grid = m->grid;
            else
                memset(&grid, 0, sizeof grid);
            m->tracked_runs++;
            terr = plim_det_run_grid(&m->det, &pr, profile, n, m->work, m->work_bytes, &tr, &grid);
            if (tr.valid && !scale_follows(m, &tr)) {
                /* a grid at another scale than the track's: not the track */
                tr.valid = 0;
                tr.status = PLIM_DET_BAD_FIT;
            }
        }
        if (tr.valid) {
            res = tr;
            err = terr;
            tracked = 1;
            m->grid = grid;
        } else {
            if (!cold_done) {
                m->cold++;
                m->since_cold = 0;
                err = plim_det_run_grid(&m->det, NULL, profile, n, m->work, m->work_bytes, &res,
                                        &m->grid);
            }
            /* neither: the tracked attempt's reasons (how near the track
             * came), unless the cold one saw no tape at all (a blank view
             * says so, whatever a grid forced on it from the last pitch) */
            if (!res.valid && !blank_status(res.status)) {
                res = tr;
                err = terr;
            }
        }
    }
    from_result(m, &res, t_us, out);
    if (!res.valid)
        return err;
    if (tracked) {
        out->tracking = 1;
        m->tracked++;
        track_take(m, &res, t_us, 0);
        return err;
    }
    /* a cold reading: does it agree with the track? */
    const int agrees = have && res.reverse == pr.reverse && res.position_q16 >= pr.lo_q16 &&
                       res.position_q16 <= pr.hi_q16;
    if (have && !agrees) {
        out->jump = 1;
        m->jumps++;
    }
    out->tracking = (uint8_t)agrees;
    track_take(m, &res, t_us, have && !agrees);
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
    return detect(m, profile, n, t_us, out);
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
        return ferr; /* no band: a blank view; the track ages (detect()) */
    }
    /* the detector's workspace is the part before the profile */
    const size_t whole = m->work_bytes;
    m->work_bytes = det_bytes;
    const int err = detect(m, profile, w, t_us, out);
    m->work_bytes = whole;
    frame_geometry(m, &fi, out);
    return err;
}
