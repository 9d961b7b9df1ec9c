/*
 * test_board_position.c - the register contract's arithmetic
 * (firmware/device/sensor.c) against an exact reference, with cmocka: the
 * position register (direction, length correction, offset, unit, rounding
 * half away from zero, saturation) over the whole range a tape can have
 * (degree 24 at the largest pitch), the raw tape coordinate, the velocity,
 * and preset. The reference is computed in 128-bit integers.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "plim_registers.h"
#include "sensor.h"
#include "sensor_port.h"

__extension__ typedef __int128 i128; /* gcc and clang on 64-bit hosts */

static uint64_t rng = 88172645463325252ull;

static uint64_t next(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return rng;
}

static int64_t uniform(int64_t lo, int64_t hi)
{
    return lo + (int64_t)(next() % (uint64_t)(hi - lo + 1));
}

static void set(plim_sensor_t *s, const char *name, int64_t v)
{
    char err[256];
    if (plim_sensor_set(s, name, v, err, sizeof err) != 0)
        print_error("set %s=%lld: %s\n", name, (long long)v, err);
    assert_int_equal(plim_sensor_set(s, name, v, err, sizeof err), 0);
}

static int32_t i32_at(const uint16_t *w)
{
    return (int32_t)((uint32_t)w[0] << 16 | w[1]);
}

/* round(num / den) half away from zero, den > 0 */
static i128 round_div(i128 num, i128 den)
{
    return num >= 0 ? (num + den / 2) / den : -((-num + den / 2) / den);
}

static void publish_at(plim_sensor_t *s, int64_t tape_nm, uint64_t t_ns)
{
    plim_reading_t r;
    memset(&r, 0, sizeof r);
    r.valid = 1;
    r.position_nm = tape_nm;
    r.ppb_q16 = 5u << 16;
    plim_sensor_publish(s, &r, t_ns, t_ns + 1000u);
}

static void test_the_position_is_exact_over_the_whole_range(void **state)
{
    (void)state;
    static const int64_t unit_nm[4] = {1000, 10000, 100000, 1000000};
    const int64_t tape_max = ((int64_t)1 << 24) * 65535 * 1000; /* degree 24, pitch 65.535 mm */
    plim_sensor_t *s = malloc(sizeof *s);
    assert_non_null(s);
    int near_half = 0;
    for (int i = 0; i < 20000; i++) {
        plim_sensor_init(s, &plim_sensor_posix);
        const int64_t tape = i % 4 == 0 ? uniform(0, 5000000000) : uniform(0, tape_max);
        const int64_t ppm = uniform(-20000, 20000), offset = uniform(-1000000000, 1000000000);
        const int unit = (int)uniform(0, 3), inverted = (int)uniform(0, 1);
        set(s, "length_ppm", ppm);
        set(s, "offset", offset);
        set(s, "unit", unit);
        set(s, "direction", inverted);
        publish_at(s, tape, 1000000u);
        uint16_t image[PLIM_REGMAP_SIZE];
        plim_sensor_fill(s, image, 2000000u);
        /* exact: (sign tape (1e6 + ppm) / 1e6 + offset 1000) / unit */
        const i128 x = (inverted ? -1 : 1) * (i128)tape * (1000000 + ppm) + (i128)offset * 1000 * 1000000;
        i128 want = round_div(x, (i128)unit_nm[unit] * 1000000);
        if (want > INT32_MAX)
            want = INT32_MAX;
        if (want < -INT32_MAX)
            want = -INT32_MAX;
        const int32_t got = i32_at(&image[PLIM_REG_POSITION]);
        /* the length correction is rounded to whole nm first: a value within
         * a nanometre of a half count may round the other way */
        const i128 frac = (x >= 0 ? x : -x) % ((i128)unit_nm[unit] * 1000000);
        const i128 half = (i128)unit_nm[unit] * 500000, nm = 1000000;
        const int at_half = frac > half - nm && frac < half + nm;
        near_half += at_half;
        if (got != (int32_t)want && !(at_half && (got - want == 1 || want - got == 1))) {
            print_error("tape %lld nm, ppm %lld, offset %lld um, unit %d, inverted %d: got %d, "
                        "want %lld\n", (long long)tape, (long long)ppm, (long long)offset, unit,
                        inverted, got, (long long)want);
            fail();
        }
        /* the raw tape coordinate, um */
        const i128 raw = round_div(tape, 1000);
        assert_int_equal(i32_at(&image[PLIM_REG_TAPE_UM]), raw > INT32_MAX ? INT32_MAX : (int32_t)raw);
    }
    print_message("20000 readings, %d within a nanometre of a half count\n", near_half);
    free(s);
}

