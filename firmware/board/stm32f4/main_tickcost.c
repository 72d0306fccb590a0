/* main_tickcost.c: measurement image for `make tick-cost`: the real board, link layer and core with a synthetic 12-state gain set, armed through signed link frames, fed synthetic encoder counts, with a gain upload attempted while armed. */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "app.h"
#include "board_stm32f4.h"
#include "board_storage.h"
#include "board_tick.h"
#include "link.h"
#include "proto_gain.h"
#include "rig_config.h" /* build/gen: the rig and policy values (aeroctl.rigcodegen) */

/*
 * What runs: board_init (default config: encoder mode, SysTick 1 kHz), app_init with a
 * synthetic 12-state set (six damped rotations with weak coupling; C picks states 0 and 1).
 * Every tick is tickcost_tick(): link_rx of the bytes the link delivered in this tick, then
 * board_loop_tick() as main.c runs it (link_fill_in, the replay floor, app_step, the servo
 * write, link_tx: acks, the status frame every 500 ticks, telemetry every
 * `telemetry_decimation` ticks, LCM + COBS + HMAC, and the hand-over to the USART ring).
 * The "ground station" (this file, outside the measured function) signs SELECT_AIRSPEED
 * 20 m/s at tick 1, ARM at tick ARM_TICK, a gs_heartbeat every 50 ticks, and one valid gain
 * entry in each of the ticks GAIN_TICK..GAIN_TICK+2 while armed (validated in the
 * tick, three entries cost ~2 M instructions; authenticated, ~0.2 M each), which the link must
 * refuse without authenticating them. Its frames go out through a queue at the link's line
 * rate, LINE_BYTES_PER_TICK bytes per tick (2 Mbaud, 8N1), as a USART delivers them: a gain
 * entry spans ~8 ticks. The counts are a 5 Hz oscillation that does not respond to the flap:
 * this image measures cost, not control. tools/qemu-plugin/tick_cost.py counts the
 * instructions of every app_step call and of every tickcost_tick call (one run each); the
 * line printed on the link at the end says which calls were armed and settled and which ticks
 * carried the gain entries' bytes.
 * The line does not wait for the link: a byte link_rx has no room for in the inbox is lost
 * (counted, `dropped`), as on a USART without flow control.
 * Exit: BOARD_EXIT_OK when the loop stayed armed over the whole window, every gain entry was
 * refused by the link unverified, none reached the core and no byte was lost, else
 * BOARD_EXIT_FAIL. The line also gives the bytes lost and the inbox's peak (what it held right
 * after a tick's bytes were copied in, before that tick decoded any).
 */

#define ARM_TICK            200u /* encoders are healthy after 100 ticks */
#define WINDOW_BEGIN        300u /* after the 50-tick gain blend */
#define WINDOW_END          800u /* 500 ticks, a multiple of the telemetry decimation */
#define N_STATES            12u
#define GAIN_TICK           500u /* armed: three gain entries, ticks 500..502 */
#define N_GAIN_TICKS        3u
#define LINE_BYTES_PER_TICK 200u /* 2 Mbaud 8N1: 200 000 bytes/s */
#define GS_QUEUE            (N_GAIN_TICKS * PROTO_WIRE_MAX + 256u)

/* The link, the tick loop and the ground station's side of the link (its encoder params,
 * counter, the queue of bytes not yet on the line). */
typedef struct {
    link_state_t ls;
    link_params_t lp;
    board_loop_t loop;
    proto_params_t gs;
    uint64_t counter;
    uint8_t wire[PROTO_WIRE_MAX];
    uint8_t queue[GS_QUEUE];
    size_t queued;
    proto_msg_t msg;
    uint32_t gain_cmds; /* UPLOAD_ENTRY commands the link handed to the core (must stay 0) */
} tc_link_t;

