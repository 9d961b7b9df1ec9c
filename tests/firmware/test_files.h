/*
 * test_files.h - a private temporary directory and whole-file helpers for
 * the board tests (cmocka), and the configuration store through its POSIX
 * port. Header-only; include after <cmocka.h>. A test group's setup is
 * make_dir, its teardown remove_dir.
 */
#ifndef PLIM_TEST_FILES_H
#define PLIM_TEST_FILES_H

#include <ftw.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/stat.h>

#include "config_store.h"

static char dir[64];

static inline int rm_one(const char *path, const struct stat *st, int flag, struct FTW *ftw)
{
    (void)st;
    (void)flag;
    (void)ftw;
    return remove(path);
}

static inline int make_dir(void **state)
{
    (void)state;
    snprintf(dir, sizeof dir, "/tmp/plim_test_XXXXXX");
    return mkdtemp(dir) ? 0 : -1;
}

static inline int remove_dir(void **state)
{
    (void)state;
    return nftw(dir, rm_one, 16, FTW_DEPTH | FTW_PHYS);
}

/* dir/name into out */
static inline void path_of(char *out, size_t cap, const char *name)
{
    snprintf(out, cap, "%s/%s", dir, name);
}

static inline size_t read_file(const char *path, char *buf, size_t cap)
{
    FILE *f = fopen(path, "rb");
    assert_non_null(f);
    const size_t n = fread(buf, 1, cap, f);
    assert_true(feof(f));
    fclose(f);
    return n;
}

static inline void write_file(const char *path, const char *buf, size_t n)
{
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(buf, 1, n, f), n);
    assert_int_equal(fclose(f), 0);
}

/* The configuration store through its POSIX port, as the sensor uses it. */
static inline int plim_cfg_save(const char *path, const char *text, char *err, size_t errlen)
{
    return plim_cfg_save_ops(&plim_store_posix, path, text, err, errlen);
}

static inline int plim_cfg_load(const char *path, char *text, size_t cap, char *err,
                                size_t errlen)
{
    return plim_cfg_load_ops(&plim_store_posix, path, text, cap, err, errlen);
}

#endif /* PLIM_TEST_FILES_H */
