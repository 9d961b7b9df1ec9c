/*
 * test_board_protect.c - write protection and save pacing of plim-sensor's
 * registers (firmware/device/sensor.c), with cmocka: --read-only
 * (s->read_only), register write_lock with commands unlock and lock, the
 * relock after unlock_s, and at most one save a second. Every refused write
 * is checked to change nothing (the register images compared whole).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "plim_registers.h"
#include "sensor.h"
#include "sensor_port.h"
#include "source.h"

static plim_sensor_t *new_sensor(void)
{
    plim_sensor_t *s = malloc(sizeof *s);
    assert_non_null(s);
    plim_sensor_init(s, &plim_sensor_posix);
    return s;
}

static int write1(plim_sensor_t *s, uint16_t addr, uint16_t v)
{
    char err[256] = "";
    return plim_sensor_write(s, addr, 1, &v, err, sizeof err);
}

static void image_at(plim_sensor_t *s, uint16_t *image, uint64_t now_ns)
{
    plim_sensor_fill(s, image, now_ns);
}

/* A write refused with CODE changes no register (the age and the status
 * bits, which the fill recomputes, compared whole too). */
static void expect_refused(plim_sensor_t *s, uint16_t addr, uint16_t n, const uint16_t *v, int code,
                           const char *what)
{
    uint16_t before[PLIM_REGMAP_SIZE], after[PLIM_REGMAP_SIZE];
    const uint64_t now = plim_now_ns();
    image_at(s, before, now);
    char err[256] = "";
    const int rc = plim_sensor_write(s, addr, n, v, err, sizeof err);
    if (rc != code)
        print_error("%s: %d (%s), expected %d\n", what, rc, err, code);
    assert_int_equal(rc, code);
    assert_true(err[0] != '\0');
    image_at(s, after, now);
    assert_memory_equal(after, before, sizeof before);
}

/* Every kind of write the map has: one register of each, the offset pair,
 * the whole configuration, each command. */
static void expect_every_write_refused(plim_sensor_t *s, int code, const char *what)
{
    const uint16_t v[24] = {5, 0, 0, 0, 0, 0xFFFF, 0xFF00, 0, 1, 1, 16, 0, 250, 0, 100, 24, 14, 0, 60,
                            1, 0, 20000, 8, 200};
    for (size_t i = 0; i < PLIM_REG_N_WRITABLE; i++) {
        const plim_reg_info_t *ri = &plim_reg_writable[i];
        uint16_t w[4] = {0, 0, 0, 0};
        w[ri->words - 1u] = (uint16_t)(ri->values ? ri->values[0] : ri->min < 0 ? 0 : ri->min);
        expect_refused(s, ri->addr, ri->words, w, code, what);
    }
    expect_refused(s, PLIM_REG_SLAVE, 24, v, code, what);
    const uint16_t cmds[] = {PLIM_COMMAND_SAVE, PLIM_COMMAND_DEFAULTS, PLIM_COMMAND_PRESET};
    for (size_t i = 0; i < sizeof cmds / sizeof cmds[0]; i++)
        expect_refused(s, PLIM_REG_COMMAND, 1, &cmds[i], code, what);
}

static void test_read_only_refuses_every_write_with_exception_01(void **state)
{
    (void)state;
    plim_sensor_t *s = new_sensor();
    s->read_only = 1;
    expect_every_write_refused(s, 1, "read-only");
    const uint16_t unlock = PLIM_COMMAND_UNLOCK;
    expect_refused(s, PLIM_REG_COMMAND, 1, &unlock, 1, "read-only: unlock too");
    uint16_t image[PLIM_REGMAP_SIZE];
    image_at(s, image, plim_now_ns());
    assert_true(image[PLIM_REG_STATUS] & PLIM_STATUS_READ_ONLY);
    free(s);
}

