/*
 * config_store.c - atomic, checksummed configuration file (see config_store.h).
 *
 * File format (text):
 *     # plim-sensor configuration
 *     slave=1
 *     ...
 *     crc32=1a2b3c4d
 * where the CRC-32 (the port's crc32: zlib's on Linux) covers every byte
 * before the crc32 line.
 *
 * The logic only: every file operation is a call of the port
 * (plim_store_ops_t), so the same code runs on the POSIX port
 * (config_store_posix.c), on a board's flash, and on the tests' emulator.
 */
#include <errno.h>
#include <stdio.h>
#include <string.h>

#include "config_store.h"

#define HEADER "# plim-sensor configuration (name=value; the crc32 line checks the rest)\n"

/* The whole file, and PATH split, for one save or one load at a time (not
 * reentrant). */
static char file_buf[sizeof HEADER + PLIM_CFG_MAX_TEXT + 64u];
#define TMP_SUFFIX ".tmp"

/* PATH split into its directory and its name (and the name of PATH.tmp) */
typedef struct {
    char dir[PLIM_CFG_MAX_PATH + 1u];
    char name[PLIM_CFG_MAX_PATH + 1u];
    char tmp[PLIM_CFG_MAX_PATH + sizeof TMP_SUFFIX];
} split_t;
static split_t split; /* PATH split, for one save or one load at a time */

/* 0, or -1 with the reason in err */
static int split_path(const char *path, split_t *sp, char *err, size_t errlen)
{
    const size_t len = strlen(path);
    if (len == 0u || len > PLIM_CFG_MAX_PATH) {
        snprintf(err, errlen, "%s: a configuration path has 1 to %u bytes", path,
                 PLIM_CFG_MAX_PATH);
        return -1;
    }
    const char *slash = strrchr(path, '/');
    const char *name = slash ? slash + 1 : path;
    if (*name == '\0' || strcmp(name, ".") == 0 || strcmp(name, "..") == 0) {
        snprintf(err, errlen, "%s: not a file name", path);
        return -1;
    }
    if (!slash)
        memcpy(sp->dir, ".", 2);
    else if (slash == path)
        memcpy(sp->dir, "/", 2);
    else {
        memcpy(sp->dir, path, (size_t)(slash - path));
        sp->dir[slash - path] = '\0';
    }
    memcpy(sp->name, name, strlen(name) + 1u);
    snprintf(sp->tmp, sizeof sp->tmp, "%s%s", name, TMP_SUFFIX);
    return 0;
}

static const char *reason(int rc)
{
    return strerror(rc < 0 ? -rc : rc);
}

/* the message of a failed save step: "PATH: save: STEP WHAT: reason" */
static int save_failed(char *err, size_t errlen, const char *path, const char *step,
                       const char *what, int rc)
{
    snprintf(err, errlen, "%s: save: %s %s: %s", path, step, what, reason(rc));
    return -1;
}

int plim_cfg_save_ops(const plim_store_ops_t *ops, const char *path, const char *text, char *err,
                      size_t errlen)
{
    const size_t len = strlen(text);
    if (len > PLIM_CFG_MAX_TEXT) {
        snprintf(err, errlen, "configuration text too long (%zu bytes)", len);
        return -1;
    }
    for (const char *l = text; l; l = strchr(l, '\n') ? strchr(l, '\n') + 1 : NULL) {
        if (strncmp(l, "crc32=", 6) == 0) {
            snprintf(err, errlen, "configuration text has a line 'crc32=...' of its own");
            return -1;
        }
    }
    if (split_path(path, &split, err, errlen) != 0)
        return -1;
    char *buf = file_buf;
    const int newline = len == 0u || text[len - 1u] == '\n';
    int n = snprintf(buf, sizeof file_buf, "%s%s%s", HEADER, text, newline ? "" : "\n");
    const unsigned long crc = ops->crc32(ops->arg, 0u, buf, (size_t)n);
    n += snprintf(buf + n, sizeof file_buf - (size_t)n, "crc32=%08lx\n", crc);

    void *arg = ops->arg;
    const int dir = ops->open_dir(arg, split.dir);
    if (dir < 0)
        return save_failed(err, errlen, path, "open directory", split.dir, dir);
    /* a stale PATH.tmp (a save cut short, or anything planted there) */
    int rc = ops->unlink(arg, dir, split.tmp);
    if (rc < 0 && rc != -ENOENT) {
        save_failed(err, errlen, path, "remove stale", split.tmp, rc);
        goto close_dir;
    }
    const int file = ops->create(arg, dir, split.tmp);
    if (file < 0) {
        save_failed(err, errlen, path, "create", split.tmp, file);
        goto close_dir;
    }
    for (size_t done = 0; done < (size_t)n;) {
        const long w = ops->write(arg, file, buf + done, (size_t)n - done);
        if (w <= 0) {
            save_failed(err, errlen, path, "write", split.tmp, w < 0 ? (int)w : -EIO);
            goto close_file;
        }
        done += (size_t)w;
    }
    rc = ops->sync(arg, file);
    if (rc < 0) {
        save_failed(err, errlen, path, "fsync", split.tmp, rc);
        goto close_file;
    }
    rc = ops->close(arg, file);
    if (rc < 0) { /* the handle is gone all the same */
        save_failed(err, errlen, path, "close", split.tmp, rc);
        goto remove_tmp;
    }
    rc = ops->rename(arg, dir, split.tmp, split.name);
    if (rc < 0) {
        snprintf(err, errlen, "%s: save: rename %s over %s: %s", path, split.tmp, split.name,
                 reason(rc));
        goto remove_tmp;
    }
    /* the new file is in place; this makes the rename itself durable */
    rc = ops->sync_dir(arg, dir);
    if (rc < 0) {
        save_failed(err, errlen, path, "fsync directory", split.dir, rc);
        goto close_dir;
    }
    rc = ops->close_dir(arg, dir);
    if (rc < 0)
        return save_failed(err, errlen, path, "close directory", split.dir, rc);
    return 0;

close_file:
    (void)ops->close(arg, file);
remove_tmp:
    (void)ops->unlink(arg, dir, split.tmp);
close_dir:
    (void)ops->close_dir(arg, dir);
    return -1;
}

