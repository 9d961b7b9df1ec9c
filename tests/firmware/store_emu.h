/*
 * store_emu.h - an in-memory file system behind the configuration store's
 * port (plim_store_ops_t, config_store.h), for the tests: one directory,
 * with a durable and a volatile layer, that can fail any one operation
 * and cut the power after any one.
 *
 * The model (what POSIX promises, and no more):
 *  - the directory has two sets of entries (name -> file): `live`, what a
 *    reader sees now, and `durable`, what the medium holds. create,
 *    unlink and rename change `live` only; sync_dir copies `live` to
 *    `durable`;
 *  - each file has live data and durable data: write changes the live
 *    data, sync (of that file) copies it to the durable data. A new file's
 *    durable data is empty;
 *  - a write stores at most `max_write` bytes per call (0: all), so the
 *    store's loop over short writes runs;
 *  - fail_at = N: the Nth operation (counted from 1 since emu_init or
 *    emu_arm) does nothing and returns -fail_errno (a close frees its
 *    handle all the same, as POSIX close does);
 *  - cut_after = N: after the Nth operation the power is off: every later
 *    operation does nothing and returns -EIO, until emu_power_cut();
 *  - emu_power_cut() applies the loss: every file's live data becomes its
 *    durable data (unsynced writes are lost) and every handle is gone;
 *    the entries become the durable ones (EMU_CUT_LOSE_ALL: nothing of
 *    the directory that was not synced survives) or stay the live ones
 *    (EMU_CUT_KEEP_DIR: every directory change reached the medium, as a
 *    journaling file system may commit a rename before the data of the
 *    file renamed). Then the power is on again and counting restarts.
 *
 * Built into the test program that includes store_emu.c (each board test
 * is a single source file).
 */
#ifndef PLIM_TEST_STORE_EMU_H
#define PLIM_TEST_STORE_EMU_H

#include <stddef.h>

#include "config_store.h"

#define EMU_FILES 16u
#define EMU_ENTRIES 8u
#define EMU_HANDLES 8u
#define EMU_FILE_CAP 8192u
#define EMU_NAME 96u
#define EMU_LOG 512u

typedef enum {
    EMU_OPEN_DIR,
    EMU_SYNC_DIR,
    EMU_CLOSE_DIR,
    EMU_UNLINK,
    EMU_CREATE,
    EMU_OPEN,
    EMU_WRITE,
    EMU_READ,
    EMU_SYNC,
    EMU_CLOSE,
    EMU_RENAME,
} emu_op_t;

enum { EMU_CUT_LOSE_ALL, EMU_CUT_KEEP_DIR };

typedef struct {
    int used;
    size_t len, durable_len;
    unsigned char data[EMU_FILE_CAP], durable[EMU_FILE_CAP];
} emu_file_t;

typedef struct {
    char name[EMU_NAME];
    int file; /* index in files[], -1: a free slot */
} emu_entry_t;

typedef struct {
    char dir[EMU_NAME];
    emu_entry_t live[EMU_ENTRIES], durable[EMU_ENTRIES];
    emu_file_t files[EMU_FILES];
    struct {
        int kind; /* 0 free, 1 the directory, 2 a file written, 3 a file read */
        int file;
        size_t pos;
    } handles[EMU_HANDLES];
    size_t max_write;
    unsigned ops, fail_at, cut_after;
    int fail_errno, powered;
    emu_op_t log[EMU_LOG]; /* the operations since emu_init/emu_arm */
    unsigned nlog;
} store_emu_t;

/* An empty directory `dir`, power on, no fault armed. */
void emu_init(store_emu_t *e, const char *dir, size_t max_write);
/* Restart the count of operations with the faults given (0: none). */
void emu_arm(store_emu_t *e, unsigned fail_at, int fail_errno, unsigned cut_after);
/* The port on e. */
plim_store_ops_t emu_ops(store_emu_t *e);
void emu_power_cut(store_emu_t *e, int mode);
/* Everything live reaches the medium (the caches written back in time,
 * as long after a save): for a state made without relying on syncs. */
void emu_flush(store_emu_t *e);

/* A durable file `name` holding bytes (as if saved long ago). */
void emu_put(store_emu_t *e, const char *name, const void *bytes, size_t n);
/* Is `name` a live entry? */
int emu_exists(const store_emu_t *e, const char *name);
/* Handles still open. */
unsigned emu_open_handles(const store_emu_t *e);
const char *emu_op_name(emu_op_t op);

#endif /* PLIM_TEST_STORE_EMU_H */
