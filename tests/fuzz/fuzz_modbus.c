/*
 * fuzz_modbus.c - libFuzzer target: plim-sensor's Modbus request handling
 * (firmware/board/linux/mb_server.c over sensor.c) and plim_sensor_write().
 *
 * mb_server.c is compiled into this file (#include below), so that the
 * harness reaches the server's context and its static helpers; every other
 * board object is linked as built. Two servers are opened once with
 * plim_mb_open(): TCP on 127.0.0.1:0 and RTU (slave 1, 19200 8N1) on the
 * slave side of a pty from openpty(). TCP replies go, as in the server,
 * into its capture socket and a client's output buffer, read there. For
 * each RTU frame the server's libmodbus context is pointed
 * (modbus_set_socket) at one end of a fresh socket pair, the server code
 * runs, and whatever it replied is read back from the other end. Each
 * input starts from a fresh sensor state
 * (plim_sensor_init, a configuration file in a private temporary
 * directory, removed first).
 *
 * Input: records, each [kind][len][len bytes] (the last one may be cut
 * short), at most 32:
 *   kind % 7 == 0  TCP bytes through the receive path: a client's buffer,
 *                  tcp_take() (the MBAP framing of serve_tcp()), plim_mb_handle()
 *              1  RTU bytes through the receive path: the framer
 *                  (rtu_framer.c) fed as serve_rtu() feeds it, all bytes
 *                  at one instant and then a silence; every frame it
 *                  delivers goes to rtu_frame() as in serve_rtu()
 *              2  the same with libmodbus's CRC appended to the bytes (the
 *                  harness's way past the CRC check; no CRC code here)
 *              3  plim_sensor_write(addr, n, values): [addr lo, hi][n % 8]
 *                  [values, uint16 little-endian]
 *              4  plim_sensor_publish() of a reading made of the bytes
 *              5  plim_mb_handle() on the TCP server, the bytes as the
 *                  whole ADU (an exact-size heap copy)
 *              6  the same on the RTU server
 *
 * Properties checked after every record:
 *  - every configuration register reads a value its register allows, and
 *    tape_degree/tape_id name a tape the firmware holds;
 *  - a write that is refused changes nothing: plim_sensor_write() != 0, or
 *    an exception reply to a request that came through the receive path,
 *    leaves every configuration register as it was (mb_server.h: "a
 *    rejected write changes nothing");
 *  - plim_sensor_write() returns 0, 2, 3 or 4;
 *  - receive path, TCP: bytes that are not Modbus TCP (protocol identifier
 *    not 0, MBAP length outside 2..254) close the connection with no reply;
 *    a handled request takes exactly its MBAP length of bytes and gets
 *    exactly one reply, whose
 *    MBAP header echoes the transaction ID and unit ID, whose length field
 *    counts the bytes that follow it, whose function code is the
 *    request's (| 0x80 for an exception, then 9 bytes, code 1..4);
 *  - receive path, RTU: the framer delivers only frames of 4..256 bytes
 *    whose CRC libmodbus agrees with, and none is left under way after the
 *    silence; no reply to a broadcast or to another address; otherwise one
 *    frame from our address, the request's function code (| 0x80 for an
 *    exception, then 5 bytes, code 1..4), with a CRC that libmodbus agrees
 *    with.
 * Direct plim_mb_handle() records (5, 6) may be ADUs libmodbus would never
 * deliver (a 06 of 3 bytes): for them only memory safety and the sensor
 * invariants are checked.
 */
#include <errno.h>
#include <fcntl.h>
#include <pty.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include "fuzz_common.h"

/* the server itself, with its statics */
#include "mb_server.c"

#include "plim/seq.h"
#include "plim_registers.h"
#include "fuzz_registers.h"
#include "sensor_port.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static plim_mb_server_t *tcp_srv, *rtu_srv;
static plim_sensor_t sensor;
static char cfg_dir[96], cfg_path[128];

static void cleanup(void)
{
    char tmp[160];
    snprintf(tmp, sizeof tmp, "%s.tmp", cfg_path);
    unlink(tmp);
    unlink(cfg_path);
    rmdir(cfg_dir);
}

