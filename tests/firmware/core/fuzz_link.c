/* fuzz_link.c: bad-input campaign against the firmware's link layer + app tick, fed through the board's tick protocol (link.h). */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "link.h"
#include "proto_gain.h"
#include "rig_fixture.h"
#include "wire_entry.h"

/*
 * The "firmware" here is link_rx -> link_fill_in -> app_step -> link_tx, once per tick, with
 * the glue of firmware/board/host/main_fw.c (no HIL: hil_sensor frames are never taken). Bytes
 * wait in a board ring (`pend`) and go to the link at most link_rx_space() per tick. The
 * harness also plays the ground station: it signs frames with the rig key and decodes every
 * ack and telemetry frame of the outbox.
 *
 * Input classes (each one "input"): random byte strings; mutated valid signed frames (bit
 * flips, byte sets, truncation, insertion, delimiter insertion, replays of accepted frames);
 * valid signed frames with out-of-range fields (NaN/Inf gains and airspeeds, n_states above
 * 16, negative decimation, unknown ops, bad digests, wrong hash); floods of garbage and of
 * valid requests beyond the inbox; one valid frame split at every byte boundary over two ticks.
 * Random and mutated inputs are also sent while ARMED.
 *
 * Invariants checked after every input (violations are counted, the first few printed):
 *   tick:    app_step returns 0 every tick and telemetry ticks are continuous
 *   state:   safety mode, trip, active set hash, decimation and airspeed change only on a
 *            valid signed command that was acked OK
 *   account: every delimited non-empty byte run is counted once, as frames_ok or one error kind;
 *            every signed request with bad fields gets exactly one NACK ack; a retry of one
 *            (fresh counter, same seq: link.h "Retries") gets the same NACK again, once
 *   live:    a valid signed status request is still acked OK afterwards
 *
 * Usage: fuzz_link [INPUTS [SEED [JSON]]]  (default 3000 inputs, seed 1). Exit 0 when no
 * invariant was violated, 1 otherwise. Finding F3 (an unsigned hil_sensor frame blocked
 * the link for good on a non-HIL board, fixed in the link) is probed by --hil-probe: exit 0 if the link
 * survives it, 1 if it goes deaf.
 */

#define PEND_MAX (1u << 20)
#define MAX_ACKS 4096
#define KEYB     0x5Cu

typedef struct {
    safety_mode_t mode;
    safety_trip_t trip;
    uint8_t hash[GAINS_HASH_LEN];
    uint16_t n_entries;
    uint16_t decimation;
    float airspeed;
} snap_t;

typedef struct {
    link_params_t lp;
    link_state_t ls;
    app_params_t ap;
    app_state_t app;
    app_out_t out;
    proto_params_t gs;
    proto_rx_state_t gsrx;
    uint64_t counter;
    uint32_t tick;
    uint64_t rng;
    uint8_t pend[PEND_MAX];
    size_t pend_len;
    /* acks decoded this input */
    int n_acks;
    struct {
        int32_t seq;
        int8_t result;
    } acks[MAX_ACKS];
    int64_t last_tlm_tick;
    /* results */
    uint64_t inputs, bytes, ticks, frames_sent, violations, tick_faults, state_faults, count_faults, live_faults, nacks,
        acks_ok, valid_pushed, retries;
    int last_case;
    int32_t seq;
    uint8_t set_hash[GAINS_HASH_LEN];
    uint8_t last_frame[PROTO_WIRE_MAX];
    size_t last_frame_len;
} h_t;

static h_t H; /* one harness; too big for the stack */

static uint64_t rnd(h_t *h)
{
    h->rng ^= h->rng << 13;
    h->rng ^= h->rng >> 7;
    h->rng ^= h->rng << 17;
    return h->rng;
}
static uint32_t rn(h_t *h, uint32_t n) { return (uint32_t)(rnd(h) % n); }

static void violation(h_t *h, uint64_t *which, const char *what)
{
    (*which)++;
    if (h->violations++ < 10) fprintf(stderr, "fuzz_link: input %llu: %s\n", (unsigned long long)h->inputs, what);
}

static snap_t snap(const h_t *h)
{
    snap_t s;
    memset(&s, 0, sizeof s);
    s.mode = h->app.safety.mode;
    s.trip = h->app.safety.trip;
    const gains_set_t *g = gains_active(&h->app.gains);
    memcpy(s.hash, g->hash, GAINS_HASH_LEN);
    s.n_entries = g->n_entries;
    s.decimation = h->app.decimation;
    s.airspeed = h->app.airspeed_m_s;
    return s;
}

