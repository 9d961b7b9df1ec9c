/*
 * test_board_mb.c - plim-sensor's Modbus RTU server (firmware/board/linux/
 * mb_server.c over sensor.c) on the wire, with cmocka.
 *
 * The server code runs for real: plim_mb_open() on the slave side of a pty
 * pair (19200 baud, 8N1, slave 1; a pty refuses PARENB when the other side
 * has it too, so no parity), plim_mb_serve() in a thread, and the test
 * talks to the master side.
 *
 * Checks:
 *  - every literal frame of tests/modbus_frames.txt (one cmocka test per
 *    frame, named after it), applied in order to a fresh sensor with the
 *    default configuration, no configuration file and a source that ended
 *    before its first frame: the request goes out in one write(), the
 *    reply must be those exact bytes (collected until 300 ms of silence,
 *    or 30 ms after the expected length to catch trailing bytes); '-'
 *    means nothing at all within 300 ms;
 *  - a frame split in two writes 20 ms apart, at every split point, gets
 *    the same reply as the whole frame (03, 08/00 and 43/14, the last two
 *    completed by mb_server.c itself);
 *  - a frame with one byte garbled (any byte after the address and the
 *    function code) gets no reply within 300 ms and adds exactly one to
 *    bad_crc; a good frame after them is answered;
 *  - a published reading read back over the wire (libmodbus as the client,
 *    which checks the reply's CRC): position 1234567 in 0.001 mm, status
 *    valid, quality 97, bits 200, errors 1, ppb 500, frame 42; after a 06
 *    write of unit 1 (0.01 mm) position 123457 (rounded); with direction
 *    inverted -1234567 (and -123457 in 0.01 mm).
 *
 * Every CRC comes from libmodbus: new request frames are built by
 * modbus_send_raw_request() on an RTU context writing into a socket pair,
 * or sent by a libmodbus RTU client context on the pty's master fd. No CRC
 * code here.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <errno.h>
#include <poll.h>
#include <pthread.h>
#include <pty.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cmocka.h>
#include <modbus.h>

#include "mb_server.h"
#include "plim_registers.h"
#include "sensor.h"
#include "source.h"

#ifndef PLIM_FRAMES
#define PLIM_FRAMES "tests/modbus_frames.txt"
#endif

#define MAX_FRAMES 128
#define MAX_BYTES 300
#define SILENCE_MS 300 /* no reply: nothing within this long */
#define TRAIL_MS 30    /* after the expected length: nothing more within this long */
#define SPLIT_US 20000 /* between the two halves of a split frame */

/* ------------------------------------------------------------ the frames file */

typedef struct frame {
    char name[64];
    char title[80]; /* the cmocka test's name */
    uint8_t req[MAX_BYTES];
    size_t req_len;
    int has_reply;
    uint8_t rep[MAX_BYTES];
    size_t rep_len;
    int lineno;
} frame_t;

static frame_t frames[MAX_FRAMES];
static int nframes;
static char frames_error[256];

static int hex_decode(const char *hex, uint8_t *out, size_t cap, size_t *len)
{
    const size_t n = strlen(hex);
    if (n == 0u || n % 2u != 0u || n / 2u > cap)
        return -1;
    for (size_t i = 0; i < n / 2u; i++) {
        unsigned v;
        char two[3] = {hex[2u * i], hex[2u * i + 1u], '\0'};
        char *end = NULL;
        v = (unsigned)strtoul(two, &end, 16);
        if (end != two + 2)
            return -1;
        out[i] = (uint8_t)v;
    }
    *len = n / 2u;
    return 0;
}

