/*
 * test_board_rtu.c - Modbus RTU framing by silent intervals
 * (firmware/board/linux/rtu_framer.c), with cmocka: literal byte streams
 * fed with literal times, no port and no clock. The literal frames (with
 * their CRCs) are those of tests/modbus_frames.txt; libmodbus checks every
 * CRC (libmodbus_crc.h).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "libmodbus_crc.h"
#include "rtu_framer.h"

/* 19200 baud 8E1: 11 bits a character, t1.5 = 860 us, t3.5 = 2006 us */
#define BAUD 19200u
#define BITS 11u
#define T15 860u
#define T35 2006u

typedef struct rig {
    lmb_crc_t crc;
    plim_rtu_framer_t f;
    uint8_t out[PLIM_RTU_MAX_ADU];
} rig_t;

static int setup(void **state)
{
    rig_t *r = calloc(1, sizeof *r);
    assert_non_null(r);
    assert_int_equal(lmb_crc_open(&r->crc), 0);
    plim_rtu_init(&r->f, BAUD, BITS, 0, lmb_crc_fn, &r->crc);
    *state = r;
    return 0;
}

static int teardown(void **state)
{
    rig_t *r = *state;
    lmb_crc_close(&r->crc);
    free(r);
    return 0;
}

static size_t unhex(const char *hex, uint8_t *out)
{
    const size_t n = strlen(hex) / 2u;
    for (size_t i = 0; i < n; i++) {
        char two[3] = {hex[2u * i], hex[2u * i + 1u], '\0'};
        out[i] = (uint8_t)strtoul(two, NULL, 16);
    }
    return n;
}

/* Feed bytes at t_us, taking every frame they complete; the frames
 * delivered (their lengths in lens[], at most 4). */
static int feed(rig_t *r, const uint8_t *b, size_t n, uint64_t t_us, size_t *lens)
{
    int frames = 0;
    size_t off = 0, used = 0;
    while (off < n) {
        const size_t len = plim_rtu_feed(&r->f, b + off, n - off, t_us, r->out, &used);
        assert_true(used > 0u && used <= n - off);
        off += used;
        if (len) {
            assert_true(frames < 4);
            lens[frames++] = len;
        }
    }
    return frames;
}

static int feed_hex(rig_t *r, const char *hex, uint64_t t_us, size_t *lens)
{
    uint8_t b[PLIM_RTU_MAX_ADU];
    return feed(r, b, unhex(hex, b), t_us, lens);
}

static const char READ[] = "0103000000044409";           /* 03, slave 1 */
static const char WRITE16[] = "01100069000204ffffff9c7450"; /* 16 with a byte count */

/* ------------------------------------------------------------ the intervals */

static void test_intervals_are_1_5_and_3_5_characters_and_fixed_above_19200(void **state)
{
    (void)state;
    const struct {
        uint32_t baud;
        unsigned bits;
        uint32_t t15, t35;
    } cases[] = {
        {1200, 11, 13750, 32084}, {9600, 11, 1719, 4011}, {19200, 11, 860, 2006},
        {19200, 10, 782, 1823},   {38400, 11, 750, 1750}, {115200, 10, 750, 1750},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        uint32_t t15 = 0, t35 = 0;
        plim_rtu_intervals(cases[i].baud, cases[i].bits, &t15, &t35);
        if (t15 != cases[i].t15 || t35 != cases[i].t35)
            print_error("%u baud, %u bits: t1.5 %u t3.5 %u, expected %u %u\n", cases[i].baud,
                        cases[i].bits, t15, t35, cases[i].t15, cases[i].t35);
        assert_int_equal(t15, cases[i].t15);
        assert_int_equal(t35, cases[i].t35);
    }
}

static void test_request_lengths_follow_the_function_codes(void **state)
{
    (void)state;
    uint8_t a[16] = {1};
    const struct {
        uint8_t fc;
        int len;
    } fixed[] = {{1, 8}, {2, 8}, {3, 8}, {4, 8}, {5, 8}, {6, 8}, {8, 8}, {7, 4}, {11, 4},
                 {12, 4}, {17, 4}, {22, 10}, {24, 6}, {0x41, -1}, {0x80, -1}, {0xFF, -1}};
    for (size_t i = 0; i < sizeof fixed / sizeof fixed[0]; i++) {
        a[1] = fixed[i].fc;
        assert_int_equal(plim_rtu_request_length(a, 2), fixed[i].len);
    }
    a[1] = 0x10; /* byte count at [6] */
    assert_int_equal(plim_rtu_request_length(a, 6), 0);
    a[6] = 4;
    assert_int_equal(plim_rtu_request_length(a, 7), 13);
    a[1] = 0x2B;
    assert_int_equal(plim_rtu_request_length(a, 2), 0);
    a[2] = 0x0E;
    assert_int_equal(plim_rtu_request_length(a, 3), 7);
    a[2] = 0x0D;
    assert_int_equal(plim_rtu_request_length(a, 3), -1);
    assert_int_equal(plim_rtu_request_length(a, 1), 0);
}

