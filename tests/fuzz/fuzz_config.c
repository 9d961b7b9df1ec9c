/*
 * fuzz_config.c - libFuzzer target: the sensor's configuration file
 * (firmware/device/config_store.c: plim_cfg_load_ops, plim_cfg_save_ops) and
 * its interpretation (sensor.c: plim_sensor_load, plim_sensor_save).
 *
 * Input: [flags][cap][file bytes...]
 *   flags bit 0: close the bytes with a correct "crc32=%08lx\n" line
 *                (zlib's crc32 of the bytes; the harness's way past the
 *                check, so that the name=value parser is reached)
 *         bit 1: put the standard header line first (before the CRC)
 *         bit 2: no file at all (must load as missing)
 *         bit 3: also plim_cfg_save() the bytes as a text, then load it
 *   cap: plim_cfg_load()'s buffer is cap + 1 bytes (1..256), or
 *        PLIM_CFG_MAX_TEXT + 1 (as plim_sensor_load uses) when cap is 0
 * The file lives in a private temporary directory (tmpfs when there is
 * one).
 *
 * Properties checked (config_store.h, sensor.h):
 *  - plim_cfg_load returns LOADED, MISSING or CORRUPT; MISSING only when
 *    there is no file; CORRUPT with a message; LOADED text is a
 *    NUL-terminated string shorter than the buffer, holding no line that
 *    starts with "crc32=";
 *  - what loads is exactly the bytes before a "crc32=<hex>" line whose
 *    value is their zlib crc32 (less the header line): nothing unchecked
 *    loads; and that line ends the file, in the canonical 8-digit
 *    form plim_cfg_save writes;
 *  - plim_sensor_load: 1 loaded, every configuration register within its
 *    range, the tape held, and a save of it loads back to the very same
 *    registers; 0 or -1: config_lost set and every register left at its
 *    default (even those the lines before a bad one named);
 *  - plim_cfg_save of a text either fails with a message or loads back
 *    as the same text (a final newline added when there was none).
 */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <zlib.h>

#include "config_store.h"
#include "fuzz_common.h"
#include "plim/seq.h"
#include "plim_registers.h"
#include "fuzz_registers.h"
#include "sensor.h"
#include "sensor_port.h"

/* the store through its POSIX port, as the sensor uses it */
static int plim_cfg_save(const char *path, const char *text, char *err, size_t errlen)
{
    return plim_cfg_save_ops(&plim_store_posix, path, text, err, errlen);
}

static int plim_cfg_load(const char *path, char *text, size_t cap, char *err, size_t errlen)
{
    return plim_cfg_load_ops(&plim_store_posix, path, text, cap, err, errlen);
}

#define HEADER "# plim-sensor configuration (name=value; the crc32 line checks the rest)\n"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static char dir[96], path[160];
static plim_sensor_t defaults;

static void cleanup(void)
{
    char tmp[200];
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    unlink(tmp);
    unlink(path);
    rmdir(dir);
}

static void setup(void)
{
    const char *base = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
    snprintf(dir, sizeof dir, "%s/plim-fuzz-config-XXXXXX", base);
    if (!mkdtemp(dir))
        abort();
    snprintf(path, sizeof path, "%s/plim-sensor.conf", dir);
    atexit(cleanup);
    plim_sensor_init(&defaults, &plim_sensor_posix);
}

static void write_file(const uint8_t *b, size_t n, int header, int crc)
{
    FILE *f = fopen(path, "wb");
    if (!f)
        abort();
    unsigned long c = crc32(0L, Z_NULL, 0);
    if (header) {
        c = crc32(c, (const Bytef *)HEADER, (uInt)(sizeof HEADER - 1u));
        fwrite(HEADER, 1, sizeof HEADER - 1u, f);
    }
    c = crc32(c, (const Bytef *)b, (uInt)n);
    if (n)
        fwrite(b, 1, n, f);
    if (crc)
        fprintf(f, "crc32=%08lx\n", c);
    if (fclose(f) != 0)
        abort();
}

static uint8_t file_buf[2u * PLIM_CFG_MAX_TEXT + 512u];

static size_t read_file(void)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return 0;
    const size_t n = fread(file_buf, 1, sizeof file_buf, f);
    fclose(f);
    return n;
}

/* What loading promises (config_store.h): the text handed back is exactly
 * the bytes before a line "crc32=<hex>" of the file (less the header
 * line), and zlib's crc32 of those bytes is <hex>. */
static int text_is_crc_checked(const char *text)
{
    const size_t n = read_file();
    for (size_t p = 0; p + 6u <= n; p++) {
        if ((p > 0u && file_buf[p - 1u] != '\n') || memcmp(file_buf + p, "crc32=", 6) != 0)
            continue;
        /* the value as the loader reads it (sscanf's leniency included):
         * what matters here is that the bytes before it match it */
        char line[32];
        const size_t k = n - p < sizeof line - 1u ? n - p : sizeof line - 1u;
        memcpy(line, file_buf + p, k);
        line[k] = '\0';
        unsigned long want = 0;
        if (sscanf(line, "crc32=%8lx", &want) != 1 || crc32(0L, file_buf, (uInt)p) != want)
            continue;
        size_t off = 0;
        if (p >= sizeof HEADER - 1u && memcmp(file_buf, HEADER, sizeof HEADER - 1u) == 0)
            off = sizeof HEADER - 1u;
        if (strlen(text) == p - off && memcmp(text, file_buf + off, p - off) == 0)
            return 1;
    }
    return 0;
}

