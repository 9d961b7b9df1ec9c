/*
 * test_board_config.c - plim-sensor's configuration: the file
 * (firmware/device/config_store.c) and the configuration registers
 * (sensor.c: load, save, validated writes, commands), with cmocka.
 *
 * Checks:
 *  - the file: save then load gives the text back; no file is
 *    PLIM_CFG_MISSING; a byte inverted anywhere, any single bit flipped in
 *    the checked part, every truncation (0 .. size-1 bytes), the crc32
 *    line removed, an over-long file, a text longer than the caller's
 *    buffer: PLIM_CFG_CORRUPT with a message naming the path; a stale
 *    PATH.tmp next to a good file changes nothing; a save that cannot
 *    complete leaves the old file loading as before; a text whose last
 *    line has no newline is refused or loads back (never a saved file
 *    that does not load);
 *  - the sensor: save + load round-trips every writable register (images
 *    from plim_sensor_fill compared whole); a file with a good CRC but a
 *    bad value (out of range, unknown name, write-only register, not a
 *    number, a tape not held) loads as -1 with config_lost set and every
 *    default kept, even the lines before the bad one;
 *  - plim_sensor_write is all or nothing: a rejected write changes no
 *    register (images compared whole): a value out of range (3), part of
 *    a 32-bit register (2), a read-only or unmapped address (2), a tape
 *    the firmware does not hold (3, checked against plim_seq_poly);
 *  - commands: save without a configuration file (4, nothing changes),
 *    save to a file, save that fails (4, nothing changes); defaults
 *    restores every default; preset without a valid reading (4), with one
 *    sets offset so the position reads the preset (in every unit, with
 *    direction inverted and a length correction).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <ftw.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmocka.h>

#include "config_store.h"
#include "plim/seq.h"
#include "plim_registers.h"
#include "sensor.h"
#include "sensor_port.h"

#include "test_files.h"

static const char sample[] = "slave=7\nbaud=96\noffset=-12345\n# a comment\nhold_ms=250\n";

/* Load path; expect PLIM_CFG_CORRUPT with the path in the message. */
static void expect_corrupt(const char *path, const char *what)
{
    static char text[PLIM_CFG_MAX_TEXT + 1u];
    char err[512] = "";
    const int rc = plim_cfg_load(path, text, sizeof text, err, sizeof err);
    if (rc != PLIM_CFG_CORRUPT)
        print_error("%s: plim_cfg_load returned %d, expected PLIM_CFG_CORRUPT\n", what, rc);
    assert_int_equal(rc, PLIM_CFG_CORRUPT);
    if (!strstr(err, path))
        print_error("%s: message '%s' does not name %s\n", what, err, path);
    assert_non_null(strstr(err, path));
}

static void expect_loads(const char *path, const char *want)
{
    static char text[PLIM_CFG_MAX_TEXT + 1u];
    char err[512] = "";
    const int rc = plim_cfg_load(path, text, sizeof text, err, sizeof err);
    if (rc != PLIM_CFG_LOADED)
        print_error("%s: %d: %s\n", path, rc, err);
    assert_int_equal(rc, PLIM_CFG_LOADED);
    assert_string_equal(text, want);
}

/* ------------------------------------------------------------ config_store */

static void test_save_then_load_gives_the_text_back(void **state)
{
    (void)state;
    char path[128], err[512] = "";
    path_of(path, sizeof path, "roundtrip.cfg");
    assert_int_equal(plim_cfg_save(path, sample, err, sizeof err), 0);
    expect_loads(path, sample);
    /* saved again over itself: the new text, no PATH.tmp left behind */
    assert_int_equal(plim_cfg_save(path, "unit=1\n", err, sizeof err), 0);
    expect_loads(path, "unit=1\n");
    assert_int_equal(plim_cfg_save(path, "", err, sizeof err), 0);
    expect_loads(path, "");
    char tmp[160];
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    assert_int_equal(access(tmp, F_OK), -1);
    /* the longest text allowed */
    static char big[PLIM_CFG_MAX_TEXT + 1u];
    memset(big, 'x', PLIM_CFG_MAX_TEXT);
    big[PLIM_CFG_MAX_TEXT - 1u] = '\n';
    big[PLIM_CFG_MAX_TEXT] = '\0';
    assert_int_equal(plim_cfg_save(path, big, err, sizeof err), 0);
    expect_loads(path, big);
}

static void test_a_missing_file_is_missing(void **state)
{
    (void)state;
    char path[128], err[512] = "", text[64];
    path_of(path, sizeof path, "never-saved.cfg");
    assert_int_equal(plim_cfg_load(path, text, sizeof text, err, sizeof err), PLIM_CFG_MISSING);
}

