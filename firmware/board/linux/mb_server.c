/*
 * mb_server.c - plim-sensor's Modbus server over libmodbus (see mb_server.h).
 *
 * RTU: rtu_framer.c frames the bytes from the serial port by silent
 * intervals (libmodbus's receiver cannot: rtu_framer.h says why); each
 * frame's CRC is computed by libmodbus (crc_of(): a second RTU context
 * writing into a socket pair), and a frame for this slave or a broadcast
 * goes to plim_mb_handle(). TCP: libmodbus receives the MBAP frames.
 *
 * libmodbus answers the standard requests (03, 04, 06, 16) with
 * modbus_reply() and adds every RTU CRC. Function codes it does not serve
 * itself (08/00, 17, 43/14) and every exception reply are built here and
 * go out through modbus_send_raw_request() on RTU (which adds the CRC) and
 * as one send() on TCP (the MBAP header echoes the request's transaction
 * ID, which libmodbus's raw sender would not).
 */
#include <errno.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/select.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <modbus.h>

#include "mb_server.h"
#include "rtu_framer.h"
#include "snapshot.h"
#include "source.h"

#define ADU_MAX MODBUS_TCP_MAX_ADU_LENGTH

/* One Modbus TCP client: its bytes in, its replies out, its times (ns). */
typedef struct tcp_client {
    int fd;                /* -1: a free place */
    uint8_t in[ADU_MAX];   /* the bytes of the request under way (and more) */
    size_t in_len;
    uint64_t in_since_ns;  /* the request under way began */
    uint8_t out[4 * ADU_MAX]; /* replies not sent yet (the client reads slowly) */
    size_t out_len;
    uint64_t out_since_ns; /* the oldest unsent reply waits since */
    uint64_t active_ns;    /* connected, or its last request handled */
    uint32_t requests;     /* requests handled on this connection */
    char peer[64];
} tcp_client_t;

static const char vendor[] = "PLIM project";
static const char product_code[] = "PLIM-SENSOR";
static const char product_name[] = "PLIM absolute linear position encoder";
static const char model_name[] = "plim-sensor (Linux board)";
static const char vendor_url[] = "https://github.com/plim-encoder";

/* Why the server closes a connection (each counted apart for the log). */
enum { DROP_EVICTED, DROP_REQUEST, DROP_REPLIES, DROP_IDLE, DROP_NOT_MODBUS, DROP_ERROR,
       DROP_KINDS };

struct plim_mb_server {
    modbus_t *ctx;
    modbus_t *crc_ctx; /* RTU context used only to compute CRCs */
    int crc_sv[2];
    int is_tcp;
    int listen_fd;
    int cap_sv[2];        /* TCP: the context writes its replies into [0], read from [1] */
    tcp_client_t clients[PLIM_MB_MAX_CLIENTS];
    size_t max_clients;
    int timeout_ms, idle_s, keepalive_s;
    unsigned long drops[DROP_KINDS]; /* connections closed by the server, by kind */
    uint16_t image[PLIM_REGMAP_SIZE];
    modbus_mapping_t map;
    plim_rtu_framer_t rtu;
    uint32_t counted_bad_crc, counted_framing; /* the framer's counts passed on */
    plim_snapshot_t *snap; /* the snapshot block (NULL: none) */
};

void plim_mb_set_snapshot(plim_mb_server_t *m, struct plim_snapshot *snap)
{
    m->snap = snap;
}

/* 03 and 04 of q registers from a in the snapshot block: the reply PDU
 * made here (libmodbus's mapping holds the map alone). */
static void read_snapshot(plim_mb_server_t *m, plim_sensor_t *s, const uint8_t *req,
                          uint8_t fc, uint16_t a, uint16_t q);

static int crc_of(void *arg, const uint8_t *frame, size_t n, uint8_t out[2]);

/* ------------------------------------------------------------ open, close */

/* "HOST:PORT", "[V6]:PORT" or ":PORT" into host ("" for any) and port
 * (0..65535 as text). 0, or -1 with err. */
static int split_host_port(const char *spec, char *host, size_t hostlen, char *port, size_t portlen,
                           char *err, size_t errlen)
{
    const char *colon = strrchr(spec, ':');
    const char *h = spec, *h_end = colon;
    if (spec[0] == '[') { /* an IPv6 literal */
        const char *close = strchr(spec, ']');
        h = spec + 1;
        h_end = close;
        if (!close || close[1] != ':')
            colon = NULL;
    }
    char *end = NULL;
    const long p = colon ? strtol(colon + 1, &end, 10) : -1;
    if (!colon || !h_end || (size_t)(h_end - h) >= hostlen || end == colon + 1 || *end != '\0' ||
        p < 0 || p > 65535 || colon[1] == '-' || colon[1] == '+' || colon[1] == ' ') {
        snprintf(err, errlen, "--tcp '%s': expected HOST:PORT, [IPV6]:PORT or :PORT (port 0..65535)",
                 spec);
        return -1;
    }
    memcpy(host, h, (size_t)(h_end - h));
    host[h_end - h] = '\0';
    snprintf(port, portlen, "%ld", p);
    return 0;
}