static long hex8(const uint8_t *p, size_t n)
{
    unsigned long v = 0;
    if (n == 0u || n > 8u)
        return -1;
    for (size_t i = 0; i < n; i++) {
        const int c = p[i];
        const int d = c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10
                    : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
        if (d < 0)
            return -1;
        v = v * 16u + (unsigned long)d;
    }
    return (long)v;
}

/* The stricter reading of the format (config_store.c's comment and what
 * plim_cfg_save writes): the file ends with "crc32=" and exactly 8 hex
 * digits and a newline, and nothing follows. */
static int file_ends_with_crc_line(void)
{
    const size_t n = read_file();
    if (n < 15u || file_buf[n - 1u] != '\n' || memcmp(file_buf + n - 15u, "crc32=", 6) != 0)
        return 0;
    if (n > 15u && file_buf[n - 16u] != '\n')
        return 0;
    const long want = hex8(file_buf + n - 9u, 8u);
    return want >= 0 && crc32(0L, file_buf, (uInt)(n - 15u)) == (unsigned long)want;
}

/* A line of text that starts with "crc32=". */
static int has_crc_line(const char *t)
{
    for (const char *l = t; l; l = strchr(l, '\n') ? strchr(l, '\n') + 1 : NULL)
        if (strncmp(l, "crc32=", 6) == 0)
            return 1;
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (!path[0])
        setup();
    fuzz_reader_t r = {data, size};
    const uint8_t flags = fuzz_u8(&r), capb = fuzz_u8(&r);
    size_t n = 0;
    uint8_t *body = fuzz_take(&r, r.left, &n);
    const int missing = (flags & 4u) != 0u;
    unlink(path);
    if (!missing)
        write_file(body, n, flags & 2u, flags & 1u);

    /* the file layer */
    const size_t cap = capb ? (size_t)capb + 1u : PLIM_CFG_MAX_TEXT + 1u;
    char *text = malloc(cap);
    if (!text)
        abort();
    char err[512] = "";
    const int rc = plim_cfg_load(path, text, cap, err, sizeof err);
    FUZZ_CHECK(rc == PLIM_CFG_LOADED || rc == PLIM_CFG_MISSING || rc == PLIM_CFG_CORRUPT);
    FUZZ_CHECK((rc == PLIM_CFG_MISSING) == missing);
    if (rc == PLIM_CFG_CORRUPT)
        FUZZ_CHECK(err[0] != '\0');
    if (rc == PLIM_CFG_LOADED) {
        FUZZ_CHECK(memchr(text, '\0', cap) != NULL);
        FUZZ_CHECK(!has_crc_line(text));
        FUZZ_CHECK(text_is_crc_checked(text));
        /* the file ends with "crc32=", exactly 8 hex digits and a newline
         * (a finding of the first fuzzing, fixed in config_store.c) */
        FUZZ_CHECK(file_ends_with_crc_line());
    }
    free(text);

    /* the sensor's reading of it */
    plim_sensor_t s;
    plim_sensor_init(&s, &plim_sensor_posix);
    s.config_path = path;
    const int lrc = plim_sensor_load(&s, err, sizeof err);
    FUZZ_CHECK(lrc == 1 || lrc == 0 || lrc == -1);
    if (capb == 0u) { /* the same buffer size as plim_sensor_load's */
        FUZZ_CHECK((lrc == 0) == (rc == PLIM_CFG_MISSING));
        if (rc == PLIM_CFG_CORRUPT)
            FUZZ_CHECK(lrc == -1);
    }
    if (lrc == 1) {
        FUZZ_CHECK(!s.config_lost);
        fuzz_check_registers(s.cfg);
        /* save, load again: the same registers */
        FUZZ_CHECK(plim_sensor_save(&s, err, sizeof err) == 0);
        plim_sensor_t t;
        plim_sensor_init(&t, &plim_sensor_posix);
        t.config_path = path;
        FUZZ_CHECK(plim_sensor_load(&t, err, sizeof err) == 1);
        FUZZ_CHECK(memcmp(s.cfg, t.cfg, sizeof s.cfg) == 0);
    } else {
        FUZZ_CHECK(s.config_lost);
        FUZZ_CHECK(memcmp(s.cfg, defaults.cfg, sizeof s.cfg) == 0);
        FUZZ_CHECK(err[0] != '\0');
    }

    /* save any text: refused, or it loads back */
    if (flags & 8u) {
        char *t = malloc(n + 1u);
        if (!t)
            abort();
        memcpy(t, body, n);
        t[n] = '\0';
        const size_t len = strlen(t);
        err[0] = '\0';
        if (plim_cfg_save(path, t, err, sizeof err) == 0) {
            static char back[PLIM_CFG_MAX_TEXT + 2u];
            FUZZ_CHECK(plim_cfg_load(path, back, sizeof back, err, sizeof err) ==
                       PLIM_CFG_LOADED);
            const int nl = len == 0u || t[len - 1u] == '\n';
            FUZZ_CHECK(strlen(back) == len + (nl ? 0u : 1u));
            FUZZ_CHECK(memcmp(back, t, len) == 0);
        } else {
            FUZZ_CHECK(err[0] != '\0');
        }
        free(t);
    }
    free(body);
    return 0;
}