static void setup(void)
{
    char err[256], bound[128];
    plim_mb_options_t o;
    memset(&o, 0, sizeof o);
    o.tcp = "127.0.0.1:0";
    tcp_srv = plim_mb_open(&o, err, sizeof err, bound, sizeof bound);
    if (!tcp_srv) {
        fprintf(stderr, "fuzz_modbus: TCP server: %s\n", err);
        abort();
    }
    int master = -1, slave = -1;
    char name[128];
    if (openpty(&master, &slave, name, NULL, NULL) != 0) {
        perror("fuzz_modbus: openpty");
        abort();
    }
    memset(&o, 0, sizeof o);
    o.port = name;
    o.baud = 19200;
    o.parity = 'N';
    o.stop = 1;
    o.slave = 1;
    rtu_srv = plim_mb_open(&o, err, sizeof err, bound, sizeof bound);
    if (!rtu_srv) {
        fprintf(stderr, "fuzz_modbus: RTU server: %s\n", err);
        abort();
    }
    /* master and slave stay open: the RTU context keeps its own fd to the pty */
    const char *base = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
    snprintf(cfg_dir, sizeof cfg_dir, "%s/plim-fuzz-modbus-XXXXXX", base);
    if (!mkdtemp(cfg_dir))
        abort();
    snprintf(cfg_path, sizeof cfg_path, "%s/plim-sensor.conf", cfg_dir);
    atexit(cleanup);
}

static void fresh_sensor(void)
{
    plim_sensor_init(&sensor, &plim_sensor_posix);
    sensor.config_path = cfg_path;
    unlink(cfg_path);
}

/* ------------------------------------------------------------ one request */

typedef struct exchange {
    int sv[2];
} exchange_t;

/* A fresh socket pair: sv[0] becomes the context's socket, the request
 * goes into sv[1] and that direction is closed. */
static void exchange_open(exchange_t *x, modbus_t *ctx, const uint8_t *req, size_t n)
{
    if (socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, x->sv) != 0)
        abort();
    if (n && write(x->sv[1], req, n) != (ssize_t)n)
        abort();
    shutdown(x->sv[1], SHUT_WR);
    modbus_set_socket(ctx, x->sv[0]);
}

/* Everything the server wrote, then both ends closed. */
static size_t exchange_close(exchange_t *x, modbus_t *ctx, uint8_t *reply, size_t cap)
{
    modbus_set_socket(ctx, -1);
    close(x->sv[0]);
    size_t got = 0;
    for (;;) {
        const ssize_t r = read(x->sv[1], reply + got, cap - got);
        if (r <= 0)
            break;
        got += (size_t)r;
        FUZZ_CHECK(got < cap); /* never more than one ADU */
    }
    close(x->sv[1]);
    return got;
}

static int is_exception_code(uint8_t c)
{
    return c >= 1u && c <= 4u;
}

/* TCP bytes through the server's receive path: one client's buffer holding
 * them, tcp_take() as serve_tcp() calls it (MBAP framing, then
 * plim_mb_handle(), the reply queued in the client's output). */
static void tcp_record(const uint8_t *b, size_t n)
{
    uint16_t before[PLIM_REGMAP_SIZE];
    memcpy(before, sensor.cfg, sizeof before);
    static tcp_client_t c;
    memset(&c, 0, sizeof c);
    c.fd = -1;
    c.in_len = n < sizeof c.in ? n : sizeof c.in;
    memcpy(c.in, b, c.in_len);
    uint8_t req[ADU_MAX];
    memcpy(req, c.in, c.in_len);
    const char *why = NULL;
    const int rc = tcp_take(tcp_srv, &sensor, &c, 1, &why);
    if (rc <= 0) {
        FUZZ_CHECK(c.out_len == 0u);
        FUZZ_CHECK(rc == 0 || why != NULL); /* not Modbus TCP: the connection would close */
        if (rc < 0) /* ... on a bad protocol identifier or MBAP length */
            FUZZ_CHECK((req[2] | req[3]) != 0u || (req[4] << 8 | req[5]) < 2 ||
                       (req[4] << 8 | req[5]) > ADU_MAX - 6);
        return;
    }
    const size_t len = 6u + (size_t)(req[4] << 8 | req[5]);
    FUZZ_CHECK(c.in_len == (n < sizeof c.in ? n : sizeof c.in) - len); /* exactly its bytes taken */
    const uint8_t *reply = c.out;
    const size_t got = c.out_len;
    FUZZ_CHECK(got >= 9u);
    FUZZ_CHECK(reply[0] == req[0] && reply[1] == req[1]);   /* transaction ID */
    FUZZ_CHECK(reply[6] == req[6]);                         /* unit ID */
    FUZZ_CHECK((size_t)(reply[4] << 8 | reply[5]) == got - 6u); /* exactly one reply */
    FUZZ_CHECK((reply[7] & 0x7Fu) == (req[7] & 0x7Fu));
    if (reply[7] & 0x80u) {
        FUZZ_CHECK(got == 9u && is_exception_code(reply[8]));
        const int changed = memcmp(before, sensor.cfg, sizeof before) != 0;
        if (changed)
            fprintf(stderr, "TCP request of %zu bytes, function %02x: exception %u, but the "
                            "configuration changed\n", len, req[7], reply[8]);
        FUZZ_CHECK(!changed);
    }
}