static void push(h_t *h, const uint8_t *b, size_t n)
{
    if (n > PEND_MAX - h->pend_len) n = PEND_MAX - h->pend_len;
    memcpy(h->pend + h->pend_len, b, n);
    h->pend_len += n;
    h->bytes += n;
}

/* Frame a message as the ground station; returns the wire length (also kept as last_frame). */
static size_t enc(h_t *h, const proto_msg_t *m, uint8_t *buf)
{
    int n = proto_encode_frame(&h->gs, m, ++h->counter, buf, PROTO_WIRE_MAX);
    if (n <= 0) {
        fprintf(stderr, "fuzz_link: encode failed (%d)\n", n);
        exit(2);
    }
    memcpy(h->last_frame, buf, (size_t)n);
    h->last_frame_len = (size_t)n;
    return (size_t)n;
}

static void drain(h_t *h)
{
    const uint8_t *b;
    size_t n = link_tx_peek(&h->ls, &b);
    size_t used;
    static proto_msg_t m;
    const uint8_t *p = b;
    size_t left = n;
    while (left && proto_rx_step(&h->gsrx, &h->gs, p, left, &used, &m) == 1) {
        p += used;
        left -= used;
        if (m.channel == PROTO_CH_ACK && h->n_acks < MAX_ACKS) {
            h->acks[h->n_acks].seq = m.u.ack.seq;
            h->acks[h->n_acks].result = m.u.ack.result;
            h->n_acks++;
        } else if (m.channel == PROTO_CH_TELEMETRY) {
            int64_t t = (int64_t)m.u.telemetry.tick;
            if (h->last_tlm_tick >= 0 && t != h->last_tlm_tick + (int64_t)h->app.decimation &&
                t != h->last_tlm_tick + 1)
                violation(h, &h->tick_faults, "telemetry tick not continuous");
            h->last_tlm_tick = t;
        }
    }
    link_tx_consume(&h->ls, n);
}

static void tick(h_t *h)
{
    if ((h->tick + 1) % 100 == 0 && h->app.safety.mode == SAFETY_ARMED) {
        /* the ground station's heartbeat keeps an armed rig alive */
        static proto_msg_t m;
        static uint8_t buf[PROTO_WIRE_MAX];
        memset(&m, 0, sizeof m);
        m.channel = PROTO_CH_GS_HEARTBEAT;
        m.u.gs_heartbeat.seq = ++h->seq;
        m.u.gs_heartbeat.boot_id = (int32_t)link_boot_id(&h->ls);
        int k = proto_encode_frame(&h->gs, &m, ++h->counter, buf, sizeof buf);
        if (k > 0) {
            push(h, buf, (size_t)k);
            h->valid_pushed++;
        }
    }
    size_t space = link_rx_space(&h->ls);
    size_t n = h->pend_len < space ? h->pend_len : space;
    size_t took = link_rx(&h->ls, &h->lp, &h->app, h->pend, n);
    memmove(h->pend, h->pend + took, h->pend_len - took);
    h->pend_len -= took;
    app_in_t in;
    memset(&in, 0, sizeof in);
    in.tick = ++h->tick;
    in.enc_raw_counts[0] = 1000;
    in.enc_raw_counts[1] = 2000;
    link_fill_in(&h->ls, &in);
    if (app_step(&h->app, &h->ap, &in, &h->out) != 0) violation(h, &h->tick_faults, "app_step failed");
    link_tx(&h->ls, &h->lp, &h->app, &h->ap, &h->out, in.tick, (uint64_t)in.tick * 1000u);
    drain(h);
    h->ticks++;
}

/* Tick until the ring, the inbox and the downlink tag queue are empty, then once more. */
static void settle(h_t *h)
{
    for (int guard = 0; (h->pend_len || h->ls.inbox_len || link_tx_tags_pending(&h->ls)) && guard < 100000; guard++)
        tick(h);
    tick(h);
}

