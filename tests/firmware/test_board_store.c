/*
 * test_board_store.c - the configuration store (firmware/board/linux/
 * config_store.c), with cmocka: its logic on an emulated file system that
 * fails any one operation or loses its power after any one
 * (tests/firmware/store_emu.c), and the POSIX port on the real file
 * system against planted links and a swapped directory.
 *
 * Checks:
 *  - emulator, a save of NEW over OLD (also over no file, over OLD with a
 *    stale PATH.tmp, and with short writes), for every operation N of
 *    that save:
 *    (a) op N fails: the save returns -1, its message names PATH, the
 *        step of op N and the error; no handle is left open, no PATH.tmp
 *        is left (but a stale one the save failed before removing); a load gives OLD when N is the rename or earlier, NEW
 *        after it (the rename has happened; only its durability is in
 *        doubt), and after a power cut OLD or NEW, OLD up to the rename;
 *    (b) the power is cut after op N (both cut models of store_emu.h):
 *        the save reports success only when N is its last operation; a
 *        load gives OLD or NEW, never a corrupt or missing file (missing
 *        only when there was no OLD), NEW once the save returned 0, and
 *        never OLD again once a cut at an earlier N gave NEW; the next
 *        save then succeeds and loads back;
 *  - emulator, a load: op N fails: open_dir, open and read give CORRUPT
 *    naming PATH and the error, a failed close changes nothing;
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
 *    link (symbolic, or a hard link to the victim) planted at PATH.tmp
 *    between the removal and the creation makes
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
#include "store_emu.h"
/* the emulator is built into this program (one source per board test) */
#include "store_emu.c"

#include "test_files.h"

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

/* ------------------------------------------------------------ emulator */

#define EMU_DIR "/var/lib/plim-sensor"
#define EMU_PATH EMU_DIR "/config.txt"
#define EMU_NAME_CFG "config.txt"
#define EMU_NAME_TMP "config.txt.tmp"

static store_emu_t emu;

static const char old_text[] = "slave=1\nbaud=192\nparity=0\nstop=1\nunit=0\noffset=0\n";
static const char new_text[] =
    "slave=17\nbaud=96\nparity=1\nstop=2\nunit=2\noffset=-123456789\npreset=987654\n"
    "direction=1\ntape_degree=10\ntape_id=3\npitch=250\nlength_ppm=-150\nhold_ms=500\n"
    "min_bits=32\nintegrity=20\n";
static const char next_text[] = "slave=2\n";

typedef struct {
    const char *name;
    int old;          /* an OLD file saved before */
    int stale;        /* a half-written PATH.tmp left by an earlier save */
    size_t max_write; /* bytes per write call (0: all) */
} scenario_t;

static const scenario_t scenarios[] = {
    {"over OLD", 1, 0, 0},
    {"over OLD, 40-byte writes", 1, 0, 40},
    {"over OLD and a stale PATH.tmp", 1, 1, 0},
    {"over no file", 0, 0, 0},
    {"over no file, 40-byte writes, a stale PATH.tmp", 0, 1, 40},
};

enum { GOT_OLD, GOT_NEW, GOT_MISSING, GOT_CORRUPT, GOT_OTHER };
static const char *const got_names[] = {"OLD", "NEW", "missing", "corrupt", "another text"};

/* What a load through the emulator gives now. */
static int emu_load(char *err, size_t errlen)
{
    static char text[PLIM_CFG_MAX_TEXT + 1u];
    const plim_store_ops_t ops = emu_ops(&emu);
    err[0] = '\0';
    const int rc = plim_cfg_load_ops(&ops, EMU_PATH, text, sizeof text, err, errlen);
    if (rc == PLIM_CFG_MISSING)
        return GOT_MISSING;
    if (rc != PLIM_CFG_LOADED)
        return GOT_CORRUPT;
    if (emu_open_handles(&emu) != 0u)
        fail_msg("a load left %u handles open", emu_open_handles(&emu));
    return strcmp(text, old_text) == 0 ? GOT_OLD : strcmp(text, new_text) == 0 ? GOT_NEW
                                                                                 : GOT_OTHER;
}

static int emu_save(const char *text, char *err, size_t errlen)
{
    const plim_store_ops_t ops = emu_ops(&emu);
    err[0] = '\0';
    return plim_cfg_save_ops(&ops, EMU_PATH, text, err, errlen);
}

/* The state before the save: OLD saved by the store itself long ago (all
 * durable, whether the save synced or not), perhaps a stale PATH.tmp. */
