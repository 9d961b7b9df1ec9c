/*
 * test_board_store.c - the configuration store (firmware/board/linux/
 * config_store.c), with cmocka: the POSIX port on the real file system
 * against planted links and a swapped directory.
 *
 * Checks:
 *  - real file system: a symbolic link planted at PATH.tmp (to a victim
 *    file, or dangling) is never written through: the save succeeds, the
 *    victim keeps its bytes (a dangling link's target is not created);
 *  - real file system: a symbolic link at PATH is not read through (load:
 *    CORRUPT, the message names PATH and says it is a link) and a save
 *    replaces the link itself with a regular file, the victim untouched;
 *  - real file system: a directory at PATH is not read (CORRUPT, "not a
 *    regular file") nor replaced (the save fails at the rename, no
 *    PATH.tmp left);
 *  - real file system, through a port that wraps plim_store_posix: a
 *    link planted at PATH.tmp between the removal and the creation makes
 *    the save fail cleanly at "create" (the victim untouched, the old file
 *    loads); a directory swapped for another after the save opened it
 *    does not redirect the save (the file lands in the directory opened).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <errno.h>
#include <fcntl.h>
#include <ftw.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmocka.h>

#include "config_store.h"

static char dir[64];

static int rm_one(const char *path, const struct stat *st, int flag, struct FTW *ftw)
{
    (void)st;
    (void)flag;
    (void)ftw;
    return remove(path);
}

static int make_dir(void **state)
{
    (void)state;
    snprintf(dir, sizeof dir, "/tmp/plim_test_store_XXXXXX");
    return mkdtemp(dir) ? 0 : -1;
}

static int remove_dir(void **state)
{
    (void)state;
    return nftw(dir, rm_one, 16, FTW_DEPTH | FTW_PHYS);
}

static void path_of(char *out, size_t cap, const char *name)
{
    snprintf(out, cap, "%s/%s", dir, name);
}

static size_t read_file(const char *path, char *buf, size_t cap)
{
    FILE *f = fopen(path, "rb");
    assert_non_null(f);
    const size_t n = fread(buf, 1, cap, f);
    assert_true(feof(f));
    fclose(f);
    return n;
}

static void write_file(const char *path, const char *buf, size_t n)
{
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(buf, 1, n, f), n);
    assert_int_equal(fclose(f), 0);
}

static void expect_loads(const char *path, const char *want)
{
    static char text[PLIM_CFG_MAX_TEXT + 1u];
    char err[512] = "";
    const int rc = plim_cfg_load(path, text, sizeof text, err, sizeof err);
    if (rc != PLIM_CFG_LOADED)
        print_error("%s: %d: %s\n", path, rc, err);
    assert_int_equal(rc, PLIM_CFG_LOADED);
    assert_string_equal(text, want);
}

/* The victim's bytes are still `want` (n bytes). */
static void expect_bytes(const char *path, const char *want, size_t n)
{
    char buf[1024];
    const size_t got = read_file(path, buf, sizeof buf);
    if (got != n || memcmp(buf, want, n) != 0)
        print_error("%s was written: %zu bytes '%.*s', expected '%s'\n", path, got, (int)got, buf,
                    want);
    assert_int_equal(got, n);
    assert_memory_equal(buf, want, n);
}

static void expect_regular(const char *path)
{
    struct stat st;
    assert_int_equal(lstat(path, &st), 0);
    if (!S_ISREG(st.st_mode))
        print_error("%s is not a regular file (mode %o)\n", path, (unsigned)st.st_mode);
    assert_true(S_ISREG(st.st_mode));
}

static const char victim_bytes[] = "root:x:0:0:root:/root:/bin/sh\n";

/* ------------------------------------------------------------ real file system: links */