static void test_a_flipped_byte_is_corrupt(void **state)
{
    (void)state;
    char path[128], bad[128], err[512] = "";
    path_of(path, sizeof path, "flip.cfg");
    path_of(bad, sizeof bad, "flip-bad.cfg");
    assert_int_equal(plim_cfg_save(path, sample, err, sizeof err), 0);
    char good[1024], buf[1024];
    const size_t n = read_file(path, good, sizeof good);
    assert_true(n > sizeof sample);
    const char *crc_line = strstr(good, "\ncrc32=");
    assert_non_null(crc_line);
    const size_t checked = (size_t)(crc_line - good) + 1u; /* bytes the CRC covers */
    assert_int_equal(n, checked + 15u);                    /* "crc32=%08lx\n" */
    char what[96];
    /* every byte inverted, the crc32 line included */
    for (size_t i = 0; i < n; i++) {
        memcpy(buf, good, n);
        buf[i] = (char)~buf[i];
        write_file(bad, buf, n);
        snprintf(what, sizeof what, "byte %zu of %zu inverted", i, n);
        expect_corrupt(bad, what);
    }
    /* every single bit flipped in the part the CRC covers */
    for (size_t i = 0; i < checked; i++)
        for (unsigned b = 0; b < 8u; b++) {
            memcpy(buf, good, n);
            buf[i] = (char)(buf[i] ^ (char)(1u << b));
            write_file(bad, buf, n);
            snprintf(what, sizeof what, "bit %u of byte %zu flipped", b, i);
            expect_corrupt(bad, what);
        }
}

static void test_every_truncation_is_corrupt(void **state)
{
    (void)state;
    char path[128], cut[128], err[512] = "";
    path_of(path, sizeof path, "whole.cfg");
    path_of(cut, sizeof cut, "cut.cfg");
    assert_int_equal(plim_cfg_save(path, sample, err, sizeof err), 0);
    char good[1024];
    const size_t n = read_file(path, good, sizeof good);
    char what[64];
    for (size_t len = 0; len < n; len++) {
        write_file(cut, good, len);
        snprintf(what, sizeof what, "truncated to %zu of %zu bytes", len, n);
        expect_corrupt(cut, what);
    }
    write_file(cut, good, n);
    expect_loads(cut, sample);
}

static void test_a_file_without_its_crc_line_is_corrupt(void **state)
{
    (void)state;
    char path[128], err[512] = "";
    path_of(path, sizeof path, "nocrc.cfg");
    assert_int_equal(plim_cfg_save(path, sample, err, sizeof err), 0);
    char buf[1024];
    const size_t n = read_file(path, buf, sizeof buf);
    const char *crc_line = strstr(buf, "\ncrc32=");
    assert_non_null(crc_line);
    write_file(path, buf, (size_t)(crc_line - buf) + 1u);
    expect_corrupt(path, "crc32 line removed");
    /* the crc32 line moved to the top */
    char moved[1024];
    const size_t body = (size_t)(crc_line - buf) + 1u;
    memcpy(moved, crc_line + 1, n - body);
    memcpy(moved + (n - body), buf, body);
    write_file(path, moved, n);
    expect_corrupt(path, "crc32 line first");
    /* a second crc32 line after the good one */
    memcpy(moved, buf, n);
    memcpy(moved + n, crc_line + 1, n - body);
    write_file(path, moved, n + (n - body));
    expect_corrupt(path, "crc32 line twice");
}

static void test_an_over_long_file_is_corrupt(void **state)
{
    (void)state;
    char path[128], err[512] = "";
    path_of(path, sizeof path, "long.cfg");
    /* far longer than any configuration file: lines of a valid register */
    static char buf[3u * PLIM_CFG_MAX_TEXT];
    size_t n = 0;
    while (n + 16u < sizeof buf)
        n += (size_t)snprintf(buf + n, sizeof buf - n, "hold_ms=100\n");
    write_file(path, buf, n);
    expect_corrupt(path, "a file of 12 KiB");
    /* a good file whose text does not fit the caller's buffer */
    assert_int_equal(plim_cfg_save(path, sample, err, sizeof err), 0);
    char small[16];
    err[0] = '\0';
    assert_int_equal(plim_cfg_load(path, small, sizeof small, err, sizeof err), PLIM_CFG_CORRUPT);
    assert_non_null(strstr(err, path));
    /* and a text longer than a configuration may be is not saved */
    static char big[PLIM_CFG_MAX_TEXT + 2u];
    memset(big, 'x', PLIM_CFG_MAX_TEXT + 1u);
    big[PLIM_CFG_MAX_TEXT + 1u] = '\0';
    assert_int_equal(plim_cfg_save(path, big, err, sizeof err), -1);
    expect_loads(path, sample);
}

static void test_a_stale_tmp_file_does_not_affect_loading(void **state)
{
    (void)state;
    char path[128], tmp[160], err[512] = "";
    path_of(path, sizeof path, "stale.cfg");
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    assert_int_equal(plim_cfg_save(path, sample, err, sizeof err), 0);
    /* a save torn before its rename: a half-written PATH.tmp */
    write_file(tmp, "slave=9\nhold_", 13);
    expect_loads(path, sample);
    /* the next save replaces it */
    assert_int_equal(plim_cfg_save(path, "slave=9\n", err, sizeof err), 0);
    expect_loads(path, "slave=9\n");
    assert_int_equal(access(tmp, F_OK), -1);
}

