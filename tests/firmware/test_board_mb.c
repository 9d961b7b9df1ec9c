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
 *  - framing by silent intervals: a frame split by a 20 ms silence at
 *    19200 baud is two partial frames, dropped and counted, at every split
 *    point; a 20 ms gap inside a frame at 1200 baud (over t1.5) drops it
 *    (each pause starts once the server has read the bytes before it; a
 *    split frame answered is tried twice more: a loaded machine can hand
 *    both halves to the server at once);
 *    200 ms of --rtu-slack-us keeps such a frame whole; after line noise
 *    (a stray byte, ten random bytes, a request for another slave, a
 *    truncated request) and 5 ms of quiet, every poll is answered;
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
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cmocka.h>
#include <modbus.h>

#include "libmodbus_crc.h"
#include "mb_server.h"
#include "plim_registers.h"
#include "sensor.h"
#include "sensor_port.h"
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
    lmb_crc_t fr;
    modbus_t *cli; /* libmodbus RTU client on the master fd */
} rig_t;

static void *serve_thread(void *arg)
{
    rig_t *r = arg;
    r->serve_rc = plim_mb_serve(r->m, r->s, &r->stop, r->serve_err, sizeof r->serve_err);
    return NULL;
}

/* A sensor on a pty at baud 8N1, slave 1, with RTU slack slack_us. */
static rig_t *rig_open_at(int source_ended, int baud, int slack_us)
{
    rig_t *r = calloc(1, sizeof *r);
    assert_non_null(r);
    r->s = malloc(sizeof *r->s);
    assert_non_null(r->s);
    assert_int_equal(openpty(&r->master, &r->slave, NULL, NULL, NULL), 0);
    assert_int_equal(ptsname_r(r->master, r->path, sizeof r->path), 0);
    plim_sensor_init(r->s, &plim_sensor_posix);
    if (source_ended)
        plim_sensor_source_ended(r->s);
    plim_mb_options_t o;
    memset(&o, 0, sizeof o);
    o.port = r->path;
    o.baud = baud;
    o.rtu_slack_us = slack_us;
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
    assert_int_equal(lmb_crc_open(&r->fr), 0);
    r->cli = modbus_new_rtu("/dev/null", 19200, 'N', 8, 1);
    assert_non_null(r->cli);
    assert_int_equal(modbus_set_slave(r->cli, 1), 0);
    modbus_set_socket(r->cli, r->master);
    return r;
}

