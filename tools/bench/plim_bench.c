/*
 * plim_bench.c - speed of the core on this machine (host build).
 *
 *   plim-bench seq     sequence library: lookup, jump-ahead, init, memory
 *
 * Times are wall-clock nanoseconds per call (CLOCK_MONOTONIC), the best of
 * five runs of a loop over 4,096 precomputed random inputs.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "plim/seq.h"

#define NIN 4096u
#define RUNS 5

static plim_seq_t seq;
static uint32_t windows[NIN], indices[NIN];
static volatile uint32_t sink;

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static uint32_t rng = 88172645u;
static uint32_t next_rand(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 17;
    rng ^= rng << 5;
    return rng;
}

typedef enum { OP_LOCATE, OP_DLOG, OP_BIT, OP_STATE } op_t;

/* Best-of-RUNS ns per call of `op` over the prepared inputs, `reps` passes. */
static double time_op(op_t op, unsigned reps)
{
    double best = 1e30;
    for (int run = 0; run < RUNS; run++) {
        uint32_t acc = 0;
        double t0 = now_ns();
        for (unsigned r = 0; r < reps; r++) {
            for (uint32_t i = 0; i < NIN; i++) {
                uint32_t k = 0;
                switch (op) {
                case OP_LOCATE: plim_seq_locate(&seq, windows[i], PLIM_DIR_FORWARD, &k); break;
                case OP_DLOG: plim_seq_locate_dlog(&seq, windows[i], PLIM_DIR_FORWARD, &k); break;
                case OP_BIT: k = (uint32_t)plim_seq_bit(&seq, indices[i]); break;
                case OP_STATE: plim_seq_state(&seq, indices[i], &k); break;
                }
                acc += k;
            }
        }
        double dt = (now_ns() - t0) / ((double)reps * NIN);
        sink = acc;
        if (dt < best)
            best = dt;
    }
    return best;
}

static int prepare(unsigned m, uint32_t id)
{
    int err = plim_seq_init_id(&seq, m, id);
    if (err != PLIM_OK) {
        fprintf(stderr, "plim-bench: M=%u ID %u: %s\n", m, id, plim_strerror(err));
        return err;
    }
    for (uint32_t i = 0; i < NIN; i++) {
        indices[i] = next_rand() % seq.period;
        plim_seq_state(&seq, indices[i], &windows[i]);
        uint32_t k;
        plim_seq_locate_dlog(&seq, windows[i], PLIM_DIR_FORWARD, &k);
        if (k != indices[i]) {
            fprintf(stderr, "plim-bench: M=%u: lookup mismatch\n", m);
            return PLIM_E_INTERNAL;
        }
    }
    return PLIM_OK;
}

static double time_init(unsigned m)
{
    uint32_t poly;
    plim_seq_poly(m, 0, &poly);
    double best = 1e30;
    for (int run = 0; run < RUNS; run++) {
        double t0 = now_ns();
        for (int i = 0; i < 20; i++)
            plim_seq_init(&seq, m, poly);
        double dt = (now_ns() - t0) / 20.0;
        if (dt < best)
            best = dt;
    }
    return best;
}

static int bench_seq(void)
{
    printf("# plim-bench seq: ns per call, best of %d runs over %u random inputs\n", RUNS, NIN);
    printf("# sizeof(plim_seq_t) = %zu bytes; default-tape table = %zu bytes\n",
           sizeof(plim_seq_t), sizeof plim_seq16_table);
    printf("%-4s %-10s %12s %12s %12s %12s %12s\n", "M", "poly", "locate_ns",
           "dlog_ns", "bit_ns", "state_ns", "init_ns");
    for (unsigned m = PLIM_SEQ_MIN_DEGREE; m <= PLIM_SEQ_MAX_DEGREE; m++) {
        if (prepare(m, 0) != PLIM_OK)
            return 1;
        unsigned reps = seq.table ? 200u : 4u;
        double loc = time_op(OP_LOCATE, reps);
        double dl = time_op(OP_DLOG, 4u);
        double bit = time_op(OP_BIT, 20u);
        double st = time_op(OP_STATE, 20u);
        uint32_t poly = seq.poly;
        double init = time_init(m);
        printf("%-4u 0x%-8X %12.1f %12.1f %12.1f %12.1f %12.0f%s\n", m, poly, loc,
               dl, bit, st, init, m == 16u ? "  (table)" : "");
    }
    return 0;
}

int main(int argc, char **argv)
{
    if (argc == 2 && strcmp(argv[1], "seq") == 0)
        return bench_seq();
    fprintf(stderr, "usage: plim-bench seq\n");
    return 2;
}