/* Read the whole file into buf (cap bytes, the last kept for a NUL), its
 * length in *len: 0, 1 when it does not fit, or a negative errno. */
static int read_all(const plim_store_ops_t *ops, int file, char *buf, size_t cap, size_t *len)
{
    size_t n = 0;
    for (;;) {
        const long r = ops->read(ops->arg, file, buf + n, cap - 1u - n);
        if (r < 0)
            return (int)r;
        if (r == 0)
            break;
        n += (size_t)r;
        if (n == cap - 1u) {
            char more;
            const long m = ops->read(ops->arg, file, &more, 1u);
            if (m < 0)
                return (int)m;
            if (m > 0)
                return 1;
            break;
        }
    }
    *len = n;
    return 0;
}

int plim_cfg_load_ops(const plim_store_ops_t *ops, const char *path, char *text, size_t cap,
                      char *err, size_t errlen)
{
    if (split_path(path, &split, err, errlen) != 0)
        return PLIM_CFG_CORRUPT;
    void *arg = ops->arg;
    const int dir = ops->open_dir(arg, split.dir);
    if (dir == -ENOENT)
        return PLIM_CFG_MISSING;
    if (dir < 0) {
        snprintf(err, errlen, "%s: open directory %s: %s", path, split.dir, reason(dir));
        return PLIM_CFG_CORRUPT;
    }
    const int file = ops->open(arg, dir, split.name);
    if (file < 0) {
        (void)ops->close_dir(arg, dir);
        if (file == -ENOENT)
            return PLIM_CFG_MISSING;
        if (file == -ELOOP)
            snprintf(err, errlen, "%s: a symbolic link, not followed (the configuration is a "
                                  "regular file; a save replaces the link)", path);
        else if (file == -EINVAL)
            snprintf(err, errlen, "%s: not a regular file", path);
        else
            snprintf(err, errlen, "%s: %s", path, reason(file));
        return PLIM_CFG_CORRUPT;
    }
    char *buf = file_buf;
    size_t n = 0;
    const int rrc = read_all(ops, file, buf, sizeof file_buf, &n);
    /* nothing was written: a failed close changes nothing that was read */
    (void)ops->close(arg, file);
    (void)ops->close_dir(arg, dir);
    if (rrc == 1) {
        snprintf(err, errlen, "%s: longer than a configuration file can be", path);
        return PLIM_CFG_CORRUPT;
    }
    if (rrc < 0) {
        snprintf(err, errlen, "%s: read: %s", path, reason(rrc));
        return PLIM_CFG_CORRUPT;
    }
    buf[n] = '\0';
    char *crc_line = strstr(buf, "crc32=");
    while (crc_line && crc_line != buf && crc_line[-1] != '\n')
        crc_line = strstr(crc_line + 1, "crc32=");
    /* the closing line is exactly "crc32=" + 8 hex digits + "\n", and the end */
    unsigned long want = 0;
    int good = crc_line != NULL && crc_line + 15 == buf + n && crc_line[14] == '\n';
    for (int i = 6; good && i < 14; i++) {
        const char h = crc_line[i];
        const int d = h >= '0' && h <= '9'   ? h - '0'
                      : h >= 'a' && h <= 'f' ? h - 'a' + 10
                      : h >= 'A' && h <= 'F' ? h - 'A' + 10
                                             : -1;
        if (d < 0)
            good = 0;
        else
            want = want * 16u + (unsigned long)d;
    }
    if (!good) {
        snprintf(err, errlen, "%s: no closing crc32 line (torn or edited file)", path);
        return PLIM_CFG_CORRUPT;
    }
    const unsigned long sum = ops->crc32(ops->arg, 0u, buf, (size_t)(crc_line - buf));
    if (sum != want) {
        snprintf(err, errlen, "%s: CRC-32 %08lx, the file says %08lx (corrupt)", path, sum, want);
        return PLIM_CFG_CORRUPT;
    }
    *crc_line = '\0';
    const char *body = buf;
    if (strncmp(body, HEADER, sizeof HEADER - 1u) == 0)
        body += sizeof HEADER - 1u;
    if (strlen(body) + 1u > cap) {
        snprintf(err, errlen, "%s: longer than a configuration file can be", path);
        return PLIM_CFG_CORRUPT;
    }
    memcpy(text, body, strlen(body) + 1u);
    return PLIM_CFG_LOADED;
}
