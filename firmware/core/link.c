/* Link layer: decoded LCM requests to app_cmd_t, app_out_t to framed ack/status/telemetry frames. */
#include "link.h"

#include <assert.h>
#include <math.h>
#include <string.h>

#include "proto_cobs.h"
#include "proto_gain.h"

#define COUNT_OF(a) (sizeof(a) / sizeof((a)[0]))

/* The ack reserve must hold one tick's acks. */
static_assert(LINK_ACK_RESERVE < LINK_TX_BUF / 2, "ack reserve leaves room for telemetry");
static_assert(LINK_RX_BUF >= PROTO_WIRE_MAX, "inbox holds the largest frame");
static_assert(PROTO_LCM_BYTES_ACK <= PROTO_LCM_BYTES_STATUS, "a tag slot holds an ack");
static_assert(LINK_TAG_SLOTS > APP_MAX_CMDS_PER_TICK && LINK_TAG_SLOTS < 256u, "a tick's acks and a status fit");
static_assert(LINK_TAG_ROUNDS_PER_TICK >= LINK_TAG_FINAL_ROUNDS, "a tick can finish a tag");
static_assert(LINK_JOB_FRAME_BYTES % 4u == 0u && LINK_JOB_FRAME_BYTES > 0u, "framing chunks of whole words");
static_assert(LINK_JOB_SEND_BYTES > 0u && LINK_TLM_SLOTS >= 2u, "jobs make progress");

/* Every wire enum is an LCM constant (protocol/status_t.lcm, command_t.lcm, ack_t.lcm): the
 * core's enums that travel are checked against them here, where they are put on the wire. */
#define WIRE(name) AEROCTL_MSGS_STATUS_T_##name
static_assert(SAFETY_DISARMED == WIRE(STATE_DISARMED) && SAFETY_ARMED == WIRE(STATE_ARMED) &&
                  SAFETY_FAULT == WIRE(STATE_FAULT) && SAFETY_MODE_COUNT == 3,
              "safety modes are the wire states");
static_assert(SAFETY_TRIP_NONE == WIRE(TRIP_NONE) && SAFETY_TRIP_STALL == WIRE(TRIP_STALL) &&
                  SAFETY_TRIP_PLUNGE_TRAVEL == WIRE(TRIP_PLUNGE_TRAVEL) &&
                  SAFETY_TRIP_PITCH_TRAVEL == WIRE(TRIP_PITCH_TRAVEL) &&
                  SAFETY_TRIP_ENC_GLITCH == WIRE(TRIP_ENC_GLITCH) && SAFETY_TRIP_OVERRUN == WIRE(TRIP_OVERRUN) &&
                  SAFETY_TRIP_HEARTBEAT == WIRE(TRIP_HEARTBEAT) && SAFETY_TRIP_INVALID_CMD == WIRE(TRIP_INVALID_CMD) &&
                  SAFETY_TRIP_SENSOR_INCONSISTENT == WIRE(TRIP_SENSOR_INCONSISTENT) &&
                  SAFETY_TRIP_ESTIMATE_INVALID == WIRE(TRIP_ESTIMATE_INVALID) &&
                  SAFETY_TRIP_OBSERVER_DIVERGED == WIRE(TRIP_OBSERVER_DIVERGED) &&
                  SAFETY_TRIP_COUNT == WIRE(TRIP_COUNT),
              "trip reasons are the wire's");
static_assert(APP_STATUS_ENC_UNHEALTHY == WIRE(ERRBIT_ENC_UNHEALTHY) && APP_STATUS_NO_GAINS == WIRE(ERRBIT_NO_GAINS) &&
                  APP_STATUS_AIRSPEED_UNCOVERED == WIRE(ERRBIT_AIRSPEED_UNCOVERED) &&
                  APP_STATUS_SERVO_CLAMPED == WIRE(ERRBIT_SERVO_CLAMPED) &&
                  APP_STATUS_SERVO_RATE_LIMITED == WIRE(ERRBIT_SERVO_RATE_LIMITED) &&
                  APP_STATUS_SERVO_NEUTRAL == WIRE(ERRBIT_SERVO_NEUTRAL) &&
                  APP_STATUS_EXC_ACTIVE == WIRE(ERRBIT_EXC_ACTIVE) && APP_STATUS_BLENDING == WIRE(ERRBIT_BLENDING) &&
                  APP_STATUS_WING_HELD == WIRE(ERRBIT_WING_HELD) &&
                  APP_STATUS_ARM_ON_RELEASE == WIRE(ERRBIT_ARM_ON_RELEASE) &&
                  APP_STATUS_COUNT == WIRE(ERRBIT_STATUS_COUNT),
              "status bits are the wire's error bits");
static_assert(LINK_STATUS_SHIFT == 0 && LINK_COND_SHIFT == WIRE(ERRBIT_COND_FIRST) &&
                  LINK_BIT_TX_DROPPED == (1u << WIRE(ERRBIT_TX_DROPPED)),
              "error_bits layout is the wire's");
static_assert(APP_STATUS_COUNT <= LINK_COND_SHIFT && LINK_COND_SHIFT + SAFETY_TRIP_COUNT <= WIRE(ERRBIT_TX_DROPPED),
              "error_bits fields do not overlap");
static_assert(APP_RELEASE_NONE == WIRE(RELEASE_NONE) && APP_RELEASE_WAITING == WIRE(RELEASE_WAITING) &&
                  APP_RELEASE_HELD == WIRE(RELEASE_HELD) && APP_RELEASE_ARMED == WIRE(RELEASE_ARMED) &&
                  APP_RELEASE_CANCEL_TIMEOUT == WIRE(RELEASE_CANCELLED_HOLD_TIMEOUT) &&
                  APP_RELEASE_CANCEL_REFUSED == WIRE(RELEASE_CANCELLED_REFUSED) &&
                  APP_RELEASE_CANCEL_DISARM == WIRE(RELEASE_CANCELLED_DISARM) &&
                  APP_RELEASE_CANCEL_HEARTBEAT == WIRE(RELEASE_CANCELLED_HEARTBEAT) &&
                  APP_RELEASE_CANCEL_FAULT == WIRE(RELEASE_CANCELLED_FAULT) &&
                  APP_RELEASE_CANCEL_GAINS == WIRE(RELEASE_CANCELLED_GAINS_CHANGED) && APP_RELEASE_COUNT == 10,
              "arm-on-release states are the wire's");
#undef WIRE
#define WIRE(name) AEROCTL_MSGS_ACK_T_##name
static_assert(SAFETY_REFUSE_NONE == WIRE(REFUSE_NONE) && SAFETY_REFUSE_ENC_UNHEALTHY == WIRE(REFUSE_ENC_UNHEALTHY) &&
                  SAFETY_REFUSE_NO_GAINS == WIRE(REFUSE_NO_GAINS) &&
                  SAFETY_REFUSE_AIRSPEED_UNCOVERED == WIRE(REFUSE_AIRSPEED_UNCOVERED) &&
                  SAFETY_REFUSE_SERVO_NOT_NEUTRAL == WIRE(REFUSE_SERVO_NOT_NEUTRAL) &&
                  SAFETY_REFUSE_LIMIT_EXCEEDED == WIRE(REFUSE_LIMIT_EXCEEDED) &&
                  SAFETY_REFUSE_IN_FAULT == WIRE(REFUSE_IN_FAULT) && SAFETY_REFUSE_COUNT == 7,
              "safety refusals are the wire's");
