/*
 * config_store.h - the sensor's configuration file: a text of name=value
 * lines closed by a CRC-32 line (zlib), saved atomically.
 *
 * Save writes PATH.tmp, fsyncs it, renames it over PATH and fsyncs the
 * directory: a crash at any instant leaves the old file or the new one.
 * Load checks the CRC, so a torn or edited file is reported as corrupt.
 */
#ifndef PLIM_BOARD_CONFIG_STORE_H
#define PLIM_BOARD_CONFIG_STORE_H

#include <stddef.h>

#define PLIM_CFG_MAX_TEXT 4096u /* bytes of name=value text, at most */

/* load results */
#define PLIM_CFG_LOADED 1
#define PLIM_CFG_MISSING 0
#define PLIM_CFG_CORRUPT -1

/* Save `text` (name=value lines, at most PLIM_CFG_MAX_TEXT bytes) to path.
 * Returns 0, or -1 with a message in err; on failure the old file stands. */
int plim_cfg_save(const char *path, const char *text, char *err, size_t errlen);

/* Load path's text (NUL-terminated, the CRC line removed) into text (cap
 * bytes). Returns PLIM_CFG_LOADED, PLIM_CFG_MISSING (no file), or
 * PLIM_CFG_CORRUPT with the reason in err (unreadable, too long, bad CRC). */
int plim_cfg_load(const char *path, char *text, size_t cap, char *err, size_t errlen);

#endif /* PLIM_BOARD_CONFIG_STORE_H */
