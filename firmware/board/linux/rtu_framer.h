/*
 * rtu_framer.h - Modbus RTU framing by silent intervals.
 *
 * The serial-line rule: a frame ends when the line has been silent for
 * 3.5 character times (t3.5), and a silence of more than 1.5 character
 * times (t1.5) inside a frame makes the frame invalid. Above 19200 baud
 * both are fixed: t1.5 = 750 us, t3.5 = 1750 us. A receiver that met
 * garbage drops it at the next silence and starts afresh with the bytes
 * after it: one stray byte costs at most the frame it touched.
 *
 * libmodbus cannot frame this way (docs/sensor.md, "RTU framing"): its
 * receiver takes the frame length from the function code and waits up to
 * its byte timeout for the rest, so garbage is not dropped at the next
 * silence; and after a request for another slave it takes the next frame
 * for that slave's reply, whoever sent it. This module does the framing;
 * libmodbus still checks each frame's CRC (through the caller's crc
 * callback) and builds, frames and sends every reply.
 *
 * Nothing here knows about a port or a clock: the caller feeds bytes with
 * the time they were read (us, any monotonic clock) and asks, after a wait
 * of plim_rtu_wait_us(), whether a frame has ended. The same code serves a
 * microcontroller's UART interrupt and a Linux tty.
 *
 * A frame is complete
 *  - at once, when the bytes so far are a request of the length its
 *    function code fixes and its CRC is right (no need to wait t3.5 before
 *    answering), or
 *  - at a silence of t3.5 (+ slack), when all the bytes since the last
 *    silence have a right CRC (a function of a length this module does not
 *    know, or another device's reply).
 * Dropped and counted at the silence that ends them:
 *  - framing_errors: bytes cut short (fewer than 4, the shortest frame, or
 *    fewer than their function code fixes), a frame with a silence over
 *    t1.5 (+ slack) inside, more than 256 bytes;
 *  - bad_crc: any other bytes whose CRC is wrong.
 *
 * slack_us widens both intervals by how late the port may deliver bytes
 * that arrived together (a UART's receive FIFO, a USB adapter's latency
 * timer); a pseudo-terminal needs none.
 */
#ifndef PLIM_BOARD_RTU_FRAMER_H
#define PLIM_BOARD_RTU_FRAMER_H

#include <stddef.h>
#include <stdint.h>

#define PLIM_RTU_MAX_ADU 256u /* bytes: address + PDU (253) + CRC */
#define PLIM_RTU_MIN_ADU 4u   /* address, function, CRC */

/* The CRC of frame[0..n-1] as the two bytes an RTU frame carries after it:
 * 0, or -1 when it cannot be computed. */
typedef int (*plim_rtu_crc_fn)(void *arg, const uint8_t *frame, size_t n, uint8_t crc[2]);

typedef struct plim_rtu_framer {
    uint8_t buf[PLIM_RTU_MAX_ADU];
    size_t len;          /* bytes of the frame under way */
    uint64_t last_us;    /* when its latest bytes were read */
    uint32_t gap_us;     /* t1.5 + slack: a longer silence inside breaks a frame */
    uint32_t silence_us; /* t3.5 + slack: a longer silence ends a frame */
    int broken;          /* a gap inside, or too long: dropped at the next silence */
    plim_rtu_crc_fn crc;
    void *crc_arg;
    /* counters, since init */
    uint32_t frames;         /* frames delivered */
    uint32_t bad_crc;        /* 4 bytes or more ending in a silence with a wrong CRC */
    uint32_t framing_errors; /* partial frames, gaps inside, overlong frames */
} plim_rtu_framer_t;

/* t1.5 and t3.5 in us for baud (bit/s, > 0) and bits_per_char (start +
 * data + parity + stop, 10..12): 1.5 and 3.5 character times, rounded up,
 * and 750 / 1750 us above 19200 baud. */
void plim_rtu_intervals(uint32_t baud, unsigned bits_per_char, uint32_t *t15_us, uint32_t *t35_us);

/* Start empty, with the intervals for baud and bits_per_char widened by
 * slack_us (us), checking CRCs with crc(crc_arg, ...). */
void plim_rtu_init(plim_rtu_framer_t *f, uint32_t baud, unsigned bits_per_char, uint32_t slack_us,
                   plim_rtu_crc_fn crc, void *crc_arg);

/* How long to wait for more bytes before calling plim_rtu_silence(), us
 * from now_us (0: the silence has come), or -1 with no frame under way. */
int64_t plim_rtu_wait_us(const plim_rtu_framer_t *f, uint64_t now_us);

/* Has the frame under way ended by a silence at now_us? Then it is
 * delivered into out (PLIM_RTU_MAX_ADU bytes) and its length returned, or
 * dropped (counted) and 0 returned; the framer starts afresh. 0 also when
 * no frame has ended. Call it before plim_rtu_feed() of bytes read at
 * now_us, so that a silence before them ends the frame before them. */
size_t plim_rtu_silence(plim_rtu_framer_t *f, uint64_t now_us, uint8_t *out);

/* Up to n bytes read at now_us. Takes them until a request is complete
 * (its function fixes its length and its CRC is right): then copies it
 * into out (PLIM_RTU_MAX_ADU bytes) and returns its length, else 0. *used
 * gets the bytes taken; call again with the rest, which start the next
 * frame. */
size_t plim_rtu_feed(plim_rtu_framer_t *f, const uint8_t *bytes, size_t n, uint64_t now_us,
                     uint8_t *out, size_t *used);

/* The length a request ADU (address first, CRC included) has by its
 * function code, from the first `have` bytes of it: > 0, 0 when more bytes
 * are needed to tell (a byte count not yet received), -1 when the function
 * does not fix it. */
int plim_rtu_request_length(const uint8_t *adu, size_t have);

#endif /* PLIM_BOARD_RTU_FRAMER_H */
