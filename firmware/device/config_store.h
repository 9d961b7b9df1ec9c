/*
 * config_store.h - the sensor's configuration file: a text of name=value
 * lines closed by a CRC-32 line (the port's CRC: zlib's on Linux), saved
 * atomically. Device layer: no OS call, the port does them.
 *
 * The store's logic (config_store.c) makes no OS call: every file
 * operation goes through a port, plim_store_ops_t. plim_store_posix
 * (config_store_posix.c) is the port the sensor uses; a microcontroller
 * board puts its flash file system behind the same struct, and the tests
 * put an emulator there that fails any one operation or cuts the power
 * after it (tests/firmware/store_emu.c).
 *
 * A save, step by step (each step one call of the port):
 *   open_dir   the directory of PATH, once; every step below is relative
 *              to that handle, so the directory cannot be swapped
 *              under the save
 *   unlink     a stale PATH.tmp (a link is removed itself; "not there"
 *              is no error)
 *   create     PATH.tmp, exclusively and never through a link
 *   write...   the whole file (as many calls as the port needs)
 *   sync       PATH.tmp's data made durable
 *   close      PATH.tmp
 *   rename     PATH.tmp over PATH (a link at PATH is replaced, not
 *              followed)
 *   sync_dir   the rename made durable
 *   close_dir
 * A power cut at any instant leaves the old file or the new one; once
 * the save has returned 0 it is the new one. A save that fails at a step
 * up to the rename leaves the old file as it was (PATH.tmp removed). A
 * failure at sync_dir or close_dir comes after the rename: the new file
 * is in place and loads, but is not known to survive a power cut, so the
 * save still reports failure (and the sensor keeps "unsaved changes").
 *
 * Load reads PATH only if it is a regular file, and never through a
 * symbolic link (the store owns PATH and replaces a link there at the
 * next save). The CRC finds a torn or edited file.
 *
 * No static buffer: a save or a load holds the whole file on its own stack
 * (PLIM_CFG_FILE_BYTES, and PATH's directory and PATH.tmp's name; tools/
 * size.sh reports the stack), so saves and loads of different files may
 * run at once.
 */
#ifndef PLIM_DEVICE_CONFIG_STORE_H
#define PLIM_DEVICE_CONFIG_STORE_H

#include <stddef.h>
#include <stdint.h>

#define PLIM_CFG_MAX_TEXT 1024u /* bytes of name=value text, at most (about 500 are used) */
#define PLIM_CFG_MAX_PATH 256u /* bytes of PATH, at most (PATH.tmp is 4 more) */
/* bytes of the file, at most: the header line, the text, its newline and
 * the CRC line, with room to spare (a longer file does not load) */
#define PLIM_CFG_FILE_BYTES (74u + PLIM_CFG_MAX_TEXT + 64u)

/* load results */
#define PLIM_CFG_LOADED 1
#define PLIM_CFG_MISSING 0
#define PLIM_CFG_CORRUPT -1

/*
 * The file operations the store needs. Every function returns >= 0 on
 * success (a handle, a byte count or 0) or a negative errno value on
 * failure; a port retries EINTR itself. Handles are the port's own small
 * integers (POSIX: file descriptors). `arg` is passed back to each call.
 */
typedef struct plim_store_ops {
    /* open the directory `dir` (a path), for the handle of every call below */
    int (*open_dir)(void *arg, const char *dir);
    /* make the directory's entries (created, renamed, removed) durable */
    int (*sync_dir)(void *arg, int dir);
    int (*close_dir)(void *arg, int dir);
    /* remove the entry `name` of dir (a link itself, never its target);
     * -ENOENT when there is none */
    int (*unlink)(void *arg, int dir, const char *name);
    /* create `name` in dir for writing: it must not exist (-EEXIST, even
     * for a link, dangling or not); returns a file handle */
    int (*create)(void *arg, int dir, const char *name);
    /* open `name` in dir for reading, never through a link: -ENOENT when
     * there is none, -ELOOP when it is a symbolic link, -EINVAL when it
     * is not a regular file; returns a file handle */
    int (*open)(void *arg, int dir, const char *name);
    /* write up to len bytes: the number written (> 0) */
    long (*write)(void *arg, int file, const void *buf, size_t len);
    /* read up to cap bytes: the number read, 0 at the end */
    long (*read)(void *arg, int file, void *buf, size_t cap);
    /* make the file's data durable */
    int (*sync)(void *arg, int file);
    int (*close)(void *arg, int file);
    /* rename `from` over `to` in dir, atomically; an entry `to` (a link
     * included) is replaced, never followed */
    int (*rename)(void *arg, int dir, const char *from, const char *to);
    /* the CRC-32 (IEEE 802.3, as zlib's crc32) of len bytes, continuing crc */
    uint32_t (*crc32)(void *arg, uint32_t crc, const void *buf, size_t len);
    /* the text of errno value e (> 0) for a message (POSIX: strerror);
     * NULL: the messages say "error E" */
    const char *(*strerror)(void *arg, int e);
    void *arg;
} plim_store_ops_t;

/* The POSIX port (openat, renameat, fsync, zlib's crc32;
 * firmware/board/linux/config_store_posix.c). */
extern const plim_store_ops_t plim_store_posix;

/* Save `text` (name=value lines, at most PLIM_CFG_MAX_TEXT bytes) to
 * path through ops. Returns 0, or -1 with a message in err naming path
 * and the step that failed ("PATH: save: fsync PATH.tmp: ..."). */
int plim_cfg_save_ops(const plim_store_ops_t *ops, const char *path, const char *text, char *err,
                      size_t errlen);

/* Load path's text (NUL-terminated, the CRC line removed) into text (cap
 * bytes) through ops. Returns PLIM_CFG_LOADED, PLIM_CFG_MISSING (no file),
 * or PLIM_CFG_CORRUPT with the reason in err, naming path (unreadable, a
 * link, not a regular file, too long, bad CRC). */
int plim_cfg_load_ops(const plim_store_ops_t *ops, const char *path, char *text, size_t cap,
                      char *err, size_t errlen);

#endif /* PLIM_DEVICE_CONFIG_STORE_H */