/* One frame the framer delivered, handled as serve_rtu() does (rtu_frame()),
 * and its reply checked. */
static void rtu_handle(const uint8_t *req, size_t len)
{
    uint16_t before[PLIM_REGMAP_SIZE];
    memcpy(before, sensor.cfg, sizeof before);
    uint8_t c[2], reply[2 * ADU_MAX];
    /* the framer delivers only frames whose CRC libmodbus agrees with */
    FUZZ_CHECK(len >= PLIM_RTU_MIN_ADU && len <= PLIM_RTU_MAX_ADU);
    FUZZ_CHECK(crc_of(rtu_srv, req, len - 2u, c) == 0);
    FUZZ_CHECK(c[0] == req[len - 2u] && c[1] == req[len - 1u]);
    exchange_t x;
    exchange_open(&x, rtu_srv->ctx, NULL, 0);
    rtu_frame(rtu_srv, &sensor, req, len);
    const size_t got = exchange_close(&x, rtu_srv->ctx, reply, sizeof reply);
    if (req[0] != (uint8_t)modbus_get_slave(rtu_srv->ctx)) { /* broadcast, another slave */
        FUZZ_CHECK(got == 0u);
        return;
    }
    FUZZ_CHECK(got >= 5u);
    FUZZ_CHECK(reply[0] == req[0]);
    FUZZ_CHECK((reply[1] & 0x7Fu) == (req[1] & 0x7Fu));
    FUZZ_CHECK(crc_of(rtu_srv, reply, got - 2u, c) == 0);
    FUZZ_CHECK(c[0] == reply[got - 2u] && c[1] == reply[got - 1u]);
    if (reply[1] & 0x80u) {
        FUZZ_CHECK(got == 5u && is_exception_code(reply[2]));
        if (memcmp(before, sensor.cfg, sizeof before) != 0)
            fprintf(stderr, "RTU request of %zu bytes, function %02x: exception %u, but the "
                            "configuration changed\n", len, req[1], reply[2]);
        FUZZ_CHECK(memcmp(before, sensor.cfg, sizeof before) == 0);
    }
}

/* RTU bytes through the framer, as serve_rtu() feeds it: all of them read
 * at one instant (a frame complete by its length is handled at once), then
 * a silence (what is left ends there). */
static void rtu_record(const uint8_t *b, size_t n, int add_crc)
{
    uint8_t frame[ADU_MAX + 2];
    if (add_crc) {
        if (n > MODBUS_RTU_MAX_ADU_LENGTH - 2u)
            n = MODBUS_RTU_MAX_ADU_LENGTH - 2u;
        uint8_t c[2];
        if (n < 2u)
            return; /* an address and a function at least */
        FUZZ_CHECK(crc_of(rtu_srv, b, n, c) == 0);
        memcpy(frame, b, n);
        frame[n] = c[0];
        frame[n + 1] = c[1];
        b = frame;
        n += 2u;
    }
    static uint64_t clock_us = 1000000u;
    clock_us += 1000000u; /* a second after the last record: a silence between them */
    uint8_t req[PLIM_RTU_MAX_ADU];
    size_t len = plim_rtu_silence(&rtu_srv->rtu, clock_us, req);
    FUZZ_CHECK(len == 0u); /* the last record's silence ended it */
    for (size_t off = 0, used = 0; off < n; off += used) {
        len = plim_rtu_feed(&rtu_srv->rtu, b + off, n - off, clock_us, req, &used);
        FUZZ_CHECK(used > 0u && used <= n - off);
        if (len)
            rtu_handle(req, len);
    }
    len = plim_rtu_silence(&rtu_srv->rtu, clock_us + 100000u, req);
    if (len)
        rtu_handle(req, len);
    FUZZ_CHECK(plim_rtu_wait_us(&rtu_srv->rtu, clock_us + 100000u) == -1);
}