static uint64_t errors(const h_t *h)
{
    const proto_counters_t *c = link_rx_counters(&h->ls);
    uint64_t t = 0;
    for (int k = 0; k < PROTO_ERR_COUNT; k++) t += c->err[k];
    return t;
}
static uint64_t oks(const h_t *h) { return link_rx_counters(&h->ls)->frames_ok; }
/* Gain-entry frames the link cut unverified (not disarmed): counted by the link, not as rx errors. */
static uint64_t cuts(const h_t *h)
{
    const link_counters_t *c = link_counters(&h->ls);
    return (uint64_t)c->entries_cut_refused + c->entries_cut_dropped;
}

/* Non-empty runs between delimiters in b, which is sent between two delimiters. */
static uint64_t runs(const uint8_t *b, size_t n)
{
    uint64_t r = 0;
    int in = 0;
    for (size_t i = 0; i < n; i++) {
        if (b[i] == 0) {
            if (in) r++;
            in = 0;
        } else {
            in = 1;
        }
    }
    return r + (uint64_t)in; /* the trailing delimiter ends the last run */
}

static proto_msg_t cmd(h_t *h, int8_t op)
{
    proto_msg_t m;
    memset(&m, 0, sizeof m);
    m.channel = PROTO_CH_COMMAND;
    m.u.command.op = op;
    m.u.command.seq = ++h->seq;
    return m;
}

static int8_t ack_of(const h_t *h, int32_t seq, int *count)
{
    int8_t r = -1;
    *count = 0;
    for (int i = 0; i < h->n_acks; i++)
        if (h->acks[i].seq == seq) {
            r = h->acks[i].result;
            (*count)++;
        }
    return r;
}

/* Send a valid signed request and return its ack result (-1: no ack). */
static int8_t request(h_t *h, const proto_msg_t *m, int32_t seq)
{
    static uint8_t buf[PROTO_WIRE_MAX];
    h->n_acks = 0;
    push(h, buf, enc(h, m, buf));
    settle(h);
    int n;
    return ack_of(h, seq, &n);
}

static void entry(aeroctl_msgs_gain_entry_t *e, int32_t seq, const uint8_t hash[32], int16_t index, int16_t count,
                  float lo, float hi)
{
    wire_entry_fill(e, "fuzz", 0, index, count, lo, hi, 1000.0f);
    e->seq = seq;
    memcpy(e->set_hash, hash, 32);
    proto_gain_entry_digest(e, e->digest);
}

static void setup(h_t *h, uint64_t seed)
{
    memset(h, 0, sizeof *h);
    h->rng = seed * 0x9E3779B97F4A7C15ull + 1;
    h->lp.proto.rx_direction = PROTO_DIR_UP;
    h->lp.proto.key_valid = 1;
    for (int i = 0; i < 32; i++) h->lp.proto.key[i] = (uint8_t)(KEYB + 7 * i);
    h->lp.tick_hz = 1000.0f;
    h->lp.status_period_ticks = 0;
    memcpy(h->lp.fw_version, "fuzz", 4);
    h->gs = h->lp.proto;
    h->gs.rx_direction = PROTO_DIR_DOWN;
    h->counter = 1000;
    h->last_tlm_tick = -1;
    proto_rx_init(&h->gsrx);
    app_params_default(&h->ap, 1000.0f, NULL);
    h->ap.telemetry_decimation = 1;
    app_init(&h->app, &h->ap, NULL);
    link_init(&h->ls);
    for (int i = 0; i < 32; i++) h->set_hash[i] = (uint8_t)(0xA0 + i);
    /* the bridge's first heartbeat, echoing the boot id: the firmware's time (link.h); before
     * it the link takes no other signed frame */
    static proto_msg_t hb;
    static uint8_t buf[PROTO_WIRE_MAX];
    memset(&hb, 0, sizeof hb);
    hb.channel = PROTO_CH_GS_HEARTBEAT;
    hb.u.gs_heartbeat.boot_id = (int32_t)link_boot_id(&h->ls);
    int k = proto_encode_frame(&h->gs, &hb, ++h->counter, buf, sizeof buf);
    if (k > 0) {
        push(h, buf, (size_t)k);
        h->valid_pushed++;
    }
}

