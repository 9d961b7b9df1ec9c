/*
 * test_measure.c - the device layer's frame path and its tracking
 * (firmware/device/measure.c), rule by rule, with cmocka.
 *
 * The profiles are drawn here: sample i integrates sensor coordinate
 * [i, i+1) (docs/conventions.md section 3), the tape coordinate under
 * sensor coordinate s is p + (s - n/2) / ppb (forward) or p - (s - n/2) / ppb
 * (reverse), a '1' bit dark; each sample is the mean of 16 points, plus a
 * small deterministic noise. Every rule of the track has a fixture that
 * fails when the rule is taken out:
 *
 *  - a small view (26 bits: cold, a bound of 2^-9) reads valid only
 *    against the track, also when the scale changed since the last reading;
 *  - the window follows the speed: a view 3 bits past where the speed and
 *    acceleration allow is not read tracked, and a readable one there is a
 *    jump;
 *  - a blank view leaves the track to age (a kidnap in it is a jump); a
 *    frame older than max_age and a clock that goes back drop it;
 *  - every cold_every-th frame is decoded cold, and a cold reading away from
 *    the track wins (jump, the counter, a new track from it);
 *  - a tracked miss falls back to a cold decode in the same frame;
 *  - the direction is part of the track;
 *  - tracking off: every frame cold.
 *
 * Error bound of every valid reading: 0.1 bit from the truth (clean views,
 * 6 px per bit and more).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <math.h>

#include <cmocka.h>

#include "measure.h"
#include "plim/seq.h"

#define BIG_N 512u      /* samples of a large view */
#define BIG_PPB 6.0     /* 85 bits in view */
#define SMALL_N 160u    /* a small view: 26.7 bits */
#define SMALL_PPB 6.0
#define TOL_BITS 0.1

static plim_seq_t seq16;
static uint64_t work[(PLIM_DET_WORK_BYTES(PLIM_DET_MAX_SAMPLES) + 7u) / 8u + 64u];
static uint16_t prof[PLIM_DET_MAX_SAMPLES];
static uint32_t noise_state = 12345u;

static int setup(void **state)
{
    (void)state;
    return plim_seq_init_id(&seq16, 16, 0) == PLIM_OK ? 0 : -1;
}

static double noise(void)
{
    noise_state = noise_state * 1103515245u + 12345u;
    return (double)((noise_state >> 16) & 0x3FFu) - 512.0; /* +-512 of 65535 */
}

/* The profile of n samples with tape coordinate p (bits) under the
 * reference point, ppb pixels per bit, into prof. */
static void draw(double p, double ppb, uint32_t n, int reverse)
{
    for (uint32_t i = 0; i < n; i++) {
        double acc = 0.0;
        for (int k = 0; k < 16; k++) {
            const double s = (double)i + (k + 0.5) / 16.0 - (double)n / 2.0;
            const double x = reverse ? p - s / ppb : p + s / ppb;
            const double fl = floor(x);
            int dark = 0;
            if (fl >= 0.0 && fl < (double)seq16.period)
                dark = plim_seq_bit(&seq16, (uint32_t)fl);
            acc += dark ? 9000.0 : 52000.0;
        }
        prof[i] = (uint16_t)(acc / 16.0 + noise());
    }
}

static void draw_flat(uint32_t n)
{
    for (uint32_t i = 0; i < n; i++)
        prof[i] = 30000;
}

/* A lifted sensor: a constant level with the noise of draw(). */
static void draw_blank(uint32_t n)
{
    for (uint32_t i = 0; i < n; i++)
        prof[i] = (uint16_t)(30000.0 + noise());
}

static void start(plim_measure_t *m, const plim_track_config_t *t)
{
    plim_det_config_t det;
    plim_det_config_default(&det, &seq16);
    assert_int_equal(plim_measure_init(m, &det, t, work, sizeof work), PLIM_OK);
}

static plim_reading_t at(plim_measure_t *m, double p, double ppb, uint32_t n, int reverse,
                         uint64_t t_us)
{
    plim_reading_t r;
    draw(p, ppb, n, reverse);
    const int err = plim_measure_profile(m, prof, n, t_us, &r);
    assert_int_equal(err, PLIM_OK);
    assert_int_equal(r.t_us, t_us);
    if (r.valid) {
        const double got = (double)r.position_q16 / 65536.0;
        if (fabs(got - p) > TOL_BITS)
            fail_msg("reading %.4f bits, truth %.4f (tracking %d)", got, p, r.tracking);
        assert_true(r.sigma_nm > 0u);
    }
    return r;
}

