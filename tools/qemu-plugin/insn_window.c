/* insn_window.c: QEMU TCG plugin counting the guest instructions executed in each window from a start address to a stop address (e.g. app_step's entry to its return site). */
#include <errno.h>
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "qemu_plugin_api.h"

/*
 * Arguments (qemu-system-arm -plugin insn_window.so,start=0x...,stop=0x...,out=FILE):
 *   start=ADDR   guest address that opens a window (the function's first instruction)
 *   stop=ADDR    guest address that closes it (the instruction after a call site); repeatable
 *   out=FILE     one line per window: the number of instructions executed in [start, stop),
 *                interrupt handlers that ran meanwhile included; a last line "total N windows W"
 *                when QEMU exits through its normal exit path.
 * Counting: every translated instruction gets an inline 64-bit add before it executes, so the
 * count is exact per executed instruction (with -icount the runs are repeatable). start and
 * stop get an exec callback that snapshots the counter at the same point relative to their
 * own add, so a window counts exactly the instructions from start up to, not including, stop.
 * A start seen inside an open window (re-entry) is counted as an error and does not restart.
 * The file is flushed per window: a semihosting exit may end QEMU without the atexit hook.
 */

#define QEMU_PLUGIN_EXPORT __attribute__((visibility("default")))

QEMU_PLUGIN_EXPORT int qemu_plugin_version = AEROCTL_QEMU_PLUGIN_VERSION;

#define MAX_STOPS 8

static struct {
    uint64_t insns; /* executed instructions since start-up */
    uint64_t start_addr;
    uint64_t stop_addr[MAX_STOPS];
    unsigned n_stops;
    int in_window;
    uint64_t window_begin;
    uint64_t windows;
    uint64_t reentries;
    FILE *out;
} g;

static void on_start(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    (void)udata;
    if (g.in_window) {
        g.reentries++;
        return;
    }
    g.in_window = 1;
    g.window_begin = g.insns;
}

static void on_stop(unsigned int vcpu, void *udata)
{
    (void)vcpu;
    (void)udata;
    if (!g.in_window) {
        return;
    }
    g.in_window = 0;
    g.windows++;
    fprintf(g.out, "%" PRIu64 "\n", g.insns - g.window_begin);
    fflush(g.out);
}

static int is_stop(uint64_t addr)
{
    for (unsigned i = 0; i < g.n_stops; i++) {
        if (g.stop_addr[i] == addr) {
            return 1;
        }
    }
    return 0;
}

static void on_translate(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    (void)id;
    size_t n = qemu_plugin_tb_n_insns(tb);
    for (size_t i = 0; i < n; i++) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        uint64_t addr = qemu_plugin_insn_vaddr(insn);
        if (addr == g.start_addr) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_start, QEMU_PLUGIN_CB_NO_REGS, NULL);
        } else if (is_stop(addr)) {
            qemu_plugin_register_vcpu_insn_exec_cb(insn, on_stop, QEMU_PLUGIN_CB_NO_REGS, NULL);
        }
        qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64, &g.insns, 1);
    }
}

static void on_exit(qemu_plugin_id_t id, void *udata)
{
    (void)id;
    (void)udata;
    fprintf(g.out, "total %" PRIu64 " windows %" PRIu64 " reentries %" PRIu64 "\n", g.insns, g.windows, g.reentries);
    fclose(g.out);
    g.out = NULL;
}

static int parse_addr(const char *s, uint64_t *out)
{
    char *end = NULL;
    errno = 0;
    unsigned long long v = strtoull(s, &end, 0);
    if (errno != 0 || end == s || *end != '\0') {
        return -1;
    }
    *out = (uint64_t)v & ~(uint64_t)1; /* a Thumb symbol's bit 0 is not part of the address */
    return 0;
}

static int fail(const char *msg, const char *arg)
{
    char line[256];
    snprintf(line, sizeof line, "insn_window: %s: %s\n", msg, arg);
    qemu_plugin_outs(line);
    return -1;
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info, int argc, char **argv)
{
    (void)info;
    const char *out_path = NULL;
    int have_start = 0;
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i];
        if (strncmp(a, "start=", 6) == 0) {
            if (parse_addr(a + 6, &g.start_addr) != 0) {
                return fail("bad address", a);
            }
            have_start = 1;
        } else if (strncmp(a, "stop=", 5) == 0) {
            if (g.n_stops == MAX_STOPS) {
                return fail("too many stop addresses", a);
            }
            if (parse_addr(a + 5, &g.stop_addr[g.n_stops]) != 0) {
                return fail("bad address", a);
            }
            g.n_stops++;
        } else if (strncmp(a, "out=", 4) == 0) {
            out_path = a + 4;
        } else {
            return fail("unknown argument", a);
        }
    }
    if (!have_start || g.n_stops == 0 || out_path == NULL) {
        return fail("usage", "start=ADDR,stop=ADDR[,stop=ADDR...],out=FILE");
    }
    g.out = fopen(out_path, "w");
    if (g.out == NULL) {
        return fail("cannot open", out_path);
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_translate);
    qemu_plugin_register_atexit_cb(id, on_exit, NULL);
    return 0;
}