static void emu_setup(const scenario_t *sc)
{
    char err[512];
    emu_init(&emu, EMU_DIR, sc->max_write);
    if (sc->old) {
        assert_int_equal(emu_save(old_text, err, sizeof err), 0);
        emu_flush(&emu);
        assert_int_equal(emu_load(err, sizeof err), GOT_OLD);
    }
    if (sc->stale)
        emu_put(&emu, EMU_NAME_TMP, "slave=9\nhold_", 13);
    emu_arm(&emu, 0, 0, 0);
}

/* what a save's message says for a failure at an operation */
static const char *step_words(emu_op_t op)
{
    switch (op) {
    case EMU_OPEN_DIR: return "save: open directory " EMU_DIR ": ";
    case EMU_UNLINK: return "save: remove stale " EMU_NAME_TMP ": ";
    case EMU_CREATE: return "save: create " EMU_NAME_TMP ": ";
    case EMU_WRITE: return "save: write " EMU_NAME_TMP ": ";
    case EMU_SYNC: return "save: fsync " EMU_NAME_TMP ": ";
    case EMU_CLOSE: return "save: close " EMU_NAME_TMP ": ";
    case EMU_RENAME: return "save: rename " EMU_NAME_TMP " over " EMU_NAME_CFG ": ";
    case EMU_SYNC_DIR: return "save: fsync directory " EMU_DIR ": ";
    case EMU_CLOSE_DIR: return "save: close directory " EMU_DIR ": ";
    default: return "(not an operation of a save)";
    }
}

/* The operations of a save that meets no fault, in order (their count). */
static unsigned reference_save(const scenario_t *sc, emu_op_t *log, unsigned cap)
{
    char err[512];
    emu_setup(sc);
    const int rc = emu_save(new_text, err, sizeof err);
    if (rc != 0)
        fail_msg("%s: the save without a fault failed: %s", sc->name, err);
    const unsigned n = emu.nlog;
    assert_true(n <= cap);
    memcpy(log, emu.log, n * sizeof log[0]);
    assert_int_equal(emu_open_handles(&emu), 0);
    assert_false(emu_exists(&emu, EMU_NAME_TMP));
    assert_int_equal(emu_load(err, sizeof err), GOT_NEW);
    return n;
}

static unsigned index_of(const emu_op_t *log, unsigned n, emu_op_t op)
{
    for (unsigned i = 0; i < n; i++)
        if (log[i] == op)
            return i + 1u;
    fail_msg("no %s among the operations of a save", emu_op_name(op));
    return 0;
}

static void print_steps(const scenario_t *sc, const emu_op_t *log, unsigned n)
{
    char line[512];
    size_t k = (size_t)snprintf(line, sizeof line, "# save %s:", sc->name);
    for (unsigned i = 0; i < n && k < sizeof line; i++)
        k += (size_t)snprintf(line + k, sizeof line - k, " %u:%s", i + 1u, emu_op_name(log[i]));
    print_message("%s\n", line);
}

static void test_every_failed_step_leaves_old_or_reports_new_in_place(void **state)
{
    (void)state;
    static emu_op_t log[EMU_LOG];
    const int modes[] = {-1, EMU_CUT_LOSE_ALL, EMU_CUT_KEEP_DIR}; /* -1: no cut */
    unsigned saves = 0, steps = 0;
    for (size_t s = 0; s < sizeof scenarios / sizeof scenarios[0]; s++) {
        const scenario_t *sc = &scenarios[s];
        const unsigned total = reference_save(sc, log, EMU_LOG);
        print_steps(sc, log, total);
        steps += total;
        const unsigned renamed = index_of(log, total, EMU_RENAME);
        const unsigned removed = index_of(log, total, EMU_UNLINK);
        const int old = sc->old ? GOT_OLD : GOT_MISSING;
        for (unsigned n = 1; n <= total; n++)
            for (size_t m = 0; m < sizeof modes / sizeof modes[0]; m++) {
                const int errnum = log[n - 1u] == EMU_WRITE ? ENOSPC : EIO;
                char err[512], lerr[512];
                emu_setup(sc);
                emu_arm(&emu, n, errnum, 0);
                const int rc = emu_save(new_text, err, sizeof err);
                saves++;
                if (rc != -1)
                    fail_msg("%s: op %u (%s) failed, the save returned %d", sc->name, n,
                             emu_op_name(log[n - 1u]), rc);
                /* the message: PATH, the step, the error */
                const char *words = step_words(log[n - 1u]);
                if (strncmp(err, EMU_PATH ": ", strlen(EMU_PATH ": ")) != 0 ||
                    !strstr(err, words) || !strstr(err, strerror(errnum)))
                    fail_msg("%s: op %u (%s) failed: message '%s', expected '%s: ...%s%s'",
                             sc->name, n, emu_op_name(log[n - 1u]), err, EMU_PATH, words,
                             strerror(errnum));
                if (emu_open_handles(&emu) != 0u)
                    fail_msg("%s: op %u (%s) failed: %u handles left open", sc->name, n,
                             emu_op_name(log[n - 1u]), emu_open_handles(&emu));
                /* a stale PATH.tmp stays only when the save failed before removing it */
                if (emu_exists(&emu, EMU_NAME_TMP) && !(sc->stale && n <= removed))
                    fail_msg("%s: op %u (%s) failed: PATH.tmp left behind", sc->name, n,
                             emu_op_name(log[n - 1u]));
                if (modes[m] >= 0)
                    emu_power_cut(&emu, modes[m]);
                const int got = emu_load(lerr, sizeof lerr);
                /* up to the rename: OLD; after it: NEW in place, and after a cut
                 * OLD or NEW (the rename's durability is what failed) */
                const int ok = n <= renamed ? got == old
                               : modes[m] < 0 ? got == GOT_NEW
                                              : got == old || got == GOT_NEW;
                if (!ok)
                    fail_msg("%s: op %u (%s) failed (%s), %s: a load gives %s (%s), expected %s",
                             sc->name, n, emu_op_name(log[n - 1u]), err,
                             modes[m] < 0 ? "no power cut"
                             : modes[m] == EMU_CUT_LOSE_ALL ? "power cut, unsynced lost"
                                                            : "power cut, directory kept",
                             got_names[got], lerr,
                             n <= renamed ? got_names[old] : modes[m] < 0 ? "NEW" : "OLD or NEW");
            }
    }
    print_message("# %u saves, each with one of the %u operations of %zu scenarios failed\n",
                  saves, steps, sizeof scenarios / sizeof scenarios[0]);
}

