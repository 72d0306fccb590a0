/* sim_operator.c: the runner's operator script (sim_operator.h). */
#include "sim_operator.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "board_host.h"

static app_cmd_t *cmd_add(sim_operator_t *op, app_cmd_t *cmds, uint16_t *nc, app_cmd_kind_t kind)
{
    app_cmd_t *c = &cmds[(*nc)++];
    memset(c, 0, sizeof *c);
    c->kind = kind;
    c->seq = ++op->seq;
    return c;
}

void sim_operator_init(sim_operator_t *op, const sim_opts_t *o, const gains_set_t *gset, long pre_ticks)
{
    memset(op, 0, sizeof *op);
    op->o = o;
    op->gset = gset;
    op->pre_ticks = pre_ticks;
    op->hb_every = lround(0.1 * o->tick_hz);
    op->cmd_airspeed = -1.0f;
    op->next_hb = -1;
}

/* Nothing but heartbeats can come any more: the upload, commit, arm, save and excitations are
 * sent (or never will be) and the airspeed is constant and commanded. */
static int only_heartbeats_left(const sim_operator_t *op)
{
    const sim_opts_t *o = op->o;
    return (!op->gset || (op->upload_next >= op->gset->n_entries && op->committed)) && o->n_prof == 1 &&
        op->cmd_airspeed == (float)o->prof_u[0] && (op->save_sent || isinf(o->save_at_s)) &&
        op->exc_sent >= o->n_excite && (op->armed_sent || o->open_loop || o->boot_from_flash) && op->hb_every > 0;
}

uint16_t sim_operator_tick_due(sim_operator_t *op, long k, app_cmd_t cmds[APP_MAX_CMDS_PER_TICK])
{
    const sim_opts_t *o = op->o;
    uint16_t nc = 0;
    if (op->next_hb >= 0) { /* the quiet part of a run: the schedule below, at a fraction of its cost */
        op->next_hb = (k / op->hb_every + 1) * op->hb_every;
        if (k % op->hb_every == 0 && (k - op->pre_ticks) / o->tick_hz < o->gs_silent_at_s)
            (void)cmd_add(op, cmds, &nc, APP_CMD_HEARTBEAT);
        return nc;
    }
    const double t_rel = (k - op->pre_ticks) / o->tick_hz;
    if (op->gset && op->upload_next < op->gset->n_entries) {
        op->upl = op->gset->entry[op->upload_next];
        app_cmd_t *c = cmd_add(op, cmds, &nc, APP_CMD_UPLOAD_ENTRY);
        c->arg.upload.index = (uint16_t)op->upload_next;
        c->arg.upload.n_entries = op->gset->n_entries;
        memcpy(c->arg.upload.set_name, op->gset->name, GAINS_NAME_LEN);
        memcpy(c->arg.upload.set_hash, op->gset->hash, GAINS_HASH_LEN);
        c->arg.upload.entry = &op->upl;
        op->upload_next++;
    } else if (op->gset && !op->committed) {
        (void)cmd_add(op, cmds, &nc, APP_CMD_COMMIT_GAINS);
        op->committed = 1;
    }
    if ((k % 10) == 0) {
        float u_now = (float)sim_opts_airspeed_at(o, t_rel);
        if (fabsf(u_now - op->cmd_airspeed) >= 0.05f) {
            cmd_add(op, cmds, &nc, APP_CMD_SET_AIRSPEED)->arg.airspeed_m_s = u_now;
            op->cmd_airspeed = u_now;
        }
    }
    if (k % op->hb_every == 0 && t_rel < o->gs_silent_at_s) (void)cmd_add(op, cmds, &nc, APP_CMD_HEARTBEAT);
    if (!op->save_sent && t_rel >= o->save_at_s && nc < APP_MAX_CMDS_PER_TICK) {
        (void)cmd_add(op, cmds, &nc, APP_CMD_SAVE_GAINS);
        op->save_sent = 1;
        if (o->power_loss_bytes >= 0) board_host_power_loss_after(o->power_loss_bytes);
    }
    if (op->exc_sent < o->n_excite && k > op->pre_ticks && t_rel >= o->excite[op->exc_sent].t &&
        nc < APP_MAX_CMDS_PER_TICK) {
        app_cmd_t *c = cmd_add(op, cmds, &nc, APP_CMD_EXC_START);
        c->arg.exc = o->excite[op->exc_sent].cfg;
        c->arg.exc.duration_ticks = (uint32_t)lround(o->excite_dur_s[op->exc_sent] * o->tick_hz);
        op->exc_sent++;
    }
    /* arming: a plain ARM at --arm-at, else ARM_ON_RELEASE a quarter into the pre-roll (the
     * firmware arms itself at the release); without an initial displacement nothing is
     * released: a plain ARM at t = 0 */
    if (!op->armed_sent && !o->open_loop && !o->boot_from_flash && nc < APP_MAX_CMDS_PER_TICK) {
        const int on_release = isnan(o->arm_at_s) && (o->ic_h != 0.0 || o->ic_alpha != 0.0);
        const long arm_tick = on_release ? op->pre_ticks / 4
                                         : op->pre_ticks + (isnan(o->arm_at_s) ? 0 : lround(o->arm_at_s * o->tick_hz));
        if (k >= arm_tick) {
            (void)cmd_add(op, cmds, &nc, on_release ? APP_CMD_ARM_ON_RELEASE : APP_CMD_ARM);
            op->armed_sent = 1;
        }
    }
    if (only_heartbeats_left(op)) op->next_hb = (k / op->hb_every + 1) * op->hb_every;
    return nc;
}

int sim_operator_read_acks_any(const app_out_t *out, double t_rel)
{
    int code = 0;
    for (uint16_t i = 0; i < out->n_acks; i++) {
        const app_ack_t *a = &out->acks[i];
        if (!a->ok && a->kind != APP_CMD_HEARTBEAT) {
            fprintf(stderr, "aeroctl-sim: t=%.3f s: firmware refused %s: %s (detail %d)\n", t_rel,
                    app_cmd_names[a->kind], app_nack_names[a->reason], (int)a->detail);
            if (a->kind == APP_CMD_UPLOAD_ENTRY || a->kind == APP_CMD_COMMIT_GAINS || a->kind == APP_CMD_ARM ||
                a->kind == APP_CMD_ARM_ON_RELEASE || a->kind == APP_CMD_SAVE_GAINS || a->kind == APP_CMD_EXC_START)
                code = 3;
        }
    }
    for (uint16_t i = 0; i < out->n_acks; i++)
        if (out->acks[i].ok && out->acks[i].kind == APP_CMD_SAVE_GAINS) {
            printf("save: ok\n");
            fflush(stdout);
        }
    return code;
}
