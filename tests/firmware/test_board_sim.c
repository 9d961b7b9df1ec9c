/*
 * test_board_sim.c - the simulated axis (firmware/board/linux/source_sim.c),
 * with cmocka.
 *
 * Checks, with their bounds:
 *  - rendering: with no blur, no motion and negligible noise every sample
 *    equals the exact box integral of the tape over its pixel (partial bits
 *    included), forward and reverse, within 1 count;
 *  - frames: h = 1, uint16, stride 2n, seq from 0, exposure_us as asked,
 *    exposure_end_ns non-decreasing, paced at rate_hz (k frames take at
 *    least (k-1)/rate_hz), the same seed gives the same frames;
 *  - the real detector on the frames: every reading valid, in the right
 *    direction, within 0.05 bit of the trajectory's position at the middle
 *    of the exposure (start_mm + amp_mm sin(2 pi t / period_s), t = seq / rate);
 *  - bad arguments: open fails with a message naming the key.
 *
 * Link with something that defines plim_now_ns / plim_sleep_until_ns
 * (firmware/board/linux/source.c, or a stand-in).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "plim/detect.h"
#include "plim/seq.h"
#include "source.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

#define RATE_HZ 1000.0
#define FRAMES 20u
#define TOL_BITS 0.05

static plim_seq_t seq16;
static uint64_t work[(PLIM_DET_WORK_BYTES(PLIM_DET_MAX_SAMPLES) + 7u) / 8u + 1u];

static int setup(void **state)
{
    (void)state;
    return plim_seq_init_id(&seq16, 16, 0) == PLIM_OK ? 0 : -1;
}

static plim_source_t open_ok(const char *arg, double rate)
{
    plim_source_t s;
    memset(&s, 0, sizeof s);
    char err[256] = "";
    const int rc = plim_src_sim_open(&s, arg, rate, err, sizeof err);
    if (rc != 0)
        fprintf(stderr, "open(\"%s\"): %s\n", arg, err);
    assert_int_equal(rc, 0);
    assert_non_null(s.next);
    assert_non_null(s.close);
    assert_string_equal(s.name, "sim");
    return s;
}

/* ------------------------------------------------------------ rendering */

/* Exact mean reflectance of the tape over tape coordinates [a, b], bits. */
static double ref_mean(double a, double b, double black)
{
    if (b < a) {
        const double t = a;
        a = b;
        b = t;
    }
    double s = 0.0;
    for (double k = floor(a); k < b; k += 1.0) {
        const double lo = fmax(a, k), hi = fmin(b, k + 1.0);
        if (hi > lo)
            s += (hi - lo) * (plim_seq_bit(&seq16, (uint32_t)k) ? black : 1.0);
    }
    return s / (b - a);
}

static void check_exact(const char *arg, uint32_t n, double ppb, double pos, double d,
                        double black, double level)
{
    plim_source_t s = open_ok(arg, RATE_HZ);
    plim_frame_buf_t f;
    char err[256];
    assert_int_equal(s.next(&s, &f, err, sizeof err), PLIM_SRC_FRAME);
    assert_int_equal(f.w, n);
    const uint16_t *p = f.pixels;
    double worst = 0.0;
    for (uint32_t i = 0; i < n; i++) {
        const double a = pos + d * ((double)i - 0.5 * n) / ppb;
        const double b = pos + d * ((double)i + 1.0 - 0.5 * n) / ppb;
        const double want = level * 65535.0 * ref_mean(a, b, black);
        const double e = fabs((double)p[i] - want);
        if (e > worst)
            worst = e;
    }
    printf("  exact render \"%s\": max |sample - box integral| = %.3f counts\n", arg, worst);
    assert_true(worst <= 1.0);
    s.close(&s);
}

static void test_render_exact(void **state)
{
    (void)state;
    /* integer ppb, bits aligned with pixels */
    check_exact("amp_mm=0,blur=0,exposure_us=0,cnr=1e6", 1024, 5.0, 1000.0, 1.0, 0.2, 0.6);
    /* fractional ppb and position: partial bits in most pixels */
    check_exact("n=1000,ppb=2.7,start_mm=1234.567,amp_mm=0,blur=0,exposure_us=0,cnr=1e6", 1000,
                2.7, 1234.567, 1.0, 0.2, 0.6);
    check_exact("n=777,ppb=7.3,start_mm=2345.678,amp_mm=0,blur=0,exposure_us=0,cnr=1e6,"
                "reverse=1,black=0.35,level=0.8",
                777, 7.3, 2345.678, -1.0, 0.35, 0.8);
    /* pitch 250 um: 4 bits per mm */
    check_exact("n=300,ppb=3.5,start_mm=300.1,pitch_um=250,amp_mm=0,blur=0,exposure_us=0,"
                "cnr=1e6,reverse=1",
                300, 3.5, 1200.4, -1.0, 0.2, 0.6);
}

