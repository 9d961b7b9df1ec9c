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
#include <string.h>

#include "config_store.h"
#include "text.h"

#define HEADER "# plim-sensor configuration (name=value; the crc32 line checks the rest)\n"

/* The whole file: the header, the text, its newline and the CRC line
 * (on the stack of a save or a load, PLIM_CFG_FILE_BYTES). */
#define FILE_BYTES (sizeof HEADER + PLIM_CFG_MAX_TEXT + 64u)
_Static_assert(FILE_BYTES == PLIM_CFG_FILE_BYTES, "config_store.h states the file's size");
#define TMP_SUFFIX ".tmp"

/* PATH split into its directory and its name (a pointer into PATH), and
 * the name of PATH.tmp */
typedef struct {
    char dir[PLIM_CFG_MAX_PATH + 1u];
    const char *name;
    char tmp[PLIM_CFG_MAX_PATH + sizeof TMP_SUFFIX];
} split_t;

/* 1 when s starts with prefix (strncmp's answer: a NUL in s ends it) */
static int starts(const char *s, const char *prefix)
{
    while (*prefix != '\0' && *s == *prefix) {
        s++;
        prefix++;
    }
    return *prefix == '\0';
}

/* The first line of text that starts with "crc32=", or NULL: every line,
 * the empty one after a last newline too (a NUL ends the text). */
static const char *crc_line_in(const char *text)
{
    for (const char *l = text;;) {
        if (starts(l, "crc32="))
            return l;
        while (*l != '\0' && *l != '\n')
            l++;
        if (*l == '\0')
            return NULL;
        l++;
    }
}

