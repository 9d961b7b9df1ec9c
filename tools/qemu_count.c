/*
 * qemu_count.c - a QEMU TCG plugin that counts the guest instructions
 * executed between two marker addresses (tools/arm_count.py loads it into
 * qemu-arm to count what the Cortex-M7 build of plim_det_run() executes).
 *
 *   qemu-arm -plugin libqemu_count.so,begin=ADDR,end=ADDR,out=FILE ...
 *
 * Every guest instruction adds 1 to a counter when it executes (an inline
 * add that QEMU emits into the translated code of the instruction itself,
 * so a block left early counts only what ran). Each time the instruction
 * at `begin` executes the counter's value is kept; each time the one at
 * `end` executes the difference is written to FILE, one decimal line per
 * bracket. Instructions in an IT block whose condition fails count, as
 * they pass through the core's pipeline. Deterministic: the count depends
 * only on the guest program and its input.
 *
 * Debian's qemu-user is built with plugin support but ships no plugins and
 * no plugin header: tools/qemu_plugin_api.h declares the few functions of
 * the plugin API used here.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "qemu_plugin_api.h"

/* ---------------------------------------------------------- the counter */
static uint64_t insns;     /* every guest instruction executed so far */
static uint64_t at_begin;  /* insns when `begin` last executed */
static uint64_t begin_pc, end_pc;
static FILE *out;

static void on_begin(unsigned int vcpu, void *u)
{
    (void)vcpu;
    (void)u;
    at_begin = insns;
}

static void on_end(unsigned int vcpu, void *u)
{
    (void)vcpu;
    (void)u;
    fprintf(out, "%llu\n", (unsigned long long)(insns - at_begin));
}

static void on_translate(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    (void)id;
    const size_t n = qemu_plugin_tb_n_insns(tb);
    for (size_t i = 0; i < n; i++) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        const uint64_t pc = qemu_plugin_insn_vaddr(insn);
        /* the marker callbacks first: the count at a marker leaves out
         * the marker's own instruction, at both ends alike */
        if (pc == begin_pc)
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_begin, QEMU_PLUGIN_CB_NO_REGS, NULL);
        if (pc == end_pc)
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_end, QEMU_PLUGIN_CB_NO_REGS, NULL);
        qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64, &insns, 1);
    }
}

static void on_exit_cb(qemu_plugin_id_t id, void *u)
{
    (void)id;
    (void)u;
    if (out != NULL)
        fclose(out);
    out = NULL;
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const void *info, int argc,
                                           char **argv)
{
    (void)info;
    const char *path = NULL;
    int have_begin = 0, have_end = 0;
    for (int i = 0; i < argc; i++) {
        if (strncmp(argv[i], "begin=", 6) == 0) {
            begin_pc = strtoull(argv[i] + 6, NULL, 0);
            have_begin = 1;
        } else if (strncmp(argv[i], "end=", 4) == 0) {
            end_pc = strtoull(argv[i] + 4, NULL, 0);
            have_end = 1;
        } else if (strncmp(argv[i], "out=", 4) == 0) {
            path = argv[i] + 4;
        } else {
            fprintf(stderr, "qemu_count: unknown argument %s\n", argv[i]);
            return -1;
        }
    }
    if (!have_begin || !have_end || path == NULL || begin_pc == end_pc) {
        fprintf(stderr, "qemu_count: needs begin=ADDR,end=ADDR,out=FILE (two addresses)\n");
        return -1;
    }
    out = fopen(path, "w");
    if (out == NULL) {
        fprintf(stderr, "qemu_count: cannot write %s\n", path);
        return -1;
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_translate);
    qemu_plugin_register_atexit_cb(id, on_exit_cb, NULL);
    return 0;
}