static int load_frames(void)
{
    FILE *f = fopen(PLIM_FRAMES, "r");
    if (!f) {
        snprintf(frames_error, sizeof frames_error, "%s: %s", PLIM_FRAMES, strerror(errno));
        return -1;
    }
    char line[1024];
    int lineno = 0;
    while (fgets(line, sizeof line, f)) {
        lineno++;
        char *p = line;
        while (*p == ' ' || *p == '\t')
            p++;
        if (*p == '#' || *p == '\n' || *p == '\0')
            continue;
        if (nframes == MAX_FRAMES) {
            snprintf(frames_error, sizeof frames_error, "%s: more than %d frames", PLIM_FRAMES,
                     MAX_FRAMES);
            fclose(f);
            return -1;
        }
        frame_t *fr = &frames[nframes];
        char req[700], arrow[8], rep[700], extra[8];
        const int got = sscanf(p, "%63s %699s %7s %699s %7s", fr->name, req, arrow, rep, extra);
        if (got != 4 || strcmp(arrow, "->") != 0 ||
            hex_decode(req, fr->req, sizeof fr->req, &fr->req_len) != 0 ||
            (strcmp(rep, "-") != 0 && hex_decode(rep, fr->rep, sizeof fr->rep, &fr->rep_len) != 0)) {
            snprintf(frames_error, sizeof frames_error,
                     "%s: line %d: expected NAME REQUEST_HEX -> REPLY_HEX|-", PLIM_FRAMES, lineno);
            fclose(f);
            return -1;
        }
        fr->has_reply = strcmp(rep, "-") != 0;
        fr->lineno = lineno;
        memcpy(fr->title, "frame ", 6);
        memcpy(fr->title + 6, fr->name, strlen(fr->name) + 1u); /* name: at most 63 bytes */
        nframes++;
    }
    fclose(f);
    return 0;
}

static void hex_of(const uint8_t *b, size_t n, char *out, size_t cap)
{
    size_t k = 0;
    if (n == 0u) {
        snprintf(out, cap, "(nothing)");
        return;
    }
    for (size_t i = 0; i < n && k + 3u < cap; i++)
        k += (size_t)snprintf(out + k, cap - k, "%02x", b[i]);
}

/* ------------------------------------------------------------ CRCs by libmodbus */

/* An RTU context that writes into a socket pair: modbus_send_raw_request()
 * appends libmodbus's CRC, and the frame is read back from the other end. */
typedef struct framer {
    modbus_t *ctx;
    int sv[2];
} framer_t;

static int framer_open(framer_t *fr)
{
    fr->sv[0] = fr->sv[1] = -1;
    fr->ctx = modbus_new_rtu("/dev/null", 19200, 'N', 8, 1);
    if (!fr->ctx || socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, fr->sv) != 0)
        return -1;
    modbus_set_socket(fr->ctx, fr->sv[0]);
    return 0;
}

static void framer_close(framer_t *fr)
{
    if (fr->ctx) {
        modbus_set_socket(fr->ctx, -1);
        modbus_free(fr->ctx);
    }
    for (int i = 0; i < 2; i++)
        if (fr->sv[i] >= 0)
            close(fr->sv[i]);
    fr->ctx = NULL;
}

/* Read exactly n bytes from fd, each within timeout_ms. 0 or -1. */
static int read_exact(int fd, uint8_t *buf, size_t n, int timeout_ms)
{
    size_t got = 0;
    while (got < n) {
        struct pollfd pf = {fd, POLLIN, 0};
        const int rc = poll(&pf, 1, timeout_ms);
        if (rc < 0 && errno == EINTR)
            continue;
        if (rc <= 0)
            return -1;
        const ssize_t r = read(fd, buf + got, n - got);
        if (r <= 0)
            return -1;
        got += (size_t)r;
    }
    return 0;
}

/* body (address, function, data) + libmodbus's CRC -> out; the frame length. */
static size_t frame_with_crc(framer_t *fr, const uint8_t *body, size_t n, uint8_t *out)
{
    assert_int_equal(modbus_send_raw_request(fr->ctx, body, (int)n), (int)n + 2);
    assert_int_equal(read_exact(fr->sv[1], out, n + 2u, 500), 0);
    assert_memory_equal(out, body, n);
    return n + 2u;
}

/* ------------------------------------------------------------ the rig */

typedef struct rig {
    int master, slave; /* openpty(); the server opens the slave by name */
    char path[128];
    plim_sensor_t *s;
    plim_mb_server_t *m;
    pthread_t th;
    int running;
    volatile sig_atomic_t stop;
    int serve_rc;
    char serve_err[256];
    framer_t fr;
    modbus_t *cli; /* libmodbus RTU client on the master fd */
} rig_t;

static void *serve_thread(void *arg)
{
    rig_t *r = arg;
    r->serve_rc = plim_mb_serve(r->m, r->s, &r->stop, r->serve_err, sizeof r->serve_err);
    return NULL;
}