int plim_mb_check_options(const plim_mb_options_t *o, char *err, size_t errlen)
{
    if (o->tcp) {
        char host[256], port[8];
        if (split_host_port(o->tcp, host, sizeof host, port, sizeof port, err, errlen) != 0)
            return -1;
        struct addrinfo hints, *ai = NULL;
        memset(&hints, 0, sizeof hints);
        hints.ai_flags = AI_PASSIVE;
        hints.ai_family = AF_UNSPEC;
        hints.ai_socktype = SOCK_STREAM;
        const int rc = getaddrinfo(host[0] ? host : NULL, port, &hints, &ai);
        if (rc != 0) {
            snprintf(err, errlen, "--tcp '%s': %s: %s", o->tcp, host, gai_strerror(rc));
            return -1;
        }
        freeaddrinfo(ai);
    }
    if (o->rs485 && strcmp(o->rs485, "kernel") != 0 && strcmp(o->rs485, "rts-up") != 0 &&
        strcmp(o->rs485, "rts-down") != 0) {
        snprintf(err, errlen, "--rs485 '%s': expected kernel, rts-up or rts-down", o->rs485);
        return -1;
    }
    if (o->tcp_max_clients < 0 || o->tcp_max_clients > (int)PLIM_MB_MAX_CLIENTS) {
        snprintf(err, errlen, "--tcp-max-clients %d: expected 1..%u", o->tcp_max_clients,
                 PLIM_MB_MAX_CLIENTS);
        return -1;
    }
    if (o->tcp_timeout_ms < 0 || o->tcp_timeout_ms > 600000 || o->tcp_idle_s < 0 ||
        o->tcp_idle_s > 86400 || o->tcp_keepalive_s < 0 || o->tcp_keepalive_s > 7200) {
        snprintf(err, errlen, "TCP timeouts: request 1..600000 ms, idle 0..86400 s, keepalive "
                              "0..7200 s");
        return -1;
    }
    if (o->rtu_slack_us < 0 || o->rtu_slack_us > 1000000) {
        snprintf(err, errlen, "--rtu-slack-us %d: expected 0..1000000 us", o->rtu_slack_us);
        return -1;
    }
    return 0;
}

plim_mb_server_t *plim_mb_open(const plim_mb_options_t *o, char *err, size_t errlen,
                               char *bound, size_t boundlen)
{
    plim_mb_server_t *m = calloc(1, sizeof *m);
    if (!m) {
        snprintf(err, errlen, "out of memory");
        return NULL;
    }
    m->listen_fd = -1;
    m->crc_sv[0] = m->crc_sv[1] = m->cap_sv[0] = m->cap_sv[1] = -1;
    for (size_t i = 0; i < PLIM_MB_MAX_CLIENTS; i++)
        m->clients[i].fd = -1;
    m->max_clients = o->tcp_max_clients > 0 ? (size_t)o->tcp_max_clients : 16u;
    m->timeout_ms = o->tcp_timeout_ms > 0 ? o->tcp_timeout_ms : 1000;
    m->idle_s = o->tcp_idle_s;
    m->keepalive_s = o->tcp_keepalive_s;
    m->map.nb_registers = m->map.nb_input_registers = (int)PLIM_REGMAP_SIZE;
    m->map.tab_registers = m->map.tab_input_registers = m->image;
    if (o->tcp) {
        char host[256], port[8];
        if (split_host_port(o->tcp, host, sizeof host, port, sizeof port, err, errlen) != 0) {
            free(m);
            return NULL;
        }
        m->is_tcp = 1;
        /* the protocol-independent context: names, IPv4 and IPv6 (getaddrinfo) */
        m->ctx = modbus_new_tcp_pi(host[0] ? host : NULL, port);
        if (!m->ctx || (m->listen_fd = modbus_tcp_pi_listen(m->ctx, 64)) < 0) {
            snprintf(err, errlen, "--tcp %s: cannot listen: %s", o->tcp,
                     m->ctx ? modbus_strerror(errno) : "bad address");
            plim_mb_close(m);
            return NULL;
        }
        struct sockaddr_storage sa;
        socklen_t sl = sizeof sa;
        char h[NI_MAXHOST], p[NI_MAXSERV];
        if (getsockname(m->listen_fd, (struct sockaddr *)&sa, &sl) == 0 &&
            getnameinfo((struct sockaddr *)&sa, sl, h, sizeof h, p, sizeof p,
                        NI_NUMERICHOST | NI_NUMERICSERV) == 0)
            snprintf(bound, boundlen, sa.ss_family == AF_INET6 ? "[%s]:%s" : "%s:%s", h, p);
        /* replies are captured here and sent by serve_tcp(), never blocking */
        const int fl = fcntl(m->listen_fd, F_GETFL);
        if (fl < 0 || fcntl(m->listen_fd, F_SETFL, fl | O_NONBLOCK) != 0 ||
            socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0, m->cap_sv) != 0) {
            snprintf(err, errlen, "--tcp %s: %s", o->tcp, strerror(errno));
            plim_mb_close(m);
            return NULL;
        }
        modbus_set_socket(m->ctx, m->cap_sv[0]);
        return m;
    }
    m->ctx = modbus_new_rtu(o->port, o->baud, o->parity, 8, o->stop);
    if (!m->ctx) {
        snprintf(err, errlen, "serial settings %d %c %d: %s", o->baud, o->parity, o->stop,
                 modbus_strerror(errno));
        free(m);
        return NULL;
    }
    modbus_set_slave(m->ctx, o->slave);
    modbus_set_debug(m->ctx, o->debug);
    if (modbus_connect(m->ctx) != 0) {
        snprintf(err, errlen, "cannot open serial device %s: %s", o->port, modbus_strerror(errno));
        plim_mb_close(m);
        return NULL;
    }
    if (o->rs485) {
        int ok;
        if (strcmp(o->rs485, "kernel") == 0)
            ok = modbus_rtu_set_serial_mode(m->ctx, MODBUS_RTU_RS485) == 0;
        else if (strcmp(o->rs485, "rts-up") == 0 || strcmp(o->rs485, "rts-down") == 0)
            ok = modbus_rtu_set_rts(m->ctx, strcmp(o->rs485, "rts-up") == 0 ? MODBUS_RTU_RTS_UP
                                                                           : MODBUS_RTU_RTS_DOWN) == 0;
        else {
            snprintf(err, errlen, "--rs485 '%s': expected kernel, rts-up or rts-down", o->rs485);
            plim_mb_close(m);
            return NULL;
        }
        if (!ok) {
            snprintf(err, errlen, "--rs485 %s on %s: %s", o->rs485, o->port, modbus_strerror(errno));
            plim_mb_close(m);
            return NULL;
        }
    }
    m->crc_ctx = modbus_new_rtu("/dev/null", o->baud, o->parity, 8, o->stop);
    if (!m->crc_ctx || socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, m->crc_sv) != 0) {
        snprintf(err, errlen, "CRC context: %s", strerror(errno));
        plim_mb_close(m);
        return NULL;
    }
    modbus_set_socket(m->crc_ctx, m->crc_sv[0]);
    plim_rtu_init(&m->rtu, (uint32_t)o->baud, 1u + 8u + (o->parity != 'N') + (unsigned)o->stop,
                  (uint32_t)o->rtu_slack_us, crc_of, m);
    snprintf(bound, boundlen, "%s", o->port);
    return m;
}

