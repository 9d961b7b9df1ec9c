/*
 * source.c - the source dispatcher, the clock, and the two file sources:
 * text profiles (profiles:PATH) and PGM frames (frames:DIR). See source.h.
 */
#include <dirent.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "board_io.h"
#include "source.h"

uint64_t plim_now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
}

void plim_sleep_until_ns(uint64_t t_ns)
{
    struct timespec ts = {(time_t)(t_ns / 1000000000u), (long)(t_ns % 1000000000u)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR)
        ;
}

int plim_src_have_libcamera(void)
{
#ifdef PLIM_HAVE_LIBCAMERA
    return 1;
#else
    return 0;
#endif
}

#ifndef PLIM_HAVE_LIBCAMERA
int plim_src_libcamera_open(plim_source_t *s, const char *arg, double rate_hz, char *err,
                            size_t errlen)
{
    (void)s, (void)arg, (void)rate_hz;
    snprintf(err, errlen, "--source libcamera: this build has no libcamera source (libcamera-dev "
                          "was not installed when it was built, or PLIM_LIBCAMERA=0)");
    return PLIM_SRC_EUSAGE;
}
#endif

int plim_source_open(plim_source_t *s, const char *spec, double rate_hz, char *err, size_t errlen)
{
    static const struct {
        const char *kind;
        int (*open)(plim_source_t *, const char *, double, char *, size_t);
        int needs_arg;
    } kinds[] = {{"profiles", plim_src_profiles_open, 1},
                 {"frames", plim_src_frames_open, 1},
                 {"sim", plim_src_sim_open, 0},
                 {"libcamera", plim_src_libcamera_open, 0}};
    if (!(rate_hz > 0.0 && rate_hz <= 100000.0)) {
        snprintf(err, errlen, "--rate must be in (0, 100000] frames per second");
        return PLIM_SRC_EUSAGE;
    }
    const char *colon = strchr(spec, ':');
    const size_t klen = colon ? (size_t)(colon - spec) : strlen(spec);
    const char *arg = colon ? colon + 1 : "";
    for (size_t i = 0; i < sizeof kinds / sizeof kinds[0]; i++) {
        if (strlen(kinds[i].kind) != klen || strncmp(spec, kinds[i].kind, klen) != 0)
            continue;
        if (kinds[i].needs_arg && *arg == '\0') {
            snprintf(err, errlen, "--source %s needs a path: %s:PATH", kinds[i].kind, kinds[i].kind);
            return PLIM_SRC_EUSAGE;
        }
        memset(s, 0, sizeof *s);
        return kinds[i].open(s, arg, rate_hz, err, errlen);
    }
    snprintf(err, errlen, "--source '%s': unknown source (profiles:PATH, frames:DIR, sim[:k=v,...], "
                          "libcamera[:ID])", spec);
    return PLIM_SRC_EUSAGE;
}

/* ------------------------------------------------------------ profiles */

typedef struct {
    FILE *in;
    int is_stdin;
    char *path;
    char *line;
    size_t cap;
    long lineno;
    int loop;
    uint64_t seq, t0_ns, period_ns;
    uint64_t seq_at_pass; /* seq when the current pass over the file began */
    int have_t;           /* a t= line seen in this pass: */
    uint64_t t_base_us;   /* its time, */
    uint64_t t_anchor_ns; /* when it was served */
    uint64_t t_last_us;   /* the last t= of this pass */
    uint16_t profile[PLIM_DET_MAX_SAMPLES];
} profiles_t;

void plim_src_profiles_loop(plim_source_t *s, int loop)
{
    if (s->next == NULL || strcmp(s->name, "profiles") != 0)
        return;
    profiles_t *p = s->priv;
    p->loop = loop && !p->is_stdin;
}

static int profiles_next(plim_source_t *s, plim_frame_buf_t *f, char *err, size_t errlen)
{
    profiles_t *p = s->priv;
    ssize_t got = -1;
    for (;;) {
        if (!p->in || (got = getline(&p->line, &p->cap, p->in)) == -1) {
            if (!p->loop || !p->in || p->seq == p->seq_at_pass)
                return PLIM_SRC_END;
            rewind(p->in); /* --loop: again from the first line */
            p->lineno = 0;
            p->seq_at_pass = p->seq;
            p->have_t = 0;
            continue;
        }
        p->lineno++;
        if (plim_io_control_byte(p->line, (size_t)got) >= 0 || !plim_io_skip_line(p->line))
            break;
    }
    const uint64_t seq = p->seq++;
    /* the frame's time: its t= (the trajectory's own clock, from when its
     * first t= line was served), else one period after the last */
    const long ctl = plim_io_control_byte(p->line, (size_t)got);
    char *samples = p->line;
    uint64_t t_us = 0;
    const int tt = ctl >= 0 ? 0 : plim_io_time_token(p->line, &t_us, &samples);
    uint64_t due = p->t0_ns + seq * p->period_ns;
    if (tt > 0 && (!p->have_t || t_us >= p->t_last_us)) {
        if (!p->have_t) {
            p->have_t = 1;
            p->t_base_us = t_us;
            p->t_anchor_ns = due > plim_now_ns() ? due : plim_now_ns();
        }
        p->t_last_us = t_us;
        due = p->t_anchor_ns + (t_us - p->t_base_us) * 1000u;
    }
    plim_sleep_until_ns(due);
    if (ctl >= 0) {
        snprintf(err, errlen, "%s: line %ld: byte %ld is a control character (0x%02x)", p->path,
                 p->lineno, ctl + 1, (unsigned char)p->line[ctl]);
        return PLIM_SRC_BAD;
    }
    if (tt < 0 || (tt > 0 && p->t_last_us != t_us)) {
        snprintf(err, errlen, "%s: line %ld: %s", p->path, p->lineno,
                 tt < 0 ? "t= must be a whole number of microseconds, then a space"
                        : "t= goes back in time (the times must not decrease)");
        return PLIM_SRC_BAD;
    }
    size_t bad = 0;
    const char *why = "";
    long n = plim_io_parse_profile(samples, p->profile, PLIM_DET_MAX_SAMPLES, &bad, &why);
    if (n < 0) {
        snprintf(err, errlen, "%s: line %ld: sample %zu %s", p->path, p->lineno, bad, why);
        return PLIM_SRC_BAD;
    }
    if (n < (long)PLIM_DET_MIN_SAMPLES) {
        snprintf(err, errlen, "%s: line %ld: %ld samples; a profile has 128..4096", p->path,
                 p->lineno, n);
        return PLIM_SRC_BAD;
    }
    f->pixels = p->profile;
    f->w = (uint32_t)n;
    f->h = 1;
    f->bytes_per_px = 2;
    f->stride = (size_t)n * 2u;
    f->exposure_end_ns = tt > 0 ? due : plim_now_ns();
    f->exposure_us = 0;
    f->seq = seq;
    return PLIM_SRC_FRAME;
}