#undef WIRE

void link_init(link_state_t *s)
{
    memset(s, 0, sizeof *s);
    proto_rx_init(&s->rx);
    s->boot_id = 1u;
    s->offer = SIZE_MAX;
}

void link_set_replay_floor(link_state_t *s, uint64_t floor) { proto_replay_advance(&s->rx.replay, floor); }

void link_set_boot_id(link_state_t *s, uint32_t boot_id) { s->boot_id = boot_id != 0u ? boot_id : 1u; }

uint32_t link_boot_id(const link_state_t *s) { return s->boot_id; }

bool link_time_known(const link_state_t *s) { return s->time_known; }

uint64_t link_replay_counter(const link_state_t *s) { return s->rx.replay.last_counter; }

const uint64_t *link_replay_windows(const link_state_t *s) { return s->rx.replay.window; }

uint32_t link_take_replay_advanced(link_state_t *s)
{
    uint32_t m = s->replay_advanced;
    s->replay_advanced = 0;
    return m;
}

/* The firmware's time [us, the signing clocks' scale]: link.h, "The firmware's time". */
static uint64_t fw_time(const link_state_t *s)
{
    return s->time_ref + (s->now_us >= s->time_ref_at_us ? s->now_us - s->time_ref_at_us : 0u);
}

static link_req_t *req_add(link_state_t *s, uint32_t seq, proto_channel_t ch, int8_t op);
static void link_refuse(link_state_t *s, link_req_t *r, int8_t result);

/* A correctly signed command or gain entry the link refuses for its signing time (never
 * executed, never remembered for retries): answered with `result`, bound to its counter (the
 * tag proved the key: the tool learns it is its clock); a heartbeat is counted only. */
static void refuse_signed(link_state_t *s, const proto_msg_t *m, int8_t result, float limit)
{
    link_req_t *r;
    if (m->channel == PROTO_CH_COMMAND) {
        r = req_add(s, (uint32_t)m->u.command.seq, PROTO_CH_COMMAND, m->u.command.op);
    } else if (m->channel == PROTO_CH_GAIN_ENTRY) {
        r = req_add(s, (uint32_t)m->u.gain_entry.seq, PROTO_CH_GAIN_ENTRY, 0);
    } else {
        return;
    }
    r->unverified = 1;
    r->counter = s->rx.held_counter;
    r->limit = limit;
    link_refuse(s, r, result);
}

/* A signed frame passed the receiver's checks (tag, window, decode) and is held: accept it or
 * refuse it by its signing time (link.h, "The firmware's time"). Returns whether accepted. */
static bool admit_signed(link_state_t *s, const proto_msg_t *m)
{
    const uint64_t c = s->rx.held_counter, t = proto_counter_time(c);
    const bool echo = m->channel == PROTO_CH_GS_HEARTBEAT && (uint32_t)m->u.gs_heartbeat.boot_id == s->boot_id;
    if (!s->time_known && !echo) {
        s->counters.refused_no_time++;
        refuse_signed(s, m, AEROCTL_MSGS_ACK_T_NACK_NO_TIME, 0.0f);
        return false;
    }
    if (s->time_known && !echo) {
        const uint64_t now = fw_time(s);
        if (t > now && t - now > LINK_CLOCK_AHEAD_US) {
            proto_rx_refuse_held(&s->rx, PROTO_ERR_CLOCK_AHEAD);
            refuse_signed(s, m, AEROCTL_MSGS_ACK_T_NACK_CLOCK_AHEAD, (float)(t - now) * 1e-6f);
            return false;
        }
    }
    proto_rx_accept_held(&s->rx);
    s->replay_advanced |= 1u << proto_counter_sender(c);
    if (echo && (!s->time_known || t > fw_time(s))) {
        s->time_ref = t;
        s->time_ref_at_us = s->now_us;
        s->time_known = true;
    }
    return true;
}

size_t link_rx_space(const link_state_t *s) { return LINK_RX_BUF - s->inbox_len; }

static bool rx_full(const link_state_t *s)
{
    /* each request may need a tag slot for its ack; one slot stays for the status */
    return s->n_req >= APP_MAX_CMDS_PER_TICK || s->n_cmds >= APP_MAX_CMDS_PER_TICK || s->upload_queued ||
        s->hil_pending || s->test_end || s->n_req + s->tag_count + 1u >= LINK_TAG_SLOTS;
}

/* link.h, "One link job per armed tick": whether this tick runs one job, and which. */
static bool jobs_on(const link_params_t *p, const app_state_t *app)
{
    return p->tick_jobs && app != NULL && app->safety.mode != SAFETY_DISARMED &&
        app->decimation >= LINK_JOB_MIN_DECIMATION;
}

/* The fixed rule: a telemetry tick (not right after another) does nothing but its frame's
 * fields and LCM encoding; otherwise receiving and sending take turns while both have work
 * (receiving first while a command is under way and sending is not behind), and sending hands
 * over first when more than LINK_JOB_URGENT_BACKLOG bytes wait, else frames what waits (a
 * telemetry slot frees), then runs tags, then hands over. */
static void pick_job(link_state_t *s, const app_state_t *app)
{
    const bool tlm = app_telemetry_due(app) && !s->tlm_tick_last;
    s->tlm_tick_last = tlm;
    if (tlm) {
        s->job = LINK_JOB_NONE;
        return;
    }
    const bool rx = (s->inbox_len != 0u || s->rx.job.active) && !rx_full(s);
    const bool send = s->out_len > s->out_start;
    const bool frame = s->fj != LINK_FJ_NONE || s->tag_done != 0u || s->tlm_count != 0u;
    const bool tag = s->tag_count > s->tag_done || s->status_due != 0u;
    const bool tx = send || frame || tag;
    /* a command's bytes or checks under way (a DISARM among them), or a cut entry's bytes being
     * skipped: receiving first, while the telemetry slots keep one free and little waits to be
     * handed over */
    const bool command = (s->rx.len != 0u && s->rx.buf[0] == proto_channel_table[PROTO_CH_COMMAND].id &&
                          (s->rx.in_frame || s->rx.job.active)) ||
        s->rx.discarding;
    const bool behind = s->out_len - s->out_start > LINK_JOB_URGENT_BACKLOG;
    const bool urgent = command && s->tlm_count + 1u < LINK_TLM_SLOTS && !behind;
    const bool do_rx = rx && (!tx || s->rx_turn || urgent);
    if (rx && tx && !urgent) s->rx_turn = !s->rx_turn;
    s->job = do_rx       ? LINK_JOB_RX
        : send && behind ? LINK_JOB_SEND
        : frame          ? LINK_JOB_FRAME
        : tag            ? LINK_JOB_TAG
        : send           ? LINK_JOB_SEND
                         : LINK_JOB_NONE;
}

static link_req_t *req_add(link_state_t *s, uint32_t seq, proto_channel_t ch, int8_t op)
{
    link_req_t *r = &s->req[s->n_req++];
    memset(r, 0, sizeof *r);
    r->seq = seq;
    r->channel_id = proto_channel_table[ch].id;
    r->op = op;
    r->app_index = -1;
    r->result = AEROCTL_MSGS_ACK_T_RESULT_OK;
    r->acked = 1;
    return r;
}

/* The retry slot of a request channel id, or -1 (heartbeats and down channels have none). */
static int retry_slot(uint8_t channel_id)
{
    if (channel_id == proto_channel_table[PROTO_CH_COMMAND].id) return LINK_RETRY_COMMAND;
    if (channel_id == proto_channel_table[PROTO_CH_GAIN_ENTRY].id) return LINK_RETRY_GAIN_ENTRY;
    return -1;
}