static void test_a_power_cut_after_every_step_leaves_old_or_new(void **state)
{
    (void)state;
    static emu_op_t log[EMU_LOG];
    const int modes[] = {EMU_CUT_LOSE_ALL, EMU_CUT_KEEP_DIR};
    const char *const mode_names[] = {"unsynced lost", "directory kept"};
    unsigned cuts = 0;
    for (size_t s = 0; s < sizeof scenarios / sizeof scenarios[0]; s++) {
        const scenario_t *sc = &scenarios[s];
        const unsigned total = reference_save(sc, log, EMU_LOG);
        const int old = sc->old ? GOT_OLD : GOT_MISSING;
        for (size_t m = 0; m < sizeof modes / sizeof modes[0]; m++) {
            char seen[256];
            size_t k = (size_t)snprintf(seen, sizeof seen, "# cut (%s) %s, after op:",
                                        mode_names[m], sc->name);
            int new_seen_at = 0;
            for (unsigned n = 1; n <= total; n++) {
                char err[512], lerr[512];
                emu_setup(sc);
                emu_arm(&emu, 0, 0, n);
                const int rc = emu_save(new_text, err, sizeof err);
                /* success only when every operation ran before the cut */
                if ((rc == 0) != (n == total))
                    fail_msg("%s: power cut after op %u of %u: the save returned %d (%s)",
                             sc->name, n, total, rc, err);
                emu_power_cut(&emu, modes[m]);
                cuts++;
                const int got = emu_load(lerr, sizeof lerr);
                if (k < sizeof seen)
                    k += (size_t)snprintf(seen + k, sizeof seen - k, " %u:%s", n,
                                          got_names[got]);
                if (got != old && got != GOT_NEW)
                    fail_msg("%s: power cut (%s) after op %u (%s): a load gives %s (%s), "
                             "expected %s or NEW",
                             sc->name, mode_names[m], n, emu_op_name(log[n - 1u]),
                             got_names[got], lerr, got_names[old]);
                if (rc == 0 && got != GOT_NEW)
                    fail_msg("%s: power cut (%s) after the save returned 0: a load gives %s "
                             "(%s), expected NEW",
                             sc->name, mode_names[m], got_names[got], lerr);
                if (new_seen_at && got != GOT_NEW)
                    fail_msg("%s: power cut (%s) after op %u gives %s, but after op %u it "
                             "gave NEW already",
                             sc->name, mode_names[m], n, got_names[got], new_seen_at);
                if (got == GOT_NEW && !new_seen_at)
                    new_seen_at = (int)n;
                /* the next save, whatever the cut left, succeeds */
                if (emu_save(next_text, err, sizeof err) != 0)
                    fail_msg("%s: power cut (%s) after op %u: the next save failed: %s",
                             sc->name, mode_names[m], n, err);
                static char text[PLIM_CFG_MAX_TEXT + 1u];
                const plim_store_ops_t ops = emu_ops(&emu);
                assert_int_equal(plim_cfg_load_ops(&ops, EMU_PATH, text, sizeof text, lerr,
                                                   sizeof lerr),
                                 PLIM_CFG_LOADED);
                assert_string_equal(text, next_text);
                assert_false(emu_exists(&emu, EMU_NAME_TMP));
            }
            print_message("%s\n", seen);
        }
    }
    print_message("# %u power cuts, each followed by a load and a save\n", cuts);
}