void plim_mb_close(plim_mb_server_t *m)
{
    if (!m)
        return;
    for (size_t i = 0; i < PLIM_MB_MAX_CLIENTS; i++)
        if (m->clients[i].fd >= 0)
            close(m->clients[i].fd);
    if (m->listen_fd >= 0)
        close(m->listen_fd);
    if (m->ctx) {
        if (!m->is_tcp)
            modbus_close(m->ctx);
        else
            modbus_set_socket(m->ctx, -1);
        modbus_free(m->ctx);
    }
    if (m->crc_ctx) {
        modbus_set_socket(m->crc_ctx, -1);
        modbus_free(m->crc_ctx);
    }
    for (int i = 0; i < 2; i++) {
        if (m->crc_sv[i] >= 0)
            close(m->crc_sv[i]);
        if (m->cap_sv[i] >= 0)
            close(m->cap_sv[i]);
    }
    free(m);
}

/* ------------------------------------------------------------ replies */

/* Send reply PDU (function code first) to request req, in one write. */
static void send_pdu(plim_mb_server_t *m, const uint8_t *req, const uint8_t *pdu, int n)
{
    uint8_t buf[ADU_MAX];
    if (m->is_tcp) {
        memcpy(buf, req, 4); /* transaction ID, protocol ID */
        buf[4] = (uint8_t)((n + 1) >> 8);
        buf[5] = (uint8_t)((n + 1) & 0xFF);
        buf[6] = req[6];
        memcpy(buf + 7, pdu, (size_t)n);
        (void)send(modbus_get_socket(m->ctx), buf, (size_t)n + 7u, MSG_NOSIGNAL);
    } else {
        buf[0] = req[0];
        memcpy(buf + 1, pdu, (size_t)n);
        (void)modbus_send_raw_request(m->ctx, buf, n + 1);
    }
}

static int is_broadcast(const plim_mb_server_t *m, const uint8_t *req)
{
    return !m->is_tcp && req[0] == 0u;
}

/* Exception reply CODE to req: the request's function code with bit 7 set
 * (a code that has it already keeps it), then the code. */
static void exception(plim_mb_server_t *m, plim_sensor_t *s, const uint8_t *req, int code)
{
    if (is_broadcast(m, req))
        return;
    plim_sensor_count(s, PLIM_REG_EXCEPTIONS);
    const uint8_t pdu[2] = {(uint8_t)(req[modbus_get_header_length(m->ctx)] | 0x80u), (uint8_t)code};
    send_pdu(m, req, pdu, 2);
}