/* 0, or -1 with the reason in err */
static int split_path(const char *path, split_t *sp, char *err, size_t errlen)
{
    const size_t len = plim_strlen(path);
    if (len == 0u || len > PLIM_CFG_MAX_PATH) {
        plim_fmt(err, errlen, "%s: a configuration path has 1 to %u bytes", path,
                 PLIM_CFG_MAX_PATH);
        return -1;
    }
    const char *slash = NULL;
    for (const char *c = path; *c != '\0'; c++)
        if (*c == '/')
            slash = c;
    const char *name = slash ? slash + 1 : path;
    if (*name == '\0' || plim_streq(name, ".") || plim_streq(name, "..")) {
        plim_fmt(err, errlen, "%s: not a file name", path);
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
    sp->name = name;
    const size_t nlen = len - (size_t)(name - path);
    memcpy(sp->tmp, name, nlen);
    memcpy(sp->tmp + nlen, TMP_SUFFIX, sizeof TMP_SUFFIX);
    return 0;
}

/* The text of the port's error rc (a negative errno): the port's strerror,
 * else "error N" in buf. */
typedef char reason_buf_t[24];
static const char *reason(const plim_store_ops_t *ops, int rc, reason_buf_t buf)
{
    const int e = rc < 0 ? -rc : rc;
    if (ops->strerror)
        return ops->strerror(ops->arg, e);
    plim_fmt(buf, sizeof(reason_buf_t), "error %d", e);
    return buf;
}

/* the message of a failed save step: "PATH: save: STEP WHAT: reason" */
static int save_failed(const plim_store_ops_t *ops, char *err, size_t errlen, const char *path,
                       const char *step, const char *what, int rc)
{
    reason_buf_t rb;
    plim_fmt(err, errlen, "%s: save: %s %s: %s", path, step, what, reason(ops, rc, rb));
    return -1;
}

int plim_cfg_save_ops(const plim_store_ops_t *ops, const char *path, const char *text, char *err,
                      size_t errlen)
{
    const size_t len = plim_strlen(text);
    if (len > PLIM_CFG_MAX_TEXT) {
        plim_fmt(err, errlen, "configuration text too long (%zu bytes)", len);
        return -1;
    }
    if (crc_line_in(text) != NULL) {
        plim_fmt(err, errlen, "configuration text has a line 'crc32=...' of its own");
        return -1;
    }
    split_t split;
    if (split_path(path, &split, err, errlen) != 0)
        return -1;
    char buf[FILE_BYTES];
    const int newline = len == 0u || text[len - 1u] == '\n';
    int n = plim_fmt(buf, sizeof buf, "%s%s%s", HEADER, text, newline ? "" : "\n");
    const unsigned long crc = ops->crc32(ops->arg, 0u, buf, (size_t)n);
    n += plim_fmt(buf + n, sizeof buf - (size_t)n, "crc32=%08lx\n", crc);

    void *arg = ops->arg;
    const int dir = ops->open_dir(arg, split.dir);
    if (dir < 0)
        return save_failed(ops, err, errlen, path, "open directory", split.dir, dir);
    /* a stale PATH.tmp (a save cut short, or anything planted there) */
    int rc = ops->unlink(arg, dir, split.tmp);
    if (rc < 0 && rc != -ENOENT) {
        save_failed(ops, err, errlen, path, "remove stale", split.tmp, rc);
        goto close_dir;
    }
    const int file = ops->create(arg, dir, split.tmp);
    if (file < 0) {
        save_failed(ops, err, errlen, path, "create", split.tmp, file);
        goto close_dir;
    }
    for (size_t done = 0; done < (size_t)n;) {
        const long w = ops->write(arg, file, buf + done, (size_t)n - done);
        if (w <= 0) {
            save_failed(ops, err, errlen, path, "write", split.tmp, w < 0 ? (int)w : -EIO);
            goto close_file;
        }
        done += (size_t)w;
    }
    rc = ops->sync(arg, file);
    if (rc < 0) {
        save_failed(ops, err, errlen, path, "fsync", split.tmp, rc);
        goto close_file;
    }
    rc = ops->close(arg, file);
    if (rc < 0) { /* the handle is gone all the same */
        save_failed(ops, err, errlen, path, "close", split.tmp, rc);
        goto remove_tmp;
    }
    rc = ops->rename(arg, dir, split.tmp, split.name);
    if (rc < 0) {
        reason_buf_t rb;
        plim_fmt(err, errlen, "%s: save: rename %s over %s: %s", path, split.tmp, split.name,
                 reason(ops, rc, rb));
        goto remove_tmp;
    }
    /* the new file is in place; this makes the rename itself durable */
    rc = ops->sync_dir(arg, dir);
    if (rc < 0) {
        save_failed(ops, err, errlen, path, "fsync directory", split.dir, rc);
        goto close_dir;
    }
    rc = ops->close_dir(arg, dir);
    if (rc < 0)
        return save_failed(ops, err, errlen, path, "close directory", split.dir, rc);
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
    split_t split;
    reason_buf_t rb;
    if (split_path(path, &split, err, errlen) != 0)
        return PLIM_CFG_CORRUPT;
    void *arg = ops->arg;
    const int dir = ops->open_dir(arg, split.dir);
    if (dir == -ENOENT)
        return PLIM_CFG_MISSING;
    if (dir < 0) {
        plim_fmt(err, errlen, "%s: open directory %s: %s", path, split.dir, reason(ops, dir, rb));
        return PLIM_CFG_CORRUPT;
    }
    const int file = ops->open(arg, dir, split.name);
    if (file < 0) {
        (void)ops->close_dir(arg, dir);
        if (file == -ENOENT)
            return PLIM_CFG_MISSING;
        if (file == -ELOOP)
            plim_fmt(err, errlen, "%s: a symbolic link, not followed (the configuration is a "
                                  "regular file; a save replaces the link)", path);
        else if (file == -EINVAL)
            plim_fmt(err, errlen, "%s: not a regular file", path);
        else
            plim_fmt(err, errlen, "%s: %s", path, reason(ops, file, rb));
        return PLIM_CFG_CORRUPT;
    }
    char buf[FILE_BYTES];
    size_t n = 0;
    const int rrc = read_all(ops, file, buf, sizeof buf, &n);
    /* nothing was written: a failed close changes nothing that was read */
    (void)ops->close(arg, file);
    (void)ops->close_dir(arg, dir);
    if (rrc == 1) {
        plim_fmt(err, errlen, "%s: longer than a configuration file can be", path);
        return PLIM_CFG_CORRUPT;
    }
    if (rrc < 0) {
        plim_fmt(err, errlen, "%s: read: %s", path, reason(ops, rrc, rb));
        return PLIM_CFG_CORRUPT;
    }
    buf[n] = '\0';
    const char *const crc_at = crc_line_in(buf);
    char *const crc_line = crc_at != NULL ? buf + (crc_at - buf) : NULL;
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
        plim_fmt(err, errlen, "%s: no closing crc32 line (torn or edited file)", path);
        return PLIM_CFG_CORRUPT;
    }
    const unsigned long sum = ops->crc32(ops->arg, 0u, buf, (size_t)(crc_line - buf));
    if (sum != want) {
        plim_fmt(err, errlen, "%s: CRC-32 %08lx, the file says %08lx (corrupt)", path, sum, want);
        return PLIM_CFG_CORRUPT;
    }
    *crc_line = '\0';
    const char *body = buf;
    if (starts(body, HEADER))
        body += sizeof HEADER - 1u;
    if (plim_strlen(body) + 1u > cap) {
        plim_fmt(err, errlen, "%s: longer than a configuration file can be", path);
        return PLIM_CFG_CORRUPT;
    }
    memcpy(text, body, plim_strlen(body) + 1u);
    return PLIM_CFG_LOADED;
}
