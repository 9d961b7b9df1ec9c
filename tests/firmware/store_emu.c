/*
 * store_emu.c - the in-memory file system of store_emu.h.
 */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <zlib.h>

#include "store_emu.h"

static const char *const op_names[] = {
    [EMU_OPEN_DIR] = "open_dir", [EMU_SYNC_DIR] = "sync_dir", [EMU_CLOSE_DIR] = "close_dir",
    [EMU_UNLINK] = "unlink",     [EMU_CREATE] = "create",     [EMU_OPEN] = "open",
    [EMU_WRITE] = "write",       [EMU_READ] = "read",         [EMU_SYNC] = "sync",
    [EMU_CLOSE] = "close",       [EMU_RENAME] = "rename",
};

const char *emu_op_name(emu_op_t op)
{
    return op_names[op];
}

void emu_init(store_emu_t *e, const char *dir, size_t max_write)
{
    memset(e, 0, sizeof *e);
    snprintf(e->dir, sizeof e->dir, "%s", dir);
    for (unsigned i = 0; i < EMU_ENTRIES; i++)
        e->live[i].file = e->durable[i].file = -1;
    e->max_write = max_write;
    e->powered = 1;
}

void emu_arm(store_emu_t *e, unsigned fail_at, int fail_errno, unsigned cut_after)
{
    e->ops = 0;
    e->nlog = 0;
    e->fail_at = fail_at;
    e->fail_errno = fail_errno;
    e->cut_after = cut_after;
}

/* Count one operation: 0 to carry it out, or what it returns instead. */
static int enter(store_emu_t *e, emu_op_t op)
{
    e->ops++;
    if (e->nlog < EMU_LOG)
        e->log[e->nlog++] = op;
    if (!e->powered)
        return -EIO;
    if (e->cut_after && e->ops > e->cut_after) {
        e->powered = 0;
        return -EIO;
    }
    if (e->fail_at && e->ops == e->fail_at)
        return -e->fail_errno;
    return 0;
}

static emu_entry_t *find(emu_entry_t *set, const char *name)
{
    for (unsigned i = 0; i < EMU_ENTRIES; i++)
        if (set[i].file >= 0 && strcmp(set[i].name, name) == 0)
            return &set[i];
    return NULL;
}

static int referenced(const store_emu_t *e, int f)
{
    for (unsigned i = 0; i < EMU_ENTRIES; i++)
        if (e->live[i].file == f || e->durable[i].file == f)
            return 1;
    for (unsigned i = 0; i < EMU_HANDLES; i++)
        if (e->handles[i].kind >= 2 && e->handles[i].file == f)
            return 1;
    return 0;
}

/* a file no entry and no handle refers to, emptied; -1 when none is left */
static int new_file(store_emu_t *e)
{
    for (int f = 0; f < (int)EMU_FILES; f++)
        if (!referenced(e, f)) {
            e->files[f].used = 1;
            e->files[f].len = e->files[f].durable_len = 0;
            return f;
        }
    return -1;
}

static int add_entry(emu_entry_t *set, const char *name, int file)
{
    for (unsigned i = 0; i < EMU_ENTRIES; i++)
        if (set[i].file < 0) {
            snprintf(set[i].name, sizeof set[i].name, "%s", name);
            set[i].file = file;
            return 0;
        }
    return -ENOSPC;
}

static int new_handle(store_emu_t *e, int kind, int file)
{
    for (int h = 0; h < (int)EMU_HANDLES; h++)
        if (e->handles[h].kind == 0) {
            e->handles[h].kind = kind;
            e->handles[h].file = file;
            e->handles[h].pos = 0;
            return h;
        }
    return -EMFILE;
}

/* the handle h if it is of one of the kinds given, else NULL */
static int valid(const store_emu_t *e, int h, int kind_a, int kind_b)
{
    return h >= 0 && h < (int)EMU_HANDLES &&
           (e->handles[h].kind == kind_a || e->handles[h].kind == kind_b);
}