/* 17: server ID (the slave address), run indicator, then a text. */
static void report_server_id(plim_mb_server_t *m, const uint8_t *req)
{
    char text[96];
    int len = snprintf(text, sizeof text, "PLIM plim-sensor %u.%u map %u", PLIM_SENSOR_FW_MAJOR,
                       PLIM_SENSOR_FW_MINOR, PLIM_REGMAP_VERSION);
    uint8_t pdu[128];
    pdu[0] = MODBUS_FC_REPORT_SLAVE_ID;
    pdu[1] = (uint8_t)(len + 2);
    pdu[2] = m->is_tcp ? req[6] : req[0];
    pdu[3] = 0xFF; /* running */
    memcpy(pdu + 4, text, (size_t)len);
    send_pdu(m, req, pdu, len + 4);
}

/* 43/14: read device identification. code 1 basic (objects 0-2), 2 regular
 * (0-6), 3 extended (the same: no private objects), 4 one object. */
static void device_id(plim_mb_server_t *m, plim_sensor_t *s, const uint8_t *req,
                      const uint8_t *p)
{
    char revision[16];
    snprintf(revision, sizeof revision, "%u.%u", PLIM_SENSOR_FW_MAJOR, PLIM_SENSOR_FW_MINOR);
    const char *objs[] = {vendor, product_code, revision, vendor_url, product_name, model_name, "plim-sensor"};
    const unsigned nobj = sizeof objs / sizeof objs[0];
    const unsigned code = p[2], first = p[3];
    if (p[1] != 0x0E) {
        exception(m, s, req, MODBUS_EXCEPTION_ILLEGAL_FUNCTION);
        return;
    }
    if (code < 1u || code > 4u) {
        exception(m, s, req, MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE);
        return;
    }
    const unsigned last = code == 1u ? 2u : nobj - 1u;
    if (code == 4u && first >= nobj) {
        exception(m, s, req, MODBUS_EXCEPTION_ILLEGAL_DATA_ADDRESS);
        return;
    }
    unsigned start = code == 4u ? first : (first <= last ? first : 0u);
    uint8_t pdu[253];
    int n = 0;
    pdu[n++] = 0x2B;
    pdu[n++] = 0x0E;
    pdu[n++] = (uint8_t)code;
    pdu[n++] = 0x83; /* conformity: regular identification, stream and individual access */
    pdu[n++] = 0x00; /* more follows: no */
    pdu[n++] = 0x00; /* next object id */
    const int count_at = n++;
    unsigned count = 0;
    for (unsigned id = start; id <= (code == 4u ? first : last); id++) {
        const size_t len = strlen(objs[id]);
        pdu[n++] = (uint8_t)id;
        pdu[n++] = (uint8_t)len;
        memcpy(pdu + n, objs[id], len);
        n += (int)len;
        count++;
    }
    pdu[count_at] = (uint8_t)count;
    send_pdu(m, req, pdu, n);
}

/* 06 and 16: validate and apply (all or nothing), then libmodbus's reply
 * (none to a broadcast). */
static void write_regs(plim_mb_server_t *m, plim_sensor_t *s, const uint8_t *req, int len,
                       uint16_t addr, uint16_t n, const uint16_t *values)
{
    char why[256];
    const int ex = plim_sensor_write(s, addr, n, values, why, sizeof why);
    if (ex) {
        fprintf(stderr, "plim-sensor: write refused (exception %02d): %s\n", ex, why);
        exception(m, s, req, ex);
        return;
    }
    plim_sensor_fill(s, m->image, plim_now_ns());
    if (!is_broadcast(m, req))
        (void)modbus_reply(m->ctx, req, len, &m->map);
}

static void read_snapshot(plim_mb_server_t *m, plim_sensor_t *s, const uint8_t *req,
                          uint8_t fc, uint16_t a, uint16_t q)
{
    uint16_t v[MODBUS_MAX_READ_REGISTERS];
    const int ex = plim_snapshot_read(m->snap, s, a, q, v);
    if (ex) {
        exception(m, s, req, ex);
        return;
    }
    uint8_t pdu[2 + 2 * MODBUS_MAX_READ_REGISTERS];
    pdu[0] = fc;
    pdu[1] = (uint8_t)(2u * q);
    for (unsigned i = 0; i < q; i++) {
        pdu[2 + 2 * i] = (uint8_t)(v[i] >> 8);
        pdu[3 + 2 * i] = (uint8_t)(v[i] & 0xFFu);
    }
    send_pdu(m, req, pdu, 2 + 2 * (int)q);
}