static void default_track(plim_track_config_t *t)
{
    plim_track_config_default(t);
}

/* The first reading is cold; the next ones are tracked, with a window of a
 * few offsets. */
static void test_cold_then_tracked(void **state)
{
    (void)state;
    plim_measure_t m;
    start(&m, NULL);
    const double p0 = 30000.3, v = 0.1; /* bits per 1 ms frame: 100 mm/s */
    for (uint32_t j = 0; j < 20u; j++) {
        const uint32_t cold = m.cold;
        const plim_reading_t r = at(&m, p0 + v * j, BIG_PPB, BIG_N, 0, 1000u * (j + 1u));
        assert_true(r.valid);
        assert_int_equal(r.jump, 0);
        assert_int_equal(r.tracking, j > 0u);
        if (m.cold != cold) /* read cold: every offset counted */
            assert_int_equal(r.candidates, 2u * seq16.period);
        else
            assert_true(r.candidates <= 32u);
    }
    assert_int_equal(m.frames, 20);
    assert_int_equal(m.jumps, 0);
}

/* A view of 26 bits: cold, the bound is about 2^-9 (not valid); against
 * the track, a few candidates (valid). */
static void small_views(int on, uint32_t *valid)
{
    plim_track_config_t t;
    default_track(&t);
    t.on = (uint8_t)on;
    plim_measure_t m;
    start(&m, &t);
    double p = 20000.6;
    uint64_t t_us = 0;
    for (uint32_t j = 0; j < 3u; j++) {
        t_us += 1000u;
        p += 0.2;
        assert_true(at(&m, p, BIG_PPB, BIG_N, 0, t_us).valid);
    }
    *valid = 0;
    for (uint32_t j = 0; j < 40u; j++) {
        t_us += 1000u;
        p += 0.2;
        const plim_reading_t r = at(&m, p, SMALL_PPB, SMALL_N, 0, t_us);
        *valid += r.valid;
        if (r.valid)
            assert_int_equal(r.tracking, 1);
    }
}

static void test_small_view_valid_only_tracked(void **state)
{
    (void)state;
    uint32_t on = 0, off = 0;
    small_views(1, &on);
    small_views(0, &off);
    assert_int_equal(off, 0);
    assert_true(on >= 35u); /* the cold-first frames (1 in 8) read tracked too */
}

/* The scale of a tracked reading stays the track's: 5 % off (a standoff
 * drifting, tilt), the small view reads tracked; a tenth off (6 to 5.4 px
 * per bit), where the grid from the last pitch still reads it, it is not
 * taken as the track (bad_fit), until a large view read cold there brings
 * the new scale; then the small view is tracked again. */
static void test_scale_change(void **state)
{
    (void)state;
    for (int big_step = 0; big_step <= 1; big_step++) {
        plim_measure_t m;
        start(&m, NULL);
        assert_true(at(&m, 3000.5, 6.0, BIG_N, 0, 1000).valid);
        assert_true(at(&m, 3000.6, 6.0, BIG_N, 0, 2000).valid);
        const double ppb = big_step ? 5.4 : 5.7;
        const uint32_t n = big_step ? 140u : 160u; /* 25.9 and 28.1 bits: too few cold */
        plim_reading_t r = at(&m, 3000.7, ppb, n, 0, 3000u);
        assert_int_equal(r.valid, !big_step);
        if (!big_step) {
            assert_int_equal(r.tracking, 1);
            continue;
        }
        assert_int_equal(r.status, PLIM_DET_BAD_FIT);
        r = at(&m, 3000.8, ppb, BIG_N, 0, 4000u); /* read cold: in the window */
        assert_true(r.valid);
        assert_int_equal(r.tracking, 1);
        assert_int_equal(r.jump, 0);
        for (uint32_t j = 0; j < 3u; j++) {
            r = at(&m, 3000.9 + 0.1 * j, ppb, n, 0, 5000u + 1000u * j);
            assert_true(r.valid);
            assert_int_equal(r.tracking, 1);
        }
    }
}

/* Moving at 5 bits per frame; the next frame 3 bits short of where the
 * speed puts it (an acceleration of 3000 m/s^2): not in the window. A
 * small view there is not valid; a large one is read cold: a jump. */
