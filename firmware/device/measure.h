/*
 * measure.h - from a line profile or a camera frame to a reading, and the
 * track across frames: the device layer (firmware/device/). Integers only,
 * no heap, no OS: the caller owns the context and its workspace, and gives
 * each frame's end-of-exposure time.
 *
 * One frame path for every program: plim-sensor's measurement thread,
 * plim-detect and the host tools (through libplim.so) all call
 * plim_measure_profile() or plim_measure_frame().
 *
 * A frame (docs/conventions.md section 3) goes through the frame stage
 * (plim_frame_profile()) and the detector, and the reading is moved to the
 * foot of the perpendicular from the frame centre to the tape's centre
 * line; a line profile goes to the detector alone. With tracking on, a
 * frame that follows a valid reading closely enough is decoded against the
 * offsets the motion allows (docs/tracking.md).
 */
#ifndef PLIM_DEVICE_MEASURE_H
#define PLIM_DEVICE_MEASURE_H

#include <stddef.h>
#include <stdint.h>

#include "plim/detect.h"

#ifdef __cplusplus
extern "C" {
#endif

/* One frame's reading. Positions are tape coordinates (docs/conventions.md
 * section 2), before the sensor's direction, length correction, offset and
 * unit (sensor.h). */
typedef struct plim_reading {
    uint64_t seq;             /* the source's frame number */
    uint64_t t_us;            /* end of exposure, us (the caller's clock) */
    int32_t status;           /* plim_det_status_t; PLIM_DET_BAD_INPUT: an unusable frame */
    uint8_t valid;            /* status == PLIM_DET_OK */
    uint8_t reverse;          /* tape coordinate falls with the sample index */
    uint8_t tracking;         /* decoded against the track (the previous frames) */
    uint8_t jump;             /* valid, and not where the track it replaced said */
    int64_t position_q16;     /* tape coordinate under the reference point, bits Q16, in
                               * [0, period) (frames: at the foot of the perpendicular);
                               * not valid: the offset decoded, when `candidate` */
    int64_t position_nm;      /* the same times the pitch, nm */
    uint8_t candidate;        /* not valid, but an offset was decoded (position holds it) */
    uint32_t sigma_nm;        /* standard uncertainty of position_nm, nm (valid readings) */
    uint32_t ppb_q16;         /* pixels per bit along the tape at the reference point, Q16 (0 unknown) */
    int32_t lateral_q16;      /* frames: the tape's centre line from the frame centre,
                               * perpendicular to it, px Q16 (> 0 on the larger-y side); else 0 */
    int32_t angle_mdeg;       /* frames: the tape's angle in the frame, millidegrees; else 0 */
    uint32_t band_rows;       /* frames: rows of the band summed; else 0 */
    uint32_t quality_q16;     /* 0..65536 (detect.h) */
    uint32_t bits, erased, errors;
    int32_t false_log2_q16;   /* log2 of the false-reading bound, Q16 */
    uint32_t edges;           /* transitions in the final fit */
    uint32_t resid_q16;       /* their RMS residual about the grid, bits Q16 */
    uint32_t margin;          /* runner-up offset's disagreements minus the winner's */
    uint32_t candidates;      /* offsets the false-reading bound counted: the window's
                               * (tracked) or every offset both ways (cold) */
} plim_reading_t;

/* Tracking's tunables. */
typedef struct plim_track_config {
    /* 1: decode against the track when there is one. Default 1. 0: every
     * frame a cold start (the bound counts every offset of the tape). */
    uint8_t on;
    /* The motion envelope's acceleration, mm/s^2. Default 20000 (20 m/s^2).
     * It sets how far the tape can be from where its last speed puts it:
     * larger, a wider window (a weaker bound, slower); smaller than the
     * axis really accelerates, the tracked decode misses and falls back to a
     * cold one (never a wrong reading: the bits must agree). */
    uint32_t max_accel_mm_s2;
    /* The motion envelope's speed, mm/s, for a track of one reading (no
     * speed yet). Default 10000 (10 m/s). */
    uint32_t max_speed_mm_s;
    /* A track whose last valid reading is older than this is dropped
     * (stalls, dropped frames), us. Default 200000 (200 ms). */
    uint32_t max_age_us;
    /* While tracking, at least every this many frames is decoded cold as
     * well, to find a track gone wrong. Default 16 (docs/tracking.md, "Why
     * a wrong lock cannot persist"): a fast-path frame costs about a fifth
     * of a cold one, so the cold ones are half the time. 1: every frame. */
    uint32_t cold_every;
} plim_track_config_t;

void plim_track_config_default(plim_track_config_t *t);

/* The context: private, visible so that a caller can allocate it
 * statically. */
typedef struct plim_measure {
    plim_det_config_t det;
    plim_track_config_t track;
    void *work;           /* the caller's workspace */
    size_t work_bytes;
    /* the track: the last two valid readings */
    uint8_t have_track, have_prev, track_reverse, have_grid;
    int64_t p1_q16, p0_q16; /* tape coordinates, bits Q16 */
    uint64_t t1_us, t0_us;
    uint32_t ppb_q16;
    uint32_t since_cold;  /* tracked frames since the last cold decode */
    /* the last valid reading's grid, for the fast path (docs/tracking.md) */
    plim_det_grid_t grid;
    /* counters since init: frames, valid tracked readings, cold decodes and
     * the tracked pipeline's runs (after the fast path fell back), jumps (a
     * cold reading away from the track), tracks dropped for age */
    uint32_t frames, tracked, cold, tracked_runs, jumps, drops;
    /* fast-path attempts, and those that gave no valid reading (the frame
     * then went on through the tracked pipeline) */
    uint32_t fast_runs, fast_fallbacks;
} plim_measure_t;

/* Workspace bytes for profiles of up to max_n samples and frames of up to
 * max_w x max_h pixels (0, 0: profiles only): the detector's, plus for
 * frames one profile and the frame stage's rows. */
size_t plim_measure_work_bytes(uint32_t max_n, uint32_t max_w, uint32_t max_h);

/* a / b (b > 0) rounded to the nearest integer, halves away from zero (for
 * |a| + b / 2 below 2^63): the device layer's rounding of a division. */
int64_t plim_div_round(int64_t a, int64_t b);

/* Start: the detector configuration det (its tape, pitch, limits), tracking
 * track (NULL: the defaults), the workspace (4-byte aligned). No track yet.
 * PLIM_OK, PLIM_E_NULL, PLIM_E_CONFIG (det refused by the detector). */
int plim_measure_init(plim_measure_t *m, const plim_det_config_t *det,
                      const plim_track_config_t *track, void *work, size_t work_bytes);

/* Another workspace (4-byte aligned) for the frames to come: a program
 * that reads frames of changing size. The track is kept. */
void plim_measure_set_work(plim_measure_t *m, void *work, size_t work_bytes);

/* Forget the track (the tape or the view changed). */
void plim_measure_reset(plim_measure_t *m);

/* One line profile of n samples, exposed until t_us. Always fills *out;
 * returns PLIM_OK or the detector's error for bad input (out->status then
 * PLIM_DET_BAD_INPUT, or FLAT / SATURATED). */
int plim_measure_profile(plim_measure_t *m, const uint16_t *profile, uint32_t n, uint64_t t_us,
                         plim_reading_t *out);

/* One frame: h rows of w samples (bytes_per_px 1 or 2), row stride in
 * bytes, exposed until t_us. As plim_measure_profile(), plus lateral_q16,
 * angle_mdeg and band_rows; the frame stage's errors (PLIM_E_FLAT: no
 * band, out->status PLIM_DET_NO_TAPE). */
int plim_measure_frame(plim_measure_t *m, const void *pixels, uint32_t bytes_per_px, uint32_t w,
                       uint32_t h, size_t stride, uint64_t t_us, plim_reading_t *out);

/* sizeof the context and of a reading, for foreign-function callers. */
size_t plim_measure_sizeof(void);
size_t plim_measure_sizeof_reading(void);

#ifdef __cplusplus
}
#endif

#endif /* PLIM_DEVICE_MEASURE_H */
