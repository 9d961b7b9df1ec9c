/*
 * config_store_posix.c - the configuration store's POSIX port
 * (plim_store_ops_t, config_store.h): file descriptors for handles, every
 * file opened relative to the directory's descriptor, and no link ever
 * followed for a file the store writes or reads; zlib's CRC-32.
 */
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <zlib.h>

#include "config_store.h"

static int fail(void)
{
    return errno > 0 ? -errno : -EIO;
}

static int posix_open_dir(void *arg, const char *dir)
{
    (void)arg;
    int fd;
    do
        fd = open(dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    while (fd < 0 && errno == EINTR);
    return fd < 0 ? fail() : fd;
}

static int posix_sync(void *arg, int fd)
{
    (void)arg;
    int rc;
    do
        rc = fsync(fd);
    while (rc != 0 && errno == EINTR);
    return rc != 0 ? fail() : 0;
}

static int posix_close(void *arg, int fd)
{
    (void)arg;
    /* Linux closes the descriptor even when close() reports EINTR */
    return close(fd) != 0 && errno != EINTR ? fail() : 0;
}

static int posix_unlink(void *arg, int dir, const char *name)
{
    (void)arg;
    return unlinkat(dir, name, 0) != 0 ? fail() : 0;
}

static int posix_create(void *arg, int dir, const char *name)
{
    (void)arg;
    int fd;
    /* O_EXCL: never an existing entry, a link included (POSIX: O_CREAT |
     * O_EXCL fails on a symbolic link, dangling or not); O_NOFOLLOW says
     * the same once more */
    do
        fd = openat(dir, name, O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
    while (fd < 0 && errno == EINTR);
    return fd < 0 ? fail() : fd;
}

static int posix_open(void *arg, int dir, const char *name)
{
    (void)arg;
    int fd;
    /* O_NOFOLLOW: a link at name fails with ELOOP; O_NONBLOCK: a FIFO
     * planted there does not hang the open (no effect on a regular file) */
    do
        fd = openat(dir, name, O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_NOCTTY | O_CLOEXEC);
    while (fd < 0 && errno == EINTR);
    if (fd < 0)
        return fail();
    struct stat st;
    if (fstat(fd, &st) != 0) {
        const int rc = fail();
        close(fd);
        return rc;
    }
    if (!S_ISREG(st.st_mode)) {
        close(fd);
        return -EINVAL;
    }
    return fd;
}

static long posix_write(void *arg, int fd, const void *buf, size_t len)
{
    (void)arg;
    ssize_t n;
    do
        n = write(fd, buf, len);
    while (n < 0 && errno == EINTR);
    return n < 0 ? fail() : (long)n;
}

static long posix_read(void *arg, int fd, void *buf, size_t cap)
{
    (void)arg;
    ssize_t n;
    do
        n = read(fd, buf, cap);
    while (n < 0 && errno == EINTR);
    return n < 0 ? fail() : (long)n;
}

static int posix_rename(void *arg, int dir, const char *from, const char *to)
{
    (void)arg;
    /* renameat replaces the entry `to`, whatever it is (a link is
     * replaced itself, not followed) */
    return renameat(dir, from, dir, to) != 0 ? fail() : 0;
}

static uint32_t posix_crc32(void *arg, uint32_t crc, const void *buf, size_t len)
{
    (void)arg;
    return (uint32_t)crc32((uLong)crc, (const Bytef *)buf, (uInt)len);
}

static const char *posix_strerror(void *arg, int e)
{
    (void)arg;
    return strerror(e);
}

const plim_store_ops_t plim_store_posix = {
    .open_dir = posix_open_dir,
    .sync_dir = posix_sync,
    .close_dir = posix_close,
    .unlink = posix_unlink,
    .create = posix_create,
    .open = posix_open,
    .write = posix_write,
    .read = posix_read,
    .sync = posix_sync,
    .close = posix_close,
    .rename = posix_rename,
    .crc32 = posix_crc32,
    .strerror = posix_strerror,
    .arg = NULL,
};