static void test_window_follows_speed(void **state)
{
    (void)state;
    for (int big = 0; big <= 1; big++) {
        plim_measure_t m;
        start(&m, NULL);
        double p = 10000.2;
        uint64_t t_us = 0;
        for (uint32_t j = 0; j < 4u; j++) {
            t_us += 1000u;
            p += 5.0;
            assert_true(at(&m, p, BIG_PPB, BIG_N, 0, t_us).valid);
        }
        /* on the speed: tracked, the window a bit or two */
        t_us += 1000u;
        p += 5.0;
        plim_reading_t r = at(&m, p, SMALL_PPB, SMALL_N, 0, t_us);
        assert_true(r.valid);
        assert_int_equal(r.tracking, 1);
        assert_true(r.candidates <= 4u);
        /* 3 bits short */
        t_us += 1000u;
        p += 2.0;
        r = big ? at(&m, p, BIG_PPB, BIG_N, 0, t_us) : at(&m, p, SMALL_PPB, SMALL_N, 0, t_us);
        if (big) {
            assert_true(r.valid);
            assert_int_equal(r.jump, 1);
            assert_int_equal(r.tracking, 0);
            assert_int_equal(m.jumps, 1);
        } else {
            assert_false(r.valid);
            assert_int_equal(m.jumps, 0);
        }
    }
}

/* A blank view (flat) leaves the track to age: the small view after a
 * short blank, at the same place, reads tracked; after a blank longer than
 * max_age it cannot be read (the track dropped). A sensor set down
 * elsewhere after the blank (a kidnap), in a view the cold decode reads, is
 * a jump. */
static void test_blank_ages_track(void **state)
{
    (void)state;
    for (int kind = 0; kind < 3; kind++) {
        plim_track_config_t t;
        default_track(&t);
        t.max_age_us = 50000u;
        plim_measure_t m;
        start(&m, &t);
        const double p = 40000.5;
        assert_true(at(&m, p, BIG_PPB, BIG_N, 0, 1000).valid);
        assert_true(at(&m, p, BIG_PPB, BIG_N, 0, 2000).valid);
        plim_reading_t r;
        uint64_t t_us = 2000;
        for (uint32_t j = 0; j < (kind == 1 ? 60u : 10u); j++) { /* blank, 1 ms apart */
            t_us += 1000u;
            if (j & 1u)
                draw_flat(BIG_N);
            else
                draw_blank(BIG_N);
            /* the reading says what a cold decode says: no tape, nothing decoded */
            plim_det_result_t cold;
            plim_det_config_t det;
            plim_det_config_default(&det, &seq16);
            (void)plim_det_run(&det, prof, BIG_N, work, sizeof work, &cold);
            assert_true(cold.status == PLIM_DET_NO_TAPE || cold.status == PLIM_DET_FLAT);
            plim_measure_profile(&m, prof, BIG_N, t_us, &r);
            assert_false(r.valid);
            assert_int_equal(r.status, cold.status);
            assert_int_equal(r.bits, cold.bits);
        }
        t_us += 1000u;
        if (kind == 2) { /* set down 500 bits away */
            r = at(&m, p + 500.0, BIG_PPB, BIG_N, 0, t_us);
            assert_true(r.valid);
            assert_int_equal(r.jump, 1);
            continue;
        }
        r = at(&m, p, SMALL_PPB, SMALL_N, 0, t_us);
        assert_int_equal(r.valid, kind == 0);
        assert_int_equal(m.drops, kind == 1 ? 1u : 0u);
    }
}

/* A frame more than max_age after the last valid reading: the track is
 * dropped (the small view not valid); within it, kept. */
static void test_age_drops_track(void **state)
{
    (void)state;
    for (int late = 0; late <= 1; late++) {
        plim_track_config_t t;
        default_track(&t);
        t.max_age_us = 50000u;
        plim_measure_t m;
        start(&m, &t);
        const double p = 12345.25;
        assert_true(at(&m, p, BIG_PPB, BIG_N, 0, 1000).valid);
        assert_true(at(&m, p, BIG_PPB, BIG_N, 0, 2000).valid);
        const uint64_t t2 = late ? 2000u + 50001u : 2000u + 50000u;
        const plim_reading_t r = at(&m, p, SMALL_PPB, SMALL_N, 0, t2);
        assert_int_equal(r.valid, !late);
        assert_int_equal(m.drops, (uint32_t)late);
    }
}

/* A clock that goes back drops the track too. */
static void test_clock_back_drops_track(void **state)
{
    (void)state;
    plim_measure_t m;
    start(&m, NULL);
    const double p = 2222.5;
    assert_true(at(&m, p, BIG_PPB, BIG_N, 0, 10000).valid);
    assert_true(at(&m, p, BIG_PPB, BIG_N, 0, 11000).valid);
    assert_false(at(&m, p, SMALL_PPB, SMALL_N, 0, 9000).valid);
    assert_int_equal(m.drops, 1);
}

