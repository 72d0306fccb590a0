/* sim_operator.h: the runner's operator script: what a person at the ground station would send,
 * as typed app_cmd_t for the tick loop (the runner's firmware has no link peer). */
#ifndef AEROCTL_SIM_OPERATOR_H
#define AEROCTL_SIM_OPERATOR_H

#include <stdint.h>

#include "app.h"
#include "sim_opts.h"

/*
 * The schedule, tick k of the run (k = 0 at boot, the release at k = pre_ticks): one gain
 * entry per tick from k = 0, then the commit; the tunnel airspeed whenever it moved by
 * 0.05 m/s (checked every 10 ticks); a heartbeat every 0.1 s until --gs-silent-at; SAVE_GAINS
 * at --save-at (arming the power-loss injection with it); each --excite's EXC_START after the
 * release; ARM at the release unless
 * --open-loop or --boot-from-flash. aeroctl.target replays the same schedule as signed frames
 * on the emulated board.
 */
typedef struct {
    const sim_opts_t *o;
    const gains_set_t *gset; /* NULL: nothing to upload */
    long pre_ticks, hb_every;
    int upload_next, committed, armed_sent, save_sent, exc_sent;
    uint32_t seq;
    float cmd_airspeed;
    long next_hb;      /* >= 0: only heartbeats are left, the next at this tick (sim_operator_tick) */
    gains_entry_t upl; /* the entry an UPLOAD_ENTRY command points at */
} sim_operator_t;

void sim_operator_init(sim_operator_t *op, const sim_opts_t *o, const gains_set_t *gset, long pre_ticks);
/* This tick's commands into cmds; returns how many (<= APP_MAX_CMDS_PER_TICK). The ticks
 * between heartbeats once only heartbeats are left return 0 inline (most of a long run). */
uint16_t sim_operator_tick_due(sim_operator_t *op, long k, app_cmd_t cmds[APP_MAX_CMDS_PER_TICK]);
static inline uint16_t sim_operator_tick(sim_operator_t *op, long k, app_cmd_t cmds[APP_MAX_CMDS_PER_TICK])
{
    return op->next_hb >= 0 && k < op->next_hb ? 0 : sim_operator_tick_due(op, k, cmds);
}
/* What the operator sees in the tick's acks: a refusal is one stderr line; 3 when an upload,
 * commit, arm, save or excitation was refused (the runner's exit status), else 0. A save's OK prints
 * "save: ok" on stdout. */
int sim_operator_read_acks_any(const app_out_t *out, double t_rel);
static inline int sim_operator_read_acks(const app_out_t *out, double t_rel)
{
    return out->n_acks ? sim_operator_read_acks_any(out, t_rel) : 0;
}

#endif