/* ------------------------------------------------------------ complete frames */

static void test_a_request_in_one_chunk_is_delivered_at_once(void **state)
{
    rig_t *r = *state;
    size_t lens[4];
    assert_int_equal(plim_rtu_wait_us(&r->f, 0), -1); /* nothing under way */
    assert_int_equal(feed_hex(r, READ, 1000, lens), 1);
    assert_int_equal(lens[0], 8);
    uint8_t want[8];
    unhex(READ, want);
    assert_memory_equal(r->out, want, 8);
    assert_int_equal(plim_rtu_wait_us(&r->f, 1000), -1);
    assert_int_equal(r->f.frames, 1);
    assert_int_equal(r->f.bad_crc + r->f.framing_errors, 0);
}

static void test_bytes_closer_than_t15_make_one_frame(void **state)
{
    rig_t *r = *state;
    uint8_t b[32];
    const size_t n = unhex(WRITE16, b);
    size_t lens[4];
    uint64_t t = 5000;
    for (size_t i = 0; i + 1u < n; i++, t += T15) /* each exactly t1.5 after the last */
        assert_int_equal(feed(r, b + i, 1, t, lens), 0);
    assert_int_equal(feed(r, b + n - 1u, 1, t, lens), 1);
    assert_int_equal(lens[0], n);
    assert_int_equal(r->f.framing_errors, 0);
}

static void test_a_frame_of_unknown_length_ends_at_the_silence(void **state)
{
    rig_t *r = *state;
    const uint8_t body[] = {0x01, 0x41, 0x12, 0x34, 0x56};
    uint8_t b[16];
    const size_t n = frame_with_crc(&r->crc, body, sizeof body, b);
    size_t lens[4];
    assert_int_equal(feed(r, b, n, 10000, lens), 0);
    assert_int_equal(plim_rtu_wait_us(&r->f, 10000), T35);
    assert_int_equal(plim_rtu_wait_us(&r->f, 10000 + T35 - 1), 1);
    assert_int_equal(plim_rtu_silence(&r->f, 10000 + T35 - 1, r->out), 0); /* not yet */
    assert_int_equal(plim_rtu_silence(&r->f, 10000 + T35, r->out), n);
    assert_memory_equal(r->out, b, n);
    assert_int_equal(r->f.frames, 1);
}

static void test_two_requests_in_one_chunk_are_both_delivered(void **state)
{
    rig_t *r = *state;
    uint8_t b[64];
    size_t n = unhex(READ, b);
    n += unhex(WRITE16, b + n);
    size_t lens[4];
    assert_int_equal(feed(r, b, n, 100, lens), 2);
    assert_int_equal(lens[0], 8);
    assert_int_equal(lens[1], 13);
}

/* ------------------------------------------------------------ what is dropped */

static void test_a_gap_over_t15_inside_breaks_the_frame(void **state)
{
    rig_t *r = *state;
    uint8_t b[16];
    const size_t n = unhex(READ, b);
    size_t lens[4];
    assert_int_equal(feed(r, b, 4, 1000, lens), 0);
    /* over t1.5, under t3.5: the rest would complete the request, but no */
    assert_int_equal(feed(r, b + 4, n - 4u, 1000 + T15 + 1, lens), 0);
    assert_int_equal(plim_rtu_silence(&r->f, 1000 + T15 + 1 + T35, r->out), 0);
    assert_int_equal(r->f.framing_errors, 1);
    /* and the next request is whole */
    assert_int_equal(feed_hex(r, READ, 50000, lens), 1);
    assert_int_equal(r->f.frames, 1);
}

static void test_a_partial_frame_is_dropped_at_the_silence_and_counted(void **state)
{
    rig_t *r = *state;
    uint8_t b[16];
    const size_t n = unhex(READ, b);
    size_t lens[4];
    assert_int_equal(feed(r, b, 5, 1000, lens), 0);
    assert_int_equal(plim_rtu_silence(&r->f, 1000 + T35, r->out), 0);
    assert_int_equal(r->f.framing_errors, 1);
    assert_int_equal(r->f.bad_crc, 0);
    assert_int_equal(plim_rtu_wait_us(&r->f, 1000 + T35), -1);
    /* the whole request right after the silence */
    assert_int_equal(feed(r, b, n, 1000 + T35, lens), 1);
}

static void test_a_stray_byte_costs_nothing_once_a_silence_follows(void **state)
{
    rig_t *r = *state;
    size_t lens[4];
    assert_int_equal(feed_hex(r, "05", 1000, lens), 0);
    /* the next poll comes 20 ms later: the silence ends the stray byte */
    assert_int_equal(plim_rtu_silence(&r->f, 21000, r->out), 0);
    assert_int_equal(feed_hex(r, READ, 21000, lens), 1);
    assert_int_equal(r->f.framing_errors, 1);
    for (uint64_t t = 41000; t < 241000; t += 20000) /* and every poll after it */
        assert_int_equal(feed_hex(r, READ, t, lens), 1);
    assert_int_equal(r->f.frames, 11);
}