static void synth_entry(gains_entry_t *e)
{
    memset(e, 0, sizeof *e);
    e->n_states = N_STATES;
    e->airspeed_lo_m_s = 10.0f;
    e->airspeed_hi_m_s = 30.0f;
    e->design_airspeed_m_s = 20.0f;
    e->tick_hz = 1000.0f;
    /* 2x2 blocks r*[c s; -s c], block b at angle 0.01*(b+1) rad per tick, r = 0.995. */
    static const float cs[6][2] = {{0.99995000f, 0.00999983f}, {0.99980001f, 0.01999867f}, {0.99955003f, 0.02999550f},
                                   {0.99920011f, 0.03998933f}, {0.99875026f, 0.04997917f}, {0.99820054f, 0.05996401f}};
    for (unsigned b = 0; b < 6u; b++) {
        unsigned i = 2u * b;
        /* Phi_rc = PhiT[c * 16 + r] (the store holds Phi by columns) */
        e->PhiT[i * 16u + i] = 0.995f * cs[b][0];
        e->PhiT[(i + 1u) * 16u + i] = 0.995f * cs[b][1];
        e->PhiT[i * 16u + i + 1u] = -0.995f * cs[b][1];
        e->PhiT[(i + 1u) * 16u + i + 1u] = 0.995f * cs[b][0];
        if (b > 0u) {
            e->PhiT[(i - 1u) * 16u + i] = 0.002f; /* weak chain coupling: a full matrix product */
        }
    }
    for (unsigned i = 0; i < N_STATES; i++) {
        e->Gamma[i] = 0.001f * (float)(i + 1u);
        e->K[i] = 0.05f - 0.005f * (float)i;
        e->LT[0u * 16u + i] = (i == 0u) ? 0.2f : 0.01f;
        e->LT[1u * 16u + i] = (i == 1u) ? 0.2f : 0.01f;
    }
    e->C[0 * 16 + 0] = 1.0f;
    e->C[1 * 16 + 1] = 1.0f;
    e->q = (gains_qfmt_t){.phi = 30, .gamma = 30, .l = 30, .c = 30, .k = 28, .x = 24, .y = 26, .u = 26};
}

static void link_print(const char *s)
{
    size_t len = strlen(s);
    size_t done = 0;
    while (done < len) {
        done += board_write_link_bytes((const uint8_t *)s + done, len - done);
        (void)board_wait_tick();
    }
    for (int i = 0; i < 5; i++) {
        (void)board_wait_tick(); /* let the tx interrupt drain the ring */
    }
}

static char *put_u32(char *p, uint32_t v)
{
    char tmp[10];
    int n = 0;
    do {
        tmp[n++] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v != 0u);
    while (n > 0) {
        *p++ = tmp[--n];
    }
    return p;
}

/* The measured unit: one whole tick as main.c runs it (board_loop_tick), with the bytes the
 * link delivered in this tick given to link_rx first (what board_loop_tick does itself when
 * it reads the USART ring). Returns the bytes link_rx took. */
__attribute__((noinline)) size_t tickcost_tick(tc_link_t *t, const board_tick_in_t *in, const uint8_t *bytes, size_t n)
{
    size_t taken = link_rx(&t->ls, &t->lp, t->loop.app, bytes, n);
    for (uint32_t i = 0; i < t->ls.n_cmds; i++) {
        t->gain_cmds += t->ls.cmds[i].kind == APP_CMD_UPLOAD_ENTRY ? 1u : 0u;
    }
    board_tick_in_t fed = *in;
    fed.link_fed = true;
    int code = 0;
    (void)board_loop_tick(&t->loop, &fed, &code);
    return taken;
}