/* True when (seq, op) on this channel is the last request executed there: the last one queued
 * this tick if any, else the one remembered from earlier ticks. OP_STATUS is never a retry. */
static bool is_retry(const link_state_t *s, proto_channel_t ch, uint32_t seq, int8_t op)
{
    if (ch == PROTO_CH_COMMAND && op == AEROCTL_MSGS_COMMAND_T_OP_STATUS) return false;
    uint8_t id = proto_channel_table[ch].id;
    for (uint16_t i = s->n_req; i-- > 0;) {
        const link_req_t *r = &s->req[i];
        bool status = ch == PROTO_CH_COMMAND && r->op == AEROCTL_MSGS_COMMAND_T_OP_STATUS;
        if (r->acked && r->channel_id == id && !status && !r->unverified) return r->seq == seq && r->op == op;
    }
    int slot = retry_slot(id);
    if (slot < 0 || !s->last[slot].valid) return false;
    const aeroctl_msgs_ack_t *a = &s->last[slot].ack;
    return (uint32_t)a->seq == seq && a->request_op == op;
}

/* Queue a retry: its ack is the remembered one (link_tx), nothing reaches the app. */
static void retry_add(link_state_t *s, proto_channel_t ch, uint32_t seq, int8_t op)
{
    link_req_t *r = req_add(s, seq, ch, op);
    r->retry = 1;
}

static app_cmd_t *cmd_add(link_state_t *s, link_req_t *r, app_cmd_kind_t kind, uint32_t seq)
{
    app_cmd_t *c = &s->cmds[s->n_cmds];
    memset(c, 0, sizeof *c);
    c->kind = kind;
    c->seq = seq;
    if (r) r->app_index = (int16_t)s->n_cmds;
    s->n_cmds++;
    return c;
}

static void link_refuse(link_state_t *s, link_req_t *r, int8_t result)
{
    r->result = result;
    s->counters.refused_by_link++;
}

static bool all_zero(const uint8_t *b, size_t n)
{
    uint8_t acc = 0;
    for (size_t i = 0; i < n; i++) acc |= b[i];
    return acc == 0;
}

static void on_command(link_state_t *s, const link_params_t *p, const app_state_t *app, const aeroctl_msgs_command_t *m)
{
    uint32_t seq = (uint32_t)m->seq;
    link_req_t *r = req_add(s, seq, PROTO_CH_COMMAND, m->op);
    app_cmd_t *c;
    switch (m->op) {
    case AEROCTL_MSGS_COMMAND_T_OP_ARM:
    case AEROCTL_MSGS_COMMAND_T_OP_ARM_ON_RELEASE:
        if (memcmp(m->expect_gain_set_hash, gains_active(&app->gains)->hash, GAINS_HASH_LEN) != 0) {
            link_refuse(s, r, AEROCTL_MSGS_ACK_T_NACK_HASH_MISMATCH);
            break;
        }
        if (!all_zero(m->expect_rig_model_hash, sizeof m->expect_rig_model_hash) &&
            memcmp(m->expect_rig_model_hash, p->rig_model_hash, sizeof p->rig_model_hash) != 0) {
            link_refuse(s, r, AEROCTL_MSGS_ACK_T_NACK_RIG_MISMATCH);
            break;
        }
        c = cmd_add(s, r, m->op == AEROCTL_MSGS_COMMAND_T_OP_ARM ? APP_CMD_ARM : APP_CMD_ARM_ON_RELEASE, seq);
        /* checked again by the app at the point of arming (also the arm at a release), after the tick's commits */
        static_assert(sizeof c->arg.arm_hash == sizeof m->expect_gain_set_hash, "hash sizes");
        memcpy(c->arg.arm_hash, m->expect_gain_set_hash, GAINS_HASH_LEN);
        break;
    case AEROCTL_MSGS_COMMAND_T_OP_RESET: cmd_add(s, r, APP_CMD_RESET, seq); break;
    case AEROCTL_MSGS_COMMAND_T_OP_DISARM: cmd_add(s, r, APP_CMD_DISARM, seq); break;
    case AEROCTL_MSGS_COMMAND_T_OP_SELECT_AIRSPEED:
        c = cmd_add(s, r, APP_CMD_SET_AIRSPEED, seq);
        c->arg.airspeed_m_s = m->airspeed_m_s;
        break;
    case AEROCTL_MSGS_COMMAND_T_OP_EXCITE_START: {
        exc_config_t e;
        memset(&e, 0, sizeof e);
        e.amplitude_rad = m->excite_amplitude_rad;
        e.f0_hz = m->excite_f0_hz;
        e.f1_hz = m->excite_f1_hz;
        /* duration: rounded to ticks; negative, NaN or huge -> 0 ticks, which the app refuses */
        float ticks = m->excite_duration_s * p->tick_hz + 0.5f;
        e.duration_ticks = (ticks >= 1.0f && ticks < 4.0e9f) ? (uint32_t)ticks : 0u;
        switch (m->excite_kind) {
        case AEROCTL_MSGS_COMMAND_T_EXCITE_STEP: e.kind = EXC_STEP; break;
        case AEROCTL_MSGS_COMMAND_T_EXCITE_CHIRP: e.kind = EXC_CHIRP; break;
        case AEROCTL_MSGS_COMMAND_T_EXCITE_SINE:
            e.kind = EXC_CHIRP;
            e.f1_hz = e.f0_hz;
            break;
        case AEROCTL_MSGS_COMMAND_T_EXCITE_PRBS: {
            /* bit rate f0 -> whole ticks per bit; <= 0, NaN or above the tick rate -> 0 ticks,
             * which exc_start refuses (BAD_ARG) */
            float bit =
                (m->excite_f0_hz > 0.0f && m->excite_f0_hz <= p->tick_hz) ? p->tick_hz / m->excite_f0_hz + 0.5f : 0.0f;
            e.kind = EXC_PRBS;
            e.prbs_bit_ticks = (bit >= 1.0f && bit < 65536.0f) ? (uint16_t)bit : 0u;
            e.prbs_seed = LINK_PRBS_SEED;
            e.f0_hz = 0.0f;
            e.f1_hz = 0.0f;
            break;
        }
        default: e.kind = EXC_NONE; break; /* the app refuses it (BAD_ARG) */
        }
        c = cmd_add(s, r, APP_CMD_EXC_START, seq);
        c->arg.exc = e;
        break;
    }
    case AEROCTL_MSGS_COMMAND_T_OP_EXCITE_STOP: cmd_add(s, r, APP_CMD_EXC_STOP, seq); break;
    case AEROCTL_MSGS_COMMAND_T_OP_SET_DECIMATION:
        c = cmd_add(s, r, APP_CMD_SET_DECIMATION, seq);
        /* 0 and anything beyond uint16 become 0, which the app refuses */
        c->arg.decimation =
            (m->telemetry_decimation >= 1 && m->telemetry_decimation <= 65535) ? (uint16_t)m->telemetry_decimation : 0;
        break;
    case AEROCTL_MSGS_COMMAND_T_OP_SAVE_GAINS: cmd_add(s, r, APP_CMD_SAVE_GAINS, seq); break;
    case AEROCTL_MSGS_COMMAND_T_OP_COMMIT_GAINS:
        /* the staged set flies only on the rig it was designed for: the commit names that rig
         * (the set's model hash) and must name this board's; all zero names none and is refused */
        if (memcmp(m->expect_rig_model_hash, p->rig_model_hash, sizeof p->rig_model_hash) != 0) {
            link_refuse(s, r, AEROCTL_MSGS_ACK_T_NACK_RIG_MISMATCH);
            break;
        }
        cmd_add(s, r, APP_CMD_COMMIT_GAINS, seq);
        break;
    case AEROCTL_MSGS_COMMAND_T_OP_STATUS: s->status_requested = true; break;
    case AEROCTL_MSGS_COMMAND_T_OP_TEST_END:
        /* emulator-only: a rig board never ends its program on a command;
         * and no board ends it armed: link_tx refuses it when the tick left the rig armed
         * (a DISARM in the same tick comes first) */
        if (!p->emulator_ops) {
            link_refuse(s, r, AEROCTL_MSGS_ACK_T_NACK_UNKNOWN_OP);
        } else {
            s->test_end = true;
            s->test_end_code = m->entry_index;
        }
        break;
    default: /* OP_SELECT_ENTRY included: the entry follows the airspeed */
        link_refuse(s, r, AEROCTL_MSGS_ACK_T_NACK_UNKNOWN_OP);
        break;
    }
}