static void test_frames_and_pacing(void **state)
{
    (void)state;
    const uint64_t before = plim_now_ns();
    plim_source_t s = open_ok("n=256,exposure_us=123", 200.0);
    plim_frame_buf_t f;
    char err[256];
    uint64_t last_end = 0;
    for (uint64_t k = 0; k < 10u; k++) {
        assert_int_equal(s.next(&s, &f, err, sizeof err), PLIM_SRC_FRAME);
        assert_int_equal(f.seq, k);
        assert_int_equal(f.w, 256);
        assert_int_equal(f.h, 1);
        assert_int_equal(f.bytes_per_px, 2);
        assert_int_equal(f.stride, 512);
        assert_int_equal(f.exposure_us, 123);
        assert_non_null(f.pixels);
        assert_true(f.exposure_end_ns >= before);
        assert_true(f.exposure_end_ns >= last_end);
        last_end = f.exposure_end_ns;
    }
    /* frame 9 is released no earlier than t0 + 9 / 200 s */
    assert_true(last_end - before >= 45000000u);
    s.close(&s);

    /* same seed, same frames; another seed, other noise */
    plim_source_t a = open_ok("n=512,seed=42", RATE_HZ);
    plim_source_t b = open_ok("n=512,seed=42", RATE_HZ);
    plim_source_t c = open_ok("n=512,seed=43", RATE_HZ);
    plim_frame_buf_t fa, fb, fc;
    for (int k = 0; k < 3; k++) {
        assert_int_equal(a.next(&a, &fa, err, sizeof err), PLIM_SRC_FRAME);
        assert_int_equal(b.next(&b, &fb, err, sizeof err), PLIM_SRC_FRAME);
        assert_int_equal(c.next(&c, &fc, err, sizeof err), PLIM_SRC_FRAME);
        assert_memory_equal(fa.pixels, fb.pixels, 1024);
        assert_true(memcmp(fa.pixels, fc.pixels, 1024) != 0);
    }
    a.close(&a);
    b.close(&b);
    c.close(&c);
}

/* ------------------------------------------------- detector on the frames */

typedef struct sim_case {
    uint32_t n;
    double ppb;
    int reverse;
    double start_mm, amp_mm, period_s, pitch_um;
    const char *extra; /* further keys, or "" */
} sim_case_t;

static const sim_case_t cases[] = {
    {512, 3.0, 0, 1000, 50, 10, 1000, ""},
    {2048, 8.0, 1, 1000, 50, 10, 1000, ""},
    {512, 8.0, 1, 30000, 100, 1, 1000, ""},                  /* 0.31 bit motion blur */
    {2048, 3.0, 0, 20000, 500, 2, 500, ",exposure_us=100"},  /* 0.31 bit motion blur */
    {1024, 5.0, 0, 5000, 20, 0.5, 1000, ",cnr=20,blur=0.3,level=0.2,black=0.4,seed=7"},
    {4096, 2.5, 1, 40000, 1000, 60, 1000, ",blur=0.35,seed=3"},
    {512, 12.0, 0, 60000, 5, 3, 1000, ",level=0.9"},
    {1024, 5.0, 1, 10000, 2000, 20, 1000, ",degree=16,id=0"},
};

static void test_detector_reads_sim(void **state)
{
    (void)state;
    double worst_all = 0.0;
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        const sim_case_t *k = &cases[c];
        char arg[256];
        snprintf(arg, sizeof arg, "n=%u,ppb=%g,reverse=%d,start_mm=%g,amp_mm=%g,period_s=%g,"
                 "pitch_um=%g%s",
                 k->n, k->ppb, k->reverse, k->start_mm, k->amp_mm, k->period_s, k->pitch_um,
                 k->extra);
        plim_source_t s = open_ok(arg, RATE_HZ);
        plim_det_config_t cfg;
        plim_det_config_default(&cfg, &seq16);
        cfg.pitch_um = (uint32_t)k->pitch_um;
        const size_t wb = plim_det_work_bytes(k->n);
        assert_true(wb <= sizeof work);
        double worst = 0.0;
        for (uint32_t fr = 0; fr < FRAMES; fr++) {
            plim_frame_buf_t f;
            char err[256];
            assert_int_equal(s.next(&s, &f, err, sizeof err), PLIM_SRC_FRAME);
            assert_int_equal(f.seq, fr);
            const double t = (double)f.seq / RATE_HZ;
            const double truth_mm = k->start_mm + k->amp_mm * sin(2.0 * M_PI * t / k->period_s);
            const double truth_bits = truth_mm * 1000.0 / k->pitch_um;
            plim_det_result_t r;
            assert_int_equal(plim_det_run(&cfg, f.pixels, f.w, work, wb, &r), PLIM_OK);
            if (!r.valid)
                fprintf(stderr, "case %zu frame %u: %s\n", c, fr, plim_det_status_name(r.status));
            assert_int_equal(r.valid, 1);
            assert_int_equal(r.reverse, k->reverse);
            const double got_bits = (double)r.position_nm / (k->pitch_um * 1000.0);
            const double e = fabs(got_bits - truth_bits);
            if (e > worst)
                worst = e;
            if (e > TOL_BITS)
                fprintf(stderr, "case %zu frame %u: %.4f bits, truth %.4f\n", c, fr, got_bits,
                        truth_bits);
            assert_true(e <= TOL_BITS);
        }
        printf("  \"%s\": %u frames valid, max |error| %.4f bit\n", arg, FRAMES, worst);
        if (worst > worst_all)
            worst_all = worst;
        s.close(&s);
    }
    printf("  all cases: max |error| %.4f bit (bound %.2f)\n", worst_all, TOL_BITS);
}