/* Upload + commit a one-entry set valid on [5, 30) m/s; airspeed 20. Returns 0 on success. */
static int install(h_t *h)
{
    static proto_msg_t m;
    memset(&m, 0, sizeof m);
    m.channel = PROTO_CH_GAIN_ENTRY;
    int32_t s = ++h->seq;
    entry(&m.u.gain_entry, s, h->set_hash, 0, 1, 5.0f, 30.0f);
    if (request(h, &m, s) != AEROCTL_MSGS_ACK_T_RESULT_OK) return -1;
    m = cmd(h, AEROCTL_MSGS_COMMAND_T_OP_COMMIT_GAINS);
    if (request(h, &m, m.u.command.seq) != AEROCTL_MSGS_ACK_T_RESULT_OK) return -2;
    m = cmd(h, AEROCTL_MSGS_COMMAND_T_OP_SELECT_AIRSPEED);
    m.u.command.airspeed_m_s = 20.0f;
    if (request(h, &m, m.u.command.seq) != AEROCTL_MSGS_ACK_T_RESULT_OK) return -3;
    return 0;
}

static int arm(h_t *h, uint8_t *frame_out, size_t *len_out)
{
    static proto_msg_t m;
    m = cmd(h, AEROCTL_MSGS_COMMAND_T_OP_ARM);
    memcpy(m.u.command.expect_gain_set_hash, h->set_hash, 32);
    int8_t r = request(h, &m, m.u.command.seq);
    if (frame_out) {
        memcpy(frame_out, h->last_frame, h->last_frame_len);
        *len_out = h->last_frame_len;
    }
    return r == AEROCTL_MSGS_ACK_T_RESULT_OK && h->app.safety.mode == SAFETY_ARMED ? 0 : -1;
}

static void check_live(h_t *h)
{
    static proto_msg_t m;
    m = cmd(h, AEROCTL_MSGS_COMMAND_T_OP_STATUS);
    if (request(h, &m, m.u.command.seq) != AEROCTL_MSGS_ACK_T_RESULT_OK)
        violation(h, &h->live_faults, "link no longer answers a valid status request");
}

/* Feed raw bytes (a bad input): nothing may change, every delimited run is one counted error
 * (or, while not disarmed, one cut gain-entry frame), and only the harness's own heartbeats
 * count as good frames meanwhile. */
static void bad_bytes(h_t *h, const uint8_t *b, size_t n)
{
    snap_t before = snap(h);
    uint64_t e0 = errors(h) + cuts(h), ok0 = oks(h), v0 = h->valid_pushed;
    static const uint8_t z = 0;
    push(h, &z, 1);
    push(h, b, n);
    push(h, &z, 1);
    h->n_acks = 0;
    settle(h);
    uint64_t want = runs(b, n);
    h->frames_sent += want;
    if (errors(h) + cuts(h) - e0 != want) {
        char msg[96];
        snprintf(msg, sizeof msg, "bad frames not counted exactly once each (%llu counted, %llu sent)",
                 (unsigned long long)(errors(h) + cuts(h) - e0), (unsigned long long)want);
        violation(h, &h->count_faults, msg);
    }
    if (oks(h) - ok0 != h->valid_pushed - v0) violation(h, &h->state_faults, "a bad input was accepted as a frame");
    snap_t after = snap(h);
    if (memcmp(&before, &after, sizeof before) != 0) violation(h, &h->state_faults, "state changed on bad bytes");
    h->inputs++;
}

/* A valid signed request with a bad field: exactly one NACK, no state change. */
static void bad_request(h_t *h, const proto_msg_t *m, int32_t seq)
{
    snap_t before = snap(h);
    static uint8_t buf[PROTO_WIRE_MAX];
    h->n_acks = 0;
    push(h, buf, enc(h, m, buf));
    h->frames_sent++;
    settle(h);
    int count;
    int8_t r = ack_of(h, seq, &count);
    if (count != 1)
        violation(h, &h->count_faults, "signed bad request not acked exactly once");
    else if (r == AEROCTL_MSGS_ACK_T_RESULT_OK) {
        char msg[96];
        snprintf(msg, sizeof msg, "signed bad request (case %d) acked OK", h->last_case);
        violation(h, &h->state_faults, msg);
    } else
        h->nacks++;
    /* one in four: the ground station retries it (fresh counter, same seq), as after a late
     * ack; the link answers with the remembered NACK, exactly once, without judging it again */
    if (count == 1 && rn(h, 4) == 0) {
        h->n_acks = 0;
        push(h, buf, enc(h, m, buf));
        h->frames_sent++;
        settle(h);
        int count2;
        int8_t r2 = ack_of(h, seq, &count2);
        if (count2 != 1 || r2 != r)
            violation(h, &h->count_faults, "retried bad request not answered once with its NACK");
        else
            h->retries++;
    }
    snap_t after = snap(h);
    if (memcmp(&before, &after, sizeof before) != 0)
        violation(h, &h->state_faults, "state changed on a refused request");
    h->inputs++;
}