static rig_t *rig_open(int source_ended)
{
    rig_t *r = calloc(1, sizeof *r);
    assert_non_null(r);
    r->s = malloc(sizeof *r->s);
    assert_non_null(r->s);
    assert_int_equal(openpty(&r->master, &r->slave, NULL, NULL, NULL), 0);
    assert_int_equal(ptsname_r(r->master, r->path, sizeof r->path), 0);
    plim_sensor_init(r->s);
    if (source_ended)
        plim_sensor_source_ended(r->s);
    plim_mb_options_t o;
    memset(&o, 0, sizeof o);
    o.port = r->path;
    o.baud = 19200;
    o.parity = 'N';
    o.stop = 1;
    o.slave = 1;
    char err[256] = "", bound[128] = "";
    r->m = plim_mb_open(&o, err, sizeof err, bound, sizeof bound);
    if (!r->m)
        print_error("plim_mb_open(%s): %s\n", r->path, err);
    assert_non_null(r->m);
    assert_string_equal(bound, r->path);
    assert_int_equal(pthread_create(&r->th, NULL, serve_thread, r), 0);
    r->running = 1;
    assert_int_equal(framer_open(&r->fr), 0);
    r->cli = modbus_new_rtu("/dev/null", 19200, 'N', 8, 1);
    assert_non_null(r->cli);
    assert_int_equal(modbus_set_slave(r->cli, 1), 0);
    modbus_set_socket(r->cli, r->master);
    return r;
}

static void rig_close(rig_t *r)
{
    if (!r)
        return;
    int serve_rc = 0;
    if (r->running) {
        r->stop = 1;
        pthread_join(r->th, NULL);
        serve_rc = r->serve_rc;
        if (serve_rc != 0)
            print_error("plim_mb_serve: %s\n", r->serve_err);
    }
    if (r->cli) {
        modbus_set_socket(r->cli, -1);
        modbus_free(r->cli);
    }
    framer_close(&r->fr);
    plim_mb_close(r->m);
    close(r->master);
    close(r->slave);
    free(r->s);
    free(r);
    /* the stop flag ends plim_mb_serve() with 0 */
    assert_int_equal(serve_rc, 0);
}

static int rig_setup(void **state)
{
    *state = rig_open(1);
    return 0;
}

static int rig_teardown(void **state)
{
    rig_close(*state);
    return 0;
}

/* Bytes waiting on the master side right now (read and dropped). */
static size_t drain(int fd)
{
    size_t n = 0;
    uint8_t b[256];
    for (;;) {
        struct pollfd pf = {fd, POLLIN, 0};
        if (poll(&pf, 1, 0) <= 0)
            return n;
        const ssize_t r = read(fd, b, sizeof b);
        if (r <= 0)
            return n;
        n += (size_t)r;
    }
}

/* Collect a reply: until SILENCE_MS without a byte, or TRAIL_MS once
 * `expect` bytes are in (expect 0: no reply expected). */
static size_t collect(int fd, uint8_t *buf, size_t cap, size_t expect)
{
    size_t got = 0;
    while (got < cap) {
        struct pollfd pf = {fd, POLLIN, 0};
        const int rc = poll(&pf, 1, expect > 0u && got >= expect ? TRAIL_MS : SILENCE_MS);
        if (rc < 0 && errno == EINTR)
            continue;
        if (rc <= 0)
            break;
        const ssize_t r = read(fd, buf + got, cap - got);
        if (r <= 0)
            break;
        got += (size_t)r;
    }
    return got;
}

static void send_all(int fd, const uint8_t *b, size_t n)
{
    assert_int_equal(write(fd, b, n), (ssize_t)n);
}

/* Send req in one write(); the reply. */
static size_t exchange(rig_t *r, const uint8_t *req, size_t n, uint8_t *rep, size_t cap,
                       size_t expect)
{
    send_all(r->master, req, n);
    return collect(r->master, rep, cap, expect);
}

static uint32_t u32_at(const uint16_t *w)
{
    return (uint32_t)w[0] << 16 | w[1];
}

static uint32_t bad_crc_count(rig_t *r)
{
    uint16_t image[PLIM_REGMAP_SIZE];
    plim_sensor_fill(r->s, image, plim_now_ns());
    return u32_at(&image[PLIM_REG_BAD_CRC]);
}

/* ------------------------------------------------------------ the literal frames */