/* The ground station's frame for tick k (signed like the tools sign), or 0 bytes. */
static size_t gs_frame(tc_link_t *t, const gains_set_t *set, uint32_t k)
{
    proto_msg_t *m = &t->msg;
    memset(m, 0, sizeof *m);
    if (k == 1u || k == ARM_TICK) {
        m->channel = PROTO_CH_COMMAND;
        m->u.command.seq = (int32_t)k;
        m->u.command.op = k == 1u ? AEROCTL_MSGS_COMMAND_T_OP_SELECT_AIRSPEED : AEROCTL_MSGS_COMMAND_T_OP_ARM;
        m->u.command.airspeed_m_s = 20.0f;
        memcpy(m->u.command.expect_gain_set_hash, set->hash, GAINS_HASH_LEN);
    } else if (k >= GAIN_TICK && k < GAIN_TICK + N_GAIN_TICKS) {
        aeroctl_msgs_gain_entry_t *g = &m->u.gain_entry;
        const gains_entry_t *e = &set->entry[0];
        m->channel = PROTO_CH_GAIN_ENTRY;
        g->seq = (int32_t)k;
        memcpy(g->set_name, "tickcost-upload", 15);
        memset(g->set_hash, 0x33, sizeof g->set_hash);
        g->entry_index = (int16_t)(k - GAIN_TICK);
        g->entry_count = (int16_t)N_GAIN_TICKS;
        g->n_states = (int16_t)e->n_states;
        g->airspeed_lo_m_s = e->airspeed_lo_m_s;
        g->airspeed_hi_m_s = e->airspeed_hi_m_s;
        g->design_airspeed_m_s = e->design_airspeed_m_s;
        g->tick_rate_hz = e->tick_hz;
        gains_entry_get_rows(e, g->Phi, g->L); /* the wire's rows */
        memcpy(g->Gamma, e->Gamma, sizeof g->Gamma);
        memcpy(g->C, e->C, sizeof g->C);
        memcpy(g->K, e->K, sizeof g->K);
        g->phi_frac_bits = e->q.phi;
        g->gamma_frac_bits = e->q.gamma;
        g->l_frac_bits = e->q.l;
        g->c_frac_bits = e->q.c;
        g->k_frac_bits = e->q.k;
        g->x_frac_bits = e->q.x;
        g->y_frac_bits = e->q.y;
        g->u_frac_bits = e->q.u;
        proto_gain_entry_digest(g, g->digest); /* a valid entry: refused for the state only */
    } else if (k % 50u == 0u) {
        m->channel = PROTO_CH_GS_HEARTBEAT;
        m->u.gs_heartbeat.seq = (int32_t)k;
        m->u.gs_heartbeat.boot_id = (int32_t)link_boot_id(&t->ls); /* its time: link.h */
    } else {
        return 0u;
    }
    int n = proto_encode_frame(&t->gs, m, ++t->counter, t->wire, sizeof t->wire);
    return n > 0 ? (size_t)n : 0u;
}