static void test_a_link_at_the_temporary_file_is_never_written_through(void **state)
{
    (void)state;
    char path[128], tmp[160], victim[128], dangling[128], err[512] = "";
    path_of(path, sizeof path, "tmplink.cfg");
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    path_of(victim, sizeof victim, "victim-passwd");
    path_of(dangling, sizeof dangling, "victim-created");
    write_file(victim, victim_bytes, sizeof victim_bytes - 1u);

    /* no file yet, a link at PATH.tmp to the victim */
    assert_int_equal(symlink(victim, tmp), 0);
    const int rc = plim_cfg_save(path, "slave=5\n", err, sizeof err);
    if (rc != 0)
        print_error("save with a link at PATH.tmp: %s\n", err);
    assert_int_equal(rc, 0);
    expect_bytes(victim, victim_bytes, sizeof victim_bytes - 1u);
    expect_regular(path);
    expect_loads(path, "slave=5\n");
    assert_int_equal(access(tmp, F_OK), -1);

    /* over a good file, again */
    assert_int_equal(symlink(victim, tmp), 0);
    assert_int_equal(plim_cfg_save(path, "slave=6\n", err, sizeof err), 0);
    expect_bytes(victim, victim_bytes, sizeof victim_bytes - 1u);
    expect_loads(path, "slave=6\n");

    /* a dangling link: its target is not created */
    assert_int_equal(symlink(dangling, tmp), 0);
    assert_int_equal(plim_cfg_save(path, "slave=7\n", err, sizeof err), 0);
    struct stat st;
    if (lstat(dangling, &st) == 0)
        print_error("the save created %s through the dangling link %s\n", dangling, tmp);
    assert_int_equal(lstat(dangling, &st), -1);
    expect_loads(path, "slave=7\n");
    assert_int_equal(unlink(victim), 0);
}

static void test_a_link_at_path_is_replaced_never_followed(void **state)
{
    (void)state;
    char path[128], victim[128], err[512] = "";
    path_of(path, sizeof path, "pathlink.cfg");
    path_of(victim, sizeof victim, "victim-config");
    /* the victim is a good configuration file itself */
    assert_int_equal(plim_cfg_save(victim, "slave=9\n", err, sizeof err), 0);
    char before[1024];
    const size_t n = read_file(victim, before, sizeof before);
    assert_int_equal(symlink(victim, path), 0);

    /* load does not read through it */
    static char text[PLIM_CFG_MAX_TEXT + 1u];
    err[0] = '\0';
    const int lrc = plim_cfg_load(path, text, sizeof text, err, sizeof err);
    if (lrc != PLIM_CFG_CORRUPT)
        print_error("load of a link at PATH returned %d (%s), expected PLIM_CFG_CORRUPT\n", lrc,
                    lrc == PLIM_CFG_LOADED ? text : err);
    assert_int_equal(lrc, PLIM_CFG_CORRUPT);
    assert_non_null(strstr(err, path));
    assert_non_null(strstr(err, "symbolic link"));

    /* save replaces the link itself */
    assert_int_equal(plim_cfg_save(path, "slave=4\n", err, sizeof err), 0);
    expect_regular(path);
    expect_bytes(victim, before, n);
    expect_loads(path, "slave=4\n");
    expect_loads(victim, "slave=9\n");
}

static void test_a_path_that_is_not_a_regular_file_is_not_read(void **state)
{
    (void)state;
    char path[128], err[512] = "";
    static char text[PLIM_CFG_MAX_TEXT + 1u];
    path_of(path, sizeof path, "adir.cfg");
    assert_int_equal(mkdir(path, 0755), 0);
    assert_int_equal(plim_cfg_load(path, text, sizeof text, err, sizeof err), PLIM_CFG_CORRUPT);
    if (!strstr(err, "not a regular file"))
        print_error("message '%s'\n", err);
    assert_non_null(strstr(err, path));
    assert_non_null(strstr(err, "not a regular file"));
    /* and a save does not replace a directory */
    assert_int_equal(plim_cfg_save(path, "slave=2\n", err, sizeof err), -1);
    assert_non_null(strstr(err, "rename"));
    struct stat st;
    assert_int_equal(lstat(path, &st), 0);
    assert_true(S_ISDIR(st.st_mode));
    char tmp[160];
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    assert_int_equal(access(tmp, F_OK), -1);
    assert_int_equal(rmdir(path), 0);
}

/* ------------------------------------------------------------ real file system: races */

/* plim_store_posix with something done behind the store's back */
typedef struct {
    char dir[128], victim[128], moved[160];
} race_t;