static int entry_from_wire(gains_entry_t *e, const aeroctl_msgs_gain_entry_t *m)
{
    if (m->n_states < 1 || m->n_states > GAINS_MAX_STATES || m->entry_count < 1 || m->entry_count > GAINS_MAX_ENTRIES ||
        m->entry_index < 0 || m->entry_index >= m->entry_count)
        return -1;
    const int8_t q[] = {m->phi_frac_bits, m->gamma_frac_bits, m->l_frac_bits, m->c_frac_bits,
                        m->k_frac_bits,   m->x_frac_bits,     m->y_frac_bits, m->u_frac_bits};
    for (size_t i = 0; i < COUNT_OF(q); i++)
        if (q[i] < 0 || q[i] > 31) return -1;
    memset(e, 0, sizeof *e);
    e->n_states = (uint16_t)m->n_states;
    e->airspeed_lo_m_s = m->airspeed_lo_m_s;
    e->airspeed_hi_m_s = m->airspeed_hi_m_s;
    e->design_airspeed_m_s = m->design_airspeed_m_s;
    e->tick_hz = m->tick_rate_hz;
    static_assert(sizeof e->PhiT == sizeof m->Phi && sizeof e->Gamma == sizeof m->Gamma &&
                      sizeof e->LT == sizeof m->L && sizeof e->C == sizeof m->C && sizeof e->K == sizeof m->K,
                  "wire and store matrices have the same sizes");
    gains_entry_set_rows(e, m->Phi, m->L); /* the wire's rows into the store's columns */
    memcpy(e->Gamma, m->Gamma, sizeof e->Gamma);
    memcpy(e->C, m->C, sizeof e->C);
    memcpy(e->K, m->K, sizeof e->K);
    e->q = (gains_qfmt_t){.phi = q[0], .gamma = q[1], .l = q[2], .c = q[3], .k = q[4], .x = q[5], .y = q[6], .u = q[7]};
    return gains_entry_finalize(e) == 0 ? 0 : -1;
}

/* Nothing heavy in an armed tick: the digest check and the validation of one entry cost
 * ~0.7 M instructions on the M4F (several ms, several ticks' budget), so an entry that arrives
 * while the rig is not disarmed is refused before either runs (ack NACK_BAD_STATE). The link
 * does not even authenticate it (its HMAC over the ~1.6 KB frame is ~0.2 M instructions): the
 * receiver cuts the frame after its head (link_rx, entries_cut) and on_gain_entry_head answers. */
static void on_gain_entry(link_state_t *s, const app_state_t *app, const aeroctl_msgs_gain_entry_t *m)
{
    uint32_t seq = (uint32_t)m->seq;
    link_req_t *r = req_add(s, seq, PROTO_CH_GAIN_ENTRY, 0);
    if (app == NULL || app->safety.mode != SAFETY_DISARMED) {
        link_refuse(s, r, AEROCTL_MSGS_ACK_T_NACK_BAD_STATE);
        return;
    }
    if (proto_gain_entry_check_digest(m) != 0) {
        link_refuse(s, r, AEROCTL_MSGS_ACK_T_NACK_DIGEST_MISMATCH);
        return;
    }
    if (entry_from_wire(&s->upload, m) != 0) {
        link_refuse(s, r, AEROCTL_MSGS_ACK_T_NACK_INVALID_GAINS);
        return;
    }
    app_cmd_t *c = cmd_add(s, r, APP_CMD_UPLOAD_ENTRY, seq);
    c->arg.upload.index = (uint16_t)m->entry_index;
    c->arg.upload.n_entries = (uint16_t)m->entry_count;
    static_assert(sizeof c->arg.upload.set_name == sizeof m->set_name, "name sizes");
    static_assert(sizeof c->arg.upload.set_hash == sizeof m->set_hash, "hash sizes");
    memcpy(c->arg.upload.set_name, m->set_name, GAINS_NAME_LEN);
    memcpy(c->arg.upload.set_hash, m->set_hash, GAINS_HASH_LEN);
    c->arg.upload.entry = &s->upload;
    s->upload_queued = true;
}

/* Gain entries are cut unverified while the rig is not disarmed, and after an ARM queued this
 * tick (it takes effect in this tick's app_step). */
static bool entries_cut(const link_state_t *s, const app_state_t *app)
{
    if (app == NULL || app->safety.mode != SAFETY_DISARMED) return true;
    for (uint16_t i = 0; i < s->n_cmds; i++)
        if (s->cmds[i].kind == APP_CMD_ARM || s->cmds[i].kind == APP_CMD_ARM_ON_RELEASE) return true;
    return false;
}

static uint32_t load_be32(const uint8_t *b)
{
    return ((uint32_t)b[0] << 24) | ((uint32_t)b[1] << 16) | ((uint32_t)b[2] << 8) | (uint32_t)b[3];
}

/* A gain-entry frame cut after its head (LINK_ENTRY_HEAD decoded bytes: id, LCM fingerprint,
 * utime, seq), neither CRC-checked nor authenticated. A head of the right type is answered
 * NACK_BAD_STATE with its seq, which is the true answer to any entry while not disarmed
 * whoever sent it; nothing else changes: the ack is not remembered for retries (its seq is
 * unauthenticated) and no replay counter moves. Anything else is dropped and counted. */
static void on_gain_entry_head(link_state_t *s, const uint8_t *head, size_t len)
{
    uint64_t fp = 0;
    for (unsigned i = 0; i < 8u && len >= LINK_ENTRY_HEAD; i++) fp = (fp << 8) | head[1u + i];
    if (len < LINK_ENTRY_HEAD || fp != proto_channel_fingerprint(PROTO_CH_GAIN_ENTRY)) {
        s->counters.entries_cut_dropped++;
        return;
    }
    link_req_t *r = req_add(s, load_be32(head + 17), PROTO_CH_GAIN_ENTRY, 0);
    r->unverified = 1;
    link_refuse(s, r, AEROCTL_MSGS_ACK_T_NACK_BAD_STATE);
    s->counters.entries_cut_refused++;
}

