/*
 * plim_bench.c - speed of the core on this machine (host build).
 *
 *   plim-bench seq            sequence library: lookup, jump-ahead, init, memory
 *   plim-bench det FILE       detector: ns per profile for each N in FILE
 *   plim-bench track FILE PRIORS
 *                             the same profiles cold (plim_det_run) and tracked
 *                             (plim_det_run_prior, line j of PRIORS for profile j)
 *   plim-bench traj [--cold-every N] FILE
 *                             FILE as one trajectory (lines may begin with
 *                             t=MICROSECONDS) through plim_measure_profile(),
 *                             tracking on and off: ns per frame
 *   plim-bench track --once FILE PRIORS
 *                             each profile once cold, once tracked, untimed: for
 *                             valgrind --tool=callgrind (instructions per call)
 *
 * Times are wall-clock nanoseconds per call (CLOCK_MONOTONIC), the best of
 * five runs. seq: a loop over 4,096 precomputed random inputs. det: a loop
 * over every profile of one N in FILE (profiles as in docs/conventions.md section 3, one
 * per line), plim_det_run() with the default configuration for family 16
 * ID 0 and a static workspace of PLIM_DET_WORK_BYTES(4096) bytes, against
 * one plain summing pass over the same profiles (same loop structure).
 * track: PRIORS holds one line per profile of FILE, "LO HI PPB REVERSE": the
 * range of the reading in bits, the pitch hint in pixels per bit (0:
 * none), 0 forward or 1 reverse; the same loop times both calls.
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "measure.h"
#include "plim/detect.h"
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
    /* plim_seq_poly() tests candidates from the nearest stored polynomial:
     * its time over every ID the firmware holds */
    printf("# plim_seq_poly: us per call, best of %d runs for each ID held\n", RUNS);
    printf("%-4s %6s %12s %12s %8s\n", "M", "ids", "mean_us", "max_us", "max_id");
    for (unsigned m = PLIM_SEQ_MIN_DEGREE; m <= PLIM_SEQ_MAX_DEGREE; m++) {
        const uint32_t ids = plim_seq_shipped_ids(m);
        double sum = 0, worst = 0;
        uint32_t worst_id = 0;
        for (uint32_t id = 0; id < ids; id++) {
            double best = 1e30;
            for (int run = 0; run < RUNS; run++) {
                uint32_t poly;
                double t0 = now_ns();
                if (plim_seq_poly(m, id, &poly) != PLIM_OK)
                    return 1;
                double dt = now_ns() - t0;
                if (dt < best)
                    best = dt;
            }
            sum += best;
            if (best > worst) {
                worst = best;
                worst_id = id;
            }
        }
        printf("%-4u %6u %12.1f %12.1f %8u\n", m, ids, sum / ids / 1e3, worst / 1e3, worst_id);
    }
    return 0;
}

/* ------------------------------------------------------------ detector */

#define MAX_N PLIM_DET_MAX_SAMPLES
#define MAX_SIZES 64u

typedef struct profile {
    uint32_t n;
    uint16_t *samples;
    int has_t;     /* the line began with t=MICROSECONDS */
    uint64_t t_us; /* then that time */
} profile_t;

static profile_t *profiles;
static size_t nprofiles, capprofiles;
/* Detector workspace: static, 8-byte aligned, sized for the largest N. */
static uint64_t det_work[(PLIM_DET_WORK_BYTES(MAX_N) + 7u) / 8u];
static volatile uint64_t sum_sink;
static volatile int32_t det_sink;

/* Parse one text line (docs/conventions.md section 3) into buf; returns the sample
 * count, 0 for a line to skip, -1 when malformed (message in *why). */