/* --------------------------------------------------------- bad arguments */

static void expect_fail(const char *arg, double rate, const char *needle)
{
    plim_source_t s;
    memset(&s, 0, sizeof s);
    char err[256] = "";
    /* a spec that can never work: a usage error, not a failure to open */
    assert_int_equal(plim_src_sim_open(&s, arg, rate, err, sizeof err), PLIM_SRC_EUSAGE);
    if (strstr(err, needle) == NULL)
        fprintf(stderr, "open(\"%s\"): \"%s\" lacks \"%s\"\n", arg, err, needle);
    assert_non_null(strstr(err, needle));
    assert_null(strchr(err, '\n'));
    assert_null(s.priv);
}

static void test_bad_args(void **state)
{
    (void)state;
    expect_fail("foo=1", RATE_HZ, "foo");
    expect_fail("n=1024,colour=red", RATE_HZ, "colour");
    expect_fail("ppb=20", RATE_HZ, "ppb");
    expect_fail("ppb=2.4", RATE_HZ, "ppb");
    expect_fail("n=50", RATE_HZ, "n=50");
    expect_fail("n=5000", RATE_HZ, "n=5000");
    expect_fail("n=1024.5", RATE_HZ, "n=");
    expect_fail("ppb=abc", RATE_HZ, "ppb");
    expect_fail("ppb=nan", RATE_HZ, "ppb");
    expect_fail("reverse=2", RATE_HZ, "reverse");
    expect_fail("cnr=1", RATE_HZ, "cnr");
    expect_fail("blur=1.5", RATE_HZ, "blur");
    expect_fail("level=1", RATE_HZ, "level");
    expect_fail("black=0.7", RATE_HZ, "black");
    expect_fail("exposure_us=-1", RATE_HZ, "exposure_us");
    expect_fail("period_s=0", RATE_HZ, "period_s");
    expect_fail("pitch_um=0.5", RATE_HZ, "pitch_um");
    expect_fail("amp_mm=-1", RATE_HZ, "amp_mm");
    expect_fail("degree=6", RATE_HZ, "degree");
    expect_fail("degree=20,id=1", RATE_HZ, "id");
    expect_fail("id=2048", RATE_HZ, "id");
    expect_fail("seed=-1", RATE_HZ, "seed");
    expect_fail("ppb", RATE_HZ, "ppb");
    /* travel off the tape: below 0, past the end, a short tape */
    expect_fail("start_mm=10", RATE_HZ, "start_mm");
    expect_fail("start_mm=1000,amp_mm=990", RATE_HZ, "amp_mm");
    expect_fail("start_mm=65500", RATE_HZ, "start_mm");
    expect_fail("degree=7", RATE_HZ, "start_mm");
    expect_fail("", 0.0, "rate");

    /* the edges of the ranges are accepted */
    plim_source_t s = open_ok("n=128,ppb=12,degree=16,id=2047,blur=0,cnr=5,level=0.95,black=0,"
                              "exposure_us=0,seed=18446744073709551615,amp_mm=0",
                              RATE_HZ);
    s.close(&s);
    s = open_ok(" n = 4096 , ppb=2.5,blur=1,exposure_us=100000,amp_mm=1,period_s=0.1,", RATE_HZ);
    s.close(&s);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_render_exact),
        cmocka_unit_test(test_frames_and_pacing),
        cmocka_unit_test(test_detector_reads_sim),
        cmocka_unit_test(test_bad_args),
    };
    return cmocka_run_group_tests_name("board_sim", tests, setup, NULL);
}