static void profiles_close(plim_source_t *s)
{
    profiles_t *p = s->priv;
    if (!p)
        return;
    if (p->in && !p->is_stdin)
        fclose(p->in);
    free(p->line);
    free(p->path);
    free(p);
    s->priv = NULL;
}

int plim_src_profiles_open(plim_source_t *s, const char *arg, double rate_hz, char *err,
                           size_t errlen)
{
    profiles_t *p = calloc(1, sizeof *p);
    if (!p) {
        snprintf(err, errlen, "out of memory");
        return -1;
    }
    p->is_stdin = strcmp(arg, "-") == 0;
    p->in = p->is_stdin ? stdin : fopen(arg, "r");
    p->path = strdup(p->is_stdin ? "<stdin>" : arg);
    if (!p->in || !p->path) {
        snprintf(err, errlen, "--source profiles:%s: %s", arg, strerror(errno));
        if (p->in && !p->is_stdin)
            fclose(p->in);
        free(p->path);
        free(p);
        return -1;
    }
    p->period_ns = (uint64_t)(1e9 / rate_hz);
    p->t0_ns = plim_now_ns();
    s->priv = p;
    s->next = profiles_next;
    s->close = profiles_close;
    s->name = "profiles";
    return 0;
}

/* ------------------------------------------------------------ frames */

typedef struct {
    char *dir;
    char **names;
    size_t count;
    uint64_t seq, t0_ns, period_ns;
    void *img;
} frames_t;

static int cmp_names(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

static int frames_next(plim_source_t *s, plim_frame_buf_t *f, char *err, size_t errlen)
{
    frames_t *p = s->priv;
    plim_sleep_until_ns(p->t0_ns + p->seq * p->period_ns);
    free(p->img);
    p->img = NULL;
    const uint64_t seq = p->seq++;
    const char *name = p->names[seq % p->count];
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", p->dir, name);
    uint32_t w = 0, h = 0, bpp = 1;
    const char *why = "";
    p->img = plim_io_read_pgm(path, &w, &h, &bpp, &why);
    if (!p->img) {
        snprintf(err, errlen, "%s: %s", path, why);
        return PLIM_SRC_BAD;
    }
    f->pixels = p->img;
    f->w = w;
    f->h = h;
    f->bytes_per_px = bpp;
    f->stride = (size_t)w * bpp;
    f->exposure_end_ns = plim_now_ns();
    f->exposure_us = 0;
    f->seq = seq;
    return PLIM_SRC_FRAME;
}

static void frames_close(plim_source_t *s)
{
    frames_t *p = s->priv;
    if (!p)
        return;
    for (size_t i = 0; i < p->count; i++)
        free(p->names[i]);
    free(p->names);
    free(p->dir);
    free(p->img);
    free(p);
    s->priv = NULL;
}

int plim_src_frames_open(plim_source_t *s, const char *arg, double rate_hz, char *err,
                         size_t errlen)
{
    DIR *d = opendir(arg);
    if (!d) {
        snprintf(err, errlen, "--source frames:%s: %s", arg, strerror(errno));
        return -1;
    }
    frames_t *p = calloc(1, sizeof *p);
    size_t cap = 0;
    struct dirent *e;
    int ok = p != NULL;
    while (ok && (e = readdir(d)) != NULL) {
        const size_t len = strlen(e->d_name);
        if (len < 5 || strcmp(e->d_name + len - 4, ".pgm") != 0)
            continue;
        if (p->count == cap) {
            cap = cap ? 2 * cap : 64;
            char **grown = realloc(p->names, cap * sizeof *grown);
            if (!grown) {
                ok = 0;
                break;
            }
            p->names = grown;
        }
        if (!(p->names[p->count] = strdup(e->d_name)))
            ok = 0;
        else
            p->count++;
    }
    closedir(d);
    if (ok && p->count == 0) {
        snprintf(err, errlen, "--source frames:%s: no .pgm files in the directory", arg);
        ok = -1;
    }
    if (ok == 1 && !(p->dir = strdup(arg)))
        ok = 0;
    if (ok != 1) {
        if (ok == 0)
            snprintf(err, errlen, "out of memory");
        if (p) {
            s->priv = p;
            frames_close(s);
        }
        return -1;
    }
    qsort(p->names, p->count, sizeof *p->names, cmp_names);
    p->period_ns = (uint64_t)(1e9 / rate_hz);
    p->t0_ns = plim_now_ns();
    s->priv = p;
    s->next = frames_next;
    s->close = frames_close;
    s->name = "frames";
    return 0;
}