static long parse_line(const char *line, uint16_t *buf, size_t cap, const char **why)
{
    const char *p = line;
    long count = 0;
    while (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n')
        p++;
    if (*p == '\0' || *p == '#')
        return 0;
    for (;;) {
        while (*p == ' ' || *p == '\t' || *p == ',' || *p == '\r' || *p == '\n')
            p++;
        if (*p == '\0')
            break;
        if (*p < '0' || *p > '9') {
            *why = "not an unsigned integer";
            return -1;
        }
        char *end;
        errno = 0;
        unsigned long v = strtoul(p, &end, 10);
        if (errno != 0 || v > 65535ul) {
            *why = "sample outside 0..65535";
            return -1;
        }
        if (*end != '\0' && *end != ' ' && *end != '\t' && *end != ',' && *end != '\r' &&
            *end != '\n') {
            *why = "not an unsigned integer";
            return -1;
        }
        if ((size_t)count >= cap) {
            *why = "more than 4096 samples";
            return -1;
        }
        buf[count++] = (uint16_t)v;
        p = end;
    }
    if (count < (long)PLIM_DET_MIN_SAMPLES) {
        *why = "fewer than 128 samples";
        return -1;
    }
    return count;
}

static int load_profiles(const char *path)
{
    FILE *f = fopen(path, "r");
    if (f == NULL) {
        fprintf(stderr, "plim-bench: %s: %s\n", path, strerror(errno));
        return 1;
    }
    static uint16_t buf[MAX_N];
    char *line = NULL;
    size_t linecap = 0;
    unsigned long lineno = 0;
    int bad = 0;
    while (getline(&line, &linecap, f) >= 0) {
        lineno++;
        const char *why = "";
        /* a trajectory's line may begin with t=MICROSECONDS (traj) */
        const char *q = line;
        int has_t = 0;
        uint64_t t_us = 0;
        while (*q == ' ' || *q == '\t')
            q++;
        if (q[0] == 't' && q[1] == '=') {
            char *end;
            t_us = strtoull(q + 2, &end, 10);
            has_t = 1;
            q = end;
        }
        long count = parse_line(q, buf, MAX_N, &why);
        if (count == 0)
            continue;
        if (count < 0) {
            fprintf(stderr, "plim-bench: %s:%lu: %s\n", path, lineno, why);
            bad = 1;
            continue;
        }
        if (nprofiles == capprofiles) {
            size_t cap = capprofiles ? 2u * capprofiles : 256u;
            profile_t *np = realloc(profiles, cap * sizeof *np);
            if (np == NULL) {
                bad = 1;
                break;
            }
            profiles = np;
            capprofiles = cap;
        }
        uint16_t *copy = malloc((size_t)count * sizeof *copy);
        if (copy == NULL) {
            bad = 1;
            break;
        }
        memcpy(copy, buf, (size_t)count * sizeof *copy);
        profiles[nprofiles].n = (uint32_t)count;
        profiles[nprofiles].samples = copy;
        profiles[nprofiles].has_t = has_t;
        profiles[nprofiles].t_us = t_us;
        nprofiles++;
    }
    free(line);
    fclose(f);
    if (bad)
        return 1;
    if (nprofiles == 0) {
        fprintf(stderr, "plim-bench: %s: no profiles\n", path);
        return 1;
    }
    return 0;
}

typedef enum { PASS_DET, PASS_SUM, PASS_TRACK } pass_t;

/* track: the prior of each profile (index as in profiles[]) */
static plim_det_prior_t *priors;

/* One pass over the profiles of one N: the detector on each, or a plain sum
 * of each profile's samples (the result stored to a volatile sink so that the
 * compiler keeps the loop, otherwise optimised as usual). Returns the number
 * of valid readings (detector) or 0. */
static uint32_t one_pass(pass_t what, const plim_det_config_t *cfg,
                         const profile_t *const *set, uint32_t count)
{
    uint32_t valid = 0;
    for (uint32_t j = 0; j < count; j++) {
        /* through a volatile read: no pass can be merged with the next */
        const profile_t *volatile vp = set[j];
        const profile_t *pr = vp;
        if (what == PASS_DET) {
            plim_det_result_t res;
            (void)plim_det_run(cfg, pr->samples, pr->n, det_work, sizeof det_work, &res);
            valid += res.valid;
            det_sink = res.status;
        } else if (what == PASS_TRACK) {
            plim_det_result_t res;
            (void)plim_det_run_prior(cfg, &priors[pr - profiles], pr->samples, pr->n, det_work,
                                     sizeof det_work, &res);
            valid += res.valid;
            det_sink = res.status;
        } else {
            uint64_t acc = 0;
            const uint16_t *p = pr->samples;
            for (uint32_t i = 0; i < pr->n; i++)
                acc += p[i];
            sum_sink = acc;
        }
    }
    return valid;
}

/* Best-of-RUNS ns per profile; each run repeats the pass `reps` times. */
static double time_pass(pass_t what, const plim_det_config_t *cfg,
                        const profile_t *const *set, uint32_t count, uint32_t reps)
{
    double best = 1e30;
    for (int run = 0; run < RUNS; run++) {
        double t0 = now_ns();
        for (uint32_t r = 0; r < reps; r++)
            (void)one_pass(what, cfg, set, count);
        double dt = (now_ns() - t0) / ((double)reps * count);
        if (dt < best)
            best = dt;
    }
    return best;
}

/* Repetitions of the pass so that one run lasts about 20 ms. */
static uint32_t calibrate(pass_t what, const plim_det_config_t *cfg,
                          const profile_t *const *set, uint32_t count)
{
    double t0 = now_ns();
    (void)one_pass(what, cfg, set, count);
    double dt = now_ns() - t0;
    if (dt < 1.0)
        dt = 1.0;
    double reps = 20e6 / dt;
    if (reps < 1.0)
        reps = 1.0;
    if (reps > 1e6)
        reps = 1e6;
    return (uint32_t)reps;
}

static int cmp_u32(const void *a, const void *b)
{
    uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
    return (x > y) - (x < y);
}

static int bench_det(const char *path)
{
    if (load_profiles(path) != 0)
        return 1;
    plim_seq_t tape;
    int err = plim_seq_init_id(&tape, 16u, 0u);
    if (err != PLIM_OK) {
        fprintf(stderr, "plim-bench: M=16 ID 0: %s\n", plim_strerror(err));
        return 1;
    }
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &tape);

    uint32_t sizes[MAX_SIZES], nsizes = 0;
    for (size_t j = 0; j < nprofiles; j++) {
        uint32_t k = 0;
        while (k < nsizes && sizes[k] != profiles[j].n)
            k++;
        if (k == nsizes) {
            if (nsizes == MAX_SIZES) {
                fprintf(stderr, "plim-bench: more than %u profile lengths\n", MAX_SIZES);
                return 1;
            }
            sizes[nsizes++] = profiles[j].n;
        }
    }
    qsort(sizes, nsizes, sizeof sizes[0], cmp_u32);

    const profile_t **set = malloc(nprofiles * sizeof *set);
    if (set == NULL)
        return 1;
    printf("# plim-bench det %s: ns per profile, best of %d runs (CLOCK_MONOTONIC)\n", path, RUNS);
    printf("# plim_det_run: family 16 ID 0, default config, static workspace of "
           "PLIM_DET_WORK_BYTES(%u) = %zu bytes\n", MAX_N, (size_t)PLIM_DET_WORK_BYTES(MAX_N));
    printf("# sum: one plain pass summing the same profile's samples (uint64 accumulator, "
           "-O2, result to a volatile sink)\n");
    printf("%-6s %8s %12s %12s %8s %8s\n", "N", "profiles", "det_ns", "sum_ns", "ratio", "valid");
    for (uint32_t k = 0; k < nsizes; k++) {
        uint32_t count = 0;
        for (size_t j = 0; j < nprofiles; j++)
            if (profiles[j].n == sizes[k])
                set[count++] = &profiles[j];
        uint32_t valid = one_pass(PASS_DET, &cfg, set, count);
        uint32_t reps_det = calibrate(PASS_DET, &cfg, set, count);
        double det_ns = time_pass(PASS_DET, &cfg, set, count, reps_det);
        uint32_t reps_sum = calibrate(PASS_SUM, &cfg, set, count);
        double sum_ns = time_pass(PASS_SUM, &cfg, set, count, reps_sum);
        printf("%-6u %8u %12.1f %12.1f %8.1f %8.3f\n", sizes[k], count, det_ns, sum_ns,
               sum_ns > 0.0 ? det_ns / sum_ns : 0.0, (double)valid / (double)count);
    }
    free(set);
    for (size_t j = 0; j < nprofiles; j++)
        free(profiles[j].samples);
    free(profiles);
    return 0;
}