static int plant_link_create(void *arg, int d, const char *name)
{
    const race_t *r = arg;
    /* a link appears between the removal of PATH.tmp and its creation */
    assert_int_equal(symlinkat(r->victim, d, name), 0);
    return plim_store_posix.create(NULL, d, name);
}

static int swap_dir_open(void *arg, const char *d)
{
    const race_t *r = arg;
    const int fd = plim_store_posix.open_dir(NULL, d);
    /* the directory is moved away, another put in its place */
    assert_int_equal(rename(r->dir, r->moved), 0);
    assert_int_equal(mkdir(r->dir, 0755), 0);
    return fd;
}

static void test_a_link_planted_during_the_save_is_not_followed(void **state)
{
    (void)state;
    race_t r;
    char path[160], tmp[170], err[512] = "";
    path_of(r.dir, sizeof r.dir, "race");
    assert_int_equal(mkdir(r.dir, 0755), 0);
    snprintf(path, sizeof path, "%s/c.cfg", r.dir);
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    path_of(r.victim, sizeof r.victim, "race-victim");
    write_file(r.victim, victim_bytes, sizeof victim_bytes - 1u);
    assert_int_equal(plim_cfg_save(path, "slave=3\n", err, sizeof err), 0);

    plim_store_ops_t ops = plim_store_posix;
    ops.create = plant_link_create;
    ops.arg = &r;
    err[0] = '\0';
    assert_int_equal(plim_cfg_save_ops(&ops, path, "slave=8\n", err, sizeof err), -1);
    if (!strstr(err, "create c.cfg.tmp") || !strstr(err, strerror(EEXIST)))
        print_error("message '%s'\n", err);
    assert_non_null(strstr(err, path));
    assert_non_null(strstr(err, "create c.cfg.tmp"));
    assert_non_null(strstr(err, strerror(EEXIST)));
    expect_bytes(r.victim, victim_bytes, sizeof victim_bytes - 1u);
    expect_loads(path, "slave=3\n");
    /* the planted link is the one thing left: the next save removes it */
    struct stat st;
    assert_int_equal(lstat(tmp, &st), 0);
    assert_true(S_ISLNK(st.st_mode));
    assert_int_equal(plim_cfg_save(path, "slave=8\n", err, sizeof err), 0);
    expect_loads(path, "slave=8\n");
    expect_bytes(r.victim, victim_bytes, sizeof victim_bytes - 1u);
}

static void test_a_directory_swapped_during_the_save_does_not_redirect_it(void **state)
{
    (void)state;
    race_t r;
    char path[160], moved_path[200], err[512] = "";
    path_of(r.dir, sizeof r.dir, "swap");
    snprintf(r.moved, sizeof r.moved, "%s.moved", r.dir);
    assert_int_equal(mkdir(r.dir, 0755), 0);
    snprintf(path, sizeof path, "%s/c.cfg", r.dir);
    snprintf(moved_path, sizeof moved_path, "%s/c.cfg", r.moved);

    plim_store_ops_t ops = plim_store_posix;
    ops.open_dir = swap_dir_open;
    ops.arg = &r;
    const int rc = plim_cfg_save_ops(&ops, path, "slave=11\n", err, sizeof err);
    if (rc != 0)
        print_error("%s\n", err);
    assert_int_equal(rc, 0);
    /* the file is in the directory the save opened, nothing in the new one */
    expect_loads(moved_path, "slave=11\n");
    assert_int_equal(access(path, F_OK), -1);
    char tmp[210];
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    assert_int_equal(access(tmp, F_OK), -1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_a_link_at_the_temporary_file_is_never_written_through),
        cmocka_unit_test(test_a_link_at_path_is_replaced_never_followed),
        cmocka_unit_test(test_a_path_that_is_not_a_regular_file_is_not_read),
        cmocka_unit_test(test_a_link_planted_during_the_save_is_not_followed),
        cmocka_unit_test(test_a_directory_swapped_during_the_save_does_not_redirect_it),
    };
    return cmocka_run_group_tests_name("board_store", tests, make_dir, remove_dir);
}