/* cold_every 4: of 33 frames, the first and every 4th tracked one after it
 * are decoded cold (1 + 8); the others tracked alone. */
static void test_cold_every(void **state)
{
    (void)state;
    plim_track_config_t t;
    default_track(&t);
    t.cold_every = 4u;
    plim_measure_t m;
    start(&m, &t);
    uint32_t cold_frames = 0;
    for (uint32_t j = 0; j < 33u; j++) {
        const uint32_t before = m.cold;
        const plim_reading_t r = at(&m, 5000.5 + 0.3 * j, BIG_PPB, BIG_N, 0, 1000u * (j + 1u));
        assert_true(r.valid);
        assert_int_equal(r.tracking, j > 0u);
        cold_frames += m.cold - before;
    }
    assert_int_equal(cold_frames, 9);
    assert_int_equal(m.cold, 9);
    /* the other 24 go through the fast path, and the tracked pipeline only
     * where it fell back */
    assert_int_equal(m.fast_runs, 24);
    assert_int_equal(m.tracked_runs, m.fast_fallbacks);
    assert_int_equal(m.tracked, 24);
}

/* A cold frame (cold_every 1) whose reading lies away from the track wins:
 * jump, the counter, and a new track from it (tracked next frame). */
static void test_cold_reading_wins(void **state)
{
    (void)state;
    plim_track_config_t t;
    default_track(&t);
    t.cold_every = 1u;
    plim_measure_t m;
    start(&m, &t);
    assert_true(at(&m, 3000.5, BIG_PPB, BIG_N, 0, 1000).valid);
    assert_true(at(&m, 3000.6, BIG_PPB, BIG_N, 0, 2000).valid);
    const uint32_t runs = m.tracked_runs;
    plim_reading_t r = at(&m, 3300.5, BIG_PPB, BIG_N, 0, 3000);
    assert_true(r.valid);
    assert_int_equal(r.jump, 1);
    assert_int_equal(m.jumps, 1);
    assert_int_equal(m.tracked_runs, runs); /* read cold alone */
    /* the new track, of one reading: a small view beside it reads */
    r = at(&m, 3300.7, SMALL_PPB, SMALL_N, 0, 4000);
    assert_true(r.valid);
    assert_int_equal(r.jump, 0);
    assert_int_equal(r.tracking, 1);
}

/* A tracked miss falls back to a cold decode in the same frame. */
static void test_tracked_miss_falls_back_cold(void **state)
{
    (void)state;
    plim_track_config_t t;
    default_track(&t);
    t.cold_every = 1000u;
    plim_measure_t m;
    start(&m, &t);
    assert_true(at(&m, 7000.5, BIG_PPB, BIG_N, 0, 1000).valid);
    assert_true(at(&m, 7000.5, BIG_PPB, BIG_N, 0, 2000).valid);
    const uint32_t cold = m.cold, runs = m.tracked_runs;
    const plim_reading_t r = at(&m, 50000.5, BIG_PPB, BIG_N, 0, 3000);
    assert_true(r.valid);
    assert_int_equal(r.jump, 1);
    assert_int_equal(m.tracked_runs, runs + 1u); /* from the last pitch */
    assert_int_equal(m.cold, cold + 1u);
}

/* The direction is part of the track: the same place read the other way is
 * a jump. */
static void test_direction_in_track(void **state)
{
    (void)state;
    plim_measure_t m;
    start(&m, NULL);
    assert_true(at(&m, 9000.5, BIG_PPB, BIG_N, 0, 1000).valid);
    assert_true(at(&m, 9000.5, BIG_PPB, BIG_N, 0, 2000).valid);
    const plim_reading_t r = at(&m, 9000.5, BIG_PPB, BIG_N, 1, 3000);
    assert_true(r.valid);
    assert_int_equal(r.reverse, 1);
    assert_int_equal(r.jump, 1);
}

/* Tracking off: every frame cold, none tracking. */
static void test_tracking_off(void **state)
{
    (void)state;
    plim_track_config_t t;
    default_track(&t);
    t.on = 0;
    plim_measure_t m;
    start(&m, &t);
    for (uint32_t j = 0; j < 10u; j++) {
        const plim_reading_t r = at(&m, 100.5 + j, BIG_PPB, BIG_N, 0, 1000u * (j + 1u));
        assert_true(r.valid);
        assert_int_equal(r.tracking, 0);
    }
    assert_int_equal(m.cold, 10);
    assert_int_equal(m.tracked_runs, 0);
}