static void test_a_stray_byte_right_before_a_request_costs_that_request_only(void **state)
{
    rig_t *r = *state;
    size_t lens[4];
    /* no silence between them: one frame, 9 bytes, wrong CRC */
    assert_int_equal(feed_hex(r, "05", 1000, lens), 0);
    assert_int_equal(feed_hex(r, READ, 1100, lens), 0);
    assert_int_equal(plim_rtu_silence(&r->f, 1100 + T35, r->out), 0);
    assert_int_equal(r->f.bad_crc, 1);
    assert_int_equal(feed_hex(r, READ, 21000, lens), 1);
}

static void test_a_frame_for_another_slave_then_ours_within_5ms(void **state)
{
    rig_t *r = *state;
    size_t lens[4];
    assert_int_equal(feed_hex(r, "020300000004443a", 1000, lens), 1);
    assert_int_equal(r->out[0], 2); /* delivered: the caller tells it is not ours */
    assert_int_equal(feed_hex(r, READ, 6000, lens), 1);
    assert_int_equal(r->out[0], 1);
}

static void test_a_wrong_crc_is_dropped_and_counted_as_bad_crc(void **state)
{
    rig_t *r = *state;
    uint8_t b[16];
    const size_t n = unhex(READ, b);
    b[n - 1u] ^= 0x01;
    size_t lens[4];
    assert_int_equal(feed(r, b, n, 1000, lens), 0);
    assert_int_equal(plim_rtu_silence(&r->f, 1000 + T35, r->out), 0);
    assert_int_equal(r->f.bad_crc, 1);
    assert_int_equal(r->f.framing_errors, 0);
}

static void test_more_than_256_bytes_are_dropped_whole(void **state)
{
    rig_t *r = *state;
    uint8_t junk[300];
    memset(junk, 0x55, sizeof junk);
    size_t lens[4];
    assert_int_equal(feed(r, junk, sizeof junk, 1000, lens), 0);
    assert_int_equal(feed(r, junk, 40, 1500, lens), 0);
    assert_int_equal(plim_rtu_silence(&r->f, 1500 + T35, r->out), 0);
    assert_int_equal(r->f.framing_errors, 1);
    assert_int_equal(feed_hex(r, READ, 9000, lens), 1);
}

static void test_slack_widens_both_intervals(void **state)
{
    rig_t *r = *state;
    plim_rtu_init(&r->f, BAUD, BITS, 10000, lmb_crc_fn, &r->crc);
    uint8_t b[16];
    const size_t n = unhex(READ, b);
    size_t lens[4];
    assert_int_equal(feed(r, b, 3, 1000, lens), 0);
    assert_int_equal(plim_rtu_wait_us(&r->f, 1000), T35 + 10000);
    assert_int_equal(plim_rtu_silence(&r->f, 1000 + T35 + 5000, r->out), 0);
    assert_int_equal(r->f.framing_errors, 0); /* not a silence yet */
    assert_int_equal(feed(r, b + 3, n - 3u, 1000 + T35 + 5000, lens), 1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_intervals_are_1_5_and_3_5_characters_and_fixed_above_19200),
        cmocka_unit_test(test_request_lengths_follow_the_function_codes),
        cmocka_unit_test_setup_teardown(test_a_request_in_one_chunk_is_delivered_at_once, setup,
                                        teardown),
        cmocka_unit_test_setup_teardown(test_bytes_closer_than_t15_make_one_frame, setup, teardown),
        cmocka_unit_test_setup_teardown(test_a_frame_of_unknown_length_ends_at_the_silence, setup,
                                        teardown),
        cmocka_unit_test_setup_teardown(test_two_requests_in_one_chunk_are_both_delivered, setup,
                                        teardown),
        cmocka_unit_test_setup_teardown(test_a_gap_over_t15_inside_breaks_the_frame, setup, teardown),
        cmocka_unit_test_setup_teardown(test_a_partial_frame_is_dropped_at_the_silence_and_counted,
                                        setup, teardown),
        cmocka_unit_test_setup_teardown(test_a_stray_byte_costs_nothing_once_a_silence_follows,
                                        setup, teardown),
        cmocka_unit_test_setup_teardown(
            test_a_stray_byte_right_before_a_request_costs_that_request_only, setup, teardown),
        cmocka_unit_test_setup_teardown(test_a_frame_for_another_slave_then_ours_within_5ms, setup,
                                        teardown),
        cmocka_unit_test_setup_teardown(test_a_wrong_crc_is_dropped_and_counted_as_bad_crc, setup,
                                        teardown),
        cmocka_unit_test_setup_teardown(test_more_than_256_bytes_are_dropped_whole, setup, teardown),
        cmocka_unit_test_setup_teardown(test_slack_widens_both_intervals, setup, teardown),
    };
    return cmocka_run_group_tests_name("board_rtu", tests, NULL, NULL);
}