size_t link_rx(link_state_t *s, const link_params_t *p, const app_state_t *app, const uint8_t *bytes, size_t n)
{
    size_t take = n < link_rx_space(s) ? n : link_rx_space(s);
    if (take) { /* into the ring after its last byte */
        size_t at = s->inbox_head + s->inbox_len;
        if (at >= LINK_RX_BUF) at -= LINK_RX_BUF;
        const size_t first = take < LINK_RX_BUF - at ? take : LINK_RX_BUF - at;
        memcpy(s->inbox + at, bytes, first);
        if (take > first) memcpy(s->inbox, bytes + first, take - first);
    }
    s->inbox_len += take;
    const bool jobs = jobs_on(p, app);
    s->jobs_tick = jobs;
    if (jobs) {
        pick_job(s, app);
        if (s->job != LINK_JOB_RX) return take; /* decoded from a later tick on */
    } else {
        s->tlm_tick_last = false;
    }
    size_t pos = 0;
    /* bounded work per call while not disarmed: a frame's checks go on in the next call */
    bool armed = app == NULL || app->safety.mode != SAFETY_DISARMED;
    uint32_t units = armed && p->rx_units != 0u ? p->rx_units : UINT32_MAX;
    const size_t limit = s->inbox_len;
    while ((pos < limit || s->rx.job.active) && !rx_full(s)) {
        size_t used = 0;
        proto_msg_t *m = &s->scratch;
        s->rx.skip_id = entries_cut(s, app) ? proto_channel_table[PROTO_CH_GAIN_ENTRY].id : 0u;
        s->rx.skip_head = LINK_ENTRY_HEAD;
        s->rx.hold_signed = 1;
        size_t at = s->inbox_head + pos;
        if (at >= LINK_RX_BUF) at -= LINK_RX_BUF;
        size_t run = limit - pos; /* up to the ring's end; its start follows */
        if (run > LINK_RX_BUF - at) run = LINK_RX_BUF - at;
        int got = proto_rx_run(&s->rx, &p->proto, s->inbox + at, run, &used, m, &units);
        pos += used;
        if (got == PROTO_RX_CUT) {
            on_gain_entry_head(s, s->rx.buf, s->rx.len);
            if (jobs) break; /* one frame's end a tick: its answer is this tick's too */
            continue;
        }
        if (got == PROTO_RX_HELD && !admit_signed(s, m)) {
            if (jobs) break;
            continue;
        }
        if (got != 1 && got != PROTO_RX_HELD) {
            /* the ring wrapped: on with its start (not when a frame's checks wait for the budget) */
            if (used == run && run != 0u && pos < limit && units != 0u && !s->rx.job.active && !s->rx.cut_held)
                continue;
            break;
        }
        uint16_t n_before = s->n_req;
        switch (m->channel) {
        case PROTO_CH_COMMAND:
            if (is_retry(s, PROTO_CH_COMMAND, (uint32_t)m->u.command.seq, m->u.command.op))
                retry_add(s, PROTO_CH_COMMAND, (uint32_t)m->u.command.seq, m->u.command.op);
            else
                on_command(s, p, app, &m->u.command);
            break;
        case PROTO_CH_GAIN_ENTRY:
            if (is_retry(s, PROTO_CH_GAIN_ENTRY, (uint32_t)m->u.gain_entry.seq, 0))
                retry_add(s, PROTO_CH_GAIN_ENTRY, (uint32_t)m->u.gain_entry.seq, 0);
            else
                on_gain_entry(s, app, &m->u.gain_entry);
            break;
        case PROTO_CH_GS_HEARTBEAT: {
            link_req_t *r = req_add(s, (uint32_t)m->u.gs_heartbeat.seq, PROTO_CH_GS_HEARTBEAT, 0);
            r->acked = 0;
            cmd_add(s, r, APP_CMD_HEARTBEAT, (uint32_t)m->u.gs_heartbeat.seq);
            break;
        }
        case PROTO_CH_HIL_SENSOR:
            /* Unsigned by design. Only a board that takes them (hil_input) gets them; anywhere
             * else a pending one would stop decoding for good (RELIABILITY.md F3). */
            if (p->hil_input) {
                s->hil = m->u.hil_sensor;
                s->hil_pending = true;
            } else {
                s->counters.hil_ignored++;
            }
            break;
        default: break; /* the dispatcher admits only up channels */
        }
        /* a frame adds at most one request; signed ones: the counter the link accepted */
        if (s->n_req > n_before && proto_channel_table[m->channel].is_signed)
            s->req[s->n_req - 1u].counter = s->rx.held_counter;
        if (jobs) break;
    }
    s->inbox_head += pos;
    if (s->inbox_head >= LINK_RX_BUF) s->inbox_head -= LINK_RX_BUF;
    s->inbox_len -= pos;
    if (s->inbox_len == 0u) s->inbox_head = 0u;
    return take;
}

void link_fill_in(link_state_t *s, app_in_t *in)
{
    in->cmds = s->cmds;
    in->n_cmds = s->n_cmds;
}

int8_t link_ack_result(const app_ack_t *a)
{
    if (a->ok) return AEROCTL_MSGS_ACK_T_RESULT_OK;
    switch (a->reason) {
    case APP_NACK_UNKNOWN_CMD: return AEROCTL_MSGS_ACK_T_NACK_UNKNOWN_OP;
    case APP_NACK_BAD_ARG: return AEROCTL_MSGS_ACK_T_NACK_OUT_OF_RANGE;
    case APP_NACK_ARM_REFUSED:
        return a->detail == SAFETY_REFUSE_NO_GAINS ? AEROCTL_MSGS_ACK_T_NACK_NO_GAINS
                                                   : AEROCTL_MSGS_ACK_T_NACK_BAD_STATE;
    case APP_NACK_NOT_DISARMED:
    case APP_NACK_NOT_ARMED:
    case APP_NACK_BUSY: return AEROCTL_MSGS_ACK_T_NACK_BAD_STATE;
    case APP_NACK_HASH_MISMATCH: return AEROCTL_MSGS_ACK_T_NACK_HASH_MISMATCH;
    case APP_NACK_NO_STORAGE: return AEROCTL_MSGS_ACK_T_NACK_FLASH_ERROR;
    case APP_NACK_GAINS:
        switch (a->detail) {
        case GAINS_ERR_DIGEST: return AEROCTL_MSGS_ACK_T_NACK_DIGEST_MISMATCH;
        case GAINS_ERR_INCOMPLETE: return AEROCTL_MSGS_ACK_T_NACK_INCOMPLETE_SET;
        case GAINS_ERR_STORAGE:
        case GAINS_ERR_NO_VALID_SLOT: return AEROCTL_MSGS_ACK_T_NACK_FLASH_ERROR;
        case GAINS_ERR_EMPTY: return AEROCTL_MSGS_ACK_T_NACK_NO_GAINS;
        case GAINS_ERR_ARMED: return AEROCTL_MSGS_ACK_T_NACK_BAD_STATE;
        default: return AEROCTL_MSGS_ACK_T_NACK_INVALID_GAINS;
        }
    case APP_NACK_NONE:
    case APP_NACK_COUNT:
    default: return AEROCTL_MSGS_ACK_T_NACK_UNKNOWN_OP;
    }
}

/* Free bytes at the outbox's end; when fewer than `want`, what is still to be handed over is
 * moved to its start first (never while a frame is being framed there). */
static size_t out_room(link_state_t *s, size_t want)
{
    if (LINK_TX_BUF - s->out_len < want && s->out_start != 0u && s->fj == LINK_FJ_NONE) {
        memmove(s->outbox, s->outbox + s->out_start, s->out_len - s->out_start);
        s->out_len -= s->out_start;
        s->out_start = 0u;
    }
    return LINK_TX_BUF - s->out_len;
}