static void test_a_save_that_cannot_complete_leaves_the_old_file(void **state)
{
    (void)state;
    char path[128], tmp[160], err[512] = "";
    path_of(path, sizeof path, "keep.cfg");
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    assert_int_equal(plim_cfg_save(path, sample, err, sizeof err), 0);
    /* PATH.tmp cannot be created (a directory is in the way) */
    assert_int_equal(mkdir(tmp, 0755), 0);
    err[0] = '\0';
    assert_int_equal(plim_cfg_save(path, "slave=3\n", err, sizeof err), -1);
    assert_true(err[0] != '\0');
    expect_loads(path, sample);
    assert_int_equal(rmdir(tmp), 0);
    /* a directory that does not exist */
    char nowhere[160];
    snprintf(nowhere, sizeof nowhere, "%s/no/such/dir/x.cfg", dir);
    err[0] = '\0';
    assert_int_equal(plim_cfg_save(nowhere, sample, err, sizeof err), -1);
    assert_non_null(strstr(err, nowhere));
}

/* plim_cfg_save() never reports success for a file plim_cfg_load() then
 * rejects: a text whose last line has no newline is either refused (and
 * the old file stands) or saved so that it loads back. */
static void test_a_text_without_a_final_newline_is_refused_or_loads_back(void **state)
{
    (void)state;
    char path[128], err[512] = "";
    path_of(path, sizeof path, "nonl.cfg");
    assert_int_equal(plim_cfg_save(path, sample, err, sizeof err), 0);
    err[0] = '\0';
    const int rc = plim_cfg_save(path, "unit=1", err, sizeof err);
    static char text[PLIM_CFG_MAX_TEXT + 1u];
    char lerr[512] = "";
    const int lrc = plim_cfg_load(path, text, sizeof text, lerr, sizeof lerr);
    if (rc == 0) {
        if (lrc != PLIM_CFG_LOADED)
            print_error("plim_cfg_save(\"unit=1\") returned 0, but the file it wrote (over a "
                        "good one) does not load: %s\n", lerr);
        assert_int_equal(lrc, PLIM_CFG_LOADED);
        assert_true(strcmp(text, "unit=1") == 0 || strcmp(text, "unit=1\n") == 0);
    } else {
        assert_int_equal(rc, -1);
        assert_true(err[0] != '\0');
        assert_int_equal(lrc, PLIM_CFG_LOADED);
        assert_string_equal(text, sample);
    }
}

/* ------------------------------------------------------------ sensor helpers */

static plim_sensor_t *new_sensor(const char *config_path)
{
    plim_sensor_t *s = malloc(sizeof *s);
    assert_non_null(s);
    plim_sensor_init(s, &plim_sensor_posix);
    s->config_path = config_path;
    return s;
}

static void fill(plim_sensor_t *s, uint16_t *image)
{
    plim_sensor_fill(s, image, 0);
}

static int write1(plim_sensor_t *s, uint16_t addr, uint16_t v)
{
    char err[512];
    return plim_sensor_write(s, addr, 1, &v, err, sizeof err);
}

static int write32(plim_sensor_t *s, uint16_t addr, int32_t v)
{
    const uint32_t u = (uint32_t)v;
    const uint16_t w[2] = {(uint16_t)(u >> 16), (uint16_t)(u & 0xFFFFu)};
    char err[512];
    return plim_sensor_write(s, addr, 2, w, err, sizeof err);
}

static int32_t i32_at(const uint16_t *w)
{
    return (int32_t)((uint32_t)w[0] << 16 | w[1]);
}

/* Nothing in the image changed (a rejected write). */
static void expect_image(plim_sensor_t *s, const uint16_t *before, const char *what)
{
    uint16_t now[PLIM_REGMAP_SIZE];
    fill(s, now);
    for (unsigned a = 0; a < PLIM_REGMAP_SIZE; a++)
        if (now[a] != before[a]) {
            print_error("%s: register %u changed from %u to %u\n", what, a, before[a], now[a]);
            fail();
        }
}

static void expect_rejected(plim_sensor_t *s, uint16_t addr, uint16_t n, const uint16_t *v,
                            int code, const char *what)
{
    uint16_t before[PLIM_REGMAP_SIZE];
    fill(s, before);
    plim_sensor_tape_t t0, t1;
    plim_sensor_tape(s, &t0);
    char err[512] = "";
    const int rc = plim_sensor_write(s, addr, n, v, err, sizeof err);
    if (rc != code)
        print_error("%s: plim_sensor_write returned %d (%s), expected %d\n", what, rc, err, code);
    assert_int_equal(rc, code);
    assert_true(err[0] != '\0'); /* the reason */
    expect_image(s, before, what);
    plim_sensor_tape(s, &t1);
    assert_int_equal(t1.gen, t0.gen);
}

