/*
 * board_io.h - what plim-detect and plim-sensor share on the host side of
 * the core: text profiles and PGM frames in (docs/conventions.md section 3;
 * board layer: malloc allowed). Readings come from the device layer
 * (firmware/device/measure.h).
 */
#ifndef PLIM_BOARD_IO_H
#define PLIM_BOARD_IO_H

#include <stddef.h>
#include <stdint.h>

#include "plim/detect.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The index of the first control byte (NUL, 0x01..0x1F but tab, CR and LF,
 * DEL) in line[0..len), or -1 when there is none. A line with one is bad
 * input as a whole: as a C string it would end early, or carry bytes no
 * profile has. */
long plim_io_control_byte(const char *line, size_t len);

/* 1 when a profile line carries no profile: empty, blank, or a comment ('#'). */
int plim_io_skip_line(const char *line);

/* A trajectory line's leading t=MICROSECONDS token (docs/conventions.md
 * section 8), if any: 1 with *t_us set and *rest pointing after it, 0 when
 * the line has none, -1 when it is malformed (not digits, not followed by a
 * separator, beyond 64 bits). */
int plim_io_time_token(char *line, uint64_t *t_us, char **rest);

/* Split a text profile line (samples separated by spaces, tabs or commas)
 * into at most `max` samples (0..65535). Modifies `line`. Returns the count,
 * or -1 with *bad the offending sample (1-based) and *why the reason. */
long plim_io_parse_profile(char *line, uint16_t *out, size_t max, size_t *bad, const char **why);

/* A binary PGM (P5): 8-bit (maxval < 256) or 16-bit big-endian samples,
 * returned as a malloc'd buffer of w*h samples of *bpp bytes (16-bit ones in
 * host order); NULL with *why set. */
void *plim_io_read_pgm(const char *path, uint32_t *w, uint32_t *h, uint32_t *bpp, const char **why);

#ifdef __cplusplus
}
#endif

#endif /* PLIM_BOARD_IO_H */