static void flush_frames(link_state_t *s);

/* Append one frame if it fits with `reserve` bytes to spare. Returns 0 or -1. */
static int queue_frame(link_state_t *s, const link_params_t *p, size_t reserve)
{
    flush_frames(s); /* after the frames a job was framing */
    size_t free_bytes = out_room(s, SIZE_MAX);
    if (free_bytes <= reserve) return -1;
    int n = proto_encode_frame(&p->proto, &s->scratch, 0, s->outbox + s->out_len, free_bytes - reserve);
    if (n <= 0) return -1;
    s->out_len += (size_t)n;
    return 0;
}

/* Put the message in s->scratch (tag all zero) into the tag queue, its LCM encoding left to
 * the slot's first tag rounds (slot_encode). Returns 0 or -1 (full). */
static int stage_tagged(link_state_t *s, bool is_ack)
{
    if (s->tag_count >= LINK_TAG_SLOTS) return -1;
    link_tag_slot_t *t = &s->tag_q[(s->tag_head + s->tag_count) % LINK_TAG_SLOTS];
    if (is_ack)
        t->msg.ack = s->scratch.u.ack;
    else
        t->msg.status = s->scratch.u.status;
    t->len = (uint16_t)(1u + (is_ack ? PROTO_LCM_BYTES_ACK : PROTO_LCM_BYTES_STATUS));
    t->words_done = 0;
    t->is_ack = is_ack ? 1u : 0u;
    t->encoded = 0;
    s->tag_count++;
    return 0;
}

/* A slot's LCM bytes (through s->scratch) and its tag's start. */
static void slot_encode(link_state_t *s, link_tag_slot_t *t)
{
    proto_msg_t *m = &s->scratch;
    if (t->is_ack) {
        m->channel = PROTO_CH_ACK;
        m->u.ack = t->msg.ack;
    } else {
        m->channel = PROTO_CH_STATUS;
        m->u.status = t->msg.status;
    }
    t->raw[0] = proto_channel_table[m->channel].id;
    (void)proto_lcm_encode(m, t->raw + 1, sizeof t->raw - 1u - PROTO_CRC_BYTES); /* t->len bytes: fixed sizes */
    siphash_init(&t->mac, s->down_key);
    t->encoded = 1;
}

/* A tagged frame left the tag queue: framed into the outbox (ok) or dropped for room. */
static void tag_pop(link_state_t *s, bool ok)
{
    const link_tag_slot_t *t = &s->tag_q[s->tag_head];
    if (ok && t->is_ack) {
        s->counters.acks_sent++;
    } else if (ok) {
        s->counters.status_sent++;
    } else if (t->is_ack) {
        s->counters.acks_dropped++;
    } else {
        s->counters.status_dropped++;
        s->tx_dropped_since_tlm = true;
    }
    s->tag_head = (uint8_t)((s->tag_head + 1u) % LINK_TAG_SLOTS);
    s->tag_count--;
}

/* The frame job's frame leaves its queue: framed into the outbox (sent) or dropped for want
 * of room (counted as without jobs). */
static void frame_job_pop(link_state_t *s, bool sent)
{
    if (s->fj == LINK_FJ_TAG) {
        s->tag_done--;
        tag_pop(s, sent);
    } else {
        s->tlm_head = (uint8_t)((s->tlm_head + 1u) % LINK_TLM_SLOTS);
        s->tlm_count--;
        if (sent) {
            s->counters.tlm_sent++;
        } else {
            s->counters.tlm_dropped++;
            s->tx_dropped_since_tlm = true;
        }
    }
    s->fj = LINK_FJ_NONE;
}

/* link.h, "One link job per armed tick": the frame job. Its source is the oldest tagged frame
 * waiting (acks and status first), else the oldest telemetry frame; it is CRC'd and COBS'd into
 * the outbox's end LINK_JOB_FRAME_BYTES raw bytes a call (proto_cobs_crc_feed) and becomes part
 * of what is handed over once whole. A frame without room (reserve as for whole frames) is
 * dropped and counted as it would have been. */
static void frame_start(link_state_t *s)
{
    size_t len, reserve;
    const size_t room = out_room(s, LINK_TAG_RAW_MAX + 8u + LINK_ACK_RESERVE); /* before a job holds the end */
    if (s->tag_done != 0u) {
        const link_tag_slot_t *t = &s->tag_q[s->tag_head];
        len = t->len;
        reserve = t->is_ack ? 0u : LINK_ACK_RESERVE;
        s->fj = LINK_FJ_TAG;
    } else if (s->tlm_count != 0u) {
        len = LINK_TLM_RAW;
        reserve = LINK_ACK_RESERVE;
        s->fj = LINK_FJ_TLM;
    } else {
        return;
    }
    const size_t need = len + PROTO_CRC_BYTES + proto_cobs_overhead(len + PROTO_CRC_BYTES) + 1u;
    if (room <= reserve || room - reserve < need) {
        frame_job_pop(s, false);
        return;
    }
    proto_cobs_crc_begin(&s->fj_enc, s->outbox + s->out_len);
    s->fj_len = (uint16_t)len;
    s->fj_done = 0u;
}

/* Up to max raw bytes of the frame job; the frame goes into the outbox when whole. */
static void frame_step(link_state_t *s, size_t max)
{
    const uint8_t *src = s->fj == LINK_FJ_TAG ? s->tag_q[s->tag_head].raw : s->tlm_q[s->tlm_head];
    size_t k = (size_t)s->fj_len - s->fj_done;
    if (k > max) k = max;
    proto_cobs_crc_feed(&s->fj_enc, src + s->fj_done, k);
    s->fj_done = (uint16_t)(s->fj_done + k);
    if (s->fj_done < s->fj_len) return;
    const size_t enc = proto_cobs_crc_end(&s->fj_enc, NULL);
    s->outbox[s->out_len + enc] = 0u;
    s->out_len += enc + 1u;
    frame_job_pop(s, true);
}

/* Every frame a job was framing or had waiting, framed now (a tick without jobs, or one whose
 * new frame has no slot: counted in jobs_over then). */
static void flush_frames(link_state_t *s)
{
    while (s->fj != LINK_FJ_NONE || s->tag_done != 0u || s->tlm_count != 0u) {
        if (s->fj == LINK_FJ_NONE) frame_start(s);
        if (s->fj != LINK_FJ_NONE) frame_step(s, SIZE_MAX);
    }
}

/* SipRounds of the tags after the tagged frames waiting (defer: a finished tag waits for its
 * frame job; else it is framed now). */
