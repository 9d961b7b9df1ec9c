/*
 * source_sim.c - the simulated axis: line profiles of a tape moving back and
 * forth under a line sensor (board layer, source.h).
 *
 * The renderer is independent of the detector: it uses the core's sequence
 * API for the bits (seq.h) and nothing else of the core. Per frame:
 *
 *  1. geometry (docs/conventions.md sections 2-3): bit k occupies tape coordinate [k, k+1)
 *     (in bits; one bit = pitch_um), sample i covers sensor coordinate
 *     [i, i+1), the reference point is N/2, and the tape coordinate at
 *     sensor coordinate x is  u(x) = pos_bits + d * (x - N/2) / ppb,
 *     d = +1 forward, -1 reverse;
 *  2. exact box integration of the reflectance (1.0 for a '0' bit, `black`
 *     for a '1' bit, piecewise constant) over each sample, partial bits
 *     included; with dirt > 0, dirt fixed on the tape: blobs 0.5..3 bits
 *     wide on a quarter-bit grid, dark (0..0.3 of white) or bright
 *     (0.9..1.1), covering the fraction `dirt` of the travel, drawn once
 *     from the seed (so they move through the view with the tape), the
 *     reflectance then piecewise constant on quarter bits;
 *  3. motion blur: the mean of step 2 over SIM_SUB sub-exposures spread
 *     evenly over the exposure, each at the trajectory's position of its
 *     own time (the sub-exposure times are symmetric about the frame time,
 *     which is the middle of the exposure and the time of the truth);
 *  4. optical blur: discrete convolution with a sampled Gaussian of sigma
 *     blur * ppb samples, cut at 4 sigma and normalised, edges clamped;
 *  5. illumination level * 65535 for white, Gaussian noise of sigma
 *     (white - black) / cnr (xorshift64* seeded through splitmix64,
 *     Box-Muller), rounding and clamping to 0..65535.
 *
 * Trajectory (host/plim/simaxis.py reproduces it from the frame number):
 * frame seq is at t = seq / rate_hz s, and
 *     position_mm(t) = start_mm + amp_mm * sin(2 pi t / period_s),
 *     pos_bits = position_mm * 1000 / pitch_um.
 * The whole travel, with the view and the motion during one exposure, must
 * lie on the tape (0 .. 2^degree - 1 bits); open() refuses it otherwise.
 */
#include <ctype.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "plim/seq.h"
#include "source.h"

#define SIM_SUB 8u /* sub-exposures per frame (motion blur) */

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* ------------------------------------------------------------ parameters */

enum {
    P_N, P_PPB, P_START, P_AMP, P_PERIOD, P_DEGREE, P_ID, P_PITCH, P_REVERSE,
    P_CNR, P_BLUR, P_LEVEL, P_BLACK, P_EXPOSURE, P_SEED, P_DIRT, P_COUNT
};

typedef enum { K_INT, K_REAL, K_U64 } key_kind_t;

typedef struct sim_key {
    const char *name;
    key_kind_t kind;
    double def, lo, hi; /* lo > hi: no range (start_mm: the travel check rules) */
    const char *range;  /* as printed in messages */
} sim_key_t;

static const sim_key_t sim_keys[P_COUNT] = {
    [P_N] = {"n", K_INT, 1024, 128, 4096, "128..4096"},
    [P_PPB] = {"ppb", K_REAL, 5, 2.5, 12, "2.5..12"},
    [P_START] = {"start_mm", K_REAL, 1000, 1, 0, "any, the travel on the tape"},
    [P_AMP] = {"amp_mm", K_REAL, 50, 0, 100000, "0..100000"},
    [P_PERIOD] = {"period_s", K_REAL, 10, 0.1, 3600, "0.1..3600"},
    [P_DEGREE] = {"degree", K_INT, 16, PLIM_SEQ_MIN_DEGREE, PLIM_SEQ_MAX_DEGREE, "7..24"},
    [P_ID] = {"id", K_INT, 0, 0, 1e9, "0..family size - 1"},
    [P_PITCH] = {"pitch_um", K_REAL, 1000, 1, 100000, "1..100000"},
    [P_REVERSE] = {"reverse", K_INT, 0, 0, 1, "0|1"},
    [P_CNR] = {"cnr", K_REAL, 60, 5, 1e6, "5..1e6"},
    [P_BLUR] = {"blur", K_REAL, 0.3, 0, 1, "0..1"},
    [P_LEVEL] = {"level", K_REAL, 0.6, 0.1, 0.95, "0.1..0.95"},
    [P_BLACK] = {"black", K_REAL, 0.2, 0, 0.6, "0..0.6"},
    [P_EXPOSURE] = {"exposure_us", K_REAL, 500, 0, 100000, "0..100000"},
    [P_SEED] = {"seed", K_U64, 1, 0, 0, "0..2^64-1"},
    [P_DIRT] = {"dirt", K_REAL, 0, 0, 0.15, "0..0.15"},
};