/* A non-default value for every configuration register. */
static const struct {
    const char *name;
    int64_t value;
} non_default[] = {
    {"slave", 17},         {"baud", 96},       {"parity", 1},     {"stop", 2},
    {"unit", 2},           {"offset", -123456789}, {"preset", 987654}, {"direction", 1},
    {"tape_degree", 10},   {"tape_id", 3},     {"pitch", 250},    {"length_ppm", -150},
    {"hold_ms", 500},      {"min_bits", 32},   {"integrity", 20},
    {"write_lock", 1},     {"unlock_s", 30},   {"tracking", 0},   {"max_accel", 5000},
    {"cold_every", 4},     {"max_age_ms", 500},
};

static int64_t non_default_of(const char *name)
{
    for (size_t i = 0; i < sizeof non_default / sizeof non_default[0]; i++)
        if (strcmp(non_default[i].name, name) == 0)
            return non_default[i].value;
    print_error("no test value for configuration register %s\n", name);
    fail();
    return 0;
}

/* ------------------------------------------------------------ sensor load, save */

static void test_sensor_save_and_load_round_trip_every_writable_register(void **state)
{
    (void)state;
    char path[128], err[512] = "";
    path_of(path, sizeof path, "sensor.cfg");
    uint32_t poly;
    assert_int_equal(plim_seq_poly(10, 3, &poly), PLIM_OK); /* the tape below is held */
    plim_sensor_t *a = new_sensor(path);
    for (size_t i = 0; i < PLIM_REG_N_WRITABLE; i++) {
        const plim_reg_info_t *ri = &plim_reg_writable[i];
        if (!ri->readable)
            continue;
        const int64_t v = non_default_of(ri->name);
        assert_true(v != ri->def);
        char e[512] = "";
        const int rc = plim_sensor_set(a, ri->name, v, e, sizeof e);
        if (rc != 0)
            print_error("set %s=%lld: %s\n", ri->name, (long long)v, e);
        assert_int_equal(rc, 0);
    }
    uint16_t ia[PLIM_REGMAP_SIZE], ib[PLIM_REGMAP_SIZE], id[PLIM_REGMAP_SIZE];
    fill(a, ia);
    for (size_t i = 0; i < PLIM_REG_N_WRITABLE; i++) {
        const plim_reg_info_t *ri = &plim_reg_writable[i];
        if (!ri->readable)
            continue;
        const int64_t v = non_default_of(ri->name);
        const int64_t got = ri->words == 2u ? i32_at(&ia[ri->addr])
                            : ri->is_signed ? (int16_t)ia[ri->addr] : ia[ri->addr];
        assert_int_equal(got, v);
    }
    assert_true(ia[PLIM_REG_STATUS] & PLIM_STATUS_UNSAVED);
    assert_int_equal(plim_sensor_save(a, err, sizeof err), 0);
    fill(a, ia);
    assert_false(ia[PLIM_REG_STATUS] & PLIM_STATUS_UNSAVED);

    plim_sensor_t *b = new_sensor(path);
    fill(b, id);
    err[0] = '\0';
    const int rc = plim_sensor_load(b, err, sizeof err);
    if (rc != 1)
        print_error("load: %d: %s\n", rc, err);
    assert_int_equal(rc, 1);
    assert_int_equal(b->config_lost, 0);
    fill(b, ib);
    /* write_lock was saved on: b starts locked, where a is in the unlocked
     * session that turning it on opened */
    assert_true(ib[PLIM_REG_STATUS] & PLIM_STATUS_LOCKED);
    assert_false(ia[PLIM_REG_STATUS] & PLIM_STATUS_LOCKED);
    ib[PLIM_REG_STATUS] &= (uint16_t)~PLIM_STATUS_LOCKED;
    assert_memory_equal(ib, ia, sizeof ia);
    assert_memory_not_equal(ib, id, sizeof ib);
    /* the measurement thread sees the loaded tape */
    plim_sensor_tape_t t;
    plim_sensor_tape(b, &t);
    assert_int_equal(t.degree, 10);
    assert_int_equal(t.id, 3);
    assert_int_equal(t.pitch_um, 250);
    assert_int_equal(t.min_bits, 32);
    assert_int_equal(t.integrity, 20);
    free(a);
    free(b);
}