static size_t random_bytes(h_t *h, uint8_t *b, size_t cap)
{
    size_t n = 1 + rn(h, rn(h, 8) == 0 ? (uint32_t)cap : 300u);
    if (n > cap) n = cap;
    int zeros = (int)rn(h, 3); /* 0: no delimiters inside, else sparse ones */
    for (size_t i = 0; i < n; i++) {
        b[i] = (uint8_t)rnd(h);
        if (!zeros && b[i] == 0) b[i] = 1;
        if (zeros && b[i] == 0 && rn(h, 4)) b[i] = 0x55;
    }
    return n;
}

/* A valid signed frame of a random kind, then mutated so it can no longer pass. */
static size_t mutated(h_t *h, uint8_t *b)
{
    static proto_msg_t m;
    int kind = (int)rn(h, 4);
    if (kind == 0) {
        m = cmd(h, (int8_t)(1 + rn(h, 10)));
        m.u.command.airspeed_m_s = 20.0f;
    } else if (kind == 1) {
        memset(&m, 0, sizeof m);
        m.channel = PROTO_CH_GS_HEARTBEAT;
        m.u.gs_heartbeat.seq = ++h->seq;
    } else if (kind == 2) {
        memset(&m, 0, sizeof m);
        m.channel = PROTO_CH_GAIN_ENTRY;
        entry(&m.u.gain_entry, ++h->seq, h->set_hash, 0, 1, 5.0f, 30.0f);
    } else {
        m = cmd(h, AEROCTL_MSGS_COMMAND_T_OP_DISARM);
    }
    /* frame it (without the delimiter) */
    size_t n = enc(h, &m, b) - 1;
    static uint8_t orig[PROTO_WIRE_MAX];
    const size_t n0 = n;
    memcpy(orig, b, n);
    int how = (int)rn(h, 6);
    switch (how) {
    case 0: /* bit flips */
        for (uint32_t k = 1 + rn(h, 4); k; k--) {
            size_t i = rn(h, (uint32_t)n);
            b[i] ^= (uint8_t)(1u << rn(h, 8));
            if (!b[i]) b[i] = 0x80;
        }
        break;
    case 1: { /* one byte set to another non-zero value */
        size_t i = rn(h, (uint32_t)n);
        b[i] = (uint8_t)(b[i] == 0xFF ? 1 : b[i] + 1 + rn(h, 0xFFu - b[i]));
        break;
    }
    case 2: /* truncated */ n = n > 2 ? 1 + rn(h, (uint32_t)n - 1) : 1; break;
    case 3: { /* bytes inserted */
        size_t i = rn(h, (uint32_t)n), k = 1 + rn(h, 8);
        memmove(b + i + k, b + i, n - i);
        for (size_t j = 0; j < k; j++) b[i + j] = (uint8_t)(1 + rn(h, 255));
        n += k;
        break;
    }
    case 4: { /* a delimiter in the middle: two runs */
        size_t i = 1 + rn(h, (uint32_t)n - 2);
        b[i] = 0;
        break;
    }
    default: /* a valid status request, sent once (accepted), then replayed */
        m = cmd(h, AEROCTL_MSGS_COMMAND_T_OP_STATUS);
        n = enc(h, &m, b) - 1;
        push(h, b, n);
        static const uint8_t z = 0;
        push(h, &z, 1);
        h->valid_pushed++; /* its first copy is a good frame; settled below */
        h->n_acks = 0;
        settle(h);
        break;
    }
    if (how != 5 && n == n0 && memcmp(b, orig, n) == 0) /* flips that cancelled out */
        b[n / 2] = (uint8_t)(b[n / 2] == 1 ? 2 : 1);
    return n;
}