static void test_write_lock_refuses_all_but_unlock_and_relocks(void **state)
{
    (void)state;
    plim_sensor_t *s = new_sensor();
    uint16_t image[PLIM_REGMAP_SIZE];
    /* off (the default): writes are served; turning it on keeps this session open */
    assert_int_equal(write1(s, PLIM_REG_UNLOCK_S, 5), 0);
    assert_int_equal(write1(s, PLIM_REG_WRITE_LOCK, PLIM_WRITE_LOCK_ON), 0);
    assert_int_equal(write1(s, PLIM_REG_HOLD_MS, 100), 0);
    image_at(s, image, plim_now_ns());
    assert_false(image[PLIM_REG_STATUS] & PLIM_STATUS_LOCKED);
    /* command lock: locked now */
    assert_int_equal(write1(s, PLIM_REG_COMMAND, PLIM_COMMAND_LOCK), 0);
    image_at(s, image, plim_now_ns());
    assert_true(image[PLIM_REG_STATUS] & PLIM_STATUS_LOCKED);
    expect_every_write_refused(s, 1, "locked");
    /* unlock must come alone: written with the register after it, refused */
    const uint16_t pair[2] = {PLIM_COMMAND_UNLOCK, 20000};
    expect_refused(s, PLIM_REG_COMMAND, 2, pair, 1, "unlock with the register after it");
    assert_int_equal(write1(s, PLIM_REG_COMMAND, PLIM_COMMAND_UNLOCK), 0);
    assert_int_equal(write1(s, PLIM_REG_HOLD_MS, 200), 0);
    const uint64_t t = plim_now_ns();
    image_at(s, image, t);
    assert_false(image[PLIM_REG_STATUS] & PLIM_STATUS_LOCKED);
    assert_int_equal(image[PLIM_REG_HOLD_MS], 200);
    /* unlock_s (5 s) after the last write: locked again */
    image_at(s, image, t + 4000000000u);
    assert_false(image[PLIM_REG_STATUS] & PLIM_STATUS_LOCKED);
    image_at(s, image, t + 5100000000u);
    assert_true(image[PLIM_REG_STATUS] & PLIM_STATUS_LOCKED);
    expect_refused(s, PLIM_REG_HOLD_MS, 1, (const uint16_t[]){300}, 1, "relocked");
    /* turned off in an unlocked session: never locked after */
    assert_int_equal(write1(s, PLIM_REG_COMMAND, PLIM_COMMAND_UNLOCK), 0);
    assert_int_equal(write1(s, PLIM_REG_WRITE_LOCK, PLIM_WRITE_LOCK_OFF), 0);
    image_at(s, image, plim_now_ns() + 3600000000000u);
    assert_false(image[PLIM_REG_STATUS] & PLIM_STATUS_LOCKED);
    assert_int_equal(write1(s, PLIM_REG_HOLD_MS, 400), 0);
    free(s);
}

static void test_a_sensor_started_with_write_lock_on_is_locked(void **state)
{
    (void)state;
    plim_sensor_t *s = new_sensor();
    assert_int_equal(write1(s, PLIM_REG_WRITE_LOCK, PLIM_WRITE_LOCK_ON), 0); /* as loaded */
    plim_sensor_start_locked(s);
    expect_refused(s, PLIM_REG_HOLD_MS, 1, (const uint16_t[]){300}, 1, "locked at start");
    /* lock while locked is served, and changes nothing */
    assert_int_equal(write1(s, PLIM_REG_COMMAND, PLIM_COMMAND_LOCK), 0);
    expect_refused(s, PLIM_REG_HOLD_MS, 1, (const uint16_t[]){300}, 1, "still locked");
    free(s);
}

static void test_saves_are_at_most_one_a_second(void **state)
{
    (void)state;
    char dir[] = "/tmp/plim-protect-XXXXXX", path[64];
    assert_non_null(mkdtemp(dir));
    snprintf(path, sizeof path, "%s/s.cfg", dir);
    plim_sensor_t *s = new_sensor();
    s->config_path = path;
    assert_int_equal(write1(s, PLIM_REG_HOLD_MS, 100), 0);
    assert_int_equal(write1(s, PLIM_REG_COMMAND, PLIM_COMMAND_SAVE), 0);
    const uint16_t save = PLIM_COMMAND_SAVE;
    assert_int_equal(write1(s, PLIM_REG_HOLD_MS, 200), 0);
    expect_refused(s, PLIM_REG_COMMAND, 1, &save, 6, "a second save at once: busy");
    /* the refused save took the value with it: still unsaved */
    uint16_t image[PLIM_REGMAP_SIZE];
    image_at(s, image, plim_now_ns());
    assert_true(image[PLIM_REG_STATUS] & PLIM_STATUS_UNSAVED);
    usleep(1050000);
    assert_int_equal(write1(s, PLIM_REG_COMMAND, PLIM_COMMAND_SAVE), 0);
    image_at(s, image, plim_now_ns());
    assert_false(image[PLIM_REG_STATUS] & PLIM_STATUS_UNSAVED);
    unlink(path);
    rmdir(dir);
    free(s);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_read_only_refuses_every_write_with_exception_01),
        cmocka_unit_test(test_write_lock_refuses_all_but_unlock_and_relocks),
        cmocka_unit_test(test_a_sensor_started_with_write_lock_on_is_locked),
        cmocka_unit_test(test_saves_are_at_most_one_a_second),
    };
    return cmocka_run_group_tests_name("board_protect", tests, NULL, NULL);
}
