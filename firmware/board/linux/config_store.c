/*
 * config_store.c - atomic, checksummed configuration file (see config_store.h).
 *
 * File format (text):
 *     # plim-sensor configuration
 *     slave=1
 *     ...
 *     crc32=1a2b3c4d
 * where the CRC-32 (zlib's crc32) covers every byte before the crc32 line.
 */
#include <errno.h>
#include <fcntl.h>
#include <libgen.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <zlib.h>

#include "config_store.h"

#define HEADER "# plim-sensor configuration (name=value; the crc32 line checks the rest)\n"

static int write_all(int fd, const char *buf, size_t len)
{
    while (len > 0) {
        ssize_t n = write(fd, buf, len);
        if (n < 0) {
            if (errno == EINTR)
                continue;
            return -1;
        }
        buf += n;
        len -= (size_t)n;
    }
    return 0;
}

int plim_cfg_save(const char *path, const char *text, char *err, size_t errlen)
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
    static char buf[sizeof HEADER + PLIM_CFG_MAX_TEXT + 32u];
    const int newline = len == 0u || text[len - 1u] == '\n';
    int n = snprintf(buf, sizeof buf, "%s%s%s", HEADER, text, newline ? "" : "\n");
    const unsigned long crc = crc32(0L, (const Bytef *)buf, (uInt)n);
    n += snprintf(buf + n, sizeof buf - (size_t)n, "crc32=%08lx\n", crc);

    char tmp[4096];
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    int fd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) {
        snprintf(err, errlen, "%s: %s", tmp, strerror(errno));
        return -1;
    }
    if (write_all(fd, buf, (size_t)n) != 0 || fsync(fd) != 0) {
        snprintf(err, errlen, "%s: %s", tmp, strerror(errno));
        close(fd);
        unlink(tmp);
        return -1;
    }
    if (close(fd) != 0 || rename(tmp, path) != 0) {
        snprintf(err, errlen, "%s: %s", path, strerror(errno));
        unlink(tmp);
        return -1;
    }
    /* make the rename itself durable */
    char dir[4096];
    snprintf(dir, sizeof dir, "%s", path);
    int dfd = open(dirname(dir), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dfd >= 0) {
        (void)fsync(dfd);
        close(dfd);
    }
    return 0;
}

int plim_cfg_load(const char *path, char *text, size_t cap, char *err, size_t errlen)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        if (errno == ENOENT)
            return PLIM_CFG_MISSING;
        snprintf(err, errlen, "%s: %s", path, strerror(errno));
        return PLIM_CFG_CORRUPT;
    }
    static char buf[sizeof HEADER + PLIM_CFG_MAX_TEXT + 64u];
    const size_t n = fread(buf, 1, sizeof buf - 1u, f);
    const int too_long = !feof(f);
    fclose(f);
    if (too_long) {
        snprintf(err, errlen, "%s: longer than a configuration file can be", path);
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
    const unsigned long got = crc32(0L, (const Bytef *)buf, (uInt)(crc_line - buf));
    if (got != want) {
        snprintf(err, errlen, "%s: CRC-32 %08lx, the file says %08lx (corrupt)", path, got, want);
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