static void out_of_range(h_t *h)
{
    static proto_msg_t m;
    static const float bad_f[] = {NAN, INFINITY, -INFINITY, -1.0f, 1e9f, -0.0001f};
    h->last_case = (int)rn(h, 10);
    switch (h->last_case) {
    case 0: { /* unknown op: none of OP_ARM (1) .. OP_RESET, the highest */
        int8_t op;
        do op = (int8_t)rnd(h);
        while (op >= 1 && op <= AEROCTL_MSGS_COMMAND_T_OP_RESET);
        m = cmd(h, op);
        break;
    }
    case 1: m = cmd(h, AEROCTL_MSGS_COMMAND_T_OP_SELECT_ENTRY); break;
    case 2:
        m = cmd(h, AEROCTL_MSGS_COMMAND_T_OP_SET_DECIMATION);
        m.u.command.telemetry_decimation = rn(h, 2) ? -(int32_t)rn(h, 100000) : 65536 + (int32_t)rn(h, 1 << 20);
        break;
    case 3:
        m = cmd(h, AEROCTL_MSGS_COMMAND_T_OP_SELECT_AIRSPEED);
        m.u.command.airspeed_m_s = bad_f[rn(h, 6)];
        break;
    case 4: /* arm with the wrong set hash */
        m = cmd(h, AEROCTL_MSGS_COMMAND_T_OP_ARM);
        memset(m.u.command.expect_gain_set_hash, (int)(1 + rn(h, 255)), 32);
        break;
    case 5: /* excitation while disarmed, or with NaN amplitude */
        m = cmd(h, AEROCTL_MSGS_COMMAND_T_OP_EXCITE_START);
        m.u.command.excite_kind = (int8_t)rn(h, 5);
        m.u.command.excite_amplitude_rad = rn(h, 2) ? NAN : 0.01f;
        m.u.command.excite_f0_hz = 1.0f;
        m.u.command.excite_f1_hz = 1.0f;
        m.u.command.excite_duration_s = rn(h, 2) ? -1.0f : 1.0f;
        break;
    case 6: /* commit with nothing staged */ m = cmd(h, AEROCTL_MSGS_COMMAND_T_OP_COMMIT_GAINS); break;
    case 7: { /* gain entry: NaN/Inf somewhere, digest made to match */
        memset(&m, 0, sizeof m);
        m.channel = PROTO_CH_GAIN_ENTRY;
        entry(&m.u.gain_entry, ++h->seq, h->set_hash, 0, 1, 5.0f, 30.0f);
        aeroctl_msgs_gain_entry_t *e = &m.u.gain_entry;
        float v = bad_f[rn(h, 3)];
        switch (rn(h, 5)) {
        case 0: e->Phi[rn(h, 2) ? 0 : 17] = v; break;
        case 1: e->K[0] = v; break;
        case 2: e->L[0] = v; break;
        case 3: e->airspeed_hi_m_s = v; break;
        default: e->tick_rate_hz = v; break;
        }
        proto_gain_entry_digest(e, e->digest);
        break;
    }
    case 8: { /* gain entry: sizes and formats out of range */
        memset(&m, 0, sizeof m);
        m.channel = PROTO_CH_GAIN_ENTRY;
        entry(&m.u.gain_entry, ++h->seq, h->set_hash, 0, 1, 5.0f, 30.0f);
        aeroctl_msgs_gain_entry_t *e = &m.u.gain_entry;
        switch (rn(h, 5)) {
        case 0: e->n_states = (int8_t)(17 + rn(h, 111)); break;
        case 1: e->n_states = (int8_t) - (int)(1 + rn(h, 128)); break;
        case 2:
            e->entry_count = (int16_t)(9 + rn(h, 1000));
            e->entry_index = 0;
            break;
        case 3: e->entry_index = (int16_t)(1 + rn(h, 100)); break;
        default: e->phi_frac_bits = (int8_t)(32 + rn(h, 90)); break;
        }
        proto_gain_entry_digest(e, e->digest);
        break;
    }
    default: /* gain entry with a wrong digest */
        memset(&m, 0, sizeof m);
        m.channel = PROTO_CH_GAIN_ENTRY;
        entry(&m.u.gain_entry, ++h->seq, h->set_hash, 0, 1, 5.0f, 30.0f);
        m.u.gain_entry.digest[rn(h, 32)] ^= (uint8_t)(1 + rn(h, 255));
        break;
    }
    int32_t seq = m.channel == PROTO_CH_COMMAND ? m.u.command.seq : m.u.gain_entry.seq;
    bad_request(h, &m, seq);
}