/* One call each way, kept out of line so that callgrind counts each on its
 * own (inclusive instructions of bench_cold_call and bench_track_call). */
__attribute__((noinline)) int bench_cold_call(const plim_det_config_t *cfg, const profile_t *pr,
                                              plim_det_result_t *res);
__attribute__((noinline)) int bench_track_call(const plim_det_config_t *cfg,
                                               const plim_det_prior_t *prior,
                                               const profile_t *pr, plim_det_result_t *res);
int bench_cold_call(const plim_det_config_t *cfg, const profile_t *pr, plim_det_result_t *res)
{
    return plim_det_run(cfg, pr->samples, pr->n, det_work, sizeof det_work, res);
}
int bench_track_call(const plim_det_config_t *cfg, const plim_det_prior_t *prior,
                     const profile_t *pr, plim_det_result_t *res)
{
    return plim_det_run_prior(cfg, prior, pr->samples, pr->n, det_work, sizeof det_work, res);
}

/* The priors file: one line "LO HI PPB REVERSE" per profile loaded. */
static int load_priors(const char *path)
{
    FILE *f = fopen(path, "r");
    if (f == NULL) {
        fprintf(stderr, "plim-bench: %s: %s\n", path, strerror(errno));
        return 1;
    }
    priors = calloc(nprofiles, sizeof *priors);
    if (priors == NULL) {
        fclose(f);
        return 1;
    }
    char line[256];
    size_t j = 0;
    unsigned long lineno = 0;
    int bad = 0;
    while (fgets(line, sizeof line, f) != NULL) {
        lineno++;
        if (line[0] == '#' || line[strspn(line, " \t\r\n")] == '\0')
            continue;
        double lo, hi, ppb;
        unsigned rev;
        char extra;
        if (sscanf(line, "%lf %lf %lf %u %c", &lo, &hi, &ppb, &rev, &extra) != 4 || rev > 1u ||
            !(lo >= -1e9 && hi <= 1e12 && lo <= hi) || !(ppb >= 0.0 && ppb <= 64.0)) {
            fprintf(stderr, "plim-bench: %s:%lu: not \"LO HI PPB REVERSE\" (bits, bits, "
                    "px 0..64, 0 or 1)\n", path, lineno);
            bad = 1;
            break;
        }
        if (j == nprofiles) {
            fprintf(stderr, "plim-bench: %s:%lu: more priors than the %zu profiles\n", path,
                    lineno, nprofiles);
            bad = 1;
            break;
        }
        priors[j].lo_q16 = (int64_t)(lo * 65536.0);
        priors[j].hi_q16 = (int64_t)(hi * 65536.0);
        priors[j].ppb_q16 = (uint32_t)(ppb * 65536.0 + 0.5);
        priors[j].reverse = (uint8_t)rev;
        j++;
    }
    fclose(f);
    if (!bad && j != nprofiles) {
        fprintf(stderr, "plim-bench: %s: %zu priors for %zu profiles\n", path, j, nprofiles);
        bad = 1;
    }
    return bad;
}