/* A good file (valid CRC) with `text`: load gives -1, config_lost, defaults. */
static void expect_bad_config(const char *text, const char *mention)
{
    char path[128], err[512] = "";
    path_of(path, sizeof path, "badvalue.cfg");
    assert_int_equal(plim_cfg_save(path, text, err, sizeof err), 0);
    plim_sensor_t *def = new_sensor(NULL), *s = new_sensor(path);
    uint16_t idef[PLIM_REGMAP_SIZE], is[PLIM_REGMAP_SIZE];
    err[0] = '\0';
    const int rc = plim_sensor_load(s, err, sizeof err);
    if (rc != -1)
        print_error("'%s': load returned %d, expected -1\n", text, rc);
    assert_int_equal(rc, -1);
    assert_int_equal(s->config_lost, 1);
    if (!strstr(err, mention))
        print_error("'%s': message '%s' does not mention %s\n", text, err, mention);
    assert_non_null(strstr(err, mention));
    fill(def, idef);
    fill(s, is);
    assert_true(is[PLIM_REG_STATUS] & PLIM_STATUS_CONFIG_LOST);
    assert_false(is[PLIM_REG_STATUS] & PLIM_STATUS_UNSAVED);
    is[PLIM_REG_STATUS] &= (uint16_t)~PLIM_STATUS_CONFIG_LOST;
    assert_memory_equal(is, idef, sizeof is);
    free(def);
    free(s);
}

static void test_a_good_file_with_a_bad_value_keeps_the_defaults(void **state)
{
    (void)state;
    expect_bad_config("hold_ms=99999\n", "hold_ms");
    /* the good lines before a bad one are not applied either */
    expect_bad_config("hold_ms=500\nunit=2\nmin_bits=5\n", "min_bits");
    expect_bad_config("baud=95\n", "baud"); /* not one of the baud rates */
    expect_bad_config("offset=99999999999999999999\n", "offset");
    expect_bad_config("bogus=1\n", "bogus");
    expect_bad_config("command=21334\n", "command"); /* write-only */
    expect_bad_config("hold_ms=12x\n", "hold_ms");
    expect_bad_config("hold_ms=\n", "hold_ms");
    expect_bad_config("hold_ms\n", "hold_ms");
    uint32_t poly;
    assert_int_not_equal(plim_seq_poly(20, 1, &poly), PLIM_OK);
    expect_bad_config("tape_degree=20\ntape_id=1\n", "tape_id");
}

static void test_load_reports_missing_and_corrupt_files(void **state)
{
    (void)state;
    char path[128], err[512] = "";
    uint16_t image[PLIM_REGMAP_SIZE];
    /* no configuration file at all: defaults, nothing lost */
    plim_sensor_t *s = new_sensor(NULL);
    assert_int_equal(plim_sensor_load(s, err, sizeof err), 0);
    assert_int_equal(s->config_lost, 0);
    free(s);
    /* a file that was never saved */
    path_of(path, sizeof path, "absent.cfg");
    s = new_sensor(path);
    assert_int_equal(plim_sensor_load(s, err, sizeof err), 0);
    assert_int_equal(s->config_lost, 1);
    fill(s, image);
    assert_true(image[PLIM_REG_STATUS] & PLIM_STATUS_CONFIG_LOST);
    assert_non_null(strstr(err, path));
    free(s);
    /* a corrupt file */
    path_of(path, sizeof path, "torn.cfg");
    write_file(path, "hold_ms=500\n", 12);
    s = new_sensor(path);
    assert_int_equal(plim_sensor_load(s, err, sizeof err), -1);
    assert_int_equal(s->config_lost, 1);
    fill(s, image);
    assert_int_equal(image[PLIM_REG_HOLD_MS], PLIM_REG_HOLD_MS_DEFAULT);
    assert_non_null(strstr(err, path));
    free(s);
    /* comments, blank lines and a held tape are fine */
    path_of(path, sizeof path, "fine.cfg");
    assert_int_equal(plim_cfg_save(path, "# hand-made\n\nhold_ms=500\ntape_degree=20\ntape_id=0\n",
                                   err, sizeof err), 0);
    s = new_sensor(path);
    assert_int_equal(plim_sensor_load(s, err, sizeof err), 1);
    fill(s, image);
    assert_int_equal(image[PLIM_REG_HOLD_MS], 500);
    assert_int_equal(image[PLIM_REG_TAPE_DEGREE], 20);
    assert_false(image[PLIM_REG_STATUS] & (PLIM_STATUS_UNSAVED | PLIM_STATUS_CONFIG_LOST));
    free(s);
}

/* ------------------------------------------------------------ writes */