static rig_t *frames_rig; /* the one sensor every frame is applied to, in order */

static int frames_setup(void **state)
{
    (void)state;
    if (nframes == 0)
        return 0;
    frames_rig = rig_open(1);
    return 0;
}

static int frames_teardown(void **state)
{
    (void)state;
    rig_t *r = frames_rig;
    frames_rig = NULL;
    rig_close(r);
    return 0;
}

static void test_frames_file_is_read(void **state)
{
    (void)state;
    if (frames_error[0])
        print_error("%s\n", frames_error);
    assert_string_equal(frames_error, "");
    assert_true(nframes >= 20);
}

static void test_frame(void **state)
{
    const frame_t *f = *state;
    rig_t *r = frames_rig;
    assert_non_null(r);
    char a[2 * MAX_BYTES + 16], b[2 * MAX_BYTES + 16], c[2 * MAX_BYTES + 16];
    const size_t stale = drain(r->master);
    if (stale) {
        print_error("frame %s (%s line %d): %zu bytes arrived after the previous frame's reply\n",
                    f->name, PLIM_FRAMES, f->lineno, stale);
        fail();
    }
    uint8_t rep[MAX_BYTES];
    const size_t n = exchange(r, f->req, f->req_len, rep, sizeof rep, f->has_reply ? f->rep_len : 0u);
    const size_t want = f->has_reply ? f->rep_len : 0u;
    if (n != want || memcmp(rep, f->rep, n) != 0) {
        hex_of(f->req, f->req_len, a, sizeof a);
        hex_of(f->rep, want, b, sizeof b);
        hex_of(rep, n, c, sizeof c);
        print_error("frame %s (%s line %d): sent %s, expected %s, got %s\n", f->name, PLIM_FRAMES,
                    f->lineno, a, b, c);
        fail();
    }
}

/* ------------------------------------------------------------ split, garbled */

/* A frame split in two writes SPLIT_US apart, at every split point, gets
 * the reply the whole frame gets. */
static void check_splits(rig_t *r, const char *what, const uint8_t *req, size_t n)
{
    uint8_t whole[MAX_BYTES], rep[MAX_BYTES];
    const size_t wn = exchange(r, req, n, whole, sizeof whole, 0u);
    if (wn == 0u)
        print_error("%s: the whole frame got no reply\n", what);
    assert_true(wn > 0u);
    assert_int_equal(whole[0], req[0]);
    assert_int_equal(whole[1], req[1]); /* not an exception */
    for (size_t k = 1; k < n; k++) {
        assert_int_equal(drain(r->master), 0);
        send_all(r->master, req, k);
        usleep(SPLIT_US);
        send_all(r->master, req + k, n - k);
        const size_t got = collect(r->master, rep, sizeof rep, wn);
        if (got != wn || memcmp(rep, whole, wn) != 0) {
            char a[2 * MAX_BYTES + 16], b[2 * MAX_BYTES + 16];
            hex_of(whole, wn, a, sizeof a);
            hex_of(rep, got, b, sizeof b);
            print_error("%s split after byte %zu of %zu: expected %s, got %s\n", what, k, n, a, b);
            fail();
        }
    }
}

static void test_a_frame_split_in_two_writes_20ms_apart_is_answered(void **state)
{
    rig_t *r = *state;
    uint8_t req[MAX_BYTES];
    /* 03: read the measurement block (framed by libmodbus) */
    const uint8_t rd[] = {0x01, 0x03, 0x00, 0x00, 0x00, 0x04};
    size_t n = frame_with_crc(&r->fr, rd, sizeof rd, req);
    check_splits(r, "03 read 0..3", req, n);
    /* the reply itself: no frame yet, source ended */
    uint8_t rep[MAX_BYTES], want[MAX_BYTES];
    const uint8_t body[] = {0x01, 0x03, 0x08, 0x80, 0x00, 0x00, 0x00,
                            0x00, PLIM_STATUS_SOURCE_ENDED, 0x00, 0x00};
    const size_t wl = frame_with_crc(&r->fr, body, sizeof body, want);
    assert_int_equal(exchange(r, req, n, rep, sizeof rep, wl), wl);
    assert_memory_equal(rep, want, wl);
    /* 08/00 echo and 43/14: completed by mb_server.c after libmodbus */
    const uint8_t echo[] = {0x01, 0x08, 0x00, 0x00, 0xA5, 0x5A};
    n = frame_with_crc(&r->fr, echo, sizeof echo, req);
    check_splits(r, "08/00 echo", req, n);
    assert_int_equal(exchange(r, req, n, rep, sizeof rep, n), n);
    assert_memory_equal(rep, req, n); /* the echo is the request */
    const uint8_t devid[] = {0x01, 0x2B, 0x0E, 0x01, 0x00};
    n = frame_with_crc(&r->fr, devid, sizeof devid, req);
    check_splits(r, "43/14 device id", req, n);
}