static int bench_track(const char *path, const char *prior_path, int once)
{
    if (load_profiles(path) != 0 || load_priors(prior_path) != 0)
        return 1;
    plim_seq_t tape;
    int err = plim_seq_init_id(&tape, 16u, 0u);
    if (err != PLIM_OK) {
        fprintf(stderr, "plim-bench: M=16 ID 0: %s\n", plim_strerror(err));
        return 1;
    }
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &tape);
    /* each profile once each way (a bad prior is the file's fault: say which) */
    uint32_t vc = 0, vt = 0;
    for (size_t j = 0; j < nprofiles; j++) {
        plim_det_result_t res;
        (void)bench_cold_call(&cfg, &profiles[j], &res);
        vc += res.valid;
        err = bench_track_call(&cfg, &priors[j], &profiles[j], &res);
        if (err == PLIM_E_CONFIG) {
            fprintf(stderr, "plim-bench: %s: prior %zu out of range for the tape\n", prior_path,
                    j + 1u);
            return 1;
        }
        vt += res.valid;
    }
    if (once) {
        printf("# plim-bench track --once %s %s: %zu profiles, once each: %u valid cold, %u "
               "tracked\n", path, prior_path, nprofiles, vc, vt);
        return 0;
    }
    uint32_t sizes[MAX_SIZES], nsizes = 0;
    for (size_t j = 0; j < nprofiles; j++) {
        uint32_t k = 0;
        while (k < nsizes && sizes[k] != profiles[j].n)
            k++;
        if (k == nsizes) {
            if (nsizes == MAX_SIZES) {
                fprintf(stderr, "plim-bench: more than %u profile lengths\n", MAX_SIZES);
                return 1;
            }
            sizes[nsizes++] = profiles[j].n;
        }
    }
    qsort(sizes, nsizes, sizeof sizes[0], cmp_u32);
    const profile_t **set = malloc(nprofiles * sizeof *set);
    if (set == NULL)
        return 1;
    printf("# plim-bench track %s %s: ns per profile, best of %d x %d runs, cold and tracked "
           "alternating (CLOCK_MONOTONIC)\n", path, prior_path, RUNS, RUNS);
    printf("# cold: plim_det_run; tracked: plim_det_run_prior with the profile's prior; "
           "family 16 ID 0, default config\n");
    printf("%-6s %8s %12s %12s %8s %8s %8s\n", "N", "profiles", "cold_ns", "track_ns", "ratio",
           "v_cold", "v_track");
    for (uint32_t k = 0; k < nsizes; k++) {
        uint32_t count = 0;
        for (size_t j = 0; j < nprofiles; j++)
            if (profiles[j].n == sizes[k])
                set[count++] = &profiles[j];
        vc = one_pass(PASS_DET, &cfg, set, count);
        vt = one_pass(PASS_TRACK, &cfg, set, count);
        /* the two alternate, run by run, so that a change of the machine's
         * speed meets both */
        const uint32_t rc = calibrate(PASS_DET, &cfg, set, count);
        const uint32_t rt = calibrate(PASS_TRACK, &cfg, set, count);
        double c_ns = 1e30, t_ns = 1e30;
        for (int run = 0; run < RUNS; run++) {
            double x = time_pass(PASS_DET, &cfg, set, count, rc);
            c_ns = x < c_ns ? x : c_ns;
            x = time_pass(PASS_TRACK, &cfg, set, count, rt);
            t_ns = x < t_ns ? x : t_ns;
        }
        printf("%-6u %8u %12.1f %12.1f %8.3f %8.3f %8.3f\n", sizes[k], count, c_ns, t_ns,
               c_ns > 0.0 ? t_ns / c_ns : 0.0, (double)vc / (double)count,
               (double)vt / (double)count);
    }
    free(set);
    return 0;
}