static void direct_record(plim_mb_server_t *m, const uint8_t *b, size_t n)
{
    uint8_t *req = malloc(n ? n : 1u);
    if (!req)
        abort();
    memcpy(req, b, n);
    if (m->is_tcp) { /* the reply goes into the capture socket: drained here */
        static tcp_client_t c;
        memset(&c, 0, sizeof c);
        plim_mb_handle(m, &sensor, req, (int)n);
        tcp_collect(m, &c, 1);
    } else {
        uint8_t reply[2 * ADU_MAX];
        exchange_t x;
        exchange_open(&x, m->ctx, NULL, 0);
        plim_mb_handle(m, &sensor, req, (int)n);
        (void)exchange_close(&x, m->ctx, reply, sizeof reply);
    }
    free(req);
}

static void write_record(fuzz_reader_t *r)
{
    const uint16_t addr = fuzz_u16(r);
    const uint16_t n = (uint16_t)(fuzz_u8(r) % 8u);
    uint16_t *v = malloc(n ? n * sizeof *v : 1u); /* exactly n values */
    if (!v)
        abort();
    for (unsigned i = 0; i < n; i++)
        v[i] = fuzz_u16(r);
    uint16_t before[PLIM_REGMAP_SIZE];
    memcpy(before, sensor.cfg, sizeof before);
    const uint32_t gen = sensor.tape_gen;
    char why[256];
    const int rc = plim_sensor_write(&sensor, addr, n, v, why, sizeof why);
    free(v);
    FUZZ_CHECK(rc == 0 || rc == 2 || rc == 3 || rc == 4);
    if (rc != 0) {
        FUZZ_CHECK(memcmp(before, sensor.cfg, sizeof before) == 0);
        FUZZ_CHECK(sensor.tape_gen == gen);
        FUZZ_CHECK(why[0] != '\0');
    }
}

static void publish_record(fuzz_reader_t *r)
{
    plim_reading_t rd;
    memset(&rd, 0, sizeof rd);
    const uint8_t f = fuzz_u8(r);
    rd.valid = f & 1u;
    rd.reverse = (f >> 1) & 1u;
    rd.tracking = (f >> 2) & 1u;
    rd.jump = (f >> 3) & 1u;
    rd.status = (int32_t)(fuzz_u16(r) % 16u);
    rd.position_nm = (int64_t)(int32_t)fuzz_u32(r) * 64;
    rd.ppb_q16 = fuzz_u32(r);
    rd.lateral_q16 = (int32_t)fuzz_u32(r);
    rd.angle_mdeg = (int16_t)fuzz_u16(r);
    rd.sigma_nm = fuzz_u32(r);
    rd.quality_q16 = fuzz_u32(r) % 65537u;
    rd.bits = fuzz_u16(r);
    rd.errors = fuzz_u16(r);
    const uint64_t now = plim_now_ns();
    const uint64_t age_us = fuzz_u16(r);
    const uint64_t exposed = now - age_us * 1000u;
    rd.seq = fuzz_u32(r);
    plim_sensor_publish(&sensor, &rd, exposed, exposed + (uint64_t)fuzz_u16(r) * 1000u);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (!tcp_srv)
        setup();
    fresh_sensor();
    fuzz_reader_t r = {data, size};
    for (int k = 0; k < 32 && r.left > 0u; k++) {
        const uint8_t kind = fuzz_u8(&r) % 7u;
        size_t n = 0;
        uint8_t *b = fuzz_take(&r, fuzz_u8(&r), &n);
        fuzz_reader_t br = {b, n};
        switch (kind) {
        case 0: tcp_record(b, n); break;
        case 1: rtu_record(b, n, 0); break;
        case 2: rtu_record(b, n, 1); break;
        case 3: write_record(&br); break;
        case 4: publish_record(&br); break;
        case 5: direct_record(tcp_srv, b, n); break;
        default: direct_record(rtu_srv, b, n); break;
        }
        free(b);
        fuzz_check_registers(sensor.cfg);
    }
    return 0;
}