/* Floods: garbage beyond the inbox, then valid status requests beyond one tick's worth. */
static void floods(h_t *h)
{
    static uint8_t b[256 * 1024];
    size_t n = sizeof b;
    for (size_t i = 0; i < n; i++) b[i] = (uint8_t)(rnd(h) | 1);
    for (size_t i = 1500; i < n; i += 1500 + rn(h, 3000)) b[i] = 0;
    bad_bytes(h, b, n);
    /* 2000 valid status requests at once: each acked OK exactly once, tick kept */
    static uint8_t fb[2000 * 192]; /* a signed command_t frame is under 150 bytes on the wire */
    size_t len = 0;
    int32_t first = h->seq + 1;
    static proto_msg_t m;
    for (int i = 0; i < 2000; i++) {
        m = cmd(h, AEROCTL_MSGS_COMMAND_T_OP_STATUS);
        len += enc(h, &m, fb + len);
    }
    snap_t before = snap(h);
    h->n_acks = 0;
    push(h, fb, len);
    h->frames_sent += 2000;
    settle(h);
    int okc = 0;
    for (int i = 0; i < h->n_acks; i++)
        if (h->acks[i].seq >= first && h->acks[i].seq < first + 2000 &&
            h->acks[i].result == AEROCTL_MSGS_ACK_T_RESULT_OK)
            okc++;
    if (okc != 2000) violation(h, &h->count_faults, "flood of valid requests: not every one acked OK once");
    h->acks_ok += (uint64_t)okc;
    snap_t after = snap(h);
    if (memcmp(&before, &after, sizeof before) != 0) violation(h, &h->state_faults, "state changed on status flood");
    h->inputs++;
}

/* One valid SELECT_AIRSPEED split at every byte boundary, halves on consecutive ticks. */
static void splits(h_t *h)
{
    static proto_msg_t m;
    static uint8_t b[PROTO_WIRE_MAX];
    for (size_t cut = 1;; cut++) {
        m = cmd(h, AEROCTL_MSGS_COMMAND_T_OP_SELECT_AIRSPEED);
        float want = 10.0f + (float)(cut % 15);
        m.u.command.airspeed_m_s = want;
        size_t n = enc(h, &m, b);
        if (cut >= n) break;
        h->n_acks = 0;
        push(h, b, cut);
        tick(h);
        push(h, b + cut, n - cut);
        settle(h);
        int count;
        int8_t r = ack_of(h, m.u.command.seq, &count);
        if (count != 1 || r != AEROCTL_MSGS_ACK_T_RESULT_OK || h->app.airspeed_m_s != want)
            violation(h, &h->count_faults, "split frame not accepted exactly once");
        else
            h->acks_ok++;
        h->frames_sent++;
        h->inputs++;
    }
}

static int campaign(h_t *h, uint64_t n_inputs)
{
    if (install(h) != 0) {
        fprintf(stderr, "fuzz_link: could not install the test gain set\n");
        return 2;
    }
    static uint8_t b[8192];
    uint64_t armed_inputs = 0;
    splits(h);
    floods(h);
    /* disarmed, then armed (heartbeats keep it alive), then disarmed again */
    for (int phase = 0; phase < 2; phase++) {
        uint64_t stop = h->inputs + (n_inputs > h->inputs ? (n_inputs - h->inputs) / (2 - (uint64_t)phase) : 0);
        if (phase == 1) {
            static uint8_t armf[PROTO_WIRE_MAX];
            size_t arml = 0;
            if (arm(h, armf, &arml) != 0) {
                fprintf(stderr, "fuzz_link: could not arm\n");
                return 2;
            }
            bad_bytes(h, armf, arml - 1); /* replay of the accepted ARM */
        }
        while (h->inputs < stop) {
            uint32_t c = rn(h, phase ? 2 : 3);
            if (c == 0)
                bad_bytes(h, b, random_bytes(h, b, sizeof b));
            else if (c == 1) {
                size_t n = mutated(h, b);
                bad_bytes(h, b, n);
            } else
                out_of_range(h);
            if (phase) armed_inputs++;
            if (h->inputs % 256 == 0) check_live(h);
        }
        if (phase == 1 && h->app.safety.mode != SAFETY_ARMED)
            violation(h, &h->state_faults, "left ARMED without a valid command");
    }
    check_live(h);
    printf("armed_inputs=%llu\n", (unsigned long long)armed_inputs);
    return 0;
}