static rig_t *rig_open(int source_ended)
{
    return rig_open_at(source_ended, 19200, 0);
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
    lmb_crc_close(&r->fr);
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

/* Wait until the server has read every byte that reached the slave side
 * (its input queue empty), 5 s at most, so that a pause starting then is
 * a pause between the server's reads too, however late a loaded machine
 * runs the server's thread. */
static void wait_read(rig_t *r)
{
    for (int i = 0; i < 5000; i++) {
        int queued = 0;
        assert_int_equal(ioctl(r->slave, FIONREAD, &queued), 0);
        if (queued == 0)
            return;
        usleep(1000);
    }
    print_error("the server left bytes unread for 5 s\n");
    fail();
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

static uint32_t counter(rig_t *r, uint16_t reg)
{
    uint16_t image[PLIM_REGMAP_SIZE];
    plim_sensor_fill(r->s, image, plim_now_ns());
    return u32_at(&image[reg]);
}

static uint32_t bad_crc_count(rig_t *r)
{
    return counter(r, PLIM_REG_BAD_CRC);
}

/* Frames dropped for their CRC or their framing. */
static uint32_t dropped_count(rig_t *r)
{
    return counter(r, PLIM_REG_BAD_CRC) + counter(r, PLIM_REG_FRAMING_ERRORS);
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

/* ------------------------------------------------------------ framing, garbled */

static void hex_fail(const char *what, const uint8_t *req, size_t n, const uint8_t *rep, size_t got)
{
    char a[2 * MAX_BYTES + 16], b[2 * MAX_BYTES + 16];
    hex_of(req, n, a, sizeof a);
    hex_of(rep, got, b, sizeof b);
    print_error("%s: sent %s, got %s\n", what, a, b);
    fail();
}

/* req gets a reply from slave 1 with its own function code. */
static void check_answered(rig_t *r, const char *what, const uint8_t *req, size_t n)
{
    uint8_t rep[MAX_BYTES];
    const size_t got = exchange(r, req, n, rep, sizeof rep, 0u);
    if (got < 5u || rep[0] != req[0] || rep[1] != req[1])
        hex_fail(what, req, n, rep, got);
}

/* req in two writes, its first k bytes and then the rest, SPLIT_US apart;
 * what came back (nothing, for a split frame). A pty hands the bytes to
 * the slave side through a kernel worker, which a loaded machine can run
 * so late that the server reads both halves at once, as one frame: then
 * up to 2 more tries, so that only a server that ignores the silence is
 * answered every time. *before: the frames dropped before the last try. */
static size_t send_split(rig_t *r, const uint8_t *req, size_t n, size_t k, uint8_t *rep,
                         size_t cap, uint32_t *before)
{
    size_t got = 0;
    for (int tries = 0; tries < 3; tries++) {
        assert_int_equal(drain(r->master), 0);
        *before = dropped_count(r);
        send_all(r->master, req, k);
        wait_read(r);
        usleep(SPLIT_US);
        send_all(r->master, req + k, n - k);
        got = collect(r->master, rep, cap, 0u);
        if (!got)
            break;
    }
    return got;
}

/* At 19200 baud a 20 ms pause is a silence (t3.5 = 1823 us at 8N1): a
 * frame split by it is two partial frames, both dropped and counted, at
 * every split point; the whole frame after them is answered. */
static void test_a_frame_split_by_a_silence_is_dropped_and_the_next_is_answered(void **state)
{
    rig_t *r = *state;
    uint8_t req[MAX_BYTES], rep[MAX_BYTES];
    const uint8_t rd[] = {0x01, 0x03, 0x00, 0x00, 0x00, 0x04};
    const uint8_t echo[] = {0x01, 0x08, 0x00, 0x00, 0xA5, 0x5A};
    const uint8_t devid[] = {0x01, 0x2B, 0x0E, 0x01, 0x00};
    const struct {
        const char *what;
        const uint8_t *body;
        size_t n;
    } cases[] = {{"03 read 0..3", rd, sizeof rd}, {"08/00 echo", echo, sizeof echo},
                 {"43/14 device id", devid, sizeof devid}};
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        const size_t n = frame_with_crc(&r->fr, cases[c].body, cases[c].n, req);
        check_answered(r, cases[c].what, req, n);
        for (size_t k = 1; k < n; k++) {
            uint32_t before = 0;
            const size_t got = send_split(r, req, n, k, rep, sizeof rep, &before);
            if (got) {
                print_error("%s split after byte %zu of %zu was answered\n", cases[c].what, k, n);
                hex_fail(cases[c].what, req, n, rep, got);
            }
            assert_int_equal(dropped_count(r), before + 2u);
        }
        check_answered(r, cases[c].what, req, n);
    }
}

/* At 1200 baud 8N1, t1.5 = 12.5 ms and t3.5 = 29.2 ms: a 20 ms pause
 * inside a request breaks it (dropped, counted); the request sent whole
 * is answered. (A pause that the machine stretches past t3.5 splits it
 * in two partial frames instead: dropped too.) */
static void test_a_gap_over_t15_inside_a_frame_drops_it(void **state)
{
    (void)state;
    rig_t *r = rig_open_at(1, 1200, 0);
    uint8_t req[MAX_BYTES], rep[MAX_BYTES];
    const uint8_t rd[] = {0x01, 0x03, 0x00, 0x00, 0x00, 0x04};
    const size_t n = frame_with_crc(&r->fr, rd, sizeof rd, req);
    check_answered(r, "03 at 1200 baud", req, n);
    uint32_t before = 0;
    const size_t got = send_split(r, req, n, 4u, rep, sizeof rep, &before);
    if (got)
        hex_fail("03 with a 20 ms gap inside at 1200 baud", req, n, rep, got);
    assert_true(counter(r, PLIM_REG_FRAMING_ERRORS) >= 1u);
    check_answered(r, "03 at 1200 baud after the broken one", req, n);
    rig_close(r);
}

/* --rtu-slack-us widens t1.5 and t3.5 for a port that delivers late: with
 * 200 ms of slack, a request split by 20 ms is one frame. */
static void test_slack_keeps_a_late_delivered_frame_whole(void **state)
{
    (void)state;
    rig_t *r = rig_open_at(1, 19200, 200000);
    uint8_t req[MAX_BYTES], whole[MAX_BYTES], rep[MAX_BYTES];
    const uint8_t rd[] = {0x01, 0x03, 0x00, 0x00, 0x00, 0x04};
    const size_t n = frame_with_crc(&r->fr, rd, sizeof rd, req);
    const size_t wn = exchange(r, req, n, whole, sizeof whole, 0u);
    assert_true(wn > 0u);
    for (size_t k = 1; k < n; k++) {
        send_all(r->master, req, k);
        usleep(SPLIT_US);
        send_all(r->master, req + k, n - k);
        const size_t got = collect(r->master, rep, sizeof rep, wn);
        if (got != wn || memcmp(rep, whole, wn) != 0)
            hex_fail("03 split by 20 ms with 200 ms of slack", req, n, rep, got);
    }
    assert_int_equal(dropped_count(r), 0);
    rig_close(r);
}

/* Line noise costs at most the poll it touches: after each burst (one
 * stray byte, ten random bytes, a request for another slave, a truncated
 * request) and 5 ms of quiet, of ten polls in a row all but the first are
 * answered (the first too, unless the machine held the sensor back so long
 * that it read the burst and the poll as one run of bytes). */
static void test_line_noise_costs_at_most_the_poll_it_touches(void **state)
{
    rig_t *r = *state;
    uint8_t req[MAX_BYTES], other[MAX_BYTES];
    const uint8_t rd[] = {0x01, 0x03, 0x00, 0x00, 0x00, 0x04};
    const uint8_t rd2[] = {0x02, 0x03, 0x00, 0x00, 0x00, 0x04};
    const size_t n = frame_with_crc(&r->fr, rd, sizeof rd, req);
    const size_t n2 = frame_with_crc(&r->fr, rd2, sizeof rd2, other);
    const uint8_t stray[] = {0x05};
    const uint8_t random10[] = {0x9e, 0x37, 0x79, 0xb9, 0x7f, 0x4a, 0x7c, 0x15, 0xf3, 0x9c};
    const struct {
        const char *what;
        const uint8_t *b;
        size_t n;
    } bursts[] = {{"one stray byte", stray, sizeof stray},
                  {"ten random bytes", random10, sizeof random10},
                  {"a request for slave 2", other, n2},
                  {"a truncated request", req, n - 3u}};
    for (size_t i = 0; i < sizeof bursts / sizeof bursts[0]; i++) {
        send_all(r->master, bursts[i].b, bursts[i].n);
        usleep(5000);
        for (int poll_no = 0; poll_no < 10; poll_no++) {
            uint8_t rep[MAX_BYTES];
            const size_t got = exchange(r, req, n, rep, sizeof rep, 13u);
            if ((got != 13u || rep[0] != 1u || rep[1] != 3u) && poll_no > 0) {
                print_error("after %s: poll %d got %zu bytes\n", bursts[i].what, poll_no, got);
                fail();
            }
        }
    }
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
    rd.position_nm = 1234567000;
    rd.quality_q16 = (97u << 16) / 100u;
    rd.bits = 200;
    rd.errors = 1;
    rd.ppb_q16 = 5u << 16;
    rd.seq = 42;
    const uint64_t exposed = plim_now_ns();
    plim_sensor_publish(r->s, &rd, exposed, exposed + 150000u); /* in the registers 150 us later */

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
    static struct CMUnitTest tests[MAX_FRAMES + 8];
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
        test_a_frame_split_by_a_silence_is_dropped_and_the_next_is_answered, rig_setup,
        rig_teardown);
    tests[n++] = (struct CMUnitTest)cmocka_unit_test(test_a_gap_over_t15_inside_a_frame_drops_it);
    tests[n++] = (struct CMUnitTest)cmocka_unit_test(test_slack_keeps_a_late_delivered_frame_whole);
    tests[n++] = (struct CMUnitTest)cmocka_unit_test_setup_teardown(
        test_line_noise_costs_at_most_the_poll_it_touches, rig_setup, rig_teardown);
    tests[n++] = (struct CMUnitTest)cmocka_unit_test_setup_teardown(
        test_a_garbled_frame_gets_no_reply_and_counts_bad_crc, rig_setup, rig_teardown);
    tests[n++] = (struct CMUnitTest)cmocka_unit_test_setup_teardown(
        test_a_published_reading_reads_back_over_the_wire, rig_setup, rig_teardown);
    return _cmocka_run_group_tests("board_mb", tests, n, frames_setup, frames_teardown);
}