static int emu_open_dir(void *arg, const char *dir)
{
    store_emu_t *e = arg;
    const int rc = enter(e, EMU_OPEN_DIR);
    if (rc)
        return rc;
    if (strcmp(dir, e->dir) != 0)
        return -ENOENT;
    return new_handle(e, 1, -1);
}

static int emu_sync_dir(void *arg, int dir)
{
    store_emu_t *e = arg;
    const int rc = enter(e, EMU_SYNC_DIR);
    if (rc)
        return rc;
    if (!valid(e, dir, 1, 1))
        return -EBADF;
    memcpy(e->durable, e->live, sizeof e->durable);
    return 0;
}

static int emu_close_any(store_emu_t *e, emu_op_t op, int h, int kind_a, int kind_b)
{
    const int rc = enter(e, op);
    if (!e->powered)
        return rc;
    if (!valid(e, h, kind_a, kind_b))
        return -EBADF;
    e->handles[h].kind = 0; /* freed even when the close reports an error */
    return rc;
}

static int emu_close_dir(void *arg, int dir)
{
    return emu_close_any(arg, EMU_CLOSE_DIR, dir, 1, 1);
}

static int emu_close(void *arg, int file)
{
    return emu_close_any(arg, EMU_CLOSE, file, 2, 3);
}

static int emu_unlink(void *arg, int dir, const char *name)
{
    store_emu_t *e = arg;
    const int rc = enter(e, EMU_UNLINK);
    if (rc)
        return rc;
    if (!valid(e, dir, 1, 1))
        return -EBADF;
    emu_entry_t *en = find(e->live, name);
    if (!en)
        return -ENOENT;
    en->file = -1;
    return 0;
}

static int emu_create(void *arg, int dir, const char *name)
{
    store_emu_t *e = arg;
    const int rc = enter(e, EMU_CREATE);
    if (rc)
        return rc;
    if (!valid(e, dir, 1, 1))
        return -EBADF;
    if (find(e->live, name))
        return -EEXIST;
    const int f = new_file(e);
    if (f < 0)
        return -ENOSPC;
    const int h = new_handle(e, 2, f);
    if (h < 0)
        return h;
    const int arc = add_entry(e->live, name, f);
    if (arc < 0) {
        e->handles[h].kind = 0;
        return arc;
    }
    return h;
}

static int emu_open(void *arg, int dir, const char *name)
{
    store_emu_t *e = arg;
    const int rc = enter(e, EMU_OPEN);
    if (rc)
        return rc;
    if (!valid(e, dir, 1, 1))
        return -EBADF;
    const emu_entry_t *en = find(e->live, name);
    if (!en)
        return -ENOENT;
    return new_handle(e, 3, en->file);
}

static long emu_write(void *arg, int file, const void *buf, size_t len)
{
    store_emu_t *e = arg;
    const int rc = enter(e, EMU_WRITE);
    if (rc)
        return rc;
    if (!valid(e, file, 2, 2))
        return -EBADF;
    emu_file_t *f = &e->files[e->handles[file].file];
    size_t *pos = &e->handles[file].pos;
    if (e->max_write && len > e->max_write)
        len = e->max_write;
    if (len > EMU_FILE_CAP - *pos)
        len = EMU_FILE_CAP - *pos;
    if (len == 0u)
        return -ENOSPC;
    memcpy(f->data + *pos, buf, len);
    *pos += len;
    if (*pos > f->len)
        f->len = *pos;
    return (long)len;
}

static long emu_read(void *arg, int file, void *buf, size_t cap)
{
    store_emu_t *e = arg;
    const int rc = enter(e, EMU_READ);
    if (rc)
        return rc;
    if (!valid(e, file, 3, 3))
        return -EBADF;
    const emu_file_t *f = &e->files[e->handles[file].file];
    size_t *pos = &e->handles[file].pos;
    size_t n = f->len > *pos ? f->len - *pos : 0u;
    if (n > cap)
        n = cap;
    memcpy(buf, f->data + *pos, n);
    *pos += n;
    return (long)n;
}