/* traj: the profiles of FILE as one trajectory through plim_measure_profile()
 * (the device layer, docs/tracking.md), tracking on (cold every cold_every
 * frames, the fast path, the fall-backs) and off (every frame cold), at
 * their t= times (else 100 frames/s). Best of RUNS x RUNS passes over the
 * whole trajectory, each from a fresh context, on and off alternating. */
static uint64_t traj_work[(PLIM_DET_WORK_BYTES(MAX_N) + 7u) / 8u];

static double traj_pass(const plim_det_config_t *cfg, const plim_track_config_t *tc,
                        uint32_t *valid, uint32_t *fast)
{
    static plim_measure_t m;
    plim_reading_t r;
    if (plim_measure_init(&m, cfg, tc, traj_work, sizeof traj_work) != PLIM_OK)
        return -1.0;
    uint32_t v = 0;
    const double t0 = now_ns();
    for (size_t j = 0; j < nprofiles; j++) {
        const uint64_t t = profiles[j].has_t ? profiles[j].t_us : (uint64_t)j * 10000u;
        (void)plim_measure_profile(&m, profiles[j].samples, profiles[j].n, t, &r);
        v += r.valid;
    }
    const double dt = now_ns() - t0;
    *valid = v;
    *fast = m.fast_runs - m.fast_fallbacks;
    return dt / (double)nprofiles;
}