static uint32_t tag_rounds(link_state_t *s, uint32_t max_rounds, bool defer)
{
    uint32_t used = 0;
    if (!defer) flush_frames(s);
    while (s->tag_count > s->tag_done) {
        link_tag_slot_t *t = &s->tag_q[(s->tag_head + s->tag_done) % LINK_TAG_SLOTS];
        if (!t->encoded) {
            slot_encode(s, t);
            if (defer) { /* with jobs, the encoding takes LINK_TAG_ENCODE_ROUNDS of the tick's */
                if (max_rounds - used <= LINK_TAG_ENCODE_ROUNDS) break;
                used += LINK_TAG_ENCODE_ROUNDS;
            }
        }
        size_t covered = (size_t)t->len - PROTO_DOWN_TAG_BYTES;
        size_t words = covered / 8u;
        if (t->words_done < words) {
            uint32_t k = (max_rounds - used) / 2u;
            if (k == 0u) break;
            if (k > words - t->words_done) k = (uint32_t)(words - t->words_done);
            siphash_words(&t->mac, t->raw + 8u * t->words_done, k);
            t->words_done = (uint16_t)(t->words_done + k);
            used += 2u * k;
            continue;
        }
        if (max_rounds - used < LINK_TAG_FINAL_ROUNDS) break;
        used += LINK_TAG_FINAL_ROUNDS;
        uint64_t tag = siphash_final(&t->mac, t->raw + 8u * words, covered);
        for (unsigned i = 0; i < PROTO_DOWN_TAG_BYTES; i++) t->raw[covered + i] = (uint8_t)(tag >> (8u * i));
        if (defer) {
            s->tag_done++;
            continue;
        }
        size_t reserve = t->is_ack ? 0u : LINK_ACK_RESERVE;
        size_t free_bytes = out_room(s, SIZE_MAX);
        int n = free_bytes > reserve ? proto_frame_raw(t->raw, t->len, s->outbox + s->out_len, free_bytes - reserve)
                                     : PROTO_RC_NOSPACE;
        if (n > 0) s->out_len += (size_t)n;
        tag_pop(s, n > 0);
    }
    return used;
}

uint32_t link_tx_tag(link_state_t *s, uint32_t max_rounds) { return tag_rounds(s, max_rounds, false); }

unsigned link_tx_tags_pending(const link_state_t *s) { return s->tag_count; }

/* An ack in s->scratch: into the tag queue (counted as sent when it reaches the outbox). */
static void queue_ack(link_state_t *s)
{
    if (stage_tagged(s, true) != 0) {
        s->counters.acks_dropped++;
        s->counters.tag_queue_full++;
    }
}

static int8_t state_code(safety_mode_t m)
{
    return (int8_t)m; /* static-asserted above: safety modes are the wire states */
}

static void queue_status(link_state_t *s, const link_params_t *p, const app_state_t *app, const app_params_t *ap,
                         uint32_t tick, uint64_t time_us)
{
    proto_msg_t *m = &s->scratch;
    m->channel = PROTO_CH_STATUS;
    aeroctl_msgs_status_t *st = &m->u.status;
    memset(st, 0, sizeof *st);
    const gains_set_t *set = gains_active(&app->gains);
    st->tick = tick;
    st->uptime_us = (int64_t)time_us;
    static_assert(sizeof st->fw_version == sizeof p->fw_version, "version size");
    memcpy(st->fw_version, p->fw_version, sizeof st->fw_version);
    st->protocol_version = PROTO_VERSION;
    memcpy(st->gain_set_hash, set->hash, GAINS_HASH_LEN);
    memcpy(st->gain_set_name, set->name, GAINS_NAME_LEN);
    st->gain_entry_index = app->obs_entry;
    st->gain_entry_count = (int16_t)set->n_entries;
    st->tick_rate_hz = ap->tick_hz;
    st->safety_state = state_code(app->safety.mode);
    st->error_bits = (int32_t)s->last_error_bits;
    st->trip_reason = (int8_t)app->safety.trip;
    static_assert(sizeof st->rig_model_hash == sizeof p->rig_model_hash, "rig hash size");
    memcpy(st->rig_model_hash, p->rig_model_hash, sizeof st->rig_model_hash);
    st->arm_on_release = (int8_t)app->release;
    st->release_refusal = (int8_t)app->release_refusal;
    st->rx_counter = (int64_t)s->rx.replay.last_counter;
    st->boot_id = (int32_t)s->boot_id;
    if (stage_tagged(s, false) != 0) {
        s->counters.status_dropped++;
        s->counters.tag_queue_full++;
        s->tx_dropped_since_tlm = true;
    }
}

static uint32_t sum_errors(const proto_counters_t *c)
{
    uint32_t n = 0;
    for (int k = 0; k < PROTO_ERR_COUNT; k++) n += c->err[k];
    return n;
}