static void test_a_garbled_frame_gets_no_reply_and_counts_bad_crc(void **state)
{
    rig_t *r = *state;
    assert_int_equal(bad_crc_count(r), 0);
    const uint8_t rd[] = {0x01, 0x03, 0x00, 0x00, 0x00, 0x04};
    const uint8_t echo[] = {0x01, 0x08, 0x00, 0x00, 0x12, 0x34};
    const uint8_t devid[] = {0x01, 0x2B, 0x0E, 0x01, 0x00};
    const struct {
        const char *what;
        const uint8_t *body;
        size_t n;
    } cases[] = {{"03 read", rd, sizeof rd}, {"08/00 echo", echo, sizeof echo},
                 {"43/14 device id", devid, sizeof devid}};
    uint32_t expect = 0;
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        uint8_t good[MAX_BYTES], bad[MAX_BYTES], rep[MAX_BYTES];
        const size_t n = frame_with_crc(&r->fr, cases[c].body, cases[c].n, good);
        /* every byte after the address and the function code, CRC included */
        for (size_t i = 2; i < n; i++) {
            memcpy(bad, good, n);
            bad[i] ^= 0x10;
            const size_t got = exchange(r, bad, n, rep, sizeof rep, 0u);
            if (got) {
                char a[2 * MAX_BYTES + 16], b[2 * MAX_BYTES + 16];
                hex_of(bad, n, a, sizeof a);
                hex_of(rep, got, b, sizeof b);
                print_error("%s with byte %zu garbled (%s) was answered: %s\n", cases[c].what, i,
                            a, b);
                fail();
            }
            expect++;
            const uint32_t counted = bad_crc_count(r);
            if (counted != expect)
                print_error("%s with byte %zu garbled: bad_crc %u, expected %u\n",
                            cases[c].what, i, counted, expect);
            assert_int_equal(counted, expect);
        }
        /* and the good frame right after is answered */
        const size_t got = exchange(r, good, n, rep, sizeof rep, 0u);
        if (got == 0u)
            print_error("%s: no reply to the good frame after the garbled ones\n", cases[c].what);
        assert_true(got > 0u);
        assert_int_equal(rep[1], good[1]);
    }
    /* bad_crc over the wire too (register 24, 2 words, high first) */
    uint16_t w[2];
    assert_int_equal(modbus_read_registers(r->cli, PLIM_REG_BAD_CRC, 2, w), 2);
    assert_int_equal(u32_at(w), expect);
}

/* ------------------------------------------------------------ a reading */

static void read_block(rig_t *r, uint16_t *w)
{
    if (modbus_read_registers(r->cli, 0, 32, w) != 32) {
        print_error("read 0..31: %s\n", modbus_strerror(errno));
        fail();
    }
}

static int32_t i32_at(const uint16_t *w)
{
    return (int32_t)u32_at(w);
}

static void write_reg(rig_t *r, uint16_t addr, uint16_t v)
{
    if (modbus_write_register(r->cli, addr, v) != 1) {
        print_error("06 write %u = %u: %s\n", addr, v, modbus_strerror(errno));
        fail();
    }
}