void plim_mb_handle(plim_mb_server_t *m, plim_sensor_t *s, const uint8_t *req, int len)
{
    const int hl = modbus_get_header_length(m->ctx);
    const int crc = m->is_tcp ? 0 : 2;
    const int pdu_len = len - hl - crc;
    const uint8_t *p = req + hl;
    if (pdu_len < 1)
        return;
    plim_sensor_count(s, PLIM_REG_REQUESTS);
    const uint8_t fc = p[0];
    /* the request's length must be the function's own: nothing is carried
     * out on a frame longer or shorter than its function says (on TCP the
     * MBAP length decides how many bytes arrive) */
    int want = -1;
    if (fc == MODBUS_FC_READ_HOLDING_REGISTERS || fc == MODBUS_FC_READ_INPUT_REGISTERS ||
        fc == MODBUS_FC_WRITE_SINGLE_REGISTER || fc == 0x08)
        want = 5;
    else if (fc == MODBUS_FC_WRITE_MULTIPLE_REGISTERS)
        want = pdu_len >= 6 ? 6 + p[5] : 6;
    else if (fc == MODBUS_FC_REPORT_SLAVE_ID)
        want = 1;
    else if (fc == 0x2B)
        want = 4;
    if (want >= 0 && pdu_len != want) {
        exception(m, s, req, MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE);
        return;
    }
    const uint16_t a = (uint16_t)(pdu_len >= 3 ? (p[1] << 8 | p[2]) : 0);
    const uint16_t q = (uint16_t)(pdu_len >= 5 ? (p[3] << 8 | p[4]) : 0);
    switch (fc) {
    case MODBUS_FC_READ_HOLDING_REGISTERS:
    case MODBUS_FC_READ_INPUT_REGISTERS:
        if (is_broadcast(m, req))
            return;
        if (q < 1u || q > MODBUS_MAX_READ_REGISTERS) {
            exception(m, s, req, MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE);
            return;
        }
        if (m->snap && plim_snapshot_holds(m->snap, a)) {
            read_snapshot(m, s, req, fc, a, q);
            return;
        }
        if ((uint32_t)a + q > PLIM_REGMAP_SIZE) {
            exception(m, s, req, MODBUS_EXCEPTION_ILLEGAL_DATA_ADDRESS);
            return;
        }
        plim_sensor_fill(s, m->image, plim_now_ns());
        (void)modbus_reply(m->ctx, req, len, &m->map);
        return;
    case MODBUS_FC_WRITE_SINGLE_REGISTER:
        write_regs(m, s, req, len, a, 1, &q);
        return;
    case MODBUS_FC_WRITE_MULTIPLE_REGISTERS: {
        if (q < 1u || q > MODBUS_MAX_WRITE_REGISTERS || p[5] != 2u * q) { /* length checked above */
            exception(m, s, req, MODBUS_EXCEPTION_ILLEGAL_DATA_VALUE);
            return;
        }
        uint16_t v[MODBUS_MAX_WRITE_REGISTERS];
        for (unsigned i = 0; i < q; i++)
            v[i] = (uint16_t)(p[6 + 2 * i] << 8 | p[7 + 2 * i]);
        write_regs(m, s, req, len, a, q, v);
        return;
    }
    case 0x08: /* diagnostics */
        if (is_broadcast(m, req))
            return;
        if (a != 0u) { /* sub-function 00 (return query data) only */
            exception(m, s, req, MODBUS_EXCEPTION_ILLEGAL_FUNCTION);
            return;
        }
        send_pdu(m, req, p, pdu_len);
        return;
    case MODBUS_FC_REPORT_SLAVE_ID:
        if (!is_broadcast(m, req))
            report_server_id(m, req);
        return;
    case 0x2B: /* encapsulated interface: 14 = read device identification */
        if (is_broadcast(m, req))
            return;
        device_id(m, s, req, p);
        return;
    default:
        exception(m, s, req, MODBUS_EXCEPTION_ILLEGAL_FUNCTION);
        return;
    }
}

/* ------------------------------------------------------------ receiving */

/* Read exactly n bytes from fd within timeout_ms per byte. 0 or -1. */
static int read_n(int fd, uint8_t *buf, int n, int timeout_ms)
{
    int got = 0;
    while (got < n) {
        struct pollfd pf = {fd, POLLIN, 0};
        int rc = poll(&pf, 1, timeout_ms);
        if (rc < 0 && errno == EINTR)
            continue;
        if (rc <= 0)
            return -1;
        ssize_t r = read(fd, buf + got, (size_t)(n - got));
        if (r <= 0)
            return -1;
        got += (int)r;
    }
    return 0;
}

/* libmodbus's CRC of frame[0..n-1] (slave + PDU), as the two bytes an RTU
 * frame carries: 0, or -1. (The framer's crc callback.) */
static int crc_of(void *arg, const uint8_t *frame, size_t n, uint8_t out[2])
{
    plim_mb_server_t *m = arg;
    uint8_t back[ADU_MAX] = {0};
    if (n + 2u > sizeof back || modbus_send_raw_request(m->crc_ctx, frame, (int)n) != (int)n + 2 ||
        read_n(m->crc_sv[1], back, (int)n + 2, 100) != 0)
        return -1;
    out[0] = back[n];
    out[1] = back[n + 1u];
    return 0;
}

static uint64_t now_us(void)
{
    return plim_now_ns() / 1000u;
}

/* A frame the framer delivered: ours (or a broadcast) is handled, one for
 * another address is not for us. */
static void rtu_frame(plim_mb_server_t *m, plim_sensor_t *s, const uint8_t *frame, size_t len)
{
    if (frame[0] == 0u || frame[0] == (uint8_t)modbus_get_slave(m->ctx))
        plim_mb_handle(m, s, frame, (int)len);
}