void link_tx(link_state_t *s, const link_params_t *p, const app_state_t *app, const app_params_t *ap,
             const app_out_t *out, uint32_t tick, uint64_t time_us)
{
    if (!s->down_key_ready) { /* the boot tick (disarmed): the one HMAC of the downlink */
        proto_down_key(p->proto.key, s->down_key);
        s->down_key_ready = true;
    }
    s->now_us = time_us;
    s->last_error_bits = (out->status_bits << LINK_STATUS_SHIFT) | (out->cond_mask << LINK_COND_SHIFT);
    /* never end the program armed: the mode this tick's commands left decides */
    if (s->test_end && app->safety.mode == SAFETY_ARMED) {
        s->test_end = false;
        for (uint16_t i = 0; i < s->n_req; i++) {
            link_req_t *r = &s->req[i];
            if (r->channel_id == proto_channel_table[PROTO_CH_COMMAND].id &&
                r->op == AEROCTL_MSGS_COMMAND_T_OP_TEST_END && r->app_index < 0 &&
                r->result == AEROCTL_MSGS_ACK_T_RESULT_OK)
                link_refuse(s, r, AEROCTL_MSGS_ACK_T_NACK_BAD_STATE);
        }
    }
    /* acks, in request order; only a full outbox drops one */
    for (uint16_t i = 0; i < s->n_req; i++) {
        const link_req_t *r = &s->req[i];
        if (!r->acked) continue;
        proto_msg_t *m = &s->scratch;
        m->channel = PROTO_CH_ACK;
        aeroctl_msgs_ack_t *a = &m->u.ack;
        memset(a, 0, sizeof *a); /* the member, not the whole union (a gain entry's size) */
        int slot = retry_slot(r->channel_id);
        if (r->retry) {
            /* is_retry() matched the last request of this channel: its ack was queued
             * before this one (this tick or earlier), so the slot holds it */
            if (slot >= 0 && s->last[slot].valid) {
                *a = s->last[slot].ack;
                s->counters.retries_answered++;
            } else { /* unreachable; never answer OK for something not executed */
                a->seq = (int32_t)r->seq;
                a->request_channel = (int8_t)r->channel_id;
                a->request_op = r->op;
                a->result = AEROCTL_MSGS_ACK_T_NACK_UNKNOWN_OP;
            }
            queue_ack(s);
            continue;
        }
        a->tick = tick;
        a->seq = (int32_t)r->seq;
        a->request_channel = (int8_t)r->channel_id;
        a->request_op = r->op;
        a->request_counter = (int64_t)r->counter;
        a->result = r->result;
        a->limit_value = r->limit;
        if (r->app_index >= 0 && r->app_index < out->n_acks) {
            const app_ack_t *aa = &out->acks[r->app_index];
            a->result = link_ack_result(aa);
            if (aa->reason == APP_NACK_ARM_REFUSED) a->refusal = (int8_t)aa->detail;
            a->y_plunge_m = aa->h_m;
            a->y_pitch_rad = aa->alpha_rad;
            a->limit_value = aa->limit;
        }
        memcpy(a->active_gain_hash, gains_active(&app->gains)->hash, GAINS_HASH_LEN);
        a->active_entry_index = app->obs_entry;
        a->safety_state = state_code(app->safety.mode);
        a->error_bits = (int32_t)s->last_error_bits;
        /* remembered even if the outbox drops it: a lost ack is what a retry is for */
        if (slot >= 0 && !r->unverified &&
            !(r->channel_id == proto_channel_table[PROTO_CH_COMMAND].id && r->op == AEROCTL_MSGS_COMMAND_T_OP_STATUS)) {
            s->last[slot].valid = true;
            s->last[slot].ack = *a;
        }
        queue_ack(s);
    }
    s->n_req = 0;
    s->n_cmds = 0;
    s->upload_queued = false;

    /* One link job per armed tick (link.h): this tick's job, from its link_rx */
    const bool jobs = s->jobs_tick;
    const uint8_t job = jobs ? s->job : LINK_JOB_NONE;
    s->jobs_tick = false;
    if (!jobs) flush_frames(s);
    /* status: on request, and every status_period_ticks; with jobs, staged by a tag job */
    if (p->status_period_ticks) {
        if (s->status_countdown == 0) {
            s->status_due = s->status_due < LINK_TAG_SLOTS ? s->status_due + 1u : s->status_due;
            s->status_countdown = p->status_period_ticks;
        }
        s->status_countdown--;
    }
    if (s->status_requested) s->status_due = s->status_due < LINK_TAG_SLOTS ? s->status_due + 1u : s->status_due;
    s->status_requested = false;
    bool staged = false;
    if (!jobs && s->status_due != 0u) { /* a periodic and a requested one due in a tick: one status */
        queue_status(s, p, app, ap, tick, time_us);
        s->status_due = 0u;
    } else if (s->status_due != 0u && job == LINK_JOB_TAG) {
        queue_status(s, p, app, ap, tick, time_us);
        s->status_due--;
        staged = true;
    }
    /* an accepted TEST_END (never armed) ends the program after this tick: its tags finish now
     * (a lockstep board gets no further tick to finish them in) */
    if (!jobs)
        (void)tag_rounds(s, s->test_end ? UINT32_MAX : LINK_TAG_ROUNDS_PER_TICK, false);
    else if (job == LINK_JOB_TAG && !staged)
        (void)tag_rounds(s, LINK_JOB_TAG_ROUNDS, true);
    else if (job == LINK_JOB_FRAME) {
        if (s->fj == LINK_FJ_NONE) frame_start(s);
        if (s->fj != LINK_FJ_NONE) frame_step(s, LINK_JOB_FRAME_BYTES);
    }
    s->offer = !jobs ? SIZE_MAX : job == LINK_JOB_SEND ? LINK_JOB_SEND_BYTES : 0u;
    if (jobs && s->out_len - s->out_start > LINK_TX_BUF / 2u) { /* sending behind: all of it now */
        s->offer = SIZE_MAX;
        s->counters.jobs_over++;
    }

    /* telemetry */
    if (out->telemetry_ready) {
        const app_telemetry_t *t = &out->tlm;
        proto_msg_t *m = &s->scratch;
        m->channel = PROTO_CH_TELEMETRY;
        aeroctl_msgs_telemetry_t *w = &m->u.telemetry;
        memset(w, 0, sizeof *w);
        const proto_counters_t *c = &s->rx.counters;
        w->tick = t->tick;
        w->time_us = (int64_t)time_us;
        w->enc_raw_counts[0] = t->raw_counts[0];
        w->enc_raw_counts[1] = t->raw_counts[1];
        w->y_plunge_m = t->y[0];
        w->y_pitch_rad = t->y[1];
        w->flap_cmd_rad = t->beta_cmd_rad;
        w->flap_applied_rad = t->beta_applied_rad;
        w->servo_pulse_us = t->pulse_us;
        w->n_states = (int8_t)t->n_states;
        for (uint16_t i = 0; i < t->n_states && i < GAINS_MAX_STATES; i++) w->xhat[i] = t->xhat[i];
        w->safety_state = state_code(t->mode);
        w->error_bits = (int32_t)(s->last_error_bits | (s->tx_dropped_since_tlm ? LINK_BIT_TX_DROPPED : 0u));
        w->trip_reason = (int8_t)t->trip;
        /* the wire counters are int32 and documented to wrap at 2^31 */
        w->frames_dropped_count = (int32_t)(sum_errors(c) & 0x7FFFFFFFu);
        w->crc_error_count = (int32_t)(c->err[PROTO_ERR_CRC] & 0x7FFFFFFFu);
        w->tick_overrun_count = (int32_t)(t->overruns_total & 0x7FFFFFFFu);
        w->auth_failure_count = (int32_t)((c->err[PROTO_ERR_AUTH] + c->err[PROTO_ERR_REPLAY]) & 0x7FFFFFFFu);
        if (jobs) {
            /* its LCM bytes wait in a slot for the frame job; a job queue behind by a whole
             * slot frames the oldest now (over the tick's budget: counted) */
            if (s->tlm_count == LINK_TLM_SLOTS) {
                s->counters.jobs_over++;
                while (s->tlm_count == LINK_TLM_SLOTS) {
                    if (s->fj == LINK_FJ_NONE) frame_start(s);
                    if (s->fj != LINK_FJ_NONE) frame_step(s, SIZE_MAX);
                }
            }
            uint8_t *raw = s->tlm_q[(s->tlm_head + s->tlm_count) % LINK_TLM_SLOTS];
            raw[0] = proto_channel_table[PROTO_CH_TELEMETRY].id;
            (void)proto_lcm_encode(m, raw + 1, LINK_TLM_RAW - 1u);
            s->tlm_count++;
            s->tx_dropped_since_tlm = false;
        } else if (queue_frame(s, p, LINK_ACK_RESERVE) == 0) {
            s->counters.tlm_sent++;
            s->tx_dropped_since_tlm = false;
        } else {
            s->counters.tlm_dropped++;
            s->tx_dropped_since_tlm = true;
        }
    }
}

int link_tx_hil_actuator(link_state_t *s, const link_params_t *p, int64_t tick, float pulse_us)
{
    proto_msg_t *m = &s->scratch;
    m->channel = PROTO_CH_HIL_ACTUATOR;
    memset(&m->u.hil_actuator, 0, sizeof m->u.hil_actuator);
    m->u.hil_actuator.tick = tick;
    m->u.hil_actuator.servo_pulse_us = pulse_us;
    if (queue_frame(s, p, LINK_ACK_RESERVE) == 0) return 0;
    s->counters.tlm_dropped++;
    s->tx_dropped_since_tlm = true;
    return -1;
}

size_t link_tx_peek(const link_state_t *s, const uint8_t **bytes)
{
    *bytes = s->outbox + s->out_start;
    const size_t n = s->out_len - s->out_start;
    return n < s->offer ? n : s->offer;
}

void link_tx_consume(link_state_t *s, size_t n)
{
    if (n > s->out_len - s->out_start) n = s->out_len - s->out_start;
    s->out_start += n;
    if (s->offer != SIZE_MAX) s->offer = s->offer > n ? s->offer - n : 0u;
    if (s->out_start == s->out_len && s->fj == LINK_FJ_NONE) s->out_start = s->out_len = 0u;
}

bool link_take_hil_sensor(link_state_t *s, aeroctl_msgs_hil_sensor_t *out)
{
    if (!s->hil_pending) return false;
    *out = s->hil;
    s->hil_pending = false;
    return true;
}

bool link_test_end(const link_state_t *s, int *code)
{
    if (!s->test_end || s->n_req || s->tag_count) return false;
    *code = s->test_end_code;
    return true;
}

const link_counters_t *link_counters(const link_state_t *s) { return &s->counters; }
const proto_counters_t *link_rx_counters(const link_state_t *s) { return &s->rx.counters; }