/* plim_measure_reset() forgets the track. */
static void test_reset_forgets(void **state)
{
    (void)state;
    plim_measure_t m;
    start(&m, NULL);
    assert_true(at(&m, 600.5, BIG_PPB, BIG_N, 0, 1000).valid);
    plim_measure_reset(&m);
    assert_false(at(&m, 600.5, SMALL_PPB, SMALL_N, 0, 2000).valid);
}


/* The fast path (docs/tracking.md): after a cold reading, tracked frames of
 * the same length start from the last reading's grid, and read right. */
static void test_fast_path_reads(void **state)
{
    (void)state;
    plim_measure_t m;
    start(&m, NULL);
    const double p0 = 12000.2, v = 0.13; /* bits per 1 ms frame */
    for (uint32_t j = 0; j < 24u; j++) {
        const plim_reading_t r = at(&m, p0 + v * j, BIG_PPB, BIG_N, 0, 1000u * (j + 1u));
        assert_true(r.valid);
        assert_int_equal(r.tracking, j > 0u);
        assert_int_equal(r.jump, 0);
    }
    /* every frame but the cold ones tried the fast path, and it read them */
    assert_int_equal(m.fast_runs, m.frames - m.cold);
    assert_int_equal(m.fast_fallbacks, 0);
    assert_int_equal(m.tracked_runs, 0);
}

/* A frame half a bit from where the motion puts it, inside the window: the
 * fast path's grid is half a bit off, it gives no reading, and the frame
 * goes on to the tracked pipeline (counted), which reads it right. (On
 * these sharp synthetic views the fast path fails here whichever of its
 * checks is taken out; the half-bit rule's own fixtures are
 * test_fast_half_bit_off in test_track.c and test_track_fast_path.py.) */
static void test_fast_half_bit_off_falls_back(void **state)
{
    (void)state;
    for (int k = 0; k < 3; k++) {
        plim_measure_t m;
        start(&m, NULL);
        const double p0 = 21000.1 + 0.37 * k, v = 0.1;
        for (uint32_t j = 0; j < 4u; j++)
            assert_true(at(&m, p0 + v * j, BIG_PPB, BIG_N, 0, 1000u * (j + 1u)).valid);
        const uint32_t fb = m.fast_fallbacks, runs = m.tracked_runs;
        /* half a bit on from the prediction (within the window of +-0.8 bit) */
        const plim_reading_t r = at(&m, p0 + v * 4 + 0.5, BIG_PPB, BIG_N, 0, 5000u);
        assert_true(r.valid);
        assert_int_equal(r.tracking, 1);
        assert_int_equal(m.fast_fallbacks, fb + 1u);
        assert_int_equal(m.tracked_runs, runs + 1u);
    }
}

/* A blank frame between two with tape: the fast path finds no grid in it
 * (not valid) and the frame reads no_tape through the fallbacks; the next
 * frame with tape is read by the fast path from the grid kept. */
static void test_fast_blank_keeps_grid(void **state)
{
    (void)state;
    plim_measure_t m;
    start(&m, NULL);
    assert_true(at(&m, 5000.3, BIG_PPB, BIG_N, 0, 1000u).valid);
    assert_true(at(&m, 5000.4, BIG_PPB, BIG_N, 0, 2000u).valid);
    draw_blank(BIG_N);
    plim_reading_t r;
    assert_int_equal(plim_measure_profile(&m, prof, BIG_N, 3000u, &r), PLIM_OK);
    assert_false(r.valid);
    const uint32_t fb = m.fast_fallbacks;
    r = at(&m, 5000.6, BIG_PPB, BIG_N, 0, 4000u);
    assert_true(r.valid);
    assert_int_equal(r.tracking, 1);
    assert_int_equal(m.fast_fallbacks, fb);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_cold_then_tracked),
        cmocka_unit_test(test_small_view_valid_only_tracked),
        cmocka_unit_test(test_scale_change),
        cmocka_unit_test(test_window_follows_speed),
        cmocka_unit_test(test_blank_ages_track),
        cmocka_unit_test(test_age_drops_track),
        cmocka_unit_test(test_clock_back_drops_track),
        cmocka_unit_test(test_cold_every),
        cmocka_unit_test(test_cold_reading_wins),
        cmocka_unit_test(test_tracked_miss_falls_back_cold),
        cmocka_unit_test(test_direction_in_track),
        cmocka_unit_test(test_tracking_off),
        cmocka_unit_test(test_reset_forgets),
        cmocka_unit_test(test_fast_path_reads),
        cmocka_unit_test(test_fast_half_bit_off_falls_back),
        cmocka_unit_test(test_fast_blank_keeps_grid),
    };
    return cmocka_run_group_tests(tests, setup, NULL);
}
