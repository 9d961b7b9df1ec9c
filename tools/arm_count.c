/*
 * arm_count.c - the detector core as the Cortex-M7 build runs it, one call
 * of plim_det_run() per profile, under qemu-arm (linux-user), so that
 * tools/arm_count.py can count the instructions each call executes.
 *
 * Built with the board's compiler and flags (-mcpu=cortex-m7 -mthumb -Os,
 * the objects of build/arm), linked without newlib's start files: _start
 * below takes the stack Linux (qemu-arm) hands over, and the four system
 * calls it needs (open, read, write, exit) are Linux's EABI calls (svc 0,
 * number in r7). qemu-arm runs it on an A-profile CPU model (its
 * linux-user mode does not start M-profile images); the instructions are
 * the M7 build's, Thumb-2 only, none of them M-profile specific.
 *
 *   qemu-arm -cpu cortex-a15 arm-count.elf PROFILES.bin
 *
 * PROFILES.bin: records of a uint32 N (little-endian) then N uint16
 * samples, written by tools/arm_count.py. Record by record it calls
 * arm_count_begin(), plim_det_run() with the default tape and
 * configuration (plim_det_config_default(&plim_seq_default)), then
 * arm_count_end(), and prints one line per record:
 *   INDEX N RETURN STATUS VALID POSITION_Q16 BITS
 * Before the first record it brackets nothing once (INDEX -1), the
 * markers' own cost that the counter subtracts. The counter
 * (tools/arm_count.py) counts what executes between the entries of the two
 * markers. A record of N > 4096 is read and skipped (no line); one of
 * N < 128 is passed on (plim_det_run() refuses it: RETURN is its error).
 * Exit status 0, 1 for an unreadable file or a truncated record.
 */
#include <stddef.h>
#include <stdint.h>

#include "plim/detect.h"
#include "plim/seq.h"

#define SYS_EXIT 1
#define SYS_READ 3
#define SYS_WRITE 4
#define SYS_OPEN 5

static long sys3(long nr, long a, long b, long c)
{
    register long r0 __asm("r0") = a;
    register long r1 __asm("r1") = b;
    register long r2 __asm("r2") = c;
    register long r7 __asm("r7") = nr;
    __asm volatile("svc 0" : "+r"(r0) : "r"(r1), "r"(r2), "r"(r7) : "memory");
    return r0;
}

static void put(const char *s, size_t n)
{
    (void)sys3(SYS_WRITE, 1, (long)s, (long)n);
}

/* decimal, signed */
static char *fmt_i64(char *p, int64_t v)
{
    char tmp[24];
    int k = 0;
    uint64_t u = v < 0 ? (uint64_t)0 - (uint64_t)v : (uint64_t)v;
    do {
        tmp[k++] = (char)('0' + (int)(u % 10u));
        u /= 10u;
    } while (u != 0u);
    if (v < 0)
        *p++ = '-';
    while (k > 0)
        *p++ = tmp[--k];
    return p;
}

static int read_all(long fd, void *buf, size_t n)
{
    uint8_t *b = buf;
    while (n > 0) {
        long got = sys3(SYS_READ, fd, (long)b, (long)n);
        if (got <= 0)
            return got == 0 ? 0 : -1;
        b += got;
        n -= (size_t)got;
    }
    return 1;
}

/* The markers: their entries are what the counter looks for. noipa: called
 * and kept apart, never merged with each other or inlined. */
__attribute__((noipa)) void arm_count_begin(void)
{
    __asm volatile("" ::: "memory");
}

__attribute__((noipa)) void arm_count_end(void)
{
    __asm volatile("" ::: "memory");
}

static uint16_t profile[PLIM_DET_MAX_SAMPLES];
static uint64_t work[(PLIM_DET_WORK_BYTES(PLIM_DET_MAX_SAMPLES) + 7u) / 8u];

static void line(int64_t index, uint32_t n, int ret, const plim_det_result_t *r)
{
    char out[128], *p = out;
    const int64_t f[7] = {index, n, ret, r->status, r->valid, r->position_q16, r->bits};
    for (int i = 0; i < 7; i++) {
        p = fmt_i64(p, f[i]);
        *p++ = i < 6 ? ' ' : '\n';
    }
    put(out, (size_t)(p - out));
}

static int run(int argc, char **argv)
{
    if (argc != 2) {
        put("usage: arm-count PROFILES.bin\n", 30);
        return 2;
    }
    long fd = sys3(SYS_OPEN, (long)argv[1], 0, 0);
    if (fd < 0) {
        put("arm-count: cannot open the profiles\n", 36);
        return 1;
    }
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &plim_seq_default);
    plim_det_result_t res = {0};

    arm_count_begin();
    arm_count_end();
    line(-1, 0, 0, &res);

    for (int64_t index = 0;; index++) {
        uint32_t n;
        int got = read_all(fd, &n, sizeof n);
        if (got == 0)
            return 0;
        if (got < 0)
            return 1;
        if (n > PLIM_DET_MAX_SAMPLES) {
            /* longer than the buffer: skipped, read past its samples */
            for (uint32_t k = 0; k < n; k++)
                if (read_all(fd, profile, 2) != 1)
                    return 1;
            continue;
        }
        if (read_all(fd, profile, (size_t)n * 2u) != 1)
            return 1;
        arm_count_begin();
        int ret = plim_det_run(&cfg, profile, n, work, sizeof work, &res);
        arm_count_end();
        line(index, n, ret, &res);
    }
}

__attribute__((noreturn, used)) void arm_count_start(uint32_t *sp)
{
    int argc = (int)sp[0];
    char **argv = (char **)(void *)(sp + 1);
    int rc = run(argc, argv);
    for (;;)
        (void)sys3(SYS_EXIT, rc, 0, 0);
}

/* Linux's entry: sp points at argc, then argv[] */
__attribute__((naked, noreturn)) void _start(void)
{
    __asm volatile("mov r0, sp\n\tbl arm_count_start\n");
}