static int emu_sync(void *arg, int file)
{
    store_emu_t *e = arg;
    const int rc = enter(e, EMU_SYNC);
    if (rc)
        return rc;
    if (!valid(e, file, 2, 3))
        return -EBADF;
    emu_file_t *f = &e->files[e->handles[file].file];
    memcpy(f->durable, f->data, f->len);
    f->durable_len = f->len;
    return 0;
}

static int emu_rename(void *arg, int dir, const char *from, const char *to)
{
    store_emu_t *e = arg;
    const int rc = enter(e, EMU_RENAME);
    if (rc)
        return rc;
    if (!valid(e, dir, 1, 1))
        return -EBADF;
    emu_entry_t *src = find(e->live, from);
    if (!src)
        return -ENOENT;
    if (strcmp(from, to) == 0)
        return 0;
    emu_entry_t *dst = find(e->live, to);
    if (dst) {
        dst->file = src->file; /* one step: `to` is never missing */
        src->file = -1;
    } else {
        snprintf(src->name, sizeof src->name, "%s", to);
    }
    return 0;
}

/* The CRC is no file operation: zlib's, not counted, never failed. */
static uint32_t emu_crc32(void *arg, uint32_t crc, const void *buf, size_t len)
{
    (void)arg;
    return (uint32_t)crc32((uLong)crc, (const Bytef *)buf, (uInt)len);
}

/* The errors' texts: the host's, as the POSIX port gives them. */
static const char *emu_strerror(void *arg, int e)
{
    (void)arg;
    return strerror(e);
}

plim_store_ops_t emu_ops(store_emu_t *e)
{
    const plim_store_ops_t ops = {
        .open_dir = emu_open_dir,
        .sync_dir = emu_sync_dir,
        .close_dir = emu_close_dir,
        .unlink = emu_unlink,
        .create = emu_create,
        .open = emu_open,
        .write = emu_write,
        .read = emu_read,
        .sync = emu_sync,
        .close = emu_close,
        .rename = emu_rename,
        .crc32 = emu_crc32,
        .strerror = emu_strerror,
        .arg = e,
    };
    return ops;
}

void emu_power_cut(store_emu_t *e, int mode)
{
    if (mode == EMU_CUT_LOSE_ALL)
        memcpy(e->live, e->durable, sizeof e->live);
    else
        memcpy(e->durable, e->live, sizeof e->durable);
    for (unsigned f = 0; f < EMU_FILES; f++) {
        memcpy(e->files[f].data, e->files[f].durable, e->files[f].durable_len);
        e->files[f].len = e->files[f].durable_len;
    }
    memset(e->handles, 0, sizeof e->handles);
    e->powered = 1;
    emu_arm(e, 0, 0, 0);
}

void emu_flush(store_emu_t *e)
{
    memcpy(e->durable, e->live, sizeof e->durable);
    for (unsigned f = 0; f < EMU_FILES; f++) {
        memcpy(e->files[f].durable, e->files[f].data, e->files[f].len);
        e->files[f].durable_len = e->files[f].len;
    }
}

void emu_put(store_emu_t *e, const char *name, const void *bytes, size_t n)
{
    emu_entry_t *en = find(e->live, name);
    const int f = en ? en->file : new_file(e);
    if (f < 0 || n > EMU_FILE_CAP)
        abort();
    memcpy(e->files[f].data, bytes, n);
    memcpy(e->files[f].durable, bytes, n);
    e->files[f].len = e->files[f].durable_len = n;
    if (!en && add_entry(e->live, name, f) != 0)
        abort();
    memcpy(e->durable, e->live, sizeof e->durable);
}

int emu_exists(const store_emu_t *e, const char *name)
{
    for (unsigned i = 0; i < EMU_ENTRIES; i++)
        if (e->live[i].file >= 0 && strcmp(e->live[i].name, name) == 0)
            return 1;
    return 0;
}

unsigned emu_open_handles(const store_emu_t *e)
{
    unsigned n = 0;
    for (unsigned i = 0; i < EMU_HANDLES; i++)
        n += e->handles[i].kind != 0;
    return n;
}