static void test_a_write_is_all_or_nothing(void **state)
{
    (void)state;
    plim_sensor_t *s = new_sensor(NULL);
    /* function 16 over hold_ms and min_bits, min_bits out of range */
    const uint16_t hm_bad[2] = {500, 5};
    expect_rejected(s, PLIM_REG_HOLD_MS, 2, hm_bad, 3, "hold_ms=500 with min_bits=5");
    const uint16_t hm_bad2[2] = {20000, 32};
    expect_rejected(s, PLIM_REG_HOLD_MS, 2, hm_bad2, 3, "hold_ms=20000 with min_bits=32");
    /* the same write with good values goes through whole */
    const uint16_t hm_ok[2] = {500, 32};
    char err[512] = "";
    assert_int_equal(plim_sensor_write(s, PLIM_REG_HOLD_MS, 2, hm_ok, err, sizeof err), 0);
    uint16_t image[PLIM_REGMAP_SIZE];
    fill(s, image);
    assert_int_equal(image[PLIM_REG_HOLD_MS], 500);
    assert_int_equal(image[PLIM_REG_MIN_BITS], 32);

    /* part of a 32-bit register */
    const uint16_t w3[4] = {1, 0x1234, 0x5678, 0};
    expect_rejected(s, PLIM_REG_OFFSET, 1, w3, 2, "offset high word alone");
    expect_rejected(s, PLIM_REG_OFFSET + 1u, 1, w3, 2, "offset low word alone");
    expect_rejected(s, PLIM_REG_UNIT, 2, w3, 2, "unit and the high word of offset");
    expect_rejected(s, PLIM_REG_OFFSET + 1u, 3, w3, 2, "offset low word and preset");
    expect_rejected(s, PLIM_REG_PRESET + 1u, 2, w3, 2, "preset low word and direction");
    /* not writable */
    expect_rejected(s, PLIM_REG_QUALITY, 1, w3, 2, "read-only quality");
    expect_rejected(s, PLIM_REG_MAX_AGE_MS, 2, w3, 2, "max_age_ms..reserved 124");
    expect_rejected(s, 124, 1, w3, 2, "reserved 124");
    expect_rejected(s, PLIM_REGMAP_SIZE - 1u, 1, w3, 2, "last address");
    expect_rejected(s, PLIM_REGMAP_SIZE, 1, w3, 2, "beyond the map");
    /* a whole 32-bit register is fine */
    assert_int_equal(write32(s, PLIM_REG_OFFSET, -100), 0);
    fill(s, image);
    assert_int_equal(i32_at(&image[PLIM_REG_OFFSET]), -100);
    assert_int_equal(write32(s, PLIM_REG_OFFSET, 1000000001), 3);
    free(s);
}

static void test_a_tape_the_firmware_does_not_hold_is_refused(void **state)
{
    (void)state;
    uint32_t poly;
    /* degree 20: a family of many IDs of which only ID 0 is held */
    assert_true(plim_seq_family_size(20) > 1u);
    assert_int_equal(plim_seq_poly(20, 0, &poly), PLIM_OK);
    assert_int_equal(plim_seq_poly(20, 1, &poly), PLIM_E_NOT_SHIPPED);
    /* degree 16: the whole family is held */
    assert_int_equal(plim_seq_poly(16, 1, &poly), PLIM_OK);

    plim_sensor_t *s = new_sensor(NULL);
    const uint16_t pair[2] = {20, 1};
    expect_rejected(s, PLIM_REG_TAPE_DEGREE, 2, pair, 3, "tape 20/1 in one write");
    /* tape_id 1 first (16/1 is held), then tape_degree 20 alone */
    assert_int_equal(write1(s, PLIM_REG_TAPE_ID, 1), 0);
    expect_rejected(s, PLIM_REG_TAPE_DEGREE, 1, pair, 3, "tape_degree 20 with tape_id 1");
    /* a degree whose ID space is smaller than the ID */
    const uint16_t pair7[2] = {7, 500};
    assert_true(plim_seq_family_size(7) <= 500u);
    expect_rejected(s, PLIM_REG_TAPE_DEGREE, 2, pair7, 3, "tape 7/500");
    /* a held pair goes through, and bumps the tape generation */
    plim_sensor_tape_t t0, t1;
    plim_sensor_tape(s, &t0);
    const uint16_t held[2] = {20, 0};
    char err[512] = "";
    assert_int_equal(plim_sensor_write(s, PLIM_REG_TAPE_DEGREE, 2, held, err, sizeof err), 0);
    plim_sensor_tape(s, &t1);
    assert_int_equal(t1.degree, 20);
    assert_int_equal(t1.id, 0);
    assert_true(t1.gen != t0.gen);
    free(s);
}

/* ------------------------------------------------------------ commands */

