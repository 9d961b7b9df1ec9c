/*
 * source.h - where plim-sensor's frames come from (board layer).
 *
 * A source hands out one frame at a time: a camera frame (h rows), or a
 * line profile (h == 1). Each source paces itself: a camera by its frame
 * rate, a file or the simulated axis by the rate asked for. The buffer a
 * source hands out stays valid until its next call to next() or close().
 *
 * Sources (spec strings, as given to --source):
 *   profiles:PATH   text profiles, one per line (docs/conventions.md section 3), '-' = stdin
 *   frames:DIR      binary PGM frames in DIR, in name order, looping
 *   sim[:k=v,...]   the simulated axis (source_sim.c)
 *   libcamera[:ID]  the board's camera (source_libcamera.cpp, compiled when
 *                   libcamera-dev is present)
 */
#ifndef PLIM_BOARD_SOURCE_H
#define PLIM_BOARD_SOURCE_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct plim_frame_buf {
    const void *pixels;       /* h rows of w samples, row stride `stride` bytes */
    uint32_t w;               /* samples per row (128..4096 to be readable) */
    uint32_t h;               /* rows; 1 for a line profile */
    uint32_t bytes_per_px;    /* 1 (uint8) or 2 (uint16, host order) */
    size_t stride;            /* bytes from one row to the next */
    uint64_t exposure_end_ns; /* CLOCK_MONOTONIC, ns: end of exposure (a camera's
                               * sensor timestamp plus exposure time, or the moment
                               * a file line or simulated frame became available) */
    uint32_t exposure_us;     /* exposure time, us (0 when not known) */
    uint64_t seq;             /* the source's frame number, from 0 */
} plim_frame_buf_t;

/* next() results */
#define PLIM_SRC_FRAME 1  /* *f holds a frame */
#define PLIM_SRC_END 0    /* no more frames (a file ended); keep the last result */
#define PLIM_SRC_BAD 2    /* this frame is unusable (message in err); go on */
#define PLIM_SRC_ERROR -1 /* the source failed (message in err); stop */

typedef struct plim_source plim_source_t;
struct plim_source {
    /* Wait for the next frame and describe it in *f. Returns one of the
     * PLIM_SRC_ codes above; err (errlen bytes) gets a one-line message for
     * PLIM_SRC_BAD and PLIM_SRC_ERROR. */
    int (*next)(plim_source_t *s, plim_frame_buf_t *f, char *err, size_t errlen);
    /* Release everything the source holds. */
    void (*close)(plim_source_t *s);
    void *priv;
    const char *name; /* "profiles", "frames", "sim", "libcamera" */
};

/* plim_source_open() results besides 0 */
#define PLIM_SRC_EOPEN -1  /* the source exists but cannot be opened now (a file, a camera) */
#define PLIM_SRC_EUSAGE -2 /* the spec itself is wrong: unknown kind, bad key or value */

/* Open the source named by `spec` (see above), pacing files and the
 * simulated axis at rate_hz frames per second (> 0). Returns 0, or
 * PLIM_SRC_EOPEN / PLIM_SRC_EUSAGE with a one-line message in err. */
int plim_source_open(plim_source_t *s, const char *spec, double rate_hz, char *err, size_t errlen);

/* The individual sources (arg: the text after "kind:", or "" when absent);
 * each returns as plim_source_open() does. */
int plim_src_profiles_open(plim_source_t *s, const char *arg, double rate_hz, char *err, size_t errlen);
int plim_src_frames_open(plim_source_t *s, const char *arg, double rate_hz, char *err, size_t errlen);
int plim_src_sim_open(plim_source_t *s, const char *arg, double rate_hz, char *err, size_t errlen);
int plim_src_libcamera_open(plim_source_t *s, const char *arg, double rate_hz, char *err, size_t errlen);

/* profiles:PATH only: at the end of the file, start again from its first
 * line (soak tests). A file without a single profile still ends. */
void plim_src_profiles_loop(plim_source_t *s, int loop);

/* 1 when this build has the libcamera source. */
int plim_src_have_libcamera(void);

/* CLOCK_MONOTONIC now, ns. */
uint64_t plim_now_ns(void);

/* Sleep until CLOCK_MONOTONIC reaches t_ns (no-op when it has passed). */
void plim_sleep_until_ns(uint64_t t_ns);

#ifdef __cplusplus
}
#endif

#endif /* PLIM_BOARD_SOURCE_H */