/* The framer's counters since the last call, into the sensor's. */
static void rtu_counts(plim_mb_server_t *m, plim_sensor_t *s)
{
    for (; m->counted_bad_crc != m->rtu.bad_crc; m->counted_bad_crc++)
        plim_sensor_count(s, PLIM_REG_BAD_CRC);
    for (; m->counted_framing != m->rtu.framing_errors; m->counted_framing++)
        plim_sensor_count(s, PLIM_REG_FRAMING_ERRORS);
}

static int serve_rtu(plim_mb_server_t *m, plim_sensor_t *s, volatile sig_atomic_t *stop,
                     char *err, size_t errlen)
{
    const int fd = modbus_get_socket(m->ctx);
    uint8_t chunk[512], frame[PLIM_RTU_MAX_ADU];
    int failures = 0;
    while (!*stop) {
        /* wait for bytes, or until the frame under way ends by silence */
        const int64_t wait = plim_rtu_wait_us(&m->rtu, now_us());
        const int64_t w = wait < 0 ? 200000 : wait; /* idle: wake up now and then for *stop */
        const struct timespec ts = {(time_t)(w / 1000000), (long)(w % 1000000) * 1000L};
        struct pollfd pf = {fd, POLLIN, 0};
        const int rc = ppoll(&pf, 1, &ts, NULL);
        const uint64_t now = now_us();
        if (rc < 0 && errno != EINTR) {
            snprintf(err, errlen, "serial port: poll: %s", strerror(errno));
            return -1;
        }
        size_t len = plim_rtu_silence(&m->rtu, now, frame);
        if (len)
            rtu_frame(m, s, frame, len);
        if (rc > 0 && (pf.revents & POLLIN)) {
            const ssize_t r = read(fd, chunk, sizeof chunk);
            if (r > 0) {
                failures = 0;
                for (size_t off = 0, used = 0; off < (size_t)r; off += used) {
                    len = plim_rtu_feed(&m->rtu, chunk + off, (size_t)r - off, now, frame, &used);
                    if (len)
                        rtu_frame(m, s, frame, len);
                }
            } else if (r == 0 || (errno != EAGAIN && errno != EINTR)) {
                pf.revents |= POLLERR;
            }
        }
        rtu_counts(m, s);
        if (rc > 0 && (pf.revents & (POLLERR | POLLHUP | POLLNVAL))) {
            /* the port itself failed (EIO: a USB adapter unplugged, the
             * other end of a pty closed...): give it a second to come back */
            if (++failures >= 50) {
                snprintf(err, errlen, "serial port: %s",
                         pf.revents & POLLNVAL ? "not open" : "hung up or failed");
                return -1;
            }
            usleep(20000);
        }
    }
    return 0;
}

/* ------------------------------------------------------------ TCP */

/* Close client i's connection. A close by the server (kind >= 0, WHY
 * saying what) goes to the log, the first 10 of each kind and then every
 * 1000th, and counts in register clients_dropped; one by the client (kind
 * -1) is not counted. */
static void tcp_drop(plim_mb_server_t *m, plim_sensor_t *s, size_t i, int kind, const char *why)
{
    tcp_client_t *c = &m->clients[i];
    if (kind >= 0) {
        const unsigned long n = ++m->drops[kind];
        if (n <= 10u || n % 1000u == 0u)
            fprintf(stderr, "plim-sensor: TCP: closed %s: %s (%lu so far)\n", c->peer, why, n);
        plim_sensor_count(s, PLIM_REG_CLIENTS_DROPPED);
    }
    close(c->fd);
    memset(c, 0, sizeof *c);
    c->fd = -1;
}

/* Is a whole request in client c's bytes (by its MBAP length)? */
static int tcp_ready(const tcp_client_t *c)
{
    return c->in_len >= 7u && c->in_len >= 6u + (size_t)(c->in[4] << 8 | c->in[5]);
}

/* Queue everything libmodbus and send_pdu() wrote into the reply capture
 * socket for client c (made room for before the request was handled). */
static void tcp_collect(plim_mb_server_t *m, tcp_client_t *c, uint64_t now)
{
    for (;;) {
        const ssize_t r = read(m->cap_sv[1], c->out + c->out_len, sizeof c->out - c->out_len);
        if (r <= 0)
            return;
        if (c->out_len == 0u)
            c->out_since_ns = now;
        c->out_len += (size_t)r;
    }
}

/* Send what is queued for client c without blocking: 0, or -1 when the
 * connection failed. */
static int tcp_flush(tcp_client_t *c, uint64_t now)
{
    while (c->out_len > 0u) {
        const ssize_t r = send(c->fd, c->out, c->out_len, MSG_NOSIGNAL | MSG_DONTWAIT);
        if (r < 0)
            return errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR ? 0 : -1;
        memmove(c->out, c->out + r, c->out_len - (size_t)r);
        c->out_len -= (size_t)r;
        c->out_since_ns = now; /* the client reads: the rest waits from now */
    }
    return 0;
}