static int bench_traj(const char *path, unsigned cold_every)
{
    if (load_profiles(path) != 0)
        return 1;
    plim_seq_t tape;
    if (plim_seq_init_id(&tape, 16u, 0u) != PLIM_OK)
        return 1;
    plim_det_config_t cfg;
    plim_det_config_default(&cfg, &tape);
    plim_track_config_t on, off;
    plim_track_config_default(&on);
    if (cold_every > 0u)
        on.cold_every = cold_every;
    plim_track_config_default(&off);
    off.on = 0;
    double best_on = 1e300, best_off = 1e300;
    uint32_t v_on = 0, v_off = 0, f_on = 0, f_off = 0;
    for (int run = 0; run < RUNS * RUNS; run++) {
        const double a = traj_pass(&cfg, &on, &v_on, &f_on);
        const double b = traj_pass(&cfg, &off, &v_off, &f_off);
        if (a < 0.0 || b < 0.0)
            return 1;
        best_on = a < best_on ? a : best_on;
        best_off = b < best_off ? b : best_off;
    }
    printf("# plim-bench traj %s: ns per frame through plim_measure_profile(), best of %d "
           "passes, tracking on (cold_every %u) and off alternating (CLOCK_MONOTONIC)\n",
           path, RUNS * RUNS, (unsigned)on.cold_every);
    printf("%-8s %12s %12s %8s %8s %8s %8s\n", "frames", "cold_ns", "track_ns", "ratio", "v_cold",
           "v_track", "fast");
    printf("%-8zu %12.0f %12.0f %8.3f %8u %8u %8u\n", nprofiles, best_off, best_on,
           best_on / best_off, v_off, v_on, f_on);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc == 3 && strcmp(argv[1], "traj") == 0)
        return bench_traj(argv[2], 0u);
    if (argc == 5 && strcmp(argv[1], "traj") == 0 && strcmp(argv[2], "--cold-every") == 0)
        return bench_traj(argv[4], (unsigned)strtoul(argv[3], NULL, 10));
    if (argc == 2 && strcmp(argv[1], "seq") == 0)
        return bench_seq();
    if (argc == 3 && strcmp(argv[1], "det") == 0)
        return bench_det(argv[2]);
    if (argc == 4 && strcmp(argv[1], "track") == 0)
        return bench_track(argv[2], argv[3], 0);
    if (argc == 5 && strcmp(argv[1], "track") == 0 && strcmp(argv[2], "--once") == 0)
        return bench_track(argv[3], argv[4], 1);
    fprintf(stderr, "usage: plim-bench seq\n       plim-bench det PROFILES.txt\n"
                    "       plim-bench track [--once] PROFILES.txt PRIORS.txt\n"
                    "       plim-bench traj [--cold-every N] TRAJECTORY.txt\n");
    return 2;
}