static void test_save_command(void **state)
{
    (void)state;
    uint16_t before[PLIM_REGMAP_SIZE], image[PLIM_REGMAP_SIZE];
    const uint16_t save = PLIM_COMMAND_SAVE;
    /* without a configuration file: 4, nothing changes */
    plim_sensor_t *s = new_sensor(NULL);
    assert_int_equal(write1(s, PLIM_REG_HOLD_MS, 500), 0);
    fill(s, before);
    assert_true(before[PLIM_REG_STATUS] & PLIM_STATUS_UNSAVED);
    expect_rejected(s, PLIM_REG_COMMAND, 1, &save, 4, "save without config_path");
    free(s);

    /* with one: saved, no longer unsaved, the file loads */
    char path[128], err[512] = "";
    path_of(path, sizeof path, "command.cfg");
    s = new_sensor(path);
    assert_int_equal(write1(s, PLIM_REG_HOLD_MS, 500), 0);
    assert_int_equal(write1(s, PLIM_REG_COMMAND, PLIM_COMMAND_SAVE), 0);
    fill(s, image);
    assert_false(image[PLIM_REG_STATUS] & PLIM_STATUS_UNSAVED);
    assert_int_equal(image[PLIM_REG_COMMAND], 0); /* reads 0 */
    plim_sensor_t *b = new_sensor(path);
    assert_int_equal(plim_sensor_load(b, err, sizeof err), 1);
    uint16_t ib[PLIM_REGMAP_SIZE];
    fill(b, ib);
    assert_memory_equal(ib, image, sizeof ib);
    free(b);

    /* a save that fails: 4, nothing changes (still unsaved) */
    char nowhere[160];
    snprintf(nowhere, sizeof nowhere, "%s/no/such/dir/x.cfg", dir);
    s->config_path = nowhere;
    s->last_save_ns = 0; /* as a second later: saves are at most one a second */
    assert_int_equal(write1(s, PLIM_REG_HOLD_MS, 600), 0);
    expect_rejected(s, PLIM_REG_COMMAND, 1, &save, 4, "save to a missing directory");
    fill(s, image);
    assert_true(image[PLIM_REG_STATUS] & PLIM_STATUS_UNSAVED);
    assert_int_equal(image[PLIM_REG_HOLD_MS], 600);
    /* the file on disk still has the last good save */
    b = new_sensor(path);
    assert_int_equal(plim_sensor_load(b, err, sizeof err), 1);
    fill(b, ib);
    assert_int_equal(ib[PLIM_REG_HOLD_MS], 500);
    free(b);
    free(s);

    /* an unknown command value: 3 */
    s = new_sensor(NULL);
    const uint16_t unknown = 0x1234;
    expect_rejected(s, PLIM_REG_COMMAND, 1, &unknown, 3, "unknown command");
    free(s);
}

static void test_defaults_command_restores_every_default(void **state)
{
    (void)state;
    uint16_t idef[PLIM_REGMAP_SIZE], image[PLIM_REGMAP_SIZE];
    plim_sensor_t *def = new_sensor(NULL);
    fill(def, idef);
    /* never saved: back to the defaults, and so not unsaved */
    plim_sensor_t *s = new_sensor(NULL);
    for (size_t i = 0; i < PLIM_REG_N_WRITABLE; i++) {
        const plim_reg_info_t *ri = &plim_reg_writable[i];
        char err[512];
        if (ri->readable)
            assert_int_equal(plim_sensor_set(s, ri->name, non_default_of(ri->name), err, sizeof err), 0);
    }
    fill(s, image);
    assert_memory_not_equal(image, idef, sizeof image);
    assert_int_equal(write1(s, PLIM_REG_COMMAND, PLIM_COMMAND_DEFAULTS), 0);
    fill(s, image);
    assert_memory_equal(image, idef, sizeof image);
    free(s);

    /* saved with other values: the defaults, now unsaved */
    char path[128], err[512] = "";
    path_of(path, sizeof path, "defaults.cfg");
    s = new_sensor(path);
    assert_int_equal(write1(s, PLIM_REG_UNIT, 3), 0);
    assert_int_equal(write32(s, PLIM_REG_OFFSET, 42), 0);
    assert_int_equal(plim_sensor_save(s, err, sizeof err), 0);
    assert_int_equal(write1(s, PLIM_REG_COMMAND, PLIM_COMMAND_DEFAULTS), 0);
    fill(s, image);
    assert_true(image[PLIM_REG_STATUS] & PLIM_STATUS_UNSAVED);
    image[PLIM_REG_STATUS] &= (uint16_t)~PLIM_STATUS_UNSAVED;
    assert_memory_equal(image, idef, sizeof image);
    free(s);
    free(def);
}

static plim_reading_t reading(int valid, int64_t tape_um)
{
    plim_reading_t r;
    memset(&r, 0, sizeof r);
    r.valid = (uint8_t)valid;
    r.position_nm = tape_um * 1000;
    r.quality_q16 = valid ? (97u << 16) / 100u : 0u;
    r.bits = 200;
    r.ppb_q16 = 5u << 16;
    r.seq = 7;
    r.status = valid ? PLIM_DET_OK : PLIM_DET_NOT_FOUND;
    return r;
}

/* exposed at 1 ms, in the registers 100 us later */
static void publish(plim_sensor_t *s, const plim_reading_t *r)
{
    plim_sensor_publish(s, r, 1000000u, 1100000u);
}

static void expect_position(plim_sensor_t *s, int32_t want, const char *what)
{
    uint16_t image[PLIM_REGMAP_SIZE];
    plim_sensor_fill(s, image, 2000000u);
    const int32_t got = i32_at(&image[PLIM_REG_POSITION]);
    if (got != want)
        print_error("%s: position %d, expected %d (offset %d)\n", what, got, want,
                    i32_at(&image[PLIM_REG_OFFSET]));
    assert_int_equal(got, want);
    assert_true(image[PLIM_REG_STATUS] & PLIM_STATUS_VALID);
}