/* Take one complete request from client c's bytes, by its MBAP header, and
 * handle it (the reply queued in c->out). 1 handled, 0 not complete yet,
 * -1 the bytes are not Modbus TCP (why in *why). */
static int tcp_take(plim_mb_server_t *m, plim_sensor_t *s, tcp_client_t *c, uint64_t now,
                    const char **why)
{
    if (c->in_len < 7u)
        return 0;
    if (c->in[2] != 0u || c->in[3] != 0u) {
        *why = "protocol identifier not 0 (not Modbus)";
        return -1;
    }
    const size_t len = (size_t)(c->in[4] << 8 | c->in[5]); /* unit identifier + PDU */
    if (len < 2u || len > ADU_MAX - 6u) {
        *why = "MBAP length outside 2..254";
        return -1;
    }
    if (c->in_len < 6u + len)
        return 0;
    if (sizeof c->out - c->out_len < ADU_MAX)
        return 0; /* no room for the reply: wait until the client reads */
    plim_mb_handle(m, s, c->in, (int)(6u + len));
    tcp_collect(m, c, now);
    memmove(c->in, c->in + 6u + len, c->in_len - 6u - len);
    c->in_len -= 6u + len;
    c->in_since_ns = now; /* the next request, if begun, is timed from now */
    c->active_ns = now;
    c->requests++;
    return 1;
}

/* A peer's address as text, from what accept() gave. */
static void peer_name(const struct sockaddr_storage *sa, socklen_t sl, char *out, size_t cap)
{
    char h[NI_MAXHOST], p[NI_MAXSERV];
    if (getnameinfo((const struct sockaddr *)sa, sl, h, sizeof h, p, sizeof p,
                    NI_NUMERICHOST | NI_NUMERICSERV) == 0)
        snprintf(out, cap, sa->ss_family == AF_INET6 ? "[%s]:%s" : "%s:%s", h, p);
    else
        snprintf(out, cap, "an unnamed peer");
}

/* Which of two clients gives way first when the table is full: one that
 * has not had a request handled yet (the older connection first), else the
 * one idle longer. 1 when a gives way before b. */
static int idler(const tcp_client_t *a, const tcp_client_t *b)
{
    if ((a->requests == 0u) != (b->requests == 0u))
        return a->requests == 0u;
    return a->active_ns < b->active_ns;
}

/* A new connection: into a free place, or in the place of the client that
 * gives way first (idler()) when the table is full. */
static void tcp_accept(plim_mb_server_t *m, plim_sensor_t *s, uint64_t now)
{
    for (int n = 0; n < 64; n++) { /* the whole backlog: a storm must not keep others out */
        struct sockaddr_storage sa;
        memset(&sa, 0, sizeof sa);
        socklen_t sl = sizeof sa;
        const int fd = accept4(m->listen_fd, (struct sockaddr *)&sa, &sl,
                               SOCK_NONBLOCK | SOCK_CLOEXEC);
        if (fd < 0)
            return;
        const int one = 1;
        (void)setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
        if (m->keepalive_s > 0) {
            const int idle = m->keepalive_s, intvl = m->keepalive_s > 3 ? m->keepalive_s / 3 : 1,
                      cnt = 3;
            (void)setsockopt(fd, SOL_SOCKET, SO_KEEPALIVE, &one, sizeof one);
            (void)setsockopt(fd, IPPROTO_TCP, TCP_KEEPIDLE, &idle, sizeof idle);
            (void)setsockopt(fd, IPPROTO_TCP, TCP_KEEPINTVL, &intvl, sizeof intvl);
            (void)setsockopt(fd, IPPROTO_TCP, TCP_KEEPCNT, &cnt, sizeof cnt);
        }
        size_t slot = m->max_clients, oldest = m->max_clients;
        for (size_t i = 0; i < m->max_clients; i++) {
            if (m->clients[i].fd < 0) {
                slot = i;
                break;
            }
            if (oldest == m->max_clients || idler(&m->clients[i], &m->clients[oldest]))
                oldest = i;
        }
        char peer[64];
        peer_name(&sa, sl, peer, sizeof peer);
        if (slot == m->max_clients) {
            char why[192];
            snprintf(why, sizeof why, "the table of %zu clients is full; idle longest (%.1f s, "
                     "%u requests), its place goes to %s", m->max_clients,
                     (double)(now - m->clients[oldest].active_ns) * 1e-9,
                     m->clients[oldest].requests, peer);
            tcp_drop(m, s, oldest, DROP_EVICTED, why);
            slot = oldest;
        }
        tcp_client_t *c = &m->clients[slot];
        memset(c, 0, sizeof *c);
        c->fd = fd;
        c->active_ns = now;
        memcpy(c->peer, peer, sizeof c->peer);
    }
}

/* One client's turn: send what waits, read what came, handle one request,
 * check its deadlines. Returns 0, or -1 with the client dropped. */