/* F3 probe: one unsigned hil_sensor frame on a board that never takes it. */
static int hil_probe(h_t *h)
{
    static proto_msg_t m;
    static uint8_t b[PROTO_WIRE_MAX];
    memset(&m, 0, sizeof m);
    m.channel = PROTO_CH_HIL_SENSOR;
    int n = proto_encode_frame(&h->gs, &m, 0, b, sizeof b);
    if (n <= 0) return 2;
    push(h, b, (size_t)n);
    settle(h);
    m = cmd(h, AEROCTL_MSGS_COMMAND_T_OP_STATUS);
    int8_t r = request(h, &m, m.u.command.seq);
    printf("hil_probe: status request after an unsigned hil_sensor frame: %s\n",
           r == AEROCTL_MSGS_ACK_T_RESULT_OK ? "acked OK" : "no answer (link blocked)");
    return r == AEROCTL_MSGS_ACK_T_RESULT_OK ? 0 : 1;
}

int main(int argc, char **argv)
{
    h_t *h = &H;
    if (argc > 1 && !strcmp(argv[1], "--hil-probe")) {
        setup(h, 1);
        return hil_probe(h);
    }
    char *end;
    uint64_t n = argc > 1 ? strtoull(argv[1], &end, 10) : 3000;
    if (argc > 1 && (*end || n == 0)) {
        fprintf(stderr, "fuzz_link: error: INPUTS must be a positive integer, got '%s'\n", argv[1]);
        return 2;
    }
    uint64_t seed = argc > 2 ? strtoull(argv[2], &end, 10) : 1;
    if (argc > 2 && *end) {
        fprintf(stderr, "fuzz_link: error: SEED must be an integer, got '%s'\n", argv[2]);
        return 2;
    }
    setup(h, seed);
    int rc = campaign(h, n);
    if (rc) return rc;
    const link_counters_t *lc = link_counters(&h->ls);
    const proto_counters_t *pc = link_rx_counters(&h->ls);
    uint64_t errs = errors(h);
    printf(
        "inputs=%llu bytes=%llu ticks=%llu frames_sent=%llu rx_errors=%llu rx_ok=%u nacks=%llu acks_ok=%llu "
        "refused_by_link=%u retries=%llu retries_answered=%u violations=%llu tick_faults=%llu state_faults=%llu count_faults=%llu live_faults=%llu\n",
        (unsigned long long)h->inputs, (unsigned long long)h->bytes, (unsigned long long)h->ticks,
        (unsigned long long)h->frames_sent, (unsigned long long)errs, pc->frames_ok, (unsigned long long)h->nacks,
        (unsigned long long)h->acks_ok, lc->refused_by_link, (unsigned long long)h->retries, lc->retries_answered,
        (unsigned long long)h->violations, (unsigned long long)h->tick_faults, (unsigned long long)h->state_faults,
        (unsigned long long)h->count_faults, (unsigned long long)h->live_faults);
    for (int k = 0; k < PROTO_ERR_COUNT; k++) printf("rx_err_%s=%u\n", proto_err_name((proto_err_t)k), pc->err[k]);
    printf("entries_cut_refused=%u\nentries_cut_dropped=%u\n", lc->entries_cut_refused, lc->entries_cut_dropped);
    if (argc > 3) {
        FILE *f = fopen(argv[3], "w");
        if (!f) {
            fprintf(stderr, "fuzz_link: error: cannot write %s\n", argv[3]);
            return 2;
        }
        fprintf(f,
                "{\"seed\": %llu, \"inputs\": %llu, \"bytes\": %llu, \"ticks\": %llu, \"frames_sent\": %llu, "
                "\"rx_errors\": %llu, \"nacks\": %llu, \"retries\": %llu, \"violations\": %llu, \"tick_faults\": %llu, "
                "\"state_faults\": %llu, \"count_faults\": %llu, \"live_faults\": %llu}\n",
                (unsigned long long)seed, (unsigned long long)h->inputs, (unsigned long long)h->bytes,
                (unsigned long long)h->ticks, (unsigned long long)h->frames_sent, (unsigned long long)errs,
                (unsigned long long)h->nacks, (unsigned long long)h->retries, (unsigned long long)h->violations,
                (unsigned long long)h->tick_faults, (unsigned long long)h->state_faults,
                (unsigned long long)h->count_faults, (unsigned long long)h->live_faults);
        fclose(f);
    }
    return h->violations ? 1 : 0;
}
