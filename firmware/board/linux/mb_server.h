/*
 * mb_server.h - plim-sensor's Modbus server (libmodbus): RTU on a serial
 * device, or TCP, over the state in sensor.h.
 *
 * Function codes: 03 and 04 (one block, the same map), 06 and 16
 * (validated first: a rejected write changes nothing), 08/00 (echo), 17
 * (report server ID), 43/14 (read device identification). Any other code
 * gets exception 01 (function code | 0x80). RTU: frames are told apart by
 * silent intervals (rtu_framer.h); a frame with a bad CRC gets no reply
 * (counted in bad_crc), a partial frame or one with a gap inside is
 * dropped (counted in framing_errors), a frame for another address is
 * ignored, a broadcast (address 0) write is carried out without a reply.
 * Every reply goes out in one write().
 */
#ifndef PLIM_BOARD_MB_SERVER_H
#define PLIM_BOARD_MB_SERVER_H

#include <signal.h>
#include <stddef.h>

#include "sensor.h"

#define PLIM_MB_MAX_CLIENTS 64u /* TCP connections at once, at most */

typedef struct plim_mb_options {
    const char *port;  /* serial device (RTU), or NULL for TCP */
    int baud;          /* RTU: baud rate */
    char parity;       /* RTU: 'N', 'E', 'O' */
    int stop;          /* RTU: 1 or 2 */
    int slave;         /* RTU: 1..247 */
    const char *rs485; /* RTU: NULL, "kernel" (TIOCSRS485), "rts-up", "rts-down" */
    int rtu_slack_us;  /* RTU: us added to t1.5 and t3.5 for a port that delivers late */
    const char *tcp;   /* TCP: "HOST:PORT", "[IPV6]:PORT", ":PORT" (port 0: any free port) */
    int tcp_max_clients; /* TCP: connections at once, 1..PLIM_MB_MAX_CLIENTS (0: 16) */
    int tcp_timeout_ms;  /* TCP: a request must be complete, a reply read, within (0: 1000) */
    int tcp_idle_s;      /* TCP: a client without a request this long is closed (0: never) */
    int tcp_keepalive_s; /* TCP: keepalive probes after this long idle (0: none) */
    int debug;         /* libmodbus debug output */
} plim_mb_options_t;

typedef struct plim_mb_server plim_mb_server_t;

/* Check the options that need no port: the --tcp address (HOST:PORT,
 * [IPV6]:PORT or :PORT; HOST a name or a literal that resolves), --rs485,
 * the slack. 0, or -1 with a one-line message in err (a usage error). */
int plim_mb_check_options(const plim_mb_options_t *o, char *err, size_t errlen);

/* Open the port or the listening socket. Returns NULL with a one-line
 * message in err (a missing serial device, a port in use...). On TCP the
 * address actually bound (with the port chosen for port 0) goes to
 * bound (boundlen bytes). */
plim_mb_server_t *plim_mb_open(const plim_mb_options_t *o, char *err, size_t errlen,
                               char *bound, size_t boundlen);

/* Serve requests until *stop becomes non-zero (a signal). Returns 0, or -1
 * with a message in err when the port fails for good. */
int plim_mb_serve(plim_mb_server_t *m, plim_sensor_t *s, volatile sig_atomic_t *stop,
                  char *err, size_t errlen);

void plim_mb_close(plim_mb_server_t *m);

/* Serve the snapshot block (snapshot.h) to reads of its addresses (03 and
 * 04, within the block); before plim_mb_serve(). NULL: none (exception 02). */
struct plim_snapshot;
void plim_mb_set_snapshot(plim_mb_server_t *m, struct plim_snapshot *snap);

/* Handle one complete request ADU (as received, header included) and
 * write the reply; for tests and for plim_mb_serve(). */
void plim_mb_handle(plim_mb_server_t *m, plim_sensor_t *s, const uint8_t *req, int len);

#endif /* PLIM_BOARD_MB_SERVER_H */