static void test_a_load_that_fails_reports_it(void **state)
{
    (void)state;
    static emu_op_t log[EMU_LOG];
    emu_setup(&scenarios[0]);
    char err[512];
    assert_int_equal(emu_load(err, sizeof err), GOT_OLD);
    const unsigned total = emu.nlog;
    memcpy(log, emu.log, total * sizeof log[0]);
    assert_true(total >= 5u); /* open_dir, open, read..., close, close_dir */
    for (unsigned n = 1; n <= total; n++) {
        emu_arm(&emu, n, EIO, 0);
        const int got = emu_load(err, sizeof err);
        const emu_op_t op = log[n - 1u];
        if (op == EMU_CLOSE || op == EMU_CLOSE_DIR) {
            if (got != GOT_OLD)
                fail_msg("load, op %u (%s) failed: %s (%s), expected OLD", n, emu_op_name(op),
                         got_names[got], err);
        } else if (got != GOT_CORRUPT || !strstr(err, EMU_PATH) || !strstr(err, strerror(EIO))) {
            fail_msg("load, op %u (%s) failed: %s, message '%s': expected corrupt, naming %s "
                     "and the error",
                     n, emu_op_name(op), got_names[got], err, EMU_PATH);
        }
        assert_int_equal(emu_open_handles(&emu), 0);
    }
}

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
    int hard; /* plant a hard link rather than a symbolic one */
} race_t;

static int plant_link_create(void *arg, int d, const char *name)
{
    const race_t *r = arg;
    /* a link appears between the removal of PATH.tmp and its creation */
    if (r->hard)
        assert_int_equal(linkat(AT_FDCWD, r->victim, d, name, 0), 0);
    else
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

    /* a hard link to the victim (O_NOFOLLOW alone would open the victim
     * through it), then a symbolic link: O_EXCL refuses both */
    for (int k = 0; k < 2; k++) {
        r.hard = k == 0;
        plim_store_ops_t ops = plim_store_posix;
        ops.create = plant_link_create;
        ops.arg = &r;
        err[0] = '\0';
        const int rc = plim_cfg_save_ops(&ops, path, "slave=8\n", err, sizeof err);
        expect_bytes(r.victim, victim_bytes, sizeof victim_bytes - 1u);
        if (rc != -1)
            print_error("%s link planted: the save returned %d\n", r.hard ? "hard" : "symbolic",
                        rc);
        assert_int_equal(rc, -1);
        if (!strstr(err, "create c.cfg.tmp") || !strstr(err, strerror(EEXIST)))
            print_error("message '%s'\n", err);
        assert_non_null(strstr(err, path));
        assert_non_null(strstr(err, "create c.cfg.tmp"));
        assert_non_null(strstr(err, strerror(EEXIST)));
        expect_loads(path, "slave=3\n");
        /* the planted link is the one thing left: the next save removes it */
        struct stat st;
        assert_int_equal(lstat(tmp, &st), 0);
        assert_true(r.hard ? S_ISREG(st.st_mode) : S_ISLNK(st.st_mode));
        assert_int_equal(plim_cfg_save(path, "slave=8\n", err, sizeof err), 0);
        expect_loads(path, "slave=8\n");
        expect_bytes(r.victim, victim_bytes, sizeof victim_bytes - 1u);
        assert_int_equal(plim_cfg_save(path, "slave=3\n", err, sizeof err), 0);
    }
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
        cmocka_unit_test(test_every_failed_step_leaves_old_or_reports_new_in_place),
        cmocka_unit_test(test_a_power_cut_after_every_step_leaves_old_or_new),
        cmocka_unit_test(test_a_load_that_fails_reports_it),
        cmocka_unit_test(test_a_link_at_the_temporary_file_is_never_written_through),
        cmocka_unit_test(test_a_link_at_path_is_replaced_never_followed),
        cmocka_unit_test(test_a_path_that_is_not_a_regular_file_is_not_read),
        cmocka_unit_test(test_a_link_planted_during_the_save_is_not_followed),
        cmocka_unit_test(test_a_directory_swapped_during_the_save_does_not_redirect_it),
    };
    return cmocka_run_group_tests_name("board_store", tests, make_dir, remove_dir);
}