static void test_preset_command(void **state)
{
    (void)state;
    const uint16_t preset = PLIM_COMMAND_PRESET;
    plim_sensor_t *s = new_sensor(NULL);
    assert_int_equal(write32(s, PLIM_REG_PRESET, 5000), 0);
    /* no reading yet */
    expect_rejected(s, PLIM_REG_COMMAND, 1, &preset, 4, "preset with no reading");
    /* the last frame not valid (even with a valid one before it) */
    plim_reading_t r = reading(0, 0);
    publish(s, &r);
    expect_rejected(s, PLIM_REG_COMMAND, 1, &preset, 4, "preset after an invalid frame");
    r = reading(1, 1234567);
    publish(s, &r);
    r = reading(0, 0);
    publish(s, &r);
    expect_rejected(s, PLIM_REG_COMMAND, 1, &preset, 4, "preset after valid then invalid");

    /* a valid reading: offset = preset - tape, the position reads the preset */
    r = reading(1, 1234567);
    publish(s, &r);
    expect_position(s, 1234567, "before preset");
    assert_int_equal(write1(s, PLIM_REG_COMMAND, PLIM_COMMAND_PRESET), 0);
    uint16_t image[PLIM_REGMAP_SIZE];
    fill(s, image);
    assert_int_equal(i32_at(&image[PLIM_REG_OFFSET]), 5000 - 1234567);
    assert_int_equal(i32_at(&image[PLIM_REG_PRESET]), 5000);
    assert_true(image[PLIM_REG_STATUS] & PLIM_STATUS_UNSAVED);
    expect_position(s, 5000, "preset 5000 um, unit 0.001 mm");
    /* preset is in um whatever the unit */
    assert_int_equal(write1(s, PLIM_REG_UNIT, PLIM_UNIT_0_01MM), 0);
    expect_position(s, 500, "preset 5000 um, unit 0.01 mm");
    assert_int_equal(write1(s, PLIM_REG_UNIT, PLIM_UNIT_1MM), 0);
    expect_position(s, 5, "preset 5000 um, unit 1 mm");

    /* direction inverted and a length correction, back in um */
    assert_int_equal(write1(s, PLIM_REG_UNIT, PLIM_UNIT_0_001MM), 0);
    assert_int_equal(write1(s, PLIM_REG_DIRECTION, PLIM_DIRECTION_INVERTED), 0);
    assert_int_equal(write1(s, PLIM_REG_LENGTH_PPM, 100), 0);
    assert_int_equal(write32(s, PLIM_REG_PRESET, -2000), 0);
    assert_int_equal(write1(s, PLIM_REG_COMMAND, PLIM_COMMAND_PRESET), 0);
    expect_position(s, -2000, "preset -2000 um, inverted, +100 ppm");
    /* the tape moves on by 10000 um: inverted, the position goes down by 10001
     * (-2000.46 - 10001.0 = -12001.46) */
    r = reading(1, 1244567);
    publish(s, &r);
    expect_position(s, -12001, "10000 um further, inverted, +100 ppm");

    /* an offset beyond its range is refused (3) and changes nothing */
    assert_int_equal(write1(s, PLIM_REG_DIRECTION, PLIM_DIRECTION_NORMAL), 0);
    assert_int_equal(write1(s, PLIM_REG_LENGTH_PPM, 0), 0);
    assert_int_equal(write32(s, PLIM_REG_PRESET, -999999999), 0);
    expect_rejected(s, PLIM_REG_COMMAND, 1, &preset, 3, "preset needing an offset out of range");
    free(s);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_save_then_load_gives_the_text_back),
        cmocka_unit_test(test_a_missing_file_is_missing),
        cmocka_unit_test(test_a_flipped_byte_is_corrupt),
        cmocka_unit_test(test_every_truncation_is_corrupt),
        cmocka_unit_test(test_a_file_without_its_crc_line_is_corrupt),
        cmocka_unit_test(test_an_over_long_file_is_corrupt),
        cmocka_unit_test(test_a_stale_tmp_file_does_not_affect_loading),
        cmocka_unit_test(test_a_save_that_cannot_complete_leaves_the_old_file),
        cmocka_unit_test(test_a_text_without_a_final_newline_is_refused_or_loads_back),
        cmocka_unit_test(test_sensor_save_and_load_round_trip_every_writable_register),
        cmocka_unit_test(test_a_good_file_with_a_bad_value_keeps_the_defaults),
        cmocka_unit_test(test_load_reports_missing_and_corrupt_files),
        cmocka_unit_test(test_a_write_is_all_or_nothing),
        cmocka_unit_test(test_a_tape_the_firmware_does_not_hold_is_refused),
        cmocka_unit_test(test_save_command),
        cmocka_unit_test(test_defaults_command_restores_every_default),
        cmocka_unit_test(test_preset_command),
    };
    return cmocka_run_group_tests_name("board_config", tests, make_dir, remove_dir);
}
