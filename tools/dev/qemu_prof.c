/*
 * qemu_prof.c - development aid: a QEMU TCG plugin that counts how often
 * each guest instruction executes, per address (tools/dev/arm_profile.py
 * loads it into qemu-arm to say where the Cortex-M7 build of the detector
 * spends its instructions; tools/qemu_count.c counts them in all).
 *
 *   qemu-arm -plugin libqemu_prof.so,out=FILE ...
 *
 * Every guest instruction adds 1 to its address's counter when it executes
 * (an inline add, as in tools/qemu_count.c); at exit FILE gets one line
 * "ADDRESS COUNT" (hexadecimal, decimal) per address that executed. The
 * whole run is counted, the program's own reading of its input included.
 * The plugin API: tools/qemu_plugin_api.h.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../qemu_plugin_api.h"

/* ---------------------------------------------------------- the counters */
/* open addressing, address + 1 as the key (0: empty) */
#define SLOTS (1u << 18)
static uint64_t keys[SLOTS];
static uint64_t counts[SLOTS];
static const char *path;

static uint64_t *counter(uint64_t pc)
{
    uint32_t h = (uint32_t)((pc * 0x9E3779B97F4A7C15ull) >> 46);
    for (;; h = (h + 1u) & (SLOTS - 1u)) {
        if (keys[h] == pc + 1u)
            return &counts[h];
        if (keys[h] == 0u) {
            keys[h] = pc + 1u;
            return &counts[h];
        }
    }
}

static void on_translate(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    (void)id;
    const size_t n = qemu_plugin_tb_n_insns(tb);
    for (size_t i = 0; i < n; i++) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64,
                                                   counter(qemu_plugin_insn_vaddr(insn)), 1);
    }
}

static void on_exit_cb(qemu_plugin_id_t id, void *u)
{
    (void)id;
    (void)u;
    FILE *out = fopen(path, "w");
    if (out == NULL) {
        fprintf(stderr, "qemu_prof: cannot write %s\n", path);
        return;
    }
    for (uint32_t h = 0; h < SLOTS; h++)
        if (keys[h] != 0u && counts[h] != 0u)
            fprintf(out, "%llx %llu\n", (unsigned long long)(keys[h] - 1u),
                    (unsigned long long)counts[h]);
    fclose(out);
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const void *info, int argc,
                                           char **argv)
{
    (void)info;
    for (int i = 0; i < argc; i++) {
        if (strncmp(argv[i], "out=", 4) == 0) {
            path = argv[i] + 4;
        } else {
            fprintf(stderr, "qemu_prof: unknown argument %s\n", argv[i]);
            return -1;
        }
    }
    if (path == NULL) {
        fprintf(stderr, "qemu_prof: needs out=FILE\n");
        return -1;
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_translate);
    qemu_plugin_register_atexit_cb(id, on_exit_cb, NULL);
    return 0;
}