static void test_velocity_is_the_corrected_distance_over_the_time(void **state)
{
    (void)state;
    plim_sensor_t *s = malloc(sizeof *s);
    assert_non_null(s);
    plim_sensor_init(s, &plim_sensor_posix);
    set(s, "length_ppm", 1000); /* the tape 0.1 % long */
    set(s, "direction", 1);
    set(s, "unit", 1); /* 0.01 mm */
    publish_at(s, 500000000, 1000000000u);  /* 500 mm at 1 s */
    publish_at(s, 500250000, 1010000000u);  /* 0.25 mm further 10 ms later: 25 mm/s */
    uint16_t image[PLIM_REGMAP_SIZE];
    plim_sensor_fill(s, image, 1015000000u);
    /* -25 mm/s * 1.001 = -25.025 mm/s = -2502.5 -> -2503 counts of 0.01 mm per s */
    assert_int_equal(i32_at(&image[PLIM_REG_VELOCITY]), -2503);
    /* a frame older than 200 ms: no velocity */
    plim_sensor_fill(s, image, 1300000000u);
    assert_int_equal(i32_at(&image[PLIM_REG_VELOCITY]), 0);
    free(s);
}

static void test_preset_makes_the_reading_show_it_in_every_setting(void **state)
{
    (void)state;
    plim_sensor_t *s = malloc(sizeof *s);
    assert_non_null(s);
    for (int i = 0; i < 2000; i++) {
        plim_sensor_init(s, &plim_sensor_posix);
        const int unit = (int)uniform(0, 3);
        set(s, "length_ppm", uniform(-20000, 20000));
        set(s, "direction", uniform(0, 1));
        set(s, "unit", unit);
        const int64_t preset = uniform(-500000000, 500000000);
        set(s, "preset", preset);
        publish_at(s, uniform(0, 60000000000), 1000000u);
        const uint16_t cmd = PLIM_COMMAND_PRESET;
        char err[256];
        assert_int_equal(plim_sensor_write(s, PLIM_REG_COMMAND, 1, &cmd, err, sizeof err), 0);
        uint16_t image[PLIM_REGMAP_SIZE];
        plim_sensor_fill(s, image, 2000000u);
        static const int64_t unit_um[4] = {1, 10, 100, 1000};
        /* the offset is whole um: the position is the preset within half a um, in its unit */
        const int64_t got_um = (int64_t)i32_at(&image[PLIM_REG_POSITION]) * unit_um[unit];
        const int64_t d = got_um - preset;
        if (d > unit_um[unit] / 2 + 1 || d < -(unit_um[unit] / 2 + 1)) {
            print_error("preset %lld um, unit %d: reads %lld um\n", (long long)preset, unit,
                        (long long)got_um);
            fail();
        }
    }
    free(s);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_the_position_is_exact_over_the_whole_range),
        cmocka_unit_test(test_velocity_is_the_corrected_distance_over_the_time),
        cmocka_unit_test(test_preset_makes_the_reading_show_it_in_every_setting),
    };
    return cmocka_run_group_tests_name("board_position", tests, NULL, NULL);
}