static void test_a_published_reading_reads_back_over_the_wire(void **state)
{
    rig_t *r = *state;
    plim_reading_t rd;
    memset(&rd, 0, sizeof rd);
    rd.valid = 1;
    rd.tape_um = 1234567.0;
    rd.quality = 97;
    rd.bits = 200;
    rd.errors = 1;
    rd.ppb = 5.0;
    rd.seq = 42;
    rd.exposure_end_ns = plim_now_ns();
    rd.published_ns = rd.exposure_end_ns + 150000u; /* 150 us */
    plim_sensor_publish(r->s, &rd);

    uint16_t w[32], in[32];
    read_block(r, w);
    assert_int_equal(i32_at(&w[PLIM_REG_POSITION]), 1234567);
    assert_true(w[PLIM_REG_STATUS] & PLIM_STATUS_VALID);
    assert_false(w[PLIM_REG_STATUS] & (PLIM_STATUS_HELD | PLIM_STATUS_INVERTED | PLIM_STATUS_UNSAVED));
    assert_int_equal(w[PLIM_REG_QUALITY], 97);
    assert_int_equal(w[PLIM_REG_BITS], 200);
    assert_int_equal(w[PLIM_REG_ERRORS], 1);
    assert_int_equal(w[PLIM_REG_PPB], 500);
    assert_int_equal(u32_at(&w[PLIM_REG_FRAME]), 42);
    assert_int_equal(w[PLIM_REG_ERROR_CODE], PLIM_ERROR_CODE_OK);
    assert_int_equal(w[PLIM_REG_LATENCY], 150);
    assert_int_equal(u32_at(&w[PLIM_REG_FRAMES]), 1);
    assert_int_equal(u32_at(&w[PLIM_REG_VALID_FRAMES]), 1);
    assert_int_equal(i32_at(&w[PLIM_REG_TAPE_UM]), 1234567);
    /* function 04 reads the same block */
    if (modbus_read_input_registers(r->cli, 0, 7, in) != 7) {
        print_error("04 read 0..6: %s\n", modbus_strerror(errno));
        fail();
    }
    assert_memory_equal(in, w, 7 * sizeof in[0]);

    /* unit 1 = 0.01 mm, by a 06 frame: 12345.67 -> 123457 */
    write_reg(r, PLIM_REG_UNIT, PLIM_UNIT_0_01MM);
    read_block(r, w);
    assert_int_equal(i32_at(&w[PLIM_REG_POSITION]), 123457);
    assert_true(w[PLIM_REG_STATUS] & PLIM_STATUS_UNSAVED);
    assert_int_equal(i32_at(&w[PLIM_REG_TAPE_UM]), 1234567); /* raw, unscaled */

    /* direction inverted, back in 0.001 mm */
    write_reg(r, PLIM_REG_UNIT, PLIM_UNIT_0_001MM);
    write_reg(r, PLIM_REG_DIRECTION, PLIM_DIRECTION_INVERTED);
    read_block(r, w);
    assert_int_equal(i32_at(&w[PLIM_REG_POSITION]), -1234567);
    assert_true(w[PLIM_REG_STATUS] & PLIM_STATUS_VALID);
    assert_true(w[PLIM_REG_STATUS] & PLIM_STATUS_INVERTED);
    assert_int_equal(i32_at(&w[PLIM_REG_TAPE_UM]), 1234567);
    /* inverted in 0.01 mm: -12345.67 -> -123457 */
    write_reg(r, PLIM_REG_UNIT, PLIM_UNIT_0_01MM);
    read_block(r, w);
    assert_int_equal(i32_at(&w[PLIM_REG_POSITION]), -123457);
}

/* ------------------------------------------------------------ main */

int main(void)
{
    if (load_frames() != 0)
        nframes = 0;
    static struct CMUnitTest tests[MAX_FRAMES + 4];
    size_t n = 0;
    tests[n++] = (struct CMUnitTest)cmocka_unit_test(test_frames_file_is_read);
    for (int i = 0; i < nframes; i++) {
        tests[n].name = frames[i].title;
        tests[n].test_func = test_frame;
        tests[n].setup_func = NULL;
        tests[n].teardown_func = NULL;
        tests[n].initial_state = &frames[i];
        n++;
    }
    tests[n++] = (struct CMUnitTest)cmocka_unit_test_setup_teardown(
        test_a_frame_split_in_two_writes_20ms_apart_is_answered, rig_setup, rig_teardown);
    tests[n++] = (struct CMUnitTest)cmocka_unit_test_setup_teardown(
        test_a_garbled_frame_gets_no_reply_and_counts_bad_crc, rig_setup, rig_teardown);
    tests[n++] = (struct CMUnitTest)cmocka_unit_test_setup_teardown(
        test_a_published_reading_reads_back_over_the_wire, rig_setup, rig_teardown);
    return _cmocka_run_group_tests("board_mb", tests, n, frames_setup, frames_teardown);
}