int main(void)
{
    const board_config_t cfg = BOARD_CONFIG_DEFAULT;
    if (board_init(&cfg) != 0) {
        board_fatal("board_init");
    }
    static app_params_t params;
    static app_state_t state;
    /* The built-in set is needed only until app_init has copied it; the link's state then
     * reuses its memory (both together do not fit beside the emulated gain slots). */
    static union {
        gains_set_t set;
        tc_link_t t;
    } mem;
    gains_set_t *set = &mem.set;
    if (app_params_from_rig(&params, &app_rig_config, (float)cfg.tick_hz, NULL) != 0) {
        board_fatal("rig parameters");
    }
    memset(set, 0, sizeof *set);
    strcpy(set->name, "tickcost-synthetic-12");
    for (unsigned i = 0; i < GAINS_HASH_LEN; i++) {
        set->hash[i] = (uint8_t)(0x5A ^ i);
    }
    set->n_entries = 1;
    synth_entry(&set->entry[0]);
    if (gains_entry_finalize(&set->entry[0]) != 0 || app_init(&state, &params, set) != 0) {
        link_print("tickcost gains refused\n");
        board_exit(BOARD_EXIT_FAIL);
    }

    const gains_set_t *active = gains_active(&state.gains); /* app_init's copy */
    tc_link_t *t = &mem.t;
    static const uint8_t key[PROTO_KEY_BYTES] = {0x61, 0x65, 0x72, 0x6f, 0x63, 0x74, 0x6c, 0x2d, 0x74, 0x69, 0x63,
                                                 0x6b, 0x63, 0x6f, 0x73, 0x74, 0x2d, 0x6b, 0x65, 0x79, 0x2d, 0x6e,
                                                 0x6f, 0x74, 0x2d, 0x73, 0x65, 0x63, 0x72, 0x65, 0x74, 0x21};
    memset(t, 0, sizeof *t);
    t->lp.proto.rx_direction = PROTO_DIR_UP;
    proto_params_set_key(&t->lp.proto, key); /* as main.c */
    t->lp.tick_hz = (float)cfg.tick_hz;
    t->lp.rx_units = LINK_RX_UNITS_ARMED;         /* as main.c */
    t->lp.tick_jobs = true;                       /* as main.c */
    t->lp.status_period_ticks = cfg.tick_hz / 2u; /* as main.c */
    memcpy(t->lp.fw_version, "tickcost", 8);
    t->gs = t->lp.proto;
    t->gs.rx_direction = PROTO_DIR_DOWN;
    t->counter = 1700000000000000ull; /* microseconds since 1970, as the tools sign */
    const replay_storage_t rio = board_replay_storage();
    (void)board_loop_init(&t->loop, &state, &params, &t->ls, &t->lp, &rio);

    float osc_c = 1.0f, osc_s = 0.0f; /* 5 Hz rotation: cos/sin(2 pi 5 / 1000) */
    bool ok = true;
    uint32_t upload_first = 0u, upload_last = 0u; /* ticks that carried gain-entry bytes */
    size_t upload_left = 0u;                      /* gain-entry bytes still in the queue */
    uint32_t dropped = 0u;                        /* bytes on the line the link did not take */
    uint32_t inbox_max = 0u;                      /* the inbox's peak [bytes], see above */
    for (uint32_t k = 0; k < WINDOW_END; k++) {
        board_tick_in_t in;
        memset(&in, 0, sizeof in);
        in.missed_ticks = board_wait_tick();
        in.tick = k;
        float c = osc_c * 0.99950656f - osc_s * 0.03141076f;
        osc_s = osc_s * 0.99950656f + osc_c * 0.03141076f;
        osc_c = c;
        in.enc_raw_counts[BOARD_ENC_PLUNGE] = (uint16_t)(int16_t)(300.0f * osc_c);
        in.enc_raw_counts[BOARD_ENC_PITCH] = (uint16_t)(int16_t)(150.0f * osc_s);
        size_t n = gs_frame(t, active, k);
        if (n > sizeof t->queue - t->queued) {
            ok = false; /* the queue is sized for the script: never */
            n = 0u;
        }
        memcpy(t->queue + t->queued, t->wire, n);
        t->queued += n;
        if (k >= GAIN_TICK && k < GAIN_TICK + N_GAIN_TICKS) {
            upload_left = t->queued; /* everything queued so far goes out before the entry ends */
        }
        size_t line = t->queued < LINE_BYTES_PER_TICK ? t->queued : LINE_BYTES_PER_TICK;
        if (upload_left != 0u) {
            upload_first = upload_first != 0u ? upload_first : k;
            upload_last = k;
            upload_left -= line < upload_left ? line : upload_left;
        }
        /* the line does not wait: what the inbox has no room for is lost */
        const size_t held = t->ls.inbox_len;
        const size_t taken = tickcost_tick(t, &in, t->queue, line);
        dropped += (uint32_t)(line - taken);
        inbox_max = held + taken > inbox_max ? (uint32_t)(held + taken) : inbox_max;
        memmove(t->queue, t->queue + line, t->queued - line);
        t->queued -= line;
        if (k >= ARM_TICK + 1u && state.safety.mode != SAFETY_ARMED) {
            ok = false;
        }
    }
    ok = ok && upload_last < WINDOW_END - 1u && link_counters(&t->ls)->entries_cut_refused == N_GAIN_TICKS;
    ok = ok && t->gain_cmds == 0u && dropped == 0u;
    char line[128];
    char *p = line;
    const char *head = ok ? "tickcost armed window=" : "tickcost NOT-ARMED window=";
    memcpy(p, head, strlen(head));
    p += strlen(head);
    p = put_u32(p, WINDOW_BEGIN);
    *p++ = '.';
    *p++ = '.';
    p = put_u32(p, WINDOW_END);
    memcpy(p, " upload=", 8);
    p += 8;
    p = put_u32(p, upload_first);
    *p++ = '.';
    *p++ = '.';
    p = put_u32(p, upload_last + 1u);
    memcpy(p, " dropped=", 9);
    p += 9;
    p = put_u32(p, dropped);
    memcpy(p, " inbox_max=", 11);
    p += 11;
    p = put_u32(p, inbox_max);
    *p++ = '\n';
    *p = '\0';
    link_print(line);
    board_exit(ok ? BOARD_EXIT_OK : BOARD_EXIT_FAIL);
}