/* ----------------------------------------------------------------- state */

typedef struct sim {
    double p[P_COUNT];
    uint64_t seed;
    uint32_t n;
    double ppb, dir, black;
    double white_dn, noise_dn; /* white level and noise sigma, counts */
    double exposure_s, rate_hz;
    plim_seq_t seq;
    uint32_t *bits;     /* tape bits bit0 .. bit0 + nbits - 1, packed LSB first */
    int64_t bit0;
    uint32_t nbits;
    float *cell;        /* dirt > 0: reflectance per quarter bit of that range */
    double *kernel;     /* 2 * krad + 1 taps */
    uint32_t krad;
    double *acc, *tmp;  /* n each */
    uint16_t *out;      /* n */
    uint64_t t0_ns, frame;
    uint64_t rng;
    int have_spare;
    double spare;
} sim_t;

/* ----------------------------------------------------------------- noise */

static uint64_t splitmix64(uint64_t *x)
{
    uint64_t z = (*x += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static uint64_t xorshift64s(uint64_t *x)
{
    *x ^= *x >> 12;
    *x ^= *x << 25;
    *x ^= *x >> 27;
    return *x * 0x2545F4914F6CDD1Dull;
}

/* Standard normal deviate (Box-Muller, both deviates used). */
static double gauss(sim_t *sm)
{
    if (sm->have_spare) {
        sm->have_spare = 0;
        return sm->spare;
    }
    const double u1 = ((double)(xorshift64s(&sm->rng) >> 11) + 1.0) * 0x1p-53; /* (0, 1] */
    const double u2 = (double)(xorshift64s(&sm->rng) >> 11) * 0x1p-53;         /* [0, 1) */
    const double r = sqrt(-2.0 * log(u1));
    sm->spare = r * sin(2.0 * M_PI * u2);
    sm->have_spare = 1;
    return r * cos(2.0 * M_PI * u2);
}

/* -------------------------------------------------------------- geometry */

static double position_mm(const sim_t *sm, double t)
{
    return sm->p[P_START] + sm->p[P_AMP] * sin(2.0 * M_PI * t / sm->p[P_PERIOD]);
}

/* Reflectance of bit k (white outside the stored range: never reached, the
 * open-time check keeps the view on the stored part of the tape). */
static double reflectance(const sim_t *sm, int64_t k)
{
    const int64_t j = k - sm->bit0;
    if (j < 0 || j >= (int64_t)sm->nbits)
        return 1.0;
    const uint32_t b = (sm->bits[(uint64_t)j >> 5] >> ((uint64_t)j & 31u)) & 1u;
    return b ? sm->black : 1.0;
}

/* Reflectance of quarter bit q (tape coordinate q / 4), dirt included. */
static double quarter(const sim_t *sm, int64_t q)
{
    const int64_t j = q - 4 * sm->bit0;
    if (j < 0 || j >= 4 * (int64_t)sm->nbits)
        return 1.0;
    return sm->cell[j];
}

/* Mean reflectance over tape coordinates [a, b] (bits) with dirt: exact
 * for the reflectance piecewise constant on quarter bits. */
static double box_mean_dirt(const sim_t *sm, double a, double b)
{
    a *= 4.0;
    b *= 4.0;
    const double fa = floor(a), fb = floor(b);
    const int64_t ka = (int64_t)fa, kb = (int64_t)fb;
    if (ka == kb || b - a <= 0.0)
        return quarter(sm, ka);
    double s = quarter(sm, ka) * (fa + 1.0 - a);
    for (int64_t k = ka + 1; k < kb; k++)
        s += quarter(sm, k);
    s += quarter(sm, kb) * (b - fb);
    return s / (b - a);
}

/* Mean reflectance over tape coordinates [a, b] (bits), exact for the
 * piecewise constant tape. */
static double box_mean(const sim_t *sm, double a, double b)
{
    if (b < a) {
        const double t = a;
        a = b;
        b = t;
    }
    if (sm->cell)
        return box_mean_dirt(sm, a, b);
    const double fa = floor(a), fb = floor(b);
    const int64_t ka = (int64_t)fa, kb = (int64_t)fb;
    if (ka == kb || b - a <= 0.0)
        return reflectance(sm, ka);
    double s = reflectance(sm, ka) * (fa + 1.0 - a);
    for (int64_t k = ka + 1; k < kb; k++)
        s += reflectance(sm, k);
    s += reflectance(sm, kb) * (b - fb);
    return s / (b - a);
}

static void render(sim_t *sm, uint64_t frame)
{
    const uint32_t n = sm->n;
    const double t = (double)frame / sm->rate_hz;
    const double half = 0.5 * (double)n;
    const uint32_t sub = sm->exposure_s > 0.0 ? SIM_SUB : 1u;
    const double bits_per_mm = 1000.0 / sm->p[P_PITCH];
    const double step = sm->dir / sm->ppb; /* du per sample */

    for (uint32_t i = 0; i < n; i++)
        sm->acc[i] = 0.0;
    for (uint32_t j = 0; j < sub; j++) {
        const double tj = t + (((double)j + 0.5) / (double)sub - 0.5) * sm->exposure_s;
        const double pos = position_mm(sm, tj) * bits_per_mm;
        double ua = pos + step * (0.0 - half);
        for (uint32_t i = 0; i < n; i++) {
            const double ub = pos + step * ((double)(i + 1u) - half);
            sm->acc[i] += box_mean(sm, ua, ub);
            ua = ub;
        }
    }
    for (uint32_t i = 0; i < n; i++)
        sm->acc[i] /= (double)sub;

    const double *img = sm->acc;
    if (sm->krad > 0u) {
        const int64_t r = (int64_t)sm->krad, last = (int64_t)n - 1;
        for (int64_t i = 0; i <= last; i++) {
            double s = 0.0;
            for (int64_t k = -r; k <= r; k++) {
                int64_t m = i + k;
                m = m < 0 ? 0 : (m > last ? last : m);
                s += sm->kernel[k + r] * sm->acc[m];
            }
            sm->tmp[i] = s;
        }
        img = sm->tmp;
    }

    for (uint32_t i = 0; i < n; i++) {
        double v = floor(sm->white_dn * img[i] + sm->noise_dn * gauss(sm) + 0.5);
        v = v < 0.0 ? 0.0 : (v > 65535.0 ? 65535.0 : v);
        sm->out[i] = (uint16_t)v;
    }
}

/* Dirt fixed on the tape (see the top): every quarter bit of the stored
 * range gets its bit's reflectance, then blobs overwrite theirs, with gaps
 * drawn so that they cover the fraction dirt of the range. 0, or -1 when
 * out of memory. */
static int make_dirt(sim_t *sm)
{
    const size_t q = 4u * (size_t)sm->nbits;
    sm->cell = malloc((q ? q : 1u) * sizeof *sm->cell);
    if (sm->cell == NULL)
        return -1;
    for (size_t j = 0; j < q; j++)
        sm->cell[j] = (float)reflectance(sm, sm->bit0 + (int64_t)(j / 4u));
    const double mean_width = 1.75 * 4.0, gap = mean_width * (1.0 / sm->p[P_DIRT] - 1.0);
    size_t j = (size_t)(gap * (double)(xorshift64s(&sm->rng) >> 11) * 0x1p-53);
    while (j < q) {
        const size_t w = 2u + (size_t)(xorshift64s(&sm->rng) % 11u); /* 0.5..3 bits */
        const double u = (double)(xorshift64s(&sm->rng) >> 11) * 0x1p-53;
        const float v = (float)(u < 0.5 ? 0.6 * u : 0.9 + 0.4 * (u - 0.5)); /* dark or bright */
        for (size_t k = j; k < j + w && k < q; k++)
            sm->cell[k] = v;
        j += w + (size_t)(2.0 * gap * (double)(xorshift64s(&sm->rng) >> 11) * 0x1p-53) + 1u;
    }
    return 0;
}

/* ------------------------------------------------------------ the source */

static int sim_next(plim_source_t *s, plim_frame_buf_t *f, char *err, size_t errlen)
{
    (void)err;
    (void)errlen;
    sim_t *sm = s->priv;
    const uint64_t frame = sm->frame++;
    /* frame `frame` is exposed around t = frame / rate; its exposure ends
     * half an exposure later. Wait for that moment, then "read it out"
     * (render): like a camera, the frame exists only after its exposure. */
    const uint64_t end_ns = sm->t0_ns + (uint64_t)llround((double)frame * 1e9 / sm->rate_hz +
                                                          sm->p[P_EXPOSURE] * 500.0);
    plim_sleep_until_ns(end_ns);
    render(sm, frame);
    f->pixels = sm->out;
    f->w = sm->n;
    f->h = 1;
    f->bytes_per_px = 2;
    f->stride = (size_t)sm->n * 2u;
    f->exposure_end_ns = end_ns;
    f->exposure_us = (uint32_t)llround(sm->p[P_EXPOSURE]);
    f->seq = frame;
    return PLIM_SRC_FRAME;
}

static void sim_free(sim_t *sm)
{
    if (sm == NULL)
        return;
    free(sm->bits);
    free(sm->cell);
    free(sm->kernel);
    free(sm->acc);
    free(sm->tmp);
    free(sm->out);
    free(sm);
}

static void sim_close(plim_source_t *s)
{
    if (s == NULL)
        return;
    sim_free(s->priv);
    s->priv = NULL;
}

/* ---------------------------------------------------------------- parsing */

/* Decimal number: [+-] digits [. digits] [e [+-] digits]; integers only
 * when !frac. Mirrors the regular expressions of host/plim/simaxis.py. */
static int is_number(const char *v, int frac)
{
    const char *c = v;
    if (*c == '+' || *c == '-')
        c++;
    size_t digits = 0;
    while (isdigit((unsigned char)*c)) {
        c++;
        digits++;
    }
    if (frac && *c == '.') {
        c++;
        while (isdigit((unsigned char)*c)) {
            c++;
            digits++;
        }
    }
    if (digits == 0)
        return 0;
    if (frac && (*c == 'e' || *c == 'E')) {
        c++;
        if (*c == '+' || *c == '-')
            c++;
        if (!isdigit((unsigned char)*c))
            return 0;
        while (isdigit((unsigned char)*c))
            c++;
    }
    return *c == '\0';
}

static char *trim(char *t)
{
    while (isspace((unsigned char)*t))
        t++;
    size_t len = strlen(t);
    while (len > 0 && isspace((unsigned char)t[len - 1]))
        t[--len] = '\0';
    return t;
}

static int parse_value(const sim_key_t *k, const char *v, double *out, uint64_t *u64,
                       char *err, size_t errlen)
{
    if (k->kind == K_U64) {
        if (*v == '\0' || !is_number(v, 0) || *v == '-' ) {
            snprintf(err, errlen, "sim: %s=%s: not an integer in %s", k->name, v, k->range);
            return -1;
        }
        const char *d = (*v == '+') ? v + 1 : v;
        uint64_t x = 0;
        for (; *d; d++) {
            const uint64_t digit = (uint64_t)(*d - '0');
            if (x > (UINT64_MAX - digit) / 10u) {
                snprintf(err, errlen, "sim: %s=%s: out of range %s", k->name, v, k->range);
                return -1;
            }
            x = x * 10u + digit;
        }
        *u64 = x;
        return 0;
    }
    if (!is_number(v, k->kind == K_REAL)) {
        snprintf(err, errlen, "sim: %s=%s: not %s (range %s)", k->name, v,
                 k->kind == K_REAL ? "a number" : "an integer", k->range);
        return -1;
    }
    const double x = strtod(v, NULL);
    if (!isfinite(x) || (k->lo <= k->hi && (x < k->lo || x > k->hi))) {
        snprintf(err, errlen, "sim: %s=%s: out of range %s", k->name, v, k->range);
        return -1;
    }
    *out = x;
    return 0;
}

static int parse_args(sim_t *sm, const char *arg, char *err, size_t errlen)
{
    for (int i = 0; i < P_COUNT; i++)
        sm->p[i] = sim_keys[i].def;
    sm->seed = 1;
    if (arg == NULL || *arg == '\0')
        return 0;
    const size_t len = strlen(arg);
    char *copy = malloc(len + 1u);
    if (copy == NULL) {
        snprintf(err, errlen, "sim: out of memory");
        return -1;
    }
    memcpy(copy, arg, len + 1u);
    int rc = 0;
    char *item = copy;
    while (item != NULL && rc == 0) {
        char *comma = strchr(item, ',');
        if (comma != NULL)
            *comma = '\0';
        char *t = trim(item);
        item = comma != NULL ? comma + 1 : NULL;
        if (*t == '\0')
            continue; /* empty item ("a=1,,b=2", a trailing comma) */
        char *eq = strchr(t, '=');
        if (eq == NULL) {
            snprintf(err, errlen, "sim: '%s' is not key=value", t);
            rc = -1;
            break;
        }
        *eq = '\0';
        char *key = trim(t), *val = trim(eq + 1);
        int found = -1;
        for (int i = 0; i < P_COUNT; i++)
            if (strcmp(key, sim_keys[i].name) == 0)
                found = i;
        if (found < 0) {
            snprintf(err, errlen,
                     "sim: unknown key '%s' (keys: n, ppb, start_mm, amp_mm, period_s, degree, "
                     "id, pitch_um, reverse, cnr, blur, level, black, exposure_us, seed, dirt)",
                     key);
            rc = -1;
            break;
        }
        rc = parse_value(&sim_keys[found], val, &sm->p[found], &sm->seed, err, errlen);
    }
    free(copy);
    if (rc != 0)
        return rc;

    const unsigned degree = (unsigned)sm->p[P_DEGREE];
    const uint32_t ids = plim_seq_shipped_ids(degree);
    if (sm->p[P_ID] >= (double)ids) {
        snprintf(err, errlen, "sim: id=%.0f: out of range 0..%u for degree=%u%s", sm->p[P_ID],
                 ids - 1u, degree,
                 ids == 1u ? " (the firmware tables hold ID 0 only for this degree)" : "");
        return -1;
    }
    return 0;
}

/* The whole travel, with the view and the motion within one exposure, on
 * the tape: fills [*lo, *hi] (bits) and returns 0, or -1 with a message. */
static int check_travel(const sim_t *sm, double *lo, double *hi, char *err, size_t errlen)
{
    const double bits_per_mm = 1000.0 / sm->p[P_PITCH];
    const double view = 0.5 * (double)sm->n / sm->ppb; /* half the view, bits */
    const double speed = sm->p[P_AMP] * 2.0 * M_PI / sm->p[P_PERIOD]; /* mm/s, peak */
    const double motion = 0.5 * speed * sm->exposure_s * bits_per_mm;
    const double period = (double)((1u << (unsigned)sm->p[P_DEGREE]) - 1u);
    *lo = (sm->p[P_START] - sm->p[P_AMP]) * bits_per_mm - view - motion;
    *hi = (sm->p[P_START] + sm->p[P_AMP]) * bits_per_mm + view + motion;
    if (*lo < 0.0 || *hi > period) {
        snprintf(err, errlen,
                 "sim: travel off the tape: start_mm=%g amp_mm=%g (pitch_um=%g, n=%u, ppb=%g) "
                 "needs tape bits %.1f..%.1f, the tape (degree=%u) has 0..%.0f",
                 sm->p[P_START], sm->p[P_AMP], sm->p[P_PITCH], sm->n, sm->ppb, *lo, *hi,
                 (unsigned)sm->p[P_DEGREE], period);
        return -1;
    }
    return 0;
}

int plim_src_sim_open(plim_source_t *s, const char *arg, double rate_hz, char *err, size_t errlen)
{
    if (s == NULL) {
        snprintf(err, errlen, "sim: no source");
        return -1;
    }
    if (!(rate_hz > 0.0) || !isfinite(rate_hz)) {
        snprintf(err, errlen, "sim: rate %g Hz: must be > 0", rate_hz);
        return PLIM_SRC_EUSAGE;
    }
    sim_t *sm = calloc(1, sizeof *sm);
    if (sm == NULL) {
        snprintf(err, errlen, "sim: out of memory");
        return -1;
    }
    if (parse_args(sm, arg, err, errlen) != 0) {
        sim_free(sm);
        return PLIM_SRC_EUSAGE;
    }
    sm->n = (uint32_t)sm->p[P_N];
    sm->ppb = sm->p[P_PPB];
    sm->dir = sm->p[P_REVERSE] != 0.0 ? -1.0 : 1.0;
    sm->black = sm->p[P_BLACK];
    sm->white_dn = sm->p[P_LEVEL] * 65535.0;
    sm->noise_dn = sm->white_dn * (1.0 - sm->black) / sm->p[P_CNR];
    sm->exposure_s = sm->p[P_EXPOSURE] * 1e-6;
    sm->rate_hz = rate_hz;

    double lo, hi;
    if (check_travel(sm, &lo, &hi, err, errlen) != 0) {
        sim_free(sm);
        return PLIM_SRC_EUSAGE;
    }
    const int rc = plim_seq_init_id(&sm->seq, (unsigned)sm->p[P_DEGREE], (uint32_t)sm->p[P_ID]);
    if (rc != PLIM_OK) {
        snprintf(err, errlen, "sim: degree=%.0f id=%.0f: %s", sm->p[P_DEGREE], sm->p[P_ID],
                 plim_strerror(rc));
        sim_free(sm);
        return -1;
    }

    /* The bits the travel can show, one spare on each side. */
    int64_t k0 = (int64_t)floor(lo) - 1, k1 = (int64_t)ceil(hi) + 1;
    if (k0 < 0)
        k0 = 0;
    if (k1 > (int64_t)sm->seq.period)
        k1 = (int64_t)sm->seq.period;
    sm->bit0 = k0;
    sm->nbits = (uint32_t)(k1 - k0);
    const size_t words = ((size_t)sm->nbits + 31u) / 32u + 1u;

    const double sigma = sm->p[P_BLUR] * sm->ppb; /* samples */
    sm->krad = sigma > 0.0 ? (uint32_t)ceil(4.0 * sigma) : 0u;

    sm->bits = calloc(words, sizeof *sm->bits);
    sm->kernel = malloc((2u * (size_t)sm->krad + 1u) * sizeof *sm->kernel);
    sm->acc = malloc((size_t)sm->n * sizeof *sm->acc);
    sm->tmp = malloc((size_t)sm->n * sizeof *sm->tmp);
    sm->out = malloc((size_t)sm->n * sizeof *sm->out);
    if (sm->bits == NULL || sm->kernel == NULL || sm->acc == NULL || sm->tmp == NULL ||
        sm->out == NULL) {
        snprintf(err, errlen, "sim: out of memory");
        sim_free(sm);
        return -1;
    }
    if (sm->nbits > 0u &&
        plim_seq_window(&sm->seq, (uint32_t)k0, sm->nbits, sm->bits, words) != PLIM_OK) {
        snprintf(err, errlen, "sim: cannot generate the tape bits");
        sim_free(sm);
        return -1;
    }

    if (sm->krad > 0u) {
        double sum = 0.0;
        for (uint32_t k = 0; k <= 2u * sm->krad; k++) {
            const double x = (double)k - (double)sm->krad;
            sm->kernel[k] = exp(-0.5 * x * x / (sigma * sigma));
            sum += sm->kernel[k];
        }
        for (uint32_t k = 0; k <= 2u * sm->krad; k++)
            sm->kernel[k] /= sum;
    } else {
        sm->kernel[0] = 1.0;
    }

    uint64_t sx = sm->seed;
    sm->rng = splitmix64(&sx);
    if (sm->rng == 0u)
        sm->rng = 0x9E3779B97F4A7C15ull;
    if (sm->p[P_DIRT] > 0.0 && make_dirt(sm) != 0) {
        snprintf(err, errlen, "sim: out of memory");
        sim_free(sm);
        return -1;
    }
    sm->t0_ns = plim_now_ns();
    sm->frame = 0;

    s->next = sim_next;
    s->close = sim_close;
    s->priv = sm;
    s->name = "sim";
    return 0;
}