static int tcp_turn(plim_mb_server_t *m, plim_sensor_t *s, size_t i, short revents, uint64_t now)
{
    tcp_client_t *c = &m->clients[i];
    if (tcp_flush(c, now) != 0) {
        tcp_drop(m, s, i, -1, NULL); /* reset by the client */
        return -1;
    }
    if (revents & (POLLIN | POLLHUP | POLLERR)) {
        const size_t room = sizeof c->in - c->in_len;
        if (room > 0u) {
            const ssize_t r = recv(c->fd, c->in + c->in_len, room, MSG_DONTWAIT);
            if (r == 0 || (r < 0 && (errno == ECONNRESET || errno == EPIPE))) {
                tcp_drop(m, s, i, -1, NULL); /* closed or reset by the client */
                return -1;
            }
            if (r < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR) {
                tcp_drop(m, s, i, DROP_ERROR, strerror(errno));
                return -1;
            }
            if (r > 0) {
                if (c->in_len == 0u)
                    c->in_since_ns = now;
                c->in_len += (size_t)r;
            }
        }
    }
    const char *why = NULL;
    if (tcp_take(m, s, c, now, &why) < 0) {
        tcp_drop(m, s, i, DROP_NOT_MODBUS, why);
        return -1;
    }
    if (tcp_flush(c, now) != 0) {
        tcp_drop(m, s, i, -1, NULL); /* reset by the client */
        return -1;
    }
    const uint64_t timeout = (uint64_t)m->timeout_ms * 1000000u;
    if (c->in_len > 0u && now - c->in_since_ns > timeout &&
        sizeof c->out - c->out_len >= ADU_MAX) {
        tcp_drop(m, s, i, DROP_REQUEST, "a request not complete within the timeout");
        return -1;
    }
    if (c->out_len > 0u && now - c->out_since_ns > timeout) {
        tcp_drop(m, s, i, DROP_REPLIES, "replies not read within the timeout");
        return -1;
    }
    if (m->idle_s > 0 && c->in_len == 0u && c->out_len == 0u &&
        now - c->active_ns > (uint64_t)m->idle_s * 1000000000u) {
        tcp_drop(m, s, i, DROP_IDLE, "idle longer than the idle timeout");
        return -1;
    }
    return 0;
}

/* The soonest deadline of any client, ns from now (at most 200 ms). */
static int64_t tcp_wait_ns(const plim_mb_server_t *m, uint64_t now)
{
    int64_t wait = 200000000;
    const uint64_t timeout = (uint64_t)m->timeout_ms * 1000000u;
    for (size_t i = 0; i < m->max_clients; i++) {
        const tcp_client_t *c = &m->clients[i];
        if (c->fd < 0)
            continue;
        uint64_t due = UINT64_MAX;
        if (c->in_len > 0u)
            due = c->in_since_ns + timeout;
        if (c->out_len > 0u && c->out_since_ns + timeout < due)
            due = c->out_since_ns + timeout;
        if (tcp_ready(c) && sizeof c->out - c->out_len >= ADU_MAX)
            due = now; /* a whole request waits in the buffer */
        if (due != UINT64_MAX) {
            const int64_t d = due > now ? (int64_t)(due - now) + 1000000 : 0;
            if (d < wait)
                wait = d;
        }
    }
    return wait;
}

static int serve_tcp(plim_mb_server_t *m, plim_sensor_t *s, volatile sig_atomic_t *stop,
                     char *err, size_t errlen)
{
    struct pollfd pf[1 + PLIM_MB_MAX_CLIENTS];
    size_t first = 0; /* whose turn comes first: round robin, so that no client goes first always */
    while (!*stop) {
        uint64_t now = plim_now_ns();
        pf[0].fd = m->listen_fd;
        pf[0].events = POLLIN;
        for (size_t i = 0; i < m->max_clients; i++) {
            const tcp_client_t *c = &m->clients[i];
            pf[1 + i].fd = c->fd;
            pf[1 + i].events = (short)((c->in_len < sizeof c->in ? POLLIN : 0) |
                                       (c->out_len > 0u ? POLLOUT : 0));
            pf[1 + i].revents = 0;
        }
        const int64_t w = tcp_wait_ns(m, now);
        const struct timespec ts = {(time_t)(w / 1000000000), (long)(w % 1000000000)};
        const int rc = ppoll(pf, 1 + m->max_clients, &ts, NULL);
        if (rc < 0) {
            if (errno == EINTR)
                continue;
            snprintf(err, errlen, "poll: %s", strerror(errno));
            return -1;
        }
        now = plim_now_ns();
        size_t i = first;
        for (size_t k = 0; k < m->max_clients; k++) {
            if (m->clients[i].fd >= 0)
                (void)tcp_turn(m, s, i, pf[1 + i].revents, now);
            i = i + 1u < m->max_clients ? i + 1u : 0u;
        }
        first = first + 1u < m->max_clients ? first + 1u : 0u;
        if (pf[0].revents & POLLIN)
            tcp_accept(m, s, now);
    }
    return 0;
}

int plim_mb_serve(plim_mb_server_t *m, plim_sensor_t *s, volatile sig_atomic_t *stop,
                  char *err, size_t errlen)
{
    return m->is_tcp ? serve_tcp(m, s, stop, err, errlen) : serve_rtu(m, s, stop, err, errlen);
}
