/*
 * libmodbus_crc.h - CRCs by libmodbus for the board tests (no CRC code
 * here): an RTU context that writes into a socket pair, so that
 * modbus_send_raw_request() appends libmodbus's CRC and the frame is read
 * back from the other end. Header-only; include after <cmocka.h>.
 */
#ifndef PLIM_TEST_LIBMODBUS_CRC_H
#define PLIM_TEST_LIBMODBUS_CRC_H

#include <errno.h>
#include <poll.h>
#include <stdint.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include <modbus.h>

typedef struct lmb_crc {
    modbus_t *ctx;
    int sv[2];
} lmb_crc_t;

static inline int lmb_crc_open(lmb_crc_t *c)
{
    c->sv[0] = c->sv[1] = -1;
    c->ctx = modbus_new_rtu("/dev/null", 19200, 'N', 8, 1);
    if (!c->ctx || socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, c->sv) != 0)
        return -1;
    modbus_set_socket(c->ctx, c->sv[0]);
    return 0;
}

static inline void lmb_crc_close(lmb_crc_t *c)
{
    if (c->ctx) {
        modbus_set_socket(c->ctx, -1);
        modbus_free(c->ctx);
    }
    for (int i = 0; i < 2; i++)
        if (c->sv[i] >= 0)
            close(c->sv[i]);
    c->ctx = NULL;
}

/* Read exactly n bytes from fd, each within timeout_ms. 0 or -1. */
static inline int read_exact(int fd, uint8_t *buf, size_t n, int timeout_ms)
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
static inline size_t frame_with_crc(lmb_crc_t *c, const uint8_t *body, size_t n, uint8_t *out)
{
    assert_int_equal(modbus_send_raw_request(c->ctx, body, (int)n), (int)n + 2);
    assert_int_equal(read_exact(c->sv[1], out, n + 2u, 500), 0);
    assert_memory_equal(out, body, n);
    return n + 2u;
}

/* The CRC callback of rtu_framer.h over an lmb_crc_t. */
static inline int lmb_crc_fn(void *arg, const uint8_t *frame, size_t n, uint8_t crc[2])
{
    lmb_crc_t *c = arg;
    uint8_t back[300];
    if (n + 2u > sizeof back || modbus_send_raw_request(c->ctx, frame, (int)n) != (int)n + 2 ||
        read_exact(c->sv[1], back, n + 2u, 500) != 0)
        return -1;
    crc[0] = back[n];
    crc[1] = back[n + 1u];
    return 0;
}

#endif /* PLIM_TEST_LIBMODBUS_CRC_H */
